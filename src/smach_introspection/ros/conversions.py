"""Conversions between ROS messages and the library's value types (``robot.interface``).

Pure functions: no node, no master, no clock. Stamps are given as seconds (or a
``genpy.Time``/``rospy.Time``) by the caller. Messages going out are built from valid
library values; messages coming in are checked, and anything non-finite, of the wrong
size or layout, or in an unexpected frame raises ``ValueError`` with what was wrong (the
node counts and skips it).

Tactile pads travel as ``std_msgs/Float32MultiArray`` with a two-dimensional layout,
``rows`` (4, along the finger) x ``cols`` (7, across), row-major, like
``robot.interface.TACTILE_SHAPE`` and ``MultimodalSample.tactile_*``.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import genpy
import numpy as np
import yaml
from geometry_msgs.msg import (Point, PoseStamped, Quaternion, TwistStamped, Vector3,
                               WrenchStamped)
from geometry_msgs.msg import Pose as PoseMsg
from geometry_msgs.msg import Twist as TwistMsg
from geometry_msgs.msg import Wrench as WrenchMsg
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32MultiArray, MultiArrayDimension, MultiArrayLayout

from smach_introspection.features import raw as raw_columns
from smach_introspection.features.raw import frame_vector
from smach_introspection.msg import GripperCommand, InjectedAnomaly, MultimodalSample
from smach_introspection.robot.interface import TACTILE_SHAPE, Pose, SensorFrame, Twist, Wrench

_ROWS, _COLS = TACTILE_SHAPE
_TAXELS = _ROWS * _COLS

__all__ = [
    "clock_msg", "external_torque_msg", "external_torques_from_msg", "frame_from_sample",
    "gripper_command_from_msg", "injected_anomaly_msg", "joint_state_msg", "plain",
    "pose_command_from_msg", "pose_from_msg", "pose_stamped_msg", "pose_to_msg",
    "sample_msg", "sample_msg_from_raw", "tactile_from_msg", "tactile_to_msg", "to_time", "twist_from_msg",
    "twist_stamped_msg", "twist_to_msg", "wrench_from_msg", "wrench_stamped_msg",
    "wrench_to_msg",
]


# --- time ------------------------------------------------------------------------------
def to_time(stamp: float | genpy.Time) -> genpy.Time:
    """A message time from seconds (a ``genpy.Time``/``rospy.Time`` passes through)."""
    if isinstance(stamp, genpy.Time):
        return stamp
    seconds = float(stamp)
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"a stamp must be a finite time >= 0 s, got {stamp!r}")
    return genpy.Time.from_sec(seconds)


def clock_msg(seconds: float | genpy.Time) -> Clock:
    return Clock(clock=to_time(seconds))


# --- geometry --------------------------------------------------------------------------
def _finite(values: Sequence[float], name: str) -> list[float]:
    out = [float(v) for v in values]
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} has non-finite values: {out}")
    return out


def pose_to_msg(pose: Pose) -> PoseMsg:
    p, q = pose.position, pose.orientation
    return PoseMsg(position=Point(float(p[0]), float(p[1]), float(p[2])),
                   orientation=Quaternion(float(q[0]), float(q[1]), float(q[2]), float(q[3])))


def pose_from_msg(msg: PoseMsg) -> Pose:
    """A ``Pose`` (orientation normalised) from a geometry_msgs/Pose. Non-finite values
    or an orientation that is no unit quaternion (norm outside 0.5-1.5) raise."""
    p, q = msg.position, msg.orientation
    position = _finite((p.x, p.y, p.z), "pose.position")
    orientation = _finite((q.x, q.y, q.z, q.w), "pose.orientation")
    if not any(orientation):
        raise ValueError("pose.orientation is all zero (unset?): the identity is x=y=z=0, w=1")
    return Pose(position, orientation)


def twist_to_msg(twist: Twist) -> TwistMsg:
    return TwistMsg(linear=Vector3(*map(float, twist.linear)),
                    angular=Vector3(*map(float, twist.angular)))


def twist_from_msg(msg: TwistMsg) -> Twist:
    lin, ang = msg.linear, msg.angular
    return Twist(_finite((lin.x, lin.y, lin.z), "twist.linear"),
                 _finite((ang.x, ang.y, ang.z), "twist.angular"))


def wrench_to_msg(wrench: Wrench) -> WrenchMsg:
    return WrenchMsg(force=Vector3(*map(float, wrench.force)),
                     torque=Vector3(*map(float, wrench.torque)))


def wrench_from_msg(msg: WrenchMsg) -> Wrench:
    f, t = msg.force, msg.torque
    return Wrench(_finite((f.x, f.y, f.z), "wrench.force"),
                  _finite((t.x, t.y, t.z), "wrench.torque"))


def pose_stamped_msg(pose: Pose, stamp: float | genpy.Time, frame_id: str) -> PoseStamped:
    msg = PoseStamped(pose=pose_to_msg(pose))
    msg.header.stamp, msg.header.frame_id = to_time(stamp), frame_id
    return msg


def twist_stamped_msg(twist: Twist, stamp: float | genpy.Time, frame_id: str) -> TwistStamped:
    msg = TwistStamped(twist=twist_to_msg(twist))
    msg.header.stamp, msg.header.frame_id = to_time(stamp), frame_id
    return msg


def wrench_stamped_msg(wrench: Wrench, stamp: float | genpy.Time, frame_id: str) -> WrenchStamped:
    msg = WrenchStamped(wrench=wrench_to_msg(wrench))
    msg.header.stamp, msg.header.frame_id = to_time(stamp), frame_id
    return msg


def pose_command_from_msg(msg: PoseStamped, frames: Sequence[str] = ("world", "")) -> Pose:
    """The set-point of a streamed pose command. ``header.frame_id`` must be one of
    ``frames`` ("" means the world frame; there is no TF lookup here)."""
    frame_id = msg.header.frame_id
    if frame_id not in frames:
        raise ValueError(f"pose command in frame {frame_id!r}; expected one of {list(frames)}")
    return pose_from_msg(msg.pose)


def gripper_command_from_msg(msg: GripperCommand) -> tuple[str, float | None]:
    """``("open", None)`` or ``("close", force)`` (force None: the default)."""
    command = msg.command.strip().lower()
    if command == GripperCommand.OPEN:
        return command, None
    if command != GripperCommand.CLOSE:
        raise ValueError(f"gripper command {msg.command!r}: expected 'open' or 'close'")
    force = float(msg.force)
    if force == 0.0:
        return command, None
    if not (math.isfinite(force) and force > 0):
        raise ValueError(f"gripper force must be > 0 N (or 0 for the default), got {msg.force!r}")
    return command, force


# --- tactile, joints -------------------------------------------------------------------
def tactile_to_msg(taxels: np.ndarray) -> Float32MultiArray:
    """A 4 x 7 pad as a Float32MultiArray with ``rows``/``cols`` dimensions."""
    array = np.asarray(taxels, dtype=np.float32)
    if array.shape != TACTILE_SHAPE:
        raise ValueError(f"a tactile pad is {TACTILE_SHAPE}, got shape {array.shape}")
    layout = MultiArrayLayout(dim=[MultiArrayDimension("rows", _ROWS, _TAXELS),
                                   MultiArrayDimension("cols", _COLS, _COLS)], data_offset=0)
    return Float32MultiArray(layout=layout, data=array.ravel().tolist())


def tactile_from_msg(msg: Float32MultiArray) -> np.ndarray:
    """The 4 x 7 pad of a Float32MultiArray laid out as ``tactile_to_msg`` does."""
    dims = [(d.size, d.stride) for d in msg.layout.dim]
    if dims != [(_ROWS, _TAXELS), (_COLS, _COLS)]:
        raise ValueError(f"tactile layout (size, stride) {dims}; expected "
                         f"{[(_ROWS, _TAXELS), (_COLS, _COLS)]}")
    offset = msg.layout.data_offset
    data = np.asarray(msg.data[offset:offset + _TAXELS], dtype=float)
    if data.size != _TAXELS:
        raise ValueError(f"tactile data has {len(msg.data) - offset} values after the offset; "
                         f"expected {_TAXELS}")
    if not np.all(np.isfinite(data)):
        raise ValueError("tactile data has non-finite values")
    return data.reshape(TACTILE_SHAPE)


def joint_state_msg(frame: SensorFrame, names: Sequence[str], stamp: float | genpy.Time) -> JointState:
    """The arm's joints of ``frame`` (positions, velocities, efforts), one per name."""
    n = len(frame.joint_positions)
    if len(names) != n:
        raise ValueError(f"{len(names)} joint names for {n} joints")
    msg = JointState(name=list(names), position=np.asarray(frame.joint_positions, float).tolist(),
                     velocity=np.asarray(frame.joint_velocities, float).tolist(),
                     effort=np.asarray(frame.joint_efforts, float).tolist())
    msg.header.stamp = to_time(stamp)
    return msg


