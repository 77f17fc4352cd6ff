"""robot/extrapolation.py: a set-point stream continued at its velocity."""
import numpy as np
import pytest

from smach_introspection.dmp.quaternion import quat_angle, quat_from_axis_angle
from smach_introspection.robot import Pose
from smach_introspection.robot.extrapolation import extrapolate_pose


def test_position_and_rotation_go_on_at_the_same_rate():
    axis = np.array([0.0, 0.0, 1.0])
    before = Pose([0.1, 0.2, 0.3], quat_from_axis_angle(axis, 0.10))
    last = Pose([0.11, 0.19, 0.3], quat_from_axis_angle(axis, 0.12))
    ahead = extrapolate_pose(before, last, 2.0)
    np.testing.assert_allclose(ahead.position, [0.13, 0.17, 0.3], atol=1e-12)
    assert quat_angle(ahead.orientation, quat_from_axis_angle(axis, 0.16)) == pytest.approx(0.0, abs=1e-9)
    half = extrapolate_pose(before, last, 0.5)
    assert quat_angle(half.orientation, quat_from_axis_angle(axis, 0.13)) == pytest.approx(0.0, abs=1e-9)


def test_the_sign_of_a_quaternion_does_not_turn_it_the_long_way():
    axis = np.array([1.0, 0.0, 0.0])
    before = Pose([0.0, 0.0, 0.0], -quat_from_axis_angle(axis, 0.5))  # the same rotation
    last = Pose([0.0, 0.0, 0.0], quat_from_axis_angle(axis, 0.52))
    ahead = extrapolate_pose(before, last, 1.0)
    assert quat_angle(ahead.orientation, quat_from_axis_angle(axis, 0.54)) == pytest.approx(0.0, abs=1e-9)


def test_a_still_set_point_stays():
    pose = Pose([0.4, 0.0, 0.2], [0.0, 1.0, 0.0, 0.0])
    ahead = extrapolate_pose(pose, pose, 3.0)
    np.testing.assert_allclose(ahead.position, pose.position)
    assert quat_angle(ahead.orientation, pose.orientation) == pytest.approx(0.0, abs=1e-9)
