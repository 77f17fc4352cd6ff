"""Frames are logged as raw vectors and cut into one segment per skill execution."""
from __future__ import annotations

import numpy as np

from smach_introspection.features.raw import RAW_CHANNELS, channel_slice, frame_vector
from smach_introspection.pipeline.recorder import FrameLog
from smach_introspection.robot.interface import TACTILE_SHAPE, Pose, SensorFrame, Twist, Wrench


def frame(t: float, skill: str) -> SensorFrame:
    return SensorFrame(
        time=t, pose=Pose([t, 0, 1]), twist=Twist([1, 2, 3], [4, 5, 6]),
        wrench=Wrench([t, -t, 9.81], [0.1, 0.2, 0.3]),
        tactile_left=np.full(TACTILE_SHAPE, 0.5), tactile_right=np.arange(28.0).reshape(TACTILE_SHAPE),
        gripper_width=0.04, joint_positions=np.zeros(7), joint_velocities=np.zeros(7),
        joint_efforts=np.zeros(7), skill=skill)


def test_frame_vector_follows_the_channel_names():
    v = frame_vector(frame(2.0, "pick"))
    assert len(v) == len(RAW_CHANNELS) == 83
    named = dict(zip(RAW_CHANNELS, v))
    assert named["wrench.force.y"] == -2.0 and named["pose.position.x"] == 2.0
    assert named["pose.orientation.w"] == 1.0 and named["twist.angular.z"] == 6.0
    assert named["tactile.right.27"] == 27.0 and named["gripper.width"] == 0.04
    np.testing.assert_array_equal(v[channel_slice("tactile.left")], 0.5)


def test_segments_split_by_skill_and_count_repeats():
    log = FrameLog(chunk=4)  # force several growth steps
    tags = ["", "home", "home", "pick", "pick", "pick", "", "home", "home"]
    for i, tag in enumerate(tags):
        log.append(frame(i * 0.01, tag))
    assert len(log) == 9
    segments = log.segments()
    assert [(s.skill, s.index, len(s.times)) for s in segments] == [("home", 0, 2), ("pick", 0, 3), ("home", 1, 2)]
    np.testing.assert_allclose(segments[1].times, [0.03, 0.04, 0.05])
    assert segments[1].values.shape == (3, len(RAW_CHANNELS))
    np.testing.assert_allclose(segments[2].values[:, 0], [0.07, 0.08])  # force.x = t
