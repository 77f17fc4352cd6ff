"""The robot interface: the one contract between skills and an arm.

A skill streams Cartesian set-points and reads sensors once per control period::

    frame = robot.read()
    while not done:
        robot.command_pose(target_pose, target_twist)
        frame = robot.step()          # one control period later

``step`` advances physics in the simulator and waits for the next sensor frame on a
real arm, so the same skill code runs on both. Conventions: SI units, the world frame
(z up), quaternions as (x, y, z, w) like ROS and pybullet; the wrench is measured at
the wrist sensor, in the sensor frame, with the start-up bias removed.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from smach_introspection.validation import check_vector

TACTILE_SHAPE = (4, 7)  # taxels per finger pad (rows along the finger, columns across)


@dataclass(frozen=True)
class Pose:
    """A position (m) and a unit quaternion (x, y, z, w)."""

    position: np.ndarray
    orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_vector(self.position, 3, "position"))
        q = check_vector(self.orientation, 4, "orientation")
        norm = np.linalg.norm(q)
        if not 0.5 < norm < 1.5:
            raise ValueError(f"orientation must be a unit quaternion (x, y, z, w), got {q}")
        object.__setattr__(self, "orientation", q / norm)


@dataclass(frozen=True)
class SeenObject:
    """An object ready to be picked, as a cell's perception reports it: its name and the
    TCP pose that grasps it."""

    name: str
    grasp_pose: Pose


@dataclass(frozen=True)
class Twist:
    """Linear (m/s) and angular (rad/s) velocity."""

    linear: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "linear", check_vector(self.linear, 3, "linear"))
        object.__setattr__(self, "angular", check_vector(self.angular, 3, "angular"))


@dataclass(frozen=True)
class Wrench:
    """Force (N) and torque (N m)."""

    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", check_vector(self.force, 3, "force"))
        object.__setattr__(self, "torque", check_vector(self.torque, 3, "torque"))


@dataclass(frozen=True)
class SensorFrame:
    """Everything the arm senses at one instant (``time`` in seconds on the robot's
    clock: simulated time in the simulator). ``skill`` is the active skill's tag."""

    time: float
    pose: Pose
    twist: Twist
    wrench: Wrench
    tactile_left: np.ndarray  # TACTILE_SHAPE, pressure-like units (N per taxel)
    tactile_right: np.ndarray
    gripper_width: float  # m, distance between the fingers
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    joint_efforts: np.ndarray
    skill: str = ""
    #: The estimated torques of external forces on the arm's joints (N m; a Franka
    #: publishes this as ``tau_ext_hat_filtered``): how a push above the wrist sensor
    #: shows. Empty for an arm that does not estimate it.
    external_torques: np.ndarray = field(default_factory=lambda: np.zeros(0))


class Robot(abc.ABC):
    """An arm with a wrist force/torque sensor, finger tactile pads and a gripper."""

    #: Seconds between two ``step`` calls (the sensor and command rate).
    control_period: float

    @abc.abstractmethod
    def now(self) -> float:
        """The robot's clock (s)."""

    @abc.abstractmethod
    def read(self) -> SensorFrame:
        """The newest sensor frame, without waiting."""

    @abc.abstractmethod
    def step(self) -> SensorFrame:
        """Let one control period pass (applying the last command) and return the new frame."""

    @abc.abstractmethod
    def command_pose(self, pose: Pose, twist: Twist | None = None) -> None:
        """Stream an end-effector set-point (with its velocity, for feed-forward)."""

    @abc.abstractmethod
    def hold(self) -> None:
        """Stop moving: keep the current end-effector pose."""

    @abc.abstractmethod
    def open_gripper(self) -> None:
        """Start opening the gripper fully (returns at once; ``step`` until it is open)."""

    @abc.abstractmethod
    def close_gripper(self, force: float = 40.0) -> None:
        """Start closing the gripper with at most ``force`` N (returns at once)."""

    @abc.abstractmethod
    def set_active_skill(self, skill: str) -> None:
        """Tag the following sensor frames with ``skill`` ("" for none)."""

    @property
    def setpoint(self) -> Pose | None:
        """The end-effector pose the controller is holding or tracking, if the arm says
        (None: it does not)."""
        return None


class RobotWrapper(Robot):
    """A Robot that forwards everything to the robot it wraps (``inner``); subclasses
    override what they add to, e.g. ``step`` to log or hand on the frames."""

    def __init__(self, robot: Robot) -> None:
        self.inner = robot
        self.control_period = robot.control_period

    def now(self) -> float:
        return self.inner.now()

    def read(self) -> SensorFrame:
        return self.inner.read()

    def step(self) -> SensorFrame:
        return self.inner.step()

    def command_pose(self, pose: Pose, twist: Twist | None = None) -> None:
        self.inner.command_pose(pose, twist)

    def hold(self) -> None:
        self.inner.hold()

    def open_gripper(self) -> None:
        self.inner.open_gripper()

    def close_gripper(self, force: float = 40.0) -> None:
        self.inner.close_gripper(force)

    def set_active_skill(self, skill: str) -> None:
        self.inner.set_active_skill(skill)

    @property
    def setpoint(self) -> Pose | None:
        return self.inner.setpoint


#: How far (m, rad) the arm may be from its set-point for a new motion to start there.
AT_SETPOINT = (0.005, 0.05)


def motion_start(robot: Robot) -> Pose:
    """Where a new motion starts: the controller's set-point while the arm is at it,
    else the measured pose. Starting from the measured pose commands its noise and
    the controller's small offset as a step, one jolt at the start of every motion;
    starting from a set-point the arm has left (a person moved it, it was blocked)
    would pull it back there first."""
    measured = robot.read().pose
    setpoint = robot.setpoint
    if setpoint is None:
        return measured
    cos_half = min(1.0, abs(float(np.dot(setpoint.orientation, measured.orientation))))
    if (float(np.linalg.norm(setpoint.position - measured.position)) < AT_SETPOINT[0]
            and 2.0 * float(np.arccos(cos_half)) < AT_SETPOINT[1]):
        return setpoint
    return measured