def external_torque_msg(frame: SensorFrame, names: Sequence[str],
                        stamp: float | genpy.Time) -> JointState:
    """The external joint torque estimate of ``frame`` as a JointState (``effort`` only,
    one per joint name), the way a Franka's ``tau_ext_hat_filtered`` is republished."""
    torques = np.asarray(frame.external_torques, float)
    if len(names) != len(torques):
        raise ValueError(f"{len(names)} joint names for {len(torques)} external torques")
    msg = JointState(name=list(names), effort=torques.tolist())
    msg.header.stamp = to_time(stamp)
    return msg


def external_torques_from_msg(msg: JointState, n_joints: int = 7) -> np.ndarray:
    """The efforts of an external-torque JointState, checked (size, finite)."""
    torques = np.asarray(msg.effort, dtype=float)
    if torques.shape != (n_joints,):
        raise ValueError(f"external torques: {torques.size} efforts, expected {n_joints}")
    if not np.all(np.isfinite(torques)):
        raise ValueError("external torques have non-finite values")
    return torques


# --- the multimodal sample -------------------------------------------------------------
def sample_msg(frame: SensorFrame, stamp: float | genpy.Time, frame_id: str = "world",
               skill: str | None = None) -> MultimodalSample:
    """A ``MultimodalSample`` of one frame, tagged with ``skill`` (default: the frame's
    own tag). ``features``/``feature_names`` stay empty (derived features are computed
    downstream, see features/)."""
    return sample_msg_from_raw(frame_vector(frame), stamp, frame_id,
                               frame.skill if skill is None else skill)


