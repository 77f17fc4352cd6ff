"""Continuing a set-point stream at its current velocity.

A task process that streams set-points to an arm over a network is sometimes late for
a control period. An arm that holds the last set-point then stops for a period in the
middle of a motion — a jolt in force and velocity that the skill's model has never seen
and flags. A client that sends, with each set-point, its continuation at constant
velocity for the next few periods (stamped, so the arm applies each at its time, and a
newer set-point replaces it) makes a late period a tiny deviation instead.
"""
from __future__ import annotations

import numpy as np

from smach_introspection.dmp.quaternion import quat_conjugate, quat_exp, quat_log, quat_multiply
from smach_introspection.robot.interface import Pose


def extrapolate_pose(before: Pose, last: Pose, ratio: float) -> Pose:
    """The pose ``ratio`` times the step ``before`` -> ``last`` past ``last``: position
    linearly, orientation by the same rotation (the world-frame delta, on the short way
    round) scaled by ``ratio``."""
    position = last.position + ratio * (last.position - before.position)
    q0, q1 = before.orientation, last.orientation
    if float(q0 @ q1) < 0.0:
        q0 = -q0  # the same rotation; the delta must not go the long way round
    delta = quat_multiply(q1, quat_conjugate(q0))
    orientation = quat_multiply(quat_exp(ratio * quat_log(delta)), q1)
    return Pose(position, orientation / np.linalg.norm(orientation))


__all__ = ["extrapolate_pose"]
