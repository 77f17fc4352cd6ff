"""ros/conversions.py: library values <-> ROS messages. Needs the message classes of
Debian's ROS packages (make setup), no master."""
from __future__ import annotations

import math

import genpy
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from smach_introspection.msg import GripperCommand, MultimodalSample
from smach_introspection.robot.interface import Pose, SensorFrame, Twist, Wrench
from smach_introspection.ros import conversions as conv

Q = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])


def _frame(skill="pick", t=12.34):
    rng = np.random.default_rng(1)
    return SensorFrame(time=t, pose=Pose([0.4, -0.1, 0.3], Q),
                       twist=Twist([0.01, 0.02, -0.03], [0.1, 0.0, -0.2]),
                       wrench=Wrench([1.5, -2.0, 9.81], [0.01, 0.2, -0.3]),
                       tactile_left=rng.uniform(0, 3, (4, 7)), tactile_right=np.zeros((4, 7)),
                       gripper_width=0.042, joint_positions=rng.normal(size=7),
                       joint_velocities=rng.normal(size=7), joint_efforts=rng.normal(size=7),
                       skill=skill, external_torques=rng.normal(size=7))


def _serialized_roundtrip(msg):
    """Through the wire format, as a subscriber would get it."""
    from io import BytesIO
    buffer = BytesIO()
    msg.serialize(buffer)
    return type(msg)().deserialize(buffer.getvalue())


def test_pose_twist_wrench_round_trip():
    frame = _frame()
    pose = conv.pose_from_msg(_serialized_roundtrip(conv.pose_to_msg(frame.pose)))
    np.testing.assert_allclose(pose.position, frame.pose.position)
    np.testing.assert_allclose(pose.orientation, frame.pose.orientation)
    twist = conv.twist_from_msg(conv.twist_to_msg(frame.twist))
    np.testing.assert_allclose(np.r_[twist.linear, twist.angular], np.r_[frame.twist.linear, frame.twist.angular])
    wrench = conv.wrench_from_msg(conv.wrench_to_msg(frame.wrench))
    np.testing.assert_allclose(np.r_[wrench.force, wrench.torque], np.r_[frame.wrench.force, frame.wrench.torque])


def test_stamped_messages_carry_stamp_and_frame():
    frame = _frame()
    msgs = [conv.pose_stamped_msg(frame.pose, 3.25, "world"),
            conv.twist_stamped_msg(frame.twist, genpy.Time(3, 250_000_000), "world"),
            conv.wrench_stamped_msg(frame.wrench, 3.25, "ft_sensor")]
    for msg in msgs:
        msg = _serialized_roundtrip(msg)
        assert msg.header.stamp == genpy.Time(3, 250_000_000)
    assert [m.header.frame_id for m in msgs] == ["world", "world", "ft_sensor"]
    assert conv.clock_msg(1.5).clock == genpy.Time(1, 500_000_000)
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="stamp"):
            conv.to_time(bad)


@pytest.mark.parametrize("position, orientation, match", [
    ((math.nan, 0, 0), (0, 0, 0, 1), "non-finite"),
    ((0, 0, math.inf), (0, 0, 0, 1), "non-finite"),
    ((0, 0, 0), (0, 0, 0, math.nan), "non-finite"),
    ((0, 0, 0), (0, 0, 0, 0), "unset"),
    ((0, 0, 0), (0, 0, 0, 2.0), "unit quaternion"),
])
def test_bad_poses_raise(position, orientation, match):
    msg = PoseStamped()
    msg.header.frame_id = "world"
    (msg.pose.position.x, msg.pose.position.y, msg.pose.position.z) = position
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = orientation
    with pytest.raises(ValueError, match=match):
        conv.pose_command_from_msg(msg)


def test_pose_command_frames():
    msg = PoseStamped()
    msg.pose.orientation.w = 1.0
    msg.pose.position.x = 0.5
    for frame_id in ("world", ""):
        msg.header.frame_id = frame_id
        assert conv.pose_command_from_msg(msg).position[0] == 0.5
    msg.header.frame_id = "panda_link0"
    with pytest.raises(ValueError, match="frame 'panda_link0'"):
        conv.pose_command_from_msg(msg)
    assert conv.pose_command_from_msg(msg, ("panda_link0",)).position[0] == 0.5


