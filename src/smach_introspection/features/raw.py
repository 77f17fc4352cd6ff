"""The raw channels of a sensor frame, flattened to one vector per sample.

A stream a frame does not carry is NaN in its vector: the external joint torques of an
arm without the estimate, the taxels of a gripper without tactile pads. Features that do
not use them are unaffected.

Recordings store these raw channels (so that any feature set can be recomputed later);
the feature extractors read them back by name.
"""
from __future__ import annotations

import numpy as np

from smach_introspection.robot.interface import TACTILE_SHAPE, SensorFrame

_AXES = ("x", "y", "z")
_TAXELS = TACTILE_SHAPE[0] * TACTILE_SHAPE[1]
#: Arm joints whose external torque estimate is recorded (a 7-joint arm).
N_JOINTS = 7

RAW_CHANNELS: tuple[str, ...] = (
    *(f"wrench.force.{a}" for a in _AXES),
    *(f"wrench.torque.{a}" for a in _AXES),
    *(f"pose.position.{a}" for a in _AXES),
    *(f"pose.orientation.{a}" for a in (*_AXES, "w")),
    *(f"twist.linear.{a}" for a in _AXES),
    *(f"twist.angular.{a}" for a in _AXES),
    *(f"tactile.left.{i}" for i in range(_TAXELS)),
    *(f"tactile.right.{i}" for i in range(_TAXELS)),
    "gripper.width",
    *(f"joint.external_torque.{i}" for i in range(N_JOINTS)),
)


def channel_slice(prefix: str) -> slice:
    """The columns whose names start with ``prefix`` (they are contiguous)."""
    idx = [i for i, name in enumerate(RAW_CHANNELS) if name.startswith(prefix)]
    if not idx:
        raise KeyError(f"no raw channel starts with {prefix!r}")
    return slice(idx[0], idx[-1] + 1)


#: Where each stream's channels stand in the raw vector.
FORCE = channel_slice("wrench.force.")
TORQUE = channel_slice("wrench.torque.")
WRENCH = channel_slice("wrench.")
POSITION = channel_slice("pose.position.")
ORIENTATION = channel_slice("pose.orientation.")
POSE = channel_slice("pose.")
LINEAR = channel_slice("twist.linear.")
ANGULAR = channel_slice("twist.angular.")
TWIST = channel_slice("twist.")
TACTILE_LEFT = channel_slice("tactile.left.")
TACTILE_RIGHT = channel_slice("tactile.right.")
GRIPPER = channel_slice("gripper.width")
EXTERNAL_TORQUE = channel_slice("joint.external_torque.")


def frame_vector(frame: SensorFrame, out: np.ndarray | None = None) -> np.ndarray:
    """``frame`` as a vector ordered like ``RAW_CHANNELS`` (written into ``out`` if given)."""
    vector = np.empty(len(RAW_CHANNELS)) if out is None else out
    vector[FORCE] = frame.wrench.force
    vector[TORQUE] = frame.wrench.torque
    vector[POSITION] = frame.pose.position
    vector[ORIENTATION] = frame.pose.orientation
    vector[LINEAR] = frame.twist.linear
    vector[ANGULAR] = frame.twist.angular
    for columns, pad in ((TACTILE_LEFT, frame.tactile_left), (TACTILE_RIGHT, frame.tactile_right)):
        taxels = np.ravel(pad)
        vector[columns] = taxels if taxels.size == _TAXELS else np.nan  # no pad: not measured
    vector[GRIPPER] = frame.gripper_width
    torques = frame.external_torques
    if len(torques) == N_JOINTS:
        vector[EXTERNAL_TORQUE] = torques
    else:  # an arm without the estimate (or another joint count): not measured
        vector[EXTERNAL_TORQUE] = np.nan
    return vector
