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
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.dmp.interpolation import minimum_jerk
from smach_introspection.robot import Pose, Robot
from smach_introspection.skills import SkillState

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


def build_task(robot: Robot, home: Pose, duration: float = DURATION) -> smach.StateMachine:
    """REACH (skill ``reach``: home -> home + REACH_OFFSET) then BACK (``back``: -> home)."""
    offset = np.asarray(REACH_OFFSET, float)
    reached = Pose(home.position + offset, home.orientation)
    reach = RestingStart("reach", robot, skill_dmp(offset, duration), lambda ud: reached, duration)
    back = RestingStart("back", robot, skill_dmp(-offset, duration), lambda ud: home, duration)
    task = smach.StateMachine(outcomes=["succeeded", "failed", "preempted"])
    fail = {"failed": "failed", "preempted": "preempted"}
    with task:
        smach.StateMachine.add("REACH", reach, transitions={"succeeded": "BACK", **fail})
        smach.StateMachine.add("BACK", back, transitions={"succeeded": "succeeded", **fail})
    return task


__all__ = ["DURATION", "HOME_SAMPLES", "REACH_OFFSET", "RestingStart", "SKILLS", "build_task", "mean_pose",
           "measure_home", "skill_dmp"]
