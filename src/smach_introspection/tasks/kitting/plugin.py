"""The kitting task as a plug-in (``tasks/plugin.py``): what every command gets when it
is given ``--task kitting``."""
from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Pose, Robot

from ..demonstrations import Demonstration
from ..episode import Episode
from ..plugin import SimulatedTask, SkillStep, TaskPlugin
from .episode import HandOvers, KittingEpisode
from .task import (
    SKILLS,
    CountPlaced,
    KittingConfig,
    NextObject,
    above,
    build_kitting_task,
    kitting_skill_state,
    skill_demonstrations,
    skill_path,
    transfer_top,
)

#: the skill order of the task per object (``build_kitting_task``), between two homes
PER_OBJECT: tuple[str, ...] = ("pre_pick", "pick", "lift", "pre_place", "place", "retract")
#: what the gripper does at the end of a skill of ``PER_OBJECT``
GRIPPER_ACTIONS: dict[str, str] = {"pick": "close", "place": "open"}


def kitting_config(durations: Mapping[str, float] | None) -> KittingConfig:
    """The task's configuration with ``durations`` (None: the nominal ones)."""
    return KittingConfig() if durations is None else KittingConfig(durations=dict(durations))


class KittingTask(TaskPlugin):
    """A human hands objects one at a time; the robot packs each into the next slot of a
    box (``task.py``). Its world is a ``KittingWorld``."""

    name = "kitting"
    skills = SKILLS
    durations = KittingConfig().durations
    #: the ROS client of the cell's world services, once they answer (``ros/kitting_world.py``)
    ros_world_factory = "smach_introspection.ros.kitting_world:connect"

    def build(self, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
              durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        return build_kitting_task(robot, world, dmps, kitting_config(durations))

    def demonstrations(self, world: Any, durations: Mapping[str, float] | None = None
                       ) -> dict[str, Demonstration]:
        return skill_demonstrations(world, kitting_config(durations))

    def skill_state(self, skill: str, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
                    durations: Mapping[str, float]) -> smach.State:
        return kitting_skill_state(skill, robot, world, dmps, kitting_config(durations))

    def make_state(self, name: str, robot: Robot, world: Any, params: Mapping[str, Any]) -> smach.State:
        """``next_object`` (``timeout``: s to wait for it) and ``count_placed``."""
        takes = {"next_object": {"timeout"}, "count_placed": set()}
        if name not in takes:
            raise ValueError(f"kitting has no state class {name!r}; its state classes: {', '.join(takes)}")
        unknown = sorted(set(params) - takes[name])
        if unknown:
            raise ValueError(f"{name} takes no params {unknown} (it takes {sorted(takes[name]) or 'none'})")
        if name == "next_object":
            return NextObject(robot, world, float(params.get("timeout", KittingConfig().object_timeout)))
        return CountPlaced()

    def episode(self, world: Any, robot: Robot | None = None,
                durations: Mapping[str, float] | None = None) -> Episode:
        """The world says how the hand-overs went (``world.hand_overs()``) and may be
        re-read at each run's start (``world.refresh()``)."""
        hand_overs = getattr(world, "hand_overs", None)
        if hand_overs is None:
            raise TypeError(f"the kitting episode needs a world with hand_overs(), got {type(world).__name__}")
        return KittingEpisode(world, hand_overs, robot, kitting_config(durations),
                              refresh=getattr(world, "refresh", None))

    def nominal_run(self, robot: Robot, world: Any, start: Pose, duration: Callable[[str], float],
                    objects: int, timeout: float = 20.0) -> Iterator[SkillStep]:
        """Home from ``start``, then pre_pick .. retract for each of ``objects`` objects
        where the world says it is (``world.next_object``, the arm waiting meanwhile) into
        the next slot, then home: the scripted paths of ``skill_demonstrations`` (straight,
        and an arc over the box wall for pre_place)."""
        if objects > world.n_slots:
            raise ValueError(f"the box has {world.n_slots} slots: no room for {objects} objects")
        config = KittingConfig()
        h = config.approach_height
        home = world.home_pose
        yield SkillStep("home", skill_path("home", start, home, duration("home"), 0.0))
        here = home
        for k in range(objects):
            obj = world.next_object(robot, timeout)
            if obj is None:
                raise RuntimeError(f"object {k + 1} did not come within {timeout} s")
            grasp, release = obj.grasp_pose, world.release_pose(obj, k)
            pre_grasp, pre_release = above(grasp, h), above(release, h)
            top = transfer_top(pre_grasp, pre_release, config)
            goals = {"pre_pick": pre_grasp, "pick": grasp, "lift": pre_grasp,
                     "pre_place": pre_release, "place": release, "retract": pre_release}
            for name in PER_OBJECT:
                yield SkillStep(name, skill_path(name, here, goals[name], duration(name), top),
                                GRIPPER_ACTIONS.get(name))  # type: ignore[arg-type]
                here = goals[name]
        yield SkillStep("home", skill_path("home", here, home, duration("home"), 0.0))

    def simulation(self) -> SimulatedTask:
        from .sim import KittingSimulation

        return KittingSimulation(self)


__all__ = ["GRIPPER_ACTIONS", "HandOvers", "KittingTask", "PER_OBJECT", "kitting_config"]
