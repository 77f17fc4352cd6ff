"""Episodes of the simulated cell, one after another on one continuous clock: each a fresh
``SimRobot`` with its ``SimulatedHuman``, its ``AnomalyInjector`` (made by the caller:
the simulator knows no task) and the injection requests waiting on it. ROS-free; the sim
node's ``~reset`` is ``Episodes.reset``.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

from .anomalies import AnomalyInjector
from .config import SimConfig
from .human import SimulatedHuman
from .injections import InjectionQueue, InjectorFeed
from .robot import SimRobot

#: Makes an episode's injector: (robot, human, seed) -> injector.
MakeInjector = Callable[[SimRobot, SimulatedHuman, int], AnomalyInjector]


class Episodes:
    """The current episode (``robot``, ``human``, ``injector``, ``injections``,
    ``feed``) of ``config``; ``now()`` is its time on the clock that goes on across
    resets."""

    def __init__(self, config: SimConfig, make_injector: MakeInjector) -> None:
        self.config = config
        self._make_injector = make_injector
        self.robot = SimRobot(config)
        self.time_offset = 0.0  # the clock = offset + robot.now()
        self._populate()

    def now(self) -> float:
        return self.time_offset + self.robot.now()

    def reset(self, seed: int | None = None) -> None:
        """A fresh episode (with ``seed``; None: the current one); its first frame comes
        one control period after the old episode's last."""
        old = self.robot
        config = self.config if seed is None else dataclasses.replace(self.config, seed=seed)
        end = self.now()
        if config.gui:
            old.close()  # pybullet allows one GUI per process
        robot = SimRobot(config)
        if not config.gui:
            old.close()
        self.robot, self.config = robot, config
        self.time_offset = end + robot.control_period - robot.now()
        self._populate()

    def _populate(self) -> None:
        """The episode's human and injector, on the robot from its first period (the
        injector follows the skill tags from the first one)."""
        self.human = SimulatedHuman(self.robot.cell)
        self.injector = self._make_injector(self.robot, self.human, self.config.seed)
        self.injections = InjectionQueue(self.injector)
        self.feed = InjectorFeed(self.injector)

    def close(self) -> None:
        self.robot.close()
