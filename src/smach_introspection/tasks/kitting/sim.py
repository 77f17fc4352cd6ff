"""The kitting task in the simulated cell (``KittingSimulation``, the plug-in's
``simulation()``): the cell and its simulated human, which anomalies can happen in which
skill (``KITTING_ANOMALIES``), what the anomaly injector must know of the task
(``injector_task``) and the injector of one kitting run (``kitting_injector``). The
simulator knows no task; this module hands it kitting's numbers."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Sequence

import numpy as np

from smach_introspection.robot.sim.anomalies import (
    DEFAULT_SKILLS,
    DEFAULT_WINDOWS,
    LABELS,
    WALL_COLLISION,
    AnomalyInjector,
    Planned,
    TaskProfile,
    random_schedule,
)
from smach_introspection.robot.sim.human import SimulatedHuman
from smach_introspection.robot.sim.robot import SimRobot
from smach_introspection.robot.sim.teacher import SimulatedTeacher

from ..plugin import AnomalyKinds
from .episode import HandOvers, KittingEpisode
from .task import KittingConfig


def injector_task(config: KittingConfig | None = None) -> TaskProfile:
    """The numbers of ``config`` (default: ``KittingConfig()``) the injector times and
    places its anomalies by: the skills' durations and the transfer's height."""
    config = config or KittingConfig()
    return TaskProfile(durations=dict(config.durations), approach_height=config.approach_height,
                       transfer_clearance=config.transfer_clearance)


def kitting_injector(robot: SimRobot, human: Any, seed: int, labels: Sequence[str] = (),
                     anomaly_rate: float = 0.0, lid: bool = False,
                     config: KittingConfig | None = None) -> AnomalyInjector:
    """The injector of one kitting run in the cell of ``seed``: each skill execution
    draws an anomaly of ``labels`` with probability ``anomaly_rate`` (its own stream,
    ``[seed, 1]``), and with ``lid`` the box's lid is raised as the run's first
    pre_place starts (the persistent anomaly, ``wall_collision``) and stays up. At the
    start, not later in the skill: a pre_place that is stopped early (a false alarm,
    another anomaly) must not take the lid with it; if it cannot be raised then, the
    next pre_place tries. ``config``: the task's timing and geometry (default:
    ``KittingConfig()``)."""
    unknown = [label for label in labels if label not in LABELS or label == WALL_COLLISION]
    if unknown:
        raise ValueError(f"random anomalies must be of {[a for a in LABELS if a != WALL_COLLISION]}, "
                         f"got {unknown} (the lid is the persistent one: lid=True)")
    if not 0.0 <= anomaly_rate <= 1.0:
        raise ValueError(f"anomaly_rate must be in [0, 1], got {anomaly_rate}")
    plan = [Planned(WALL_COLLISION, "pre_place", at=0.0)] if lid else []
    schedule = (random_schedule(np.random.default_rng([seed, 1]), anomaly_rate, tuple(labels))
                if labels and anomaly_rate > 0 else None)
    return AnomalyInjector(robot, human, plan=plan, schedule=schedule, task=injector_task(config))


#: which anomalies the kitting cell has, in which skills, and where in them they start
KITTING_ANOMALIES = AnomalyKinds(
    accidental=tuple(label for label in LABELS if label != WALL_COLLISION),
    skills={label: skills for label, skills in DEFAULT_SKILLS.items() if label != WALL_COLLISION},
    windows={label: window for label, window in DEFAULT_WINDOWS.items() if label != WALL_COLLISION},
    persistent=WALL_COLLISION,
)


class KittingSimulation:
    """The kitting task in the simulated cell: the simulated human is its world (it hands
    the objects over), the raised lid its persistent obstacle."""

    anomalies = KITTING_ANOMALIES

    def __init__(self, task: Any = None) -> None:
        self.task = task

    def make(self, seed: int, objects: int | None = None, **sim: Any) -> tuple[SimRobot, SimulatedHuman]:
        from smach_introspection.robot.sim.config import SimConfig

        config = SimConfig(seed=seed, **({} if objects is None else {"objects": objects}), **sim)
        robot = SimRobot(config)
        return robot, SimulatedHuman(robot.cell)

    def injector(self, robot: SimRobot, world: Any, seed: int, labels: Sequence[str] = (),
                 anomaly_rate: float = 0.0, persistent: bool = False,
                 durations: Mapping[str, float] | None = None) -> AnomalyInjector:
        config = None if durations is None else KittingConfig(durations=dict(durations))
        return kitting_injector(robot, world, seed, labels, anomaly_rate, lid=persistent, config=config)

    def teacher(self, world: Any, injector: Any) -> SimulatedTeacher:
        return SimulatedTeacher(world, injector)

    def episode(self, world: SimulatedHuman, robot: Any,
                durations: Mapping[str, float] | None = None) -> KittingEpisode:
        config = None if durations is None else KittingConfig(durations=dict(durations))
        return KittingEpisode(world, lambda: HandOvers(len(world.cell.specs), len(world.taken_back),
                                                       len(world.returned)), robot, config)
