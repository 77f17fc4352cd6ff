"""The assembly task as a plug-in (``tasks/plugin.py``): what every command gets when it
is given ``--task assembly``."""
from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Pose, Robot

from ..demonstrations import Demonstration, via_point_path
from ..plugin import SimulatedTask, SkillStep, TaskError, TaskPlugin
from .episode import AssemblyEpisode
from .task import SKILLS, AssemblyConfig, build_assembly_task, skill_demonstrations, skill_paths
from .world import assembly_world

#: what the gripper does at the end of a skill of a nominal run
GRIPPER_ACTIONS: dict[str, str] = {"grasp": "close", "insert": "open"}


def assembly_config(durations: Mapping[str, float] | None) -> AssemblyConfig:
    """The task's configuration with ``durations`` (None: the nominal ones)."""
    return AssemblyConfig() if durations is None else AssemblyConfig(durations=dict(durations))


class AssemblyTask(TaskPlugin):
    """Peg-in-hole: the robot pulls a peg out of its holder and presses it into a
    fixture's hole (``task.py``). Its world is a pose world (``world.py``: the simulated
    cell's, or the same served over ROS); a run is one peg (``episode.py``)."""

    name = "assembly"
    skills = SKILLS
    durations = AssemblyConfig().durations
    #: the ROS client of the cell's pose world, once it answers (``ros/pose_world.py``)
    ros_world_factory = "smach_introspection.ros.pose_world:connect"

    def build(self, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
              durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        return build_assembly_task(robot, assembly_world(world), dmps, assembly_config(self.timed(durations)))

    def demonstrations(self, world: Any, durations: Mapping[str, float] | None = None
                       ) -> dict[str, Demonstration]:
        return skill_demonstrations(assembly_world(world), assembly_config(self.timed(durations)))

    def episode(self, world: Any, robot: Robot | None = None,
                durations: Mapping[str, float] | None = None) -> AssemblyEpisode:
        """One peg per run, with the re-entry hook; the world says how the run went (its
        facts and counts) and is re-read at each run's start."""
        return AssemblyEpisode(assembly_world(world), robot)

    def nominal_run(self, robot: Robot, world: Any, start: Pose, duration: Callable[[str], float],
                    objects: int, timeout: float = 20.0) -> Iterator[SkillStep]:
        """Home from ``start``, then pre_grasp .. retract on the peg where the world
        locates it, then home: the scripted paths of ``skill_paths``. One peg whatever
        ``objects`` says (the scene holds one)."""
        world = assembly_world(world)
        home = world.home_pose
        yield SkillStep("home", via_point_path([start.position, home.position],
                                               [start.orientation, home.orientation], duration("home")))
        poses = world.locate()
        if poses is None:
            raise TaskError("the assembly world has no peg to grasp")
        config = AssemblyConfig()
        for name in (*SKILLS[1:], "home"):
            timed = AssemblyConfig(durations={**config.durations, name: duration(name)})
            yield SkillStep(name, skill_paths(poses, home, timed)[name],
                            GRIPPER_ACTIONS.get(name))  # type: ignore[arg-type]

    def simulation(self) -> SimulatedTask:
        from .sim import AssemblySimulation

        return AssemblySimulation()


__all__ = ["GRIPPER_ACTIONS", "AssemblyTask", "assembly_config"]
