"""The kitting task of the book (sections 4.6.3, 6.7.1): a human puts objects one at a
time in a collection area, and the robot packs each into the next slot of a box.

Per object: Pre-pick → Pick → Lift → Pre-place → Place → Retract, after one Home at the
start and one at the end. (The book names Lift "Pre-pick" and Retract "Pre-place"; they
are different motions, so here each has its own DMP, model and name.) Each skill is a
``SkillState`` running one DMP learned from one scripted demonstration::

    skills = KittingTask().learn_skills(robot, world)    # tasks/kitting/plugin.py
    task = build_kitting_task(robot, world, skills)
    outcome = task.execute()

``world`` is anything that hands over objects and says where they go (``KittingWorld``):
the simulated cell with its simulated human, or a real cell with a camera.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol

import numpy as np

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Pose, Robot, SeenObject
from smach_introspection.skills import SkillState

from ..demonstrations import Demonstration, via_point_path

LOG = logging.getLogger(__name__)

SKILLS: tuple[str, ...] = ("home", "pre_pick", "pick", "lift", "pre_place", "place", "retract")


class KittingWorld(Protocol):
    """What the kitting task needs to know about the cell."""

    @property
    def home_pose(self) -> Pose: ...

    @property
    def n_slots(self) -> int: ...

    def objects_left(self) -> int:
        """How many objects are still to come."""

    def next_object(self, robot: Robot, timeout: float) -> SeenObject | None:
        """Wait (stepping ``robot``) until the next object is there; None if none came
        within ``timeout`` s."""

    def release_pose(self, obj: SeenObject, slot: int) -> Pose:
        """The TCP pose that puts ``obj`` into ``slot`` (just above its floor)."""

    def demonstration_poses(self) -> tuple[Pose, Pose]:
        """A typical (grasp pose, release pose), to demonstrate the skills on."""


@dataclass(frozen=True)
class KittingConfig:
    """Timing and geometry of the task (durations in s, heights in m)."""

    approach_height: float = 0.12
    object_timeout: float = 20.0
    durations: Mapping[str, float] = field(default_factory=lambda: {
        "home": 2.0, "pre_pick": 2.0, "pick": 1.2, "lift": 1.2,
        "pre_place": 2.5, "place": 1.2, "retract": 1.2,
    })
    #: How high above the higher end the hand passes while carrying (over the box wall).
    transfer_clearance: float = 0.06

    def __post_init__(self) -> None:
        missing = [s for s in SKILLS if s not in self.durations]
        if missing:
            raise ValueError(f"durations missing for skills {missing}")
        if any(d <= 0 for d in self.durations.values()) or self.approach_height <= 0:
            raise ValueError("durations and approach_height must be positive")


def above(pose: Pose, height: float) -> Pose:
    return Pose(pose.position + np.array([0.0, 0.0, height]), pose.orientation)


class NextObject(smach.State):
    """Wait for the human's next object and choose its slot; ``timeout`` when none came
    (the collection area never cleared: the last object was not picked). Coming back
    here with the current object not yet counted and still in the collection area (a
    recovery re-entered the task before it was picked) takes that object again, if the
    world can ``locate`` it."""

    def __init__(self, robot: Robot, world: KittingWorld, timeout: float) -> None:
        super().__init__(outcomes=["ready", "finished", "timeout"],
                         input_keys=["placed", "object", "counted"],
                         output_keys=["object", "slot", "placed"])
        self.robot, self.world, self.timeout = robot, world, timeout

    def execute(self, ud: Any) -> str:
        if ud.placed >= self.world.n_slots:
            return "finished"
        locate = getattr(self.world, "locate", None)
        if ud.object is not None and ud.object.name != ud.counted and locate is not None:
            again = locate(ud.object)
            if again is not None:
                ud.object = again
                ud.slot = ud.placed
                return "ready"
        if self.world.objects_left() == 0:
            return "finished"
        obj = self.world.next_object(self.robot, self.timeout)
        if obj is None:
            return "timeout"
        ud.object = obj
        ud.slot = ud.placed
        return "ready"


class CountPlaced(smach.State):
    """One more object placed (``counted``: its name, so NEXT_OBJECT does not take it again)."""

    def __init__(self) -> None:
        super().__init__(outcomes=["done"], input_keys=["placed", "object"],
                         output_keys=["placed", "counted"])

    def execute(self, ud: Any) -> str:
        ud.placed = ud.placed + 1
        ud.counted = ud.object.name if ud.object is not None else None
        return "done"


#: share of the approach height above a slot's release pose below which the hand is
#: down in the box (its retract, which rises the whole approach height, not done yet)
REENTRY_RETRACT_ABOVE = 0.75

#: N on each tactile pad above which the fingers hold something: a 40 N grasp presses both
#: pads with 30-40 N each; a tool or a hand that bumps into the fingers mostly presses one
CARRY_TACTILE = 2.0


def kitting_reentry(world: Any, robot: Robot | None = None,
                    config: KittingConfig | None = None) -> Any:
    """What the recovery manager calls before re-entering a state of the kitting task.

    - Carrying the object (the fingers' tactile pads feel it), going back to HOME,
      PRE_PICK or PICK would lose it: the robot takes it on to PRE_PLACE instead.
    - Not carrying it, with the object in the box but not counted yet (released before
      the anomaly was flagged, the anomaly came in RETRACT, or it slipped out of the
      hand into the box), whatever was chosen, the robot finishes the object's cycle,
      so that it is counted and the next one goes to the next slot, not onto this one.
      With the hand down in the box (less than ``REENTRY_RETRACT_ABOVE`` of the approach
      height above the slot's release pose), RETRACT: it runs again from its start.
      Higher, COUNT: the arm goes straight to where PRE_PICK started, a move clear of the
      box's walls from about where a retract ends. (From above the box, a RETRACT whose
      start this cycle has not seen would run from wherever the hand is, a motion its
      model does not know, and be flagged again and again.)
    - Not carrying it otherwise, LIFT, PRE_PLACE and PLACE have nothing to do: it lost
      the object, and fetches it again like this:
    - before PRE_PICK or PICK it looks again for the object (``world.locate``: after a
      slip it may lie elsewhere in the collection area); when it is gone (taken away,
      dropped out of reach) it asks for the next object (NEXT_OBJECT) instead.

    Without ``robot`` the carrying checks are left out; without ``world.locate`` the
    looking again; without ``world.object_in_box`` the box check; without
    ``world.release_pose`` (or when it fails) the hand counts as down in the box."""
    locate = getattr(world, "locate", None)
    in_box = getattr(world, "object_in_box", None)
    down = (config or KittingConfig()).approach_height * REENTRY_RETRACT_ABOVE

    def hand_in_box(ud: Any, frame: Any) -> bool:
        slot = getattr(ud, "slot", None)
        release_pose = getattr(world, "release_pose", None)
        if release_pose is None or slot is None:
            return True
        try:
            release = release_pose(ud.object, slot)
        except Exception as error:  # a world service that went away: the safe default
            LOG.warning("re-entry: no release pose for %s in slot %s (%s)", ud.object.name, slot, error)
            return True
        return float(frame.pose.position[2]) < float(release.position[2]) + down

    def reentry(ud: Any, target: str) -> str:
        if ud.object is None:
            return target
        if robot is not None:
            frame = robot.read()
            carrying = min(float(frame.tactile_left.sum()), float(frame.tactile_right.sum())) > CARRY_TACTILE
            if carrying and target in ("HOME", "PRE_PICK", "PICK"):
                return "PRE_PLACE"
            if not carrying and in_box is not None and in_box(ud.object) \
                    and ud.counted != ud.object.name:   # placed, not counted: finish its cycle
                return "RETRACT" if hand_in_box(ud, frame) else "COUNT"
            if not carrying and target in ("LIFT", "PRE_PLACE", "PLACE"):
                target = "PRE_PICK"
        if target not in ("PRE_PICK", "PICK") or locate is None:
            return target
        seen = locate(ud.object)
        if seen is None:
            return "NEXT_OBJECT"
        ud.object = seen
        return target

    return reentry


#: the userdata the re-entry hook reads and writes, and the states beyond the skills it
#: may send the robot to, each with the skill whose start the arm goes back to first
REENTRY_KEYS = ("object", "counted", "slot")
REENTRY_TARGETS = {"NEXT_OBJECT": "PRE_PICK", "COUNT": "PRE_PICK"}


def skill_goals(world: KittingWorld, config: KittingConfig) -> dict[str, Any]:
    """For each skill, its goal as a function of the task's userdata."""
    h = config.approach_height
    return {
        "home": lambda ud: world.home_pose,
        "pre_pick": lambda ud: above(ud.object.grasp_pose, h),
        "pick": lambda ud: ud.object.grasp_pose,
        "lift": lambda ud: above(ud.object.grasp_pose, h),
        "pre_place": lambda ud: above(world.release_pose(ud.object, ud.slot), h),
        "place": lambda ud: world.release_pose(ud.object, ud.slot),
        "retract": lambda ud: above(world.release_pose(ud.object, ud.slot), h),
    }


GRIPPER = {"pre_pick": "open", "pick": "close", "place": "open"}


def kitting_skill_state(name: str, robot: Robot, world: KittingWorld, skills: Mapping[str, CartesianDMP],
                        config: KittingConfig) -> SkillState:
    """The state that runs skill ``name``: its DMP to its goal, its gripper action."""
    if name not in SKILLS:
        raise ValueError(f"kitting has no skill {name!r}; its skills: {', '.join(SKILLS)}")
    return SkillState(name, robot, skills[name], skill_goals(world, config)[name], config.durations[name],
                      gripper=GRIPPER.get(name), input_keys=("object", "slot"))  # type: ignore[arg-type]


def build_kitting_task(
    robot: Robot,
    world: KittingWorld,
    skills: Mapping[str, CartesianDMP],
    config: KittingConfig | None = None,
) -> smach.StateMachine:
    """The task as a state machine of skill states (labels are the skills' names in
    capitals; HOME_END is the second Home)."""
    config = config or KittingConfig()
    missing = [s for s in SKILLS if s not in skills]
    if missing:
        raise ValueError(f"no DMP for skills {missing}")

    def skill(name: str) -> SkillState:
        return kitting_skill_state(name, robot, world, skills, config)

    task = smach.StateMachine(outcomes=["succeeded", "failed", "preempted"])
    task.userdata.placed = 0
    task.userdata.object = None
    task.userdata.slot = 0
    task.userdata.counted = None
    fail = {"failed": "failed", "preempted": "preempted"}
    with task:
        smach.StateMachine.add("HOME", skill("home"), transitions={"succeeded": "NEXT_OBJECT", **fail})
        smach.StateMachine.add("NEXT_OBJECT", NextObject(robot, world, config.object_timeout),
                               transitions={"ready": "PRE_PICK", "finished": "HOME_END", "timeout": "failed"})
        chain = ["PRE_PICK", "PICK", "LIFT", "PRE_PLACE", "PLACE", "RETRACT"]
        for label, following in zip(chain, chain[1:] + ["COUNT"]):
            smach.StateMachine.add(label, skill(label.lower()), transitions={"succeeded": following, **fail})
        smach.StateMachine.add("COUNT", CountPlaced(), transitions={"done": "NEXT_OBJECT"})
        smach.StateMachine.add("HOME_END", skill("home"), transitions={"succeeded": "succeeded", **fail})
    return task


def skill_path(name: str, start: Pose, goal: Pose, duration: float, top: float) -> Demonstration:
    """The scripted path of skill ``name`` from ``start`` to ``goal``: straight, and for
    pre_place an arc whose two via points are at height ``top`` (over the box wall)."""
    a, b = start.position, goal.position
    if name == "pre_place":
        points = [a, np.array([*(a[:2] + 0.25 * (b[:2] - a[:2])), top]),
                  np.array([*(a[:2] + 0.75 * (b[:2] - a[:2])), top]), b]
        quats = [start.orientation, start.orientation, goal.orientation, goal.orientation]
    else:
        points, quats = [a, b], [start.orientation, goal.orientation]
    return via_point_path(points, quats, duration)


def transfer_top(pre_grasp: Pose, pre_release: Pose, config: KittingConfig) -> float:
    """The height the carrying arc passes at: over the higher end by the clearance."""
    return float(max(pre_grasp.position[2], pre_release.position[2]) + config.transfer_clearance)


def skill_demonstrations(world: KittingWorld, config: KittingConfig | None = None) -> dict[str, Demonstration]:
    """One scripted demonstration per skill, on the cell's typical poses: straight
    approaches and retreats, and an arc over the box wall while carrying."""
    config = config or KittingConfig()
    grasp, release = world.demonstration_poses()
    home, h = world.home_pose, config.approach_height
    pre_grasp, pre_release = above(grasp, h), above(release, h)
    top = transfer_top(pre_grasp, pre_release, config)
    moves = {"home": (pre_release, home), "pre_pick": (home, pre_grasp), "pick": (pre_grasp, grasp),
             "lift": (grasp, pre_grasp), "pre_place": (pre_grasp, pre_release),
             "place": (pre_release, release), "retract": (release, pre_release)}
    return {name: skill_path(name, a, b, config.durations[name], top) for name, (a, b) in moves.items()}
