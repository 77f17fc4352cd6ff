"""Scripted motions on any ``Robot``: minimum-jerk straight lines and a pick-and-place.

For tests, benchmarks and demos of the simulated cell; the task's real skills are built
elsewhere. A velocity step in a streamed path is an acceleration spike that the wrist
sensor feels (as on a real arm), so paths here start and stop smoothly.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..interface import Pose, Robot, SensorFrame, Twist, motion_start
from .transforms import axis_angle_matrix, matrix_to_quat, quat_to_matrix, rotation_vector


def min_jerk(s: float) -> tuple[float, float]:
    """Minimum-jerk progress and its rate for phase ``s`` in [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, 30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4


def move_linear(robot: Robot, target: Pose, duration: float, start: Pose | None = None,
                frames: list[SensorFrame] | None = None) -> list[SensorFrame]:
    """Stream a straight line (position) and a constant-axis rotation from ``start`` to
    ``target`` over ``duration`` s, minimum-jerk timed, with the matching twist as
    feed-forward. Returns the frames. ``start`` defaults to ``motion_start(robot)``."""
    if start is None:
        start = motion_start(robot)
    frames = [] if frames is None else frames
    steps = max(1, int(round(duration / robot.control_period)))
    r0 = quat_to_matrix(start.orientation)
    delta = rotation_vector(quat_to_matrix(target.orientation) @ r0.T)
    rotating = float(delta @ delta) > 1e-18
    dp = target.position - start.position
    for i in range(1, steps + 1):
        s, ds = min_jerk(i / steps)
        rate = ds / duration
        orientation = matrix_to_quat(axis_angle_matrix(delta * s) @ r0) if rotating else start.orientation
        robot.command_pose(Pose(start.position + dp * s, orientation), Twist(dp * rate, delta * rate))
        frames.append(robot.step())
    return frames


def wait(robot: Robot, seconds: float, frames: list[SensorFrame] | None = None) -> list[SensorFrame]:
    """Step for ``seconds`` with the current command."""
    frames = [] if frames is None else frames
    for _ in range(max(1, int(round(seconds / robot.control_period)))):
        frames.append(robot.step())
    return frames


def offset(pose: Pose, dz: float) -> Pose:
    return Pose(pose.position + np.array([0.0, 0.0, dz]), pose.orientation)


@dataclass
class PickPlaceLog:
    """Frames of a scripted pick-and-place, with the phase each started at."""

    frames: list[SensorFrame] = field(default_factory=list)
    phases: dict[str, int] = field(default_factory=dict)

    def mark(self, name: str) -> None:
        self.phases[name] = len(self.frames)

    def phase(self, name: str) -> list[SensorFrame]:
        names = list(self.phases)
        start = self.phases[name]
        later = [self.phases[n] for n in names[names.index(name) + 1:]]
        return self.frames[start:later[0] if later else len(self.frames)]


def pick_and_place(robot: Robot, grasp: Pose, place: Pose, *, approach: float = 0.12,
                   lift: float = 0.10, force: float = 40.0, speed: float = 0.25,
                   home: Pose | None = None) -> PickPlaceLog:
    """Above the grasp, down, close, lift, over the place pose, down, open, up (and home,
    if given). Durations follow ``speed`` (m/s, average) with at least 0.6 s a move."""
    log = PickPlaceLog()
    frames = log.frames

    def go(target: Pose, name: str) -> None:
        log.mark(name)
        start = motion_start(robot)
        distance = float(np.linalg.norm(target.position - start.position))
        move_linear(robot, target, max(0.6, distance / speed), frames=frames)

    above_grasp = offset(grasp, approach)
    above_place = offset(place, max(approach, lift + 0.15))
    go(above_grasp, "approach")
    go(grasp, "descend")
    log.mark("close")
    robot.close_gripper(force)
    wait(robot, 0.8, frames)
    go(offset(grasp, lift), "lift")
    log.mark("hold")
    wait(robot, 0.5, frames)
    go(above_place, "transfer")
    go(place, "lower")
    log.mark("release")
    robot.open_gripper()
    wait(robot, 0.8, frames)
    go(above_place, "retreat")
    if home is not None:
        go(home, "home")
    return log
