"""The raw channels of a sensor frame, flattened to one vector per sample.

The external joint torques are NaN in the vector of a frame that has none (an arm
without the estimate); features that do not use them are unaffected.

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
_EXTERNAL = 20 + 2 * _TAXELS


def frame_vector(frame: SensorFrame, out: np.ndarray | None = None) -> np.ndarray:
    """``frame`` as a vector ordered like ``RAW_CHANNELS`` (written into ``out`` if given)."""
    vector = np.empty(len(RAW_CHANNELS)) if out is None else out
    vector[0:3] = frame.wrench.force
    vector[3:6] = frame.wrench.torque
    vector[6:9] = frame.pose.position
    vector[9:13] = frame.pose.orientation
    vector[13:16] = frame.twist.linear
    vector[16:19] = frame.twist.angular
    vector[19 : 19 + _TAXELS] = np.ravel(frame.tactile_left)
    vector[19 + _TAXELS : 19 + 2 * _TAXELS] = np.ravel(frame.tactile_right)
    vector[19 + 2 * _TAXELS] = frame.gripper_width
    torques = frame.external_torques
    if len(torques) == N_JOINTS:
        vector[_EXTERNAL:_EXTERNAL + N_JOINTS] = torques
    else:  # an arm without the estimate (or another joint count): not measured
        vector[_EXTERNAL:_EXTERNAL + N_JOINTS] = np.nan
    return vector


def channel_slice(prefix: str) -> slice:
    """The columns whose names start with ``prefix`` (they are contiguous)."""
    idx = [i for i, name in enumerate(RAW_CHANNELS) if name.startswith(prefix)]
    if not idx:
        raise KeyError(f"no raw channel starts with {prefix!r}")
    return slice(idx[0], idx[-1] + 1)
