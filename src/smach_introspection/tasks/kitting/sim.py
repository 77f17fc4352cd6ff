"""The kitting task in the simulated cell (``KittingSimulation``, the plug-in's
``simulation()``): the scene and the world it builds in the generic cell
(``scene.py``), which anomalies can happen in which skill (``KITTING_ANOMALIES``, the
single source of kitting's skills and windows), what the anomaly injector must know of
the task (``kitting_profile``: those, the skills the generic effects need, the lid of
``anomalies.py``) and the injector of one kitting run (``kitting_injector``). The
simulator knows no task; this module hands it kitting's numbers."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Sequence

from smach_introspection.robot.sim.anomalies import (
    HUMAN_COLLISION,
    HUMAN_COLLISION_WITH_OBJECT,
    NO_OBJECT,
    OBJECT_SLIP,
    TOOL_COLLISION,
    AnomalyInjector,
)
from smach_introspection.robot.sim.robot import SimRobot

from ..plugin import AnomalyKinds
from ..simulation import SceneSimulation
from .anomalies import WALL_COLLISION, KittingProfile, LidEffect
from .episode import KittingEpisode
from .scene import KittingScene, SimKittingWorld
from .task import KittingConfig

#: which anomalies the kitting cell has, in which skills, and where in them they start
#: (the persistent lid too, for a schedule that raises it at random: it is raised while
#: the hand is away from the box and shows in pre_place)
KITTING_ANOMALIES = AnomalyKinds(
    accidental=(HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT, TOOL_COLLISION, OBJECT_SLIP, NO_OBJECT),
    skills={
        HUMAN_COLLISION: ("home", "pre_pick", "pick", "retract"),
        HUMAN_COLLISION_WITH_OBJECT: ("lift", "pre_place"),
        TOOL_COLLISION: ("home", "pre_pick", "pre_place"),
        OBJECT_SLIP: ("lift", "pre_place"),
        NO_OBJECT: ("pre_pick",),
        WALL_COLLISION: ("pre_pick", "pick", "lift"),
    },
    windows={
        HUMAN_COLLISION: (0.1, 0.9),
        HUMAN_COLLISION_WITH_OBJECT: (0.1, 0.9),
        TOOL_COLLISION: (0.1, 0.4),  # while the way ahead is still outside the box
        OBJECT_SLIP: (0.1, 0.8),
        NO_OBJECT: (0.1, 0.8),
        WALL_COLLISION: (0.0, 1.0),
    },
    persistent=WALL_COLLISION,
)
#: the skills that go to the waiting object and that close the hand on it (no_object)
APPROACH: tuple[str, ...] = ("pre_pick",)
CLOSING: tuple[str, ...] = ("pick", "lift")
#: the skill whose start raises the lid in a run with the persistent anomaly, and in
#: which the lid is met (no random anomaly there while it stands)
LID_SKILL = "pre_place"


def kitting_profile(config: KittingConfig | None = None) -> KittingProfile:
    """What the injector must know of kitting with ``config`` (default:
    ``KittingConfig()``): the skills' durations, ``KITTING_ANOMALIES``' skills and
    windows, the skills of no_object and of the lid, the lid's effect and the transfer's
    height."""
    config = config or KittingConfig()
    return KittingProfile(durations=dict(config.durations), skills=dict(KITTING_ANOMALIES.skills),
                          windows=dict(KITTING_ANOMALIES.windows), approach=APPROACH, closing=CLOSING,
                          obstacle_skills=(LID_SKILL,), effects={WALL_COLLISION: LidEffect},
                          approach_height=config.approach_height,
                          transfer_clearance=config.transfer_clearance)


def kitting_injector(robot: SimRobot, world: SimKittingWorld, seed: int, labels: Sequence[str] = (),
                     anomaly_rate: float = 0.0, lid: bool = False,
                     config: KittingConfig | None = None) -> AnomalyInjector:
    """The injector of one kitting run in the cell of ``seed``
    (``KittingSimulation.injector``): ``wall_collision`` among ``labels`` raises the lid
    at random, in the skills ``KITTING_ANOMALIES`` gives it; with ``lid`` the box's lid
    is raised as the run's first pre_place starts (the persistent anomaly) and stays up.
    ``config``: the task's timing and geometry (default: ``KittingConfig()``)."""
    return KittingSimulation().injector(robot, world, seed, labels, anomaly_rate, persistent=lid,
                                        durations=None if config is None else config.durations)


class KittingSimulation(SceneSimulation):
    """The kitting task in the simulated cell: its scene the box and the collection
    area, its world the simulated human's hand-overs, the raised lid its persistent
    obstacle, raised as the run's first pre_place starts (not later in the skill: a
    pre_place stopped early, by a false alarm or another anomaly, must not take the lid
    with it)."""

    anomalies = KITTING_ANOMALIES
    obstacle_plan = (LID_SKILL, 0.0)
    approach, closing, obstacle_skills = APPROACH, CLOSING, (LID_SKILL,)
    effects = {WALL_COLLISION: LidEffect}
    #: the sim node's services of the kitting world (``ros/kitting_sim_world.py``)
    ros_world_services = "smach_introspection.ros.kitting_sim_world:KittingWorldServices"

    def __init__(self, task: Any = None) -> None:
        from .plugin import KittingTask

        super().__init__(task if task is not None else KittingTask())

    def scene(self) -> KittingScene:
        return KittingScene()

    def world(self, robot: SimRobot, objects: int | None = None) -> SimKittingWorld:
        """The hand-overs of the first ``objects`` of the scene (None: all of them)."""
        return SimKittingWorld(robot.cell, n_objects=objects)

    def profile(self, durations: Mapping[str, float] | None = None) -> KittingProfile:
        return kitting_profile(None if durations is None else KittingConfig(durations=dict(durations)))

    def episode(self, world: SimKittingWorld, robot: Any,
                durations: Mapping[str, float] | None = None) -> KittingEpisode:
        config = None if durations is None else KittingConfig(durations=dict(durations))
        return KittingEpisode(world, world.hand_overs, robot, config)


__all__ = ["APPROACH", "CLOSING", "KITTING_ANOMALIES", "LID_SKILL", "KittingSimulation", "kitting_injector",
           "kitting_profile"]
