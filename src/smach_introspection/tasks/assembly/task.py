"""Peg-in-hole assembly: the robot pulls a square peg out of its holder and presses it
into the hole of a fixture. Two of its skills are in contact in every nominal run
(extract drags the peg along the holder's walls; insert slides it into a tapering hole
and presses it onto the hole's floor), so their wrench carries contact forces: a
detector must tell nominal contact from a jam, not contact from free motion.

One run: Home → Locate (where the peg is to be grasped) → Pre-grasp → Grasp → Extract
→ Transfer → Align → Insert → Retract → Home. Each skill is a ``SkillState`` running one
DMP learned from one scripted demonstration, to a goal computed from where the world
says the parts are (the userdata's ``peg``, from Locate)::

    skills = AssemblyTask().learn_skills(robot, world)     # plugin.py
    task = build_assembly_task(robot, assembly_world(world), skills)   # world.py
    outcome = task.execute()

``world`` is anything that says where the parts are (``AssemblyWorld``); the plug-in
gives the states any pose world read through ``world.PoseAssemblyWorld``: the simulated
cell's (``scene.SimAssemblyWorld``), the same over ROS, or a real cell's perception.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol

import numpy as np

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Pose, Robot
from smach_introspection.skills import SkillState

from ..demonstrations import Demonstration, via_point_path

SKILLS: tuple[str, ...] = ("home", "pre_grasp", "grasp", "extract", "transfer", "align", "insert", "retract")
#: the skills in contact with the parts in a nominal run
CONTACT_SKILLS: tuple[str, ...] = ("extract", "insert")
#: the gripper action at the end of a skill's motion
GRIPPER = {"pre_grasp": "open", "grasp": "close", "insert": "open"}


@dataclass(frozen=True)
class AssemblyPoses:
    """Where the parts are, as top-down TCP poses: ``grasp`` holds the peg in its holder;
    ``extracted`` has it lifted clear of the holder; ``mouth`` holds its bottom just above
    the hole's mouth; ``seat`` presses it onto the hole's floor."""

    grasp: Pose
    extracted: Pose
    mouth: Pose
    seat: Pose


class AssemblyWorld(Protocol):
    """What the assembly task needs to know about the cell."""

    @property
    def home_pose(self) -> Pose: ...

    def demonstration_poses(self) -> AssemblyPoses:
        """Typical poses, to demonstrate the skills on."""

    def locate(self) -> AssemblyPoses | None:
        """Where the peg is to be grasped now, and the hole (None: there is no peg)."""


@dataclass(frozen=True)
class AssemblyConfig:
    """Timing and geometry of the task (durations in s, heights in m)."""

    #: the TCP above the grasp before going down to it
    approach_height: float = 0.08
    #: the TCP above the mouth where the transfer ends and the align starts
    align_height: float = 0.03
    #: how much higher than the higher of its ends the transfer carries the peg
    transfer_clearance: float = 0.04
    #: the TCP above the seat where the retract ends
    retract_height: float = 0.08
    durations: Mapping[str, float] = field(default_factory=lambda: {
        "home": 2.0, "pre_grasp": 2.0, "grasp": 1.2, "extract": 1.5, "transfer": 2.5,
        "align": 1.0, "insert": 1.5, "retract": 1.2,
    })

    def __post_init__(self) -> None:
        missing = [s for s in SKILLS if s not in self.durations]
        if missing:
            raise ValueError(f"durations missing for skills {missing}")
        bad = {s: d for s, d in self.durations.items() if not d > 0}
        if bad:
            raise ValueError(f"durations must be > 0 s, got {bad}")
        for name in ("approach_height", "align_height", "transfer_clearance", "retract_height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"AssemblyConfig.{name} must be > 0, got {getattr(self, name)!r}")


def above(pose: Pose, height: float) -> Pose:
    return Pose(pose.position + np.array([0.0, 0.0, height]), pose.orientation)


def transfer_height(poses: AssemblyPoses, config: AssemblyConfig) -> float:
    """The TCP's height (m) while the transfer carries the peg across."""
    return max(float(poses.extracted.position[2]),
               float(poses.mouth.position[2]) + config.align_height) + config.transfer_clearance


