"""A skill: one learned Cartesian DMP, executed from wherever the arm is to a goal the
task chooses at run time (an object's pose, where it goes), streaming one set-point per
control period.

Preemption is checked every control period, so a skill stops within one period: it
holds the arm where it is and returns ``preempted``. The frames the arm produces while
the skill runs are tagged with the skill's name, which is what the recorder and the
introspection monitors key on. The tag ends with the execution, unless the execution's
monitor took it over (``keep_tag``) to hold the arm under it after stopping the motion.
"""
from __future__ import annotations

import threading
from typing import Any, Callable, Literal

import numpy as np

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.dmp.interpolation import minimum_jerk, slerp
from smach_introspection.dmp.quaternion import quat_angle
from smach_introspection.robot import Pose, Robot, Twist, motion_start

GoalFn = Callable[[Any], Pose]
GripperAction = Literal["open", "close"]

SUCCEEDED, PREEMPTED, FAILED = "succeeded", "preempted", "failed"
#: A closing grasp has stalled when the fingers moved less than this (m) in GRASP_WINDOW s.
GRASP_STILL = 0.001
GRASP_WINDOW = 0.05


def _same_hemisphere(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    return -q if float(np.dot(q, reference)) < 0 else q


class SkillState(smach.State):
    """Run ``dmp`` to ``goal(userdata)`` in ``duration`` s, then optionally act with
    the gripper. ``failed`` when the goal is not reached within ``tolerance`` (m, rad)
    after the motion and a settling time: a blocked or colliding arm.

    A grasp (``gripper="close"``) lasts ``gripper_time`` s and then, while the fingers
    still close (more than ``GRASP_STILL`` m in ``GRASP_WINDOW`` s), at most
    ``grasp_timeout`` s more, like a gripper's grasp action that returns once it stalls:
    on an object that is there the fingers stopped long before; on one that is not they
    close to the end, and the skill's signals show it (no_object)."""

    def __init__(
        self,
        name: str,
        robot: Robot,
        dmp: CartesianDMP,
        goal: GoalFn,
        duration: float,
        gripper: GripperAction | None = None,
        input_keys: tuple[str, ...] = (),
        output_keys: tuple[str, ...] = (),
        tolerance: tuple[float, float] = (0.01, 0.05),
        settle_time: float = 0.5,
        gripper_time: float = 0.6,
        grasp_timeout: float = 1.0,
        converge_time: float = 0.3,
        dmp_period: float = 0.02,
    ) -> None:
        super().__init__(outcomes=[SUCCEEDED, PREEMPTED, FAILED], input_keys=input_keys, output_keys=output_keys)
        if duration <= 0:
            raise ValueError(f"skill {name}: duration must be positive, got {duration}")
        self.name = name
        self.robot = robot
        self.dmp = dmp
        self.goal = goal
        self.duration = duration
        self.gripper = gripper
        self.tolerance = tolerance
        self.settle_time = settle_time
        self.gripper_time = gripper_time
        self.grasp_timeout = grasp_timeout
        self.converge_time = converge_time
        self.dmp_period = dmp_period
        #: The goal of the last run (where the arm was sent), for the task and for tests.
        self.last_goal: Pose | None = None
        self._tag_lock = threading.Lock()
        self._tagged = self._tag_kept = False

    def keep_tag(self) -> bool:
        """Leave the skill's tag on when this execution ends: the caller holds the arm
        under it and clears it. A monitor that stops the motion does this, so that the
        hold after its flag is part of the same execution to everyone who counts
        executions by the tag (the simulator's anomaly injector, the recorder), whatever
        the timing. False if the execution has already ended (its tag is cleared)."""
        with self._tag_lock:
            self._tag_kept = self._tagged
            return self._tagged

    def execute(self, ud: Any) -> str:
        robot = self.robot
        with self._tag_lock:
            self._tagged, self._tag_kept = True, False
            robot.set_active_skill(self.name)
        try:
            goal = self.goal(ud)
            self.last_goal = goal
            if self.gripper is None and self._at(goal):
                # already there (a recovery came back to it): nothing to do, and a motion
                # of length zero is nothing its model has seen
                return SUCCEEDED
            outcome = self._move(goal)
            if outcome == SUCCEEDED and self.gripper is not None:
                outcome = self._actuate_gripper()
            return outcome
        finally:
            with self._tag_lock:
                self._tagged = False
                if not self._tag_kept:
                    robot.set_active_skill("")

    def _move(self, goal: Pose) -> str:
        robot = self.robot
        start = motion_start(robot)
        runner = self.dmp.runner(start.position, start.orientation, goal.position, goal.orientation, self.duration)
        dt = robot.control_period
        # The DMP is integrated every ``dmp_period`` and the set-points between two of
        # its samples interpolated: the arm gets 100 Hz commands at half the cost.
        sub = max(1, round(self.dmp_period / dt))
        position, quaternion = start.position, start.orientation
        velocity = angular_velocity = np.zeros(3)
        for _ in range(int(np.ceil(self.duration / (sub * dt)))):
            nxt = runner.step(sub * dt)
            for j in range(1, sub + 1):
                if self.preempt_requested():
                    return self._stop()
                u = j / sub
                q = quaternion + u * (_same_hemisphere(nxt[1], quaternion) - quaternion)
                robot.command_pose(
                    Pose(position + u * (nxt[0] - position), q),
                    Twist(velocity + u * (nxt[2] - velocity), angular_velocity + u * (nxt[3] - angular_velocity)),
                )
                robot.step()
            position, quaternion, velocity, angular_velocity = nxt
        # A DMP sent to a goal other than its demonstration's is still a little short
        # of it at ``duration``: close the gap smoothly instead of jumping to the goal.
        steps = int(np.ceil(self.converge_time / dt))
        blend = minimum_jerk(np.arange(1, steps + 1) / steps)
        quats = slerp(quaternion, goal.orientation, blend)
        for u, q in zip(blend, quats):
            if self.preempt_requested():
                return self._stop()
            robot.command_pose(Pose(position + u * (goal.position - position), q))
            robot.step()
        robot.command_pose(goal)
        for _ in range(int(np.ceil(self.settle_time / dt))):
            if self.preempt_requested():
                return self._stop()
            if self._at(goal):
                return SUCCEEDED
            robot.step()
        return SUCCEEDED if self._at(goal) else FAILED

    def _at(self, goal: Pose) -> bool:
        pose = self.robot.read().pose
        return (
            float(np.linalg.norm(pose.position - goal.position)) < self.tolerance[0]
            and quat_angle(pose.orientation, goal.orientation) < self.tolerance[1]
        )

    def _actuate_gripper(self) -> str:
        robot = self.robot
        if self.gripper == "open":
            robot.open_gripper()
        else:
            robot.close_gripper()
        widths = []
        for _ in range(int(np.ceil(self.gripper_time / robot.control_period))):
            if self.preempt_requested():
                return self._stop()
            widths.append(robot.step().gripper_width)
        if self.gripper == "close":
            lag = max(1, int(round(GRASP_WINDOW / robot.control_period)))
            for _ in range(int(np.ceil(self.grasp_timeout / robot.control_period))):
                if len(widths) <= lag or widths[-1 - lag] - widths[-1] <= GRASP_STILL:
                    break
                if self.preempt_requested():
                    return self._stop()
                widths.append(robot.step().gripper_width)
        return SUCCEEDED

    def _stop(self) -> str:
        self.robot.hold()
        self.service_preempt()
        return PREEMPTED
