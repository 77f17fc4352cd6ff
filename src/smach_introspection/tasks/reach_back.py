"""A two-skill test task: ``reach`` moves the hand from its home pose by ``REACH_OFFSET``
(forward and down), ``back`` returns. Small enough for a live test of recovery over ROS
(ros/task_runner_node.py), and the same code runs in-process to record the data its
models are trained on, so the models describe exactly what the live task does.

Each skill is a SkillState with a DMP learned from one minimum-jerk demonstration of
``DURATION`` s; the goals are relative to ``home`` (measured once, at start-up, as the
mean of held pose samples: one noisy sample is a jolt at the start). A skill starts
from rest (:class:`RestingStart`): a skill entered while the arm still moves (right
after another one, or after a recovery's move back) would start with a transient its
model never saw, and be flagged for it.

As a plug-in (:class:`ReachBackTask`, ``--task reach_back`` / ``~task: reach_back``) it
needs no world and no skills folder: its DMPs are made in code, its home is measured
when it is built.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.dmp.interpolation import minimum_jerk
from smach_introspection.robot import Pose, Robot
from smach_introspection.skills import SkillState

from .demonstrations import Demonstration, via_point_path
from .plugin import TaskPlugin

DURATION = 2.0  # s per skill
REACH_OFFSET = (0.22, 0.0, -0.16)  # m from home: forward (+x) and down
SKILLS = ("reach", "back")
HOME_SAMPLES = 20  # held frames averaged for the home pose
REST_SPEED = 0.002  # m/s: the hand is at rest below this ...
REST_FRAMES = 10  # ... for this many frames in a row
REST_TIMEOUT = 1.0  # s: start anyway after this long


class RestingStart(SkillState):
    """A SkillState that, untagged, holds the arm until it is at rest (at most
    ``REST_TIMEOUT`` s) before it starts."""

    def execute(self, ud):
        robot = self.robot
        robot.hold()
        still = 0
        for _ in range(int(round(REST_TIMEOUT / robot.control_period))):
            if self.preempt_requested():
                break
            frame = robot.step()
            still = still + 1 if np.linalg.norm(frame.twist.linear) < REST_SPEED else 0
            if still >= REST_FRAMES:
                break
        return super().execute(ud)


def skill_dmp(offset: Sequence[float], duration: float = DURATION, rate_hz: float = 100.0) -> CartesianDMP:
    """A DMP of a straight minimum-jerk move by ``offset`` (m) at constant orientation."""
    n = int(round(duration * rate_hz)) + 1
    times = np.linspace(0.0, duration, n)
    positions = minimum_jerk(times / duration)[:, None] * np.asarray(offset, float)[None, :]
    quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return CartesianDMP().fit(times, positions, quaternions)


def mean_pose(frames: Sequence) -> Pose:
    """The mean pose of held frames (sign-aligned quaternions, renormalised)."""
    positions = np.array([f.pose.position for f in frames])
    quaternions = np.array([f.pose.orientation for f in frames])
    quaternions *= np.sign(quaternions @ quaternions[0])[:, None]
    q = quaternions.mean(axis=0)
    return Pose(positions.mean(axis=0), q / np.linalg.norm(q))


def measure_home(robot: Robot, samples: int = HOME_SAMPLES) -> Pose:
    """Hold the arm for ``samples`` control periods and return its mean pose."""
    robot.hold()
    return mean_pose([robot.step() for _ in range(samples)])


def skill_dmps(duration: float = DURATION) -> dict[str, CartesianDMP]:
    """Both skills' DMPs: ``reach`` by ``REACH_OFFSET``, ``back`` by its opposite."""
    offset = np.asarray(REACH_OFFSET, float)
    return {"reach": skill_dmp(offset, duration), "back": skill_dmp(-offset, duration)}


def build_task(robot: Robot, home: Pose, duration: float = DURATION,
               dmps: Mapping[str, CartesianDMP] | None = None) -> smach.StateMachine:
    """REACH (skill ``reach``: home -> home + REACH_OFFSET) then BACK (``back``: -> home);
    ``dmps``: the skills' (default :func:`skill_dmps`)."""
    dmps = skill_dmps(duration) if dmps is None else dmps
    reached = Pose(home.position + np.asarray(REACH_OFFSET, float), home.orientation)
    reach = RestingStart("reach", robot, dmps["reach"], lambda ud: reached, duration)
    back = RestingStart("back", robot, dmps["back"], lambda ud: home, duration)
    task = smach.StateMachine(outcomes=["succeeded", "failed", "preempted"])
    fail = {"failed": "failed", "preempted": "preempted"}
    with task:
        smach.StateMachine.add("REACH", reach, transitions={"succeeded": "BACK", **fail})
        smach.StateMachine.add("BACK", back, transitions={"succeeded": "succeeded", **fail})
    return task


class ReachBackTask(TaskPlugin):
    """The two-skill test task as a plug-in. Its ``world`` may be None (the home pose is
    measured on the arm when the machine is built) or anything with a ``home_pose``."""

    name = "reach_back"
    skills = SKILLS
    durations = {skill: DURATION for skill in SKILLS}

    def build(self, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
              durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        timed = self.timed(durations)
        if len(set(timed.values())) != 1:
            raise ValueError(f"task {self.name!r}: both skills take the same time, got {timed}")
        home = getattr(world, "home_pose", None)
        if home is None:
            home = measure_home(robot)
        return build_task(robot, home, timed["reach"], dmps)

    def demonstrations(self, world: Any, durations: Mapping[str, float] | None = None
                       ) -> dict[str, Demonstration]:
        """Straight minimum-jerk moves from ``world.home_pose`` and back."""
        home = getattr(world, "home_pose", None)
        if home is None:
            raise ValueError(f"task {self.name!r}: its demonstrations start at a world's home_pose, "
                             f"got {type(world).__name__}")
        timed = self.timed(durations)
        reached = home.position + np.asarray(REACH_OFFSET, float)
        q = [home.orientation, home.orientation]
        return {"reach": via_point_path([home.position, reached], q, timed["reach"]),
                "back": via_point_path([reached, home.position], q, timed["back"])}

    def load_skills(self, folder: str | Path) -> dict[str, CartesianDMP]:
        """The DMPs made in code (no folder needed: ``folder`` is not read)."""
        return skill_dmps()


__all__ = ["DURATION", "HOME_SAMPLES", "REACH_OFFSET", "ReachBackTask", "RestingStart", "SKILLS",
           "build_task", "mean_pose", "measure_home", "skill_dmp", "skill_dmps"]