def sample_msg_from_raw(raw: np.ndarray, stamp: float | genpy.Time, frame_id: str, skill: str,
                        feature_names: Sequence[str] = (),
                        features: Sequence[float] = ()) -> MultimodalSample:
    """A ``MultimodalSample`` of one raw vector (ordered like ``features.raw.RAW_CHANNELS``)
    and, optionally, the features computed from it."""
    msg = MultimodalSample(skill=skill, tactile_left=_taxels(raw[raw_columns.TACTILE_LEFT]),
                           tactile_right=_taxels(raw[raw_columns.TACTILE_RIGHT]),
                           gripper_width=float(raw[raw_columns.GRIPPER][0]),
                           feature_names=feature_names, features=features)
    msg.header.stamp, msg.header.frame_id = to_time(stamp), frame_id
    w, p, v = msg.wrench, msg.pose, msg.twist
    w.force.x, w.force.y, w.force.z = raw[raw_columns.FORCE].tolist()
    w.torque.x, w.torque.y, w.torque.z = raw[raw_columns.TORQUE].tolist()
    p.position.x, p.position.y, p.position.z = raw[raw_columns.POSITION].tolist()
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = \
        raw[raw_columns.ORIENTATION].tolist()
    v.linear.x, v.linear.y, v.linear.z = raw[raw_columns.LINEAR].tolist()
    v.angular.x, v.angular.y, v.angular.z = raw[raw_columns.ANGULAR].tolist()
    return msg


def _taxels(columns: np.ndarray) -> list[float]:
    """A pad's taxels for a message; none when the pad was not measured (NaN)."""
    return [] if np.isnan(columns).all() else columns.tolist()


def _pad(values: Sequence[float], name: str) -> np.ndarray:
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return np.zeros((0, _COLS))  # no tactile sensors
    if data.size != _TAXELS:
        raise ValueError(f"{name} has {data.size} values; expected {_TAXELS} (or none)")
    if not np.all(np.isfinite(data)):
        raise ValueError(f"{name} has non-finite values")
    return data.reshape(TACTILE_SHAPE)


def frame_from_sample(msg: MultimodalSample) -> SensorFrame:
    """The ``SensorFrame`` a sample carries: ``time`` from the stamp, the skill tag, pose,
    twist, wrench, tactile pads (4 x 7; shape (0, 7) when the sample has none) and the
    gripper width. A sample has no joints: the joint arrays are empty."""
    width = float(msg.gripper_width)
    if not (math.isfinite(width) and width >= 0):
        raise ValueError(f"gripper_width must be finite and >= 0, got {msg.gripper_width!r}")
    empty = np.zeros(0)
    return SensorFrame(time=msg.header.stamp.to_sec(), pose=pose_from_msg(msg.pose),
                       twist=twist_from_msg(msg.twist), wrench=wrench_from_msg(msg.wrench),
                       tactile_left=_pad(msg.tactile_left, "tactile_left"),
                       tactile_right=_pad(msg.tactile_right, "tactile_right"),
                       gripper_width=width, joint_positions=empty, joint_velocities=empty.copy(),
                       joint_efforts=empty.copy(), skill=msg.skill)


# --- ground truth ------------------------------------------------------------------------
def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays, tuples and sets made plain Python (for
    YAML/JSON)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def injected_anomaly_msg(label: str, stamp: float | genpy.Time, skill: str = "",
                         skill_index: int = -1, params: dict[str, Any] | None = None) -> InjectedAnomaly:
    """An ``InjectedAnomaly`` (ground truth) with ``params`` as a one-line YAML mapping."""
    text = yaml.safe_dump(plain(params or {}), default_flow_style=True, width=10_000).strip()
    msg = InjectedAnomaly(label=label, skill=skill, skill_index=int(skill_index), params=text)
    msg.header.stamp = to_time(stamp)
    return msg