def skill_goals(world: AssemblyWorld, config: AssemblyConfig) -> dict[str, Any]:
    """For each skill, its goal as a function of the task's userdata (``ud.peg``: the
    poses Locate found, read when the skill starts)."""
    return {
        "home": lambda ud: world.home_pose,
        "pre_grasp": lambda ud: above(ud.peg.grasp, config.approach_height),
        "grasp": lambda ud: ud.peg.grasp,
        "extract": lambda ud: ud.peg.extracted,
        "transfer": lambda ud: above(ud.peg.mouth, config.align_height),
        "align": lambda ud: ud.peg.mouth,
        "insert": lambda ud: ud.peg.seat,
        "retract": lambda ud: above(ud.peg.seat, config.retract_height),
    }


class Locate(smach.State):
    """Ask the world where the peg is to be grasped: ``ready`` with ``ud.peg`` set, or
    ``none`` when there is no peg (taken away): the run ends without one."""

    def __init__(self, world: AssemblyWorld) -> None:
        super().__init__(outcomes=["ready", "none"], output_keys=["peg"])
        self.world = world

    def execute(self, ud: Any) -> str:
        peg = self.world.locate()
        ud.peg = peg
        return "none" if peg is None else "ready"


def build_assembly_task(robot: Robot, world: AssemblyWorld, skills: Mapping[str, CartesianDMP],
                        config: AssemblyConfig | None = None) -> smach.StateMachine:
    """The task as a chain of skill states (labels are the skills' names in capitals;
    HOME_END is the second Home)."""
    config = config or AssemblyConfig()
    missing = [s for s in SKILLS if s not in skills]
    if missing:
        raise ValueError(f"no DMP for skills {missing} (the assembly task's skills: {list(SKILLS)})")
    goals = skill_goals(world, config)

    def skill(name: str) -> SkillState:
        return SkillState(name, robot, skills[name], goals[name], config.durations[name],
                          gripper=GRIPPER.get(name), input_keys=("peg",))  # type: ignore[arg-type]

    task = smach.StateMachine(outcomes=["succeeded", "failed", "preempted"])
    task.userdata.peg = None
    fail = {"failed": "failed", "preempted": "preempted"}
    chain = ["PRE_GRASP", "GRASP", "EXTRACT", "TRANSFER", "ALIGN", "INSERT", "RETRACT"]
    with task:
        smach.StateMachine.add("HOME", skill("home"), transitions={"succeeded": "LOCATE", **fail})
        smach.StateMachine.add("LOCATE", Locate(world), transitions={"ready": "PRE_GRASP", "none": "HOME_END"})
        for label, following in zip(chain, chain[1:] + ["HOME_END"]):
            smach.StateMachine.add(label, skill(label.lower()), transitions={"succeeded": following, **fail})
        smach.StateMachine.add("HOME_END", skill("home"), transitions={"succeeded": "succeeded", **fail})
    return task


def skill_paths(poses: AssemblyPoses, home: Pose, config: AssemblyConfig) -> dict[str, Demonstration]:
    """The scripted path of each skill on ``poses``: straight vertical moves at the
    parts, an arc up, across and down for the transfer; home from where the retract
    ends."""
    pre_grasp = above(poses.grasp, config.approach_height)
    over_hole = above(poses.mouth, config.align_height)
    retracted = above(poses.seat, config.retract_height)
    top = transfer_height(poses, config)

    def path(points: list[Pose], name: str) -> Demonstration:
        return via_point_path([p.position for p in points], [p.orientation for p in points],
                              config.durations[name])

    a, b = poses.extracted.position, over_hole.position
    lifted = [Pose([*(a[:2] + s * (b[:2] - a[:2])), top], poses.extracted.orientation) for s in (0.25, 0.75)]
    return {
        "home": path([retracted, home], "home"),
        "pre_grasp": path([home, pre_grasp], "pre_grasp"),
        "grasp": path([pre_grasp, poses.grasp], "grasp"),
        "extract": path([poses.grasp, poses.extracted], "extract"),
        "transfer": path([poses.extracted, *lifted, over_hole], "transfer"),
        "align": path([over_hole, poses.mouth], "align"),
        "insert": path([poses.mouth, poses.seat], "insert"),
        "retract": path([poses.seat, retracted], "retract"),
    }


def skill_demonstrations(world: AssemblyWorld, config: AssemblyConfig | None = None) -> dict[str, Demonstration]:
    """One scripted demonstration per skill (``skill_paths``), on the world's typical poses."""
    config = config or AssemblyConfig()
    return skill_paths(world.demonstration_poses(), world.home_pose, config)