def test_tactile_layout_round_trip():
    pad = np.arange(28, dtype=float).reshape(4, 7) / 10
    msg = _serialized_roundtrip(conv.tactile_to_msg(pad))
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [("rows", 4, 28), ("cols", 7, 7)]
    np.testing.assert_allclose(conv.tactile_from_msg(msg), pad, rtol=1e-6)
    assert msg.data[1 * 7 + 2] == pytest.approx(pad[1, 2])  # row-major
    with pytest.raises(ValueError, match="shape"):
        conv.tactile_to_msg(np.zeros((7, 4)))
    flat = Float32MultiArray(data=[0.0] * 28)  # no layout
    with pytest.raises(ValueError, match="layout"):
        conv.tactile_from_msg(flat)
    short = conv.tactile_to_msg(pad)
    short.data = short.data[:20]
    with pytest.raises(ValueError, match="expected 28"):
        conv.tactile_from_msg(short)
    offset = conv.tactile_to_msg(pad)
    offset.layout.data_offset, offset.data = 2, [9.0, 9.0] + offset.data
    np.testing.assert_allclose(conv.tactile_from_msg(offset), pad, rtol=1e-6)
    nan = conv.tactile_to_msg(pad)
    nan.data[3] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        conv.tactile_from_msg(nan)
    assert isinstance(conv.tactile_to_msg(pad).layout.dim[0], MultiArrayDimension)


def test_joint_state():
    frame = _frame()
    names = [f"panda_joint{i}" for i in range(1, 8)]
    msg = _serialized_roundtrip(conv.joint_state_msg(frame, names, 2.0))
    assert list(msg.name) == names and msg.header.stamp.to_sec() == 2.0
    np.testing.assert_array_equal(msg.position, frame.joint_positions)
    np.testing.assert_array_equal(msg.velocity, frame.joint_velocities)
    np.testing.assert_array_equal(msg.effort, frame.joint_efforts)
    with pytest.raises(ValueError, match="6 joint names for 7"):
        conv.joint_state_msg(frame, names[:6], 2.0)


def test_external_torques():
    frame = _frame()
    names = [f"panda_joint{i}" for i in range(1, 8)]
    msg = _serialized_roundtrip(conv.external_torque_msg(frame, names, 3.0))
    assert list(msg.name) == names and msg.header.stamp.to_sec() == 3.0 and not msg.position
    np.testing.assert_array_equal(conv.external_torques_from_msg(msg), frame.external_torques)
    with pytest.raises(ValueError, match="6 joint names for 7"):
        conv.external_torque_msg(frame, names[:6], 3.0)
    msg.effort = list(msg.effort[:6])
    with pytest.raises(ValueError, match="6 efforts, expected 7"):
        conv.external_torques_from_msg(msg)
    msg.effort = [0.0] * 6 + [float("nan")]
    with pytest.raises(ValueError, match="non-finite"):
        conv.external_torques_from_msg(msg)


def test_sample_round_trip():
    frame = _frame()
    msg = _serialized_roundtrip(conv.sample_msg(frame, 12.34))
    assert isinstance(msg, MultimodalSample) and msg.skill == "pick" and msg.header.frame_id == "world"
    assert len(msg.tactile_left) == len(msg.tactile_right) == 28
    assert list(msg.features) == [] and list(msg.feature_names) == []
    back = conv.frame_from_sample(msg)
    assert back.skill == "pick" and back.time == pytest.approx(12.34)
    np.testing.assert_allclose(back.pose.position, frame.pose.position)
    np.testing.assert_allclose(back.wrench.force, frame.wrench.force)
    np.testing.assert_allclose(back.twist.angular, frame.twist.angular)
    np.testing.assert_allclose(back.tactile_left, frame.tactile_left, rtol=1e-6)  # float32
    assert back.tactile_left.shape == (4, 7)
    assert back.gripper_width == pytest.approx(0.042) and back.joint_positions.shape == (0,)
    assert conv.sample_msg(frame, 1.0, skill="place").skill == "place"  # tag override
    msg.tactile_right = []  # a robot without tactile pads
    assert conv.frame_from_sample(msg).tactile_right.shape == (0, 7)
    msg.tactile_left = [0.0] * 5
    with pytest.raises(ValueError, match="tactile_left has 5 values"):
        conv.frame_from_sample(msg)


def test_gripper_commands():
    assert conv.gripper_command_from_msg(GripperCommand(command="open", force=5.0)) == ("open", None)
    assert conv.gripper_command_from_msg(GripperCommand(command=" Close ")) == ("close", None)
    assert conv.gripper_command_from_msg(GripperCommand(command="close", force=20.0)) == ("close", 20.0)
    for bad in (GripperCommand(command="grip"), GripperCommand(command=""),
                GripperCommand(command="close", force=-3.0),
                GripperCommand(command="close", force=math.nan),
                GripperCommand(command="close", force=math.inf)):
        with pytest.raises(ValueError, match="gripper"):
            conv.gripper_command_from_msg(bad)
