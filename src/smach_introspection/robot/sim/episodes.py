"""Episodes of the simulated cell, one after another on one continuous clock: each a fresh
``SimRobot`` in a cell with the task's scene, the task's world in it, its
``AnomalyInjector`` and the injection requests waiting on it. The task's parts come from
the caller as factories (the simulator knows no task). ROS-free; the sim node's
``~reset`` is ``Episodes.reset``.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable

from .anomalies import AnomalyInjector
from .cell import SimScene
from .config import SimConfig
from .injections import InjectionQueue, InjectorFeed
from .robot import SimRobot

#: Makes an episode's scene: a fresh one per episode.
MakeScene = Callable[[], SimScene]
#: Makes the task's world on an episode's robot (e.g. its simulated human's hand-overs).
MakeWorld = Callable[[SimRobot], Any]
#: Makes an episode's injector: (robot, world, seed) -> injector.
MakeInjector = Callable[[SimRobot, Any, int], AnomalyInjector]


class Episodes:
    """The current episode (``robot``, ``world``, ``injector``, ``injections``,
    ``feed``) of ``config``; ``now()`` is its time on the clock that goes on across
    resets."""

    def __init__(self, config: SimConfig, make_scene: MakeScene, make_world: MakeWorld,
                 make_injector: MakeInjector) -> None:
        self.config = config
        self._make_scene = make_scene
        self._make_world = make_world
        self._make_injector = make_injector
        self.robot = SimRobot(config, scene=make_scene())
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
        robot = SimRobot(config, scene=self._make_scene())
        if not config.gui:
            old.close()
        self.robot, self.config = robot, config
        self.time_offset = end + robot.control_period - robot.now()
        self._populate()

    def _populate(self) -> None:
        """The episode's world and injector, on the robot from its first period (the
        injector follows the skill tags from the first one)."""
        self.world = self._make_world(self.robot)
        self.injector = self._make_injector(self.robot, self.world, self.config.seed)
        self.injections = InjectionQueue(self.injector)
        self.feed = InjectorFeed(self.injector)

    def close(self) -> None:
        self.robot.close()
