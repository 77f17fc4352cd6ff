"""The assembly task in the simulated cell (``AssemblySimulation``, the plug-in's
``simulation()``): the scene and the world it builds in the generic cell
(``scene.py``), which anomalies can happen in which skill (``ASSEMBLY_ANOMALIES``, the
single source of the task's skills and windows) and what the anomaly injector must know
of the task (``assembly_profile``: those, the skills the generic effects need, the
task's own slip, jam and cable of ``anomalies.py``). The simulator knows no task; this
module hands it the assembly task's numbers."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from smach_introspection.robot.sim.anomalies import (
    HUMAN_COLLISION,
    HUMAN_COLLISION_WITH_OBJECT,
    NO_OBJECT,
    TOOL_COLLISION,
)
from smach_introspection.robot.sim.robot import SimRobot

from ..plugin import AnomalyKinds
from ..simulation import SceneSimulation
from .anomalies import CABLE_ACROSS, JAM, PEG_SLIP, AssemblyProfile, CableEffect, JamEffect, PegSlipEffect
from .scene import AssemblyLayout, AssemblyScene, SimAssemblyWorld
from .task import AssemblyConfig

#: which anomalies the assembly cell has, in which skills, and where in them they start
#: (fractions of the skill's duration): pushes on the empty arm on the way to the peg and
#: back, with the peg across the transfer and over the hole; the tool on the way to the
#: holder (the transfer is too short for it: a tool 3-8 cm ahead of the hand stands on
#: the fixture or beyond where the hand stops, and the hand first rises over it); the
#: slip in the transfer; the peg taken out of the holder while the hand comes down to
#: it; the fixture knocked before the peg reaches it; the cable (for a schedule that lays
#: it at random) while the hand closes on the peg in the holder, so that it shows in the
#: transfer
ASSEMBLY_ANOMALIES = AnomalyKinds(
    accidental=(HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT, TOOL_COLLISION, PEG_SLIP, NO_OBJECT, JAM),
    skills={
        HUMAN_COLLISION: ("home", "pre_grasp", "retract"),
        HUMAN_COLLISION_WITH_OBJECT: ("transfer", "align"),
        TOOL_COLLISION: ("pre_grasp",),
        PEG_SLIP: ("transfer",),
        NO_OBJECT: ("pre_grasp",),
        JAM: ("transfer",),
        CABLE_ACROSS: ("grasp",),
    },
    windows={
        HUMAN_COLLISION: (0.1, 0.9),
        HUMAN_COLLISION_WITH_OBJECT: (0.1, 0.9),
        TOOL_COLLISION: (0.1, 0.6),
        PEG_SLIP: (0.2, 0.7),
        NO_OBJECT: (0.1, 0.8),
        JAM: (0.1, 0.6),
        CABLE_ACROSS: (0.0, 1.0),
    },
    persistent=CABLE_ACROSS,
)
#: the task's own labels and their effects
EFFECTS = {PEG_SLIP: PegSlipEffect, JAM: JamEffect, CABLE_ACROSS: CableEffect}
#: the skills that go to the peg in its holder and that close the hand on it (no_object)
APPROACH: tuple[str, ...] = ("pre_grasp",)
CLOSING: tuple[str, ...] = ("grasp", "extract")
#: the skill whose start lays the cable in a run with the persistent anomaly, and in
#: which the cable is met (no random anomaly there while it lies)
CABLE_SKILL = "transfer"


def assembly_profile(config: AssemblyConfig | None = None) -> AssemblyProfile:
    """What the injector must know of the assembly task with ``config`` (default:
    ``AssemblyConfig()``): the skills' durations, ``ASSEMBLY_ANOMALIES``' skills and
    windows, the skills of no_object and of the cable, the task's own effects and the transfer's geometry."""
    config = config or AssemblyConfig()
    return AssemblyProfile(durations=dict(config.durations), skills=dict(ASSEMBLY_ANOMALIES.skills),
                           windows=dict(ASSEMBLY_ANOMALIES.windows), approach=APPROACH, closing=CLOSING,
                           obstacle_skills=(CABLE_SKILL,), effects=dict(EFFECTS),
                           config=config)


class AssemblySimulation(SceneSimulation):
    """The assembly task in the simulated cell: its scene the holder, the peg and the
    fixture, its world the perceived poses and the simulated human, the cable across
    the transfer its persistent obstacle, laid as the run's first transfer starts (not
    later in the skill: a transfer stopped early must not take the cable with it).

    The scene holds one peg: ``make``'s ``objects`` (a setting of tasks with several
    objects per run) does not change it."""

    anomalies = ASSEMBLY_ANOMALIES
    #: the sim node serves the world's view as a pose world (``world.py``)
    ros_world_services = "smach_introspection.ros.pose_world:PoseWorldServices"
    obstacle_plan = (CABLE_SKILL, 0.0)
    approach, closing, obstacle_skills = APPROACH, CLOSING, (CABLE_SKILL,)
    effects = EFFECTS

    def __init__(self, task: Any = None, layout: AssemblyLayout | None = None, settle: float = 0.2) -> None:
        from .plugin import AssemblyTask

        super().__init__(task if task is not None else AssemblyTask())
        self.layout = layout
        #: s the cell runs after it is built: the peg comes to rest in the holder
        self.settle = settle

    def scene(self) -> AssemblyScene:
        return AssemblyScene(self.layout)

    def world(self, robot: SimRobot, objects: int | None = None) -> SimAssemblyWorld:
        return SimAssemblyWorld(robot.cell)

    def make(self, seed: int, objects: int | None = None, **sim: Any) -> tuple[SimRobot, SimAssemblyWorld]:
        robot, world = super().make(seed, None, **sim)
        if self.settle > 0:
            robot.run(self.settle)
        return robot, world

    def profile(self, durations: Mapping[str, float] | None = None) -> AssemblyProfile:
        return assembly_profile(AssemblyConfig(durations=self.task.timed(durations)))


__all__ = ["APPROACH", "ASSEMBLY_ANOMALIES", "CABLE_SKILL", "CLOSING", "EFFECTS", "AssemblySimulation",
           "assembly_profile"]
