"""The assembly task in the simulated cell (``AssemblySimulation``, the plug-in's
``simulation()``): the scene built into a ``SimRobot``'s cell, which anomalies can happen
in which skill (``ASSEMBLY_ANOMALIES``), the injector of one run and the episode (a run
is one peg; it completed when the peg is in the hole).

A prototype of the contract's simulated part: its injector is this package's
``AssemblyAnomalies`` (its log holds ``anomalies.Happened``), and the simulated teacher
is not written yet.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

import smach_introspection.core as smach
from smach_introspection.robot.sim import SimConfig, SimRobot

from ..episode import Reentry
from ..plugin import AnomalyKinds, TaskError
from .anomalies import AssemblyAnomalies, CableAcross, RandomAnomalies
from .scene import AssemblyLayout, AssemblyScene
from .task import SKILLS, AssemblyConfig

#: which anomalies the assembly cell has, in which skills, and where in them they start
#: (fractions of the skill's duration: the tool only while the transfer moves across,
#: the jam before the peg reaches the fixture)
ASSEMBLY_ANOMALIES = AnomalyKinds(
    accidental=("human_collision", "tool_collision", "peg_slip", "no_object", "jam"),
    skills={
        "human_collision": ("home", "pre_grasp", "transfer", "retract"),
        "tool_collision": ("transfer",),
        "peg_slip": ("transfer", "align"),
        "no_object": ("pre_grasp",),
        "jam": ("transfer",),
    },
    windows={
        "human_collision": (0.2, 0.8), "tool_collision": (0.3, 0.4), "peg_slip": (0.2, 0.7),
        "no_object": (0.2, 0.8), "jam": (0.1, 0.6),
    },
    persistent="cable_across",
)


@dataclass(frozen=True)
class AssemblyRun:
    """The end of one run: ``completed`` when the machine succeeded with the peg in the
    hole."""

    completed: bool
    outcome: str
    inserted: bool


class AssemblyEpisode:
    """A run is one peg: each starts with the scene as built (``AssemblyScene.reset``),
    and completed means the peg ended in the hole. No re-entry hook yet."""

    starts: tuple[str, ...] = ()
    reentry: Reentry = Reentry()

    def __init__(self, scene: AssemblyScene) -> None:
        self.scene = scene
        self._runs = 0

    def begin(self, machine: smach.StateMachine) -> None:
        if self._runs:
            self.scene.reset()
        self._runs += 1

    def finish(self, machine: smach.StateMachine, outcome: str) -> AssemblyRun:
        inserted = self.scene.peg_inserted()
        return AssemblyRun(completed=outcome == "succeeded" and inserted, outcome=outcome, inserted=inserted)


class AssemblySimulation:
    """The assembly task in the simulated cell: the scene is its world, the cable
    across the transfer its persistent obstacle."""

    anomalies = ASSEMBLY_ANOMALIES

    def __init__(self, layout: AssemblyLayout | None = None, config: AssemblyConfig | None = None) -> None:
        self.layout = layout
        self.config = config or AssemblyConfig()

    def make(self, seed: int, objects: int | None = None, **sim: Any) -> tuple[SimRobot, AssemblyScene]:
        """The cell of ``seed`` with its scene (one peg: ``objects`` must be None or 1)."""
        if objects not in (None, 1):
            raise TaskError(f"the assembly scene holds one peg, got objects={objects}")
        robot = SimRobot(SimConfig(seed=seed, **sim))
        return robot, AssemblyScene.build(robot, self.layout)

    def injector(self, robot: SimRobot, world: AssemblyScene, seed: int, labels: Sequence[str] = (),
                 anomaly_rate: float = 0.0, persistent: bool = False,
                 durations: Mapping[str, float] | None = None) -> AssemblyAnomalies:
        """Each skill execution draws one of ``labels`` with probability ``anomaly_rate``
        (its own stream, ``[seed, 1]``); with ``persistent`` the cable is laid now, and
        stays."""
        kinds = self.anomalies
        unknown = [label for label in labels if label not in kinds.accidental]
        if unknown:
            raise ValueError(f"random anomalies must be of {list(kinds.accidental)}, got {unknown} "
                             f"(the cable is the persistent one: persistent=True)")
        timed = dict(self.config.durations if durations is None else durations)
        missing = [s for s in SKILLS if s not in timed]
        if missing:
            raise ValueError(f"no duration for skills {missing}")
        schedule = (RandomAnomalies(np.random.default_rng([seed, 1]), anomaly_rate, tuple(labels),
                                    kinds.skills, kinds.windows, timed)
                    if labels and anomaly_rate > 0 else None)
        injector = AssemblyAnomalies(robot, world, schedule=schedule)
        if persistent:
            injector.inject(CableAcross(config=self.config))
        return injector

    def teacher(self, world: Any, injector: Any) -> Any:
        raise TaskError("the assembly task has no simulated teacher yet: a taught recovery over the cable "
                        "is a transfer demonstrated higher (see test/unit/test_assembly_anomalies.py)")

    def episode(self, world: AssemblyScene, robot: Any, durations: Mapping[str, float] | None = None
                ) -> AssemblyEpisode:
        return AssemblyEpisode(world)
