"""The arm's motions during a recovery: holding for an accidental cause to go, and
minimum-jerk lines back to where a behaviour started (reverse execution proper) or a
short way towards it (backing off what the hand hit). Each ends with the arm held.
"""
from __future__ import annotations

import numpy as np

from smach_introspection.dmp.interpolation import minimum_jerk, slerp
from smach_introspection.robot import Pose, Robot, SensorFrame, motion_start

#: m: a gripper this much narrower than at a behaviour's start is opened before re-entering it
GRIPPER_SLACK = 0.01


def hold_for(robot: Robot, seconds: float) -> None:
    """Hold the arm ``seconds`` (stepping it, as a live arm goes on streaming)."""
    robot.hold()
    for _ in range(int(round(seconds / robot.control_period))):
        robot.step()


def return_to(robot: Robot, start: SensorFrame | None, speed: float) -> None:
    """Move back to where a re-entered behaviour started (a minimum-jerk line at
    ``speed`` m/s), with the gripper open again if it was open there, so that the
    behaviour runs again from its own start, as its model knows it, instead of from
    wherever the anomaly left the arm. Without a ``start``, nothing."""
    if start is None:
        return
    if start.gripper_width > robot.read().gripper_width + GRIPPER_SLACK:
        robot.open_gripper()
    glide(robot, motion_start(robot), start.pose, speed, shortest=0.5)


def back_off(robot: Robot, start: SensorFrame | None, distance: float, speed: float) -> None:
    """Move ``distance`` m (at most the way there) back towards ``start``, in at least
    0.3 s, and hold. Without a ``start`` or a distance, nothing."""
    if start is None or distance <= 0:
        return
    here = motion_start(robot)
    way = start.pose.position - here.position
    length = float(np.linalg.norm(way))
    if length < 1e-3:
        return
    target = here.position + way * min(1.0, distance / length)
    glide(robot, here, Pose(target, here.orientation), speed, shortest=0.3)


def glide(robot: Robot, here: Pose, to: Pose, speed: float, shortest: float) -> None:
    """A minimum-jerk line from ``here`` to ``to`` at ``speed`` m/s (at least
    ``shortest`` s), then hold."""
    distance = float(np.linalg.norm(to.position - here.position))
    steps = max(1, int(np.ceil(max(shortest, distance / speed) / robot.control_period)))
    u = minimum_jerk(np.arange(1, steps + 1) / steps)
    quaternions = slerp(here.orientation, to.orientation, u)
    for k in range(steps):
        robot.command_pose(Pose(here.position + u[k] * (to.position - here.position), quaternions[k]))
        robot.step()
    robot.hold()


__all__ = ["GRIPPER_SLACK", "back_off", "glide", "hold_for", "return_to"]
