"""The ROS parts of the live recovery path, in this process on the session's master:
the teacher's timeouts, the robot client's stale topic and its stamped set-points
against a SimNode (the rostest of the whole path: test_recovery_nodes.py)."""
from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from integration.rosutil import wait_for

pytestmark = pytest.mark.integration


def test_teacher_times_out_with_a_clear_error(ros_node):
    from smach_introspection.robot import Pose
    from smach_introspection.ros.teacher import DemonstrationTimeout, RosTeacher

    teacher = RosTeacher(request_topic="/rr_test/request", demo_topic="/rr_test/demo",
                         start_timeout=0.3, demo_timeout=1.0, reentry=lambda: {"x": "B"})
    try:
        with pytest.raises(DemonstrationTimeout, match="no START of demonstration .* within 0.3 s"):
            teacher.demonstrate("REACH", "x", Pose([0.3, 0, 0.4]), Pose([0.5, 0, 0.3]))
        assert teacher.choose_reentry("x", "A", ["A", "B"]) == "B"
    finally:
        teacher.close()


def test_robot_client_reports_a_stale_topic(ros_node):
    from smach_introspection.ros.robot_client import RosRobot, StaleTopicError

    robot = RosRobot("/rr_nobody", stale_after=0.2)
    try:
        with pytest.raises(StaleTopicError, match="no new frame on /rr_nobody/sample for 0.2 s"):
            robot.step()
        with pytest.raises(StaleTopicError, match="read"):
            robot.read()
        with pytest.raises(StaleTopicError, match="is the robot running"):
            robot.wait_ready(timeout=0.2)
    finally:
        robot.close()


def test_robot_client_stamps_set_points_and_their_continuation(ros_node):
    """A set-point after step() is stamped for the period of the returned frame and
    continued at its velocity for EXTRAPOLATE periods; hold() is stamped 0 (at once,
    the continuation dropped); ``setpoint`` is the last pose sent (where a motion
    starts). Frames come from this test on a 10 ms grid of stamps."""
    from geometry_msgs.msg import PoseStamped
    from smach_introspection.msg import MultimodalSample, SkillTag
    from smach_introspection.robot import Pose
    from smach_introspection.robot.sim import SimConfig, SimRobot
    from smach_introspection.ros import conversions as conv
    from smach_introspection.ros import robot_client
    from smach_introspection.ros.robot_client import RosRobot

    ns = f"/rc_test_{os.getpid()}"
    with SimRobot(SimConfig.from_yaml(None, seed=5)) as sim:
        template = sim.read()
    commands = []
    frames = ros_node.Publisher(f"{ns}/sample", MultimodalSample, queue_size=10)
    listener = ros_node.Subscriber(f"{ns}/command/pose", PoseStamped, commands.append, queue_size=100)
    tags = []
    tag_listener = ros_node.Subscriber(f"{ns}/command/skill_tag", SkillTag, tags.append, queue_size=10)
    robot = RosRobot(ns)
    try:
        wait_for(lambda: frames.get_num_connections() and listener.get_num_connections()
                 and tag_listener.get_num_connections(), 10.0, "the client connected")
        period, t0 = robot.control_period, 100.0

        def frame_at(k):
            """Publish the frame stamped t0 + k periods, and step() to it."""
            stepper = threading.Timer(0.05, lambda: frames.publish(
                conv.sample_msg(template, conv.to_time(t0 + k * period), "world")))
            stepper.start()
            try:
                return robot.step()
            finally:
                stepper.join()

        home = template.pose
        step = np.array([0.002, 0.0, 0.0])
        assert frame_at(0).time == pytest.approx(t0)
        assert robot.setpoint is None     # nothing commanded: a motion starts where it is
        robot.command_pose(Pose(home.position, home.orientation))  # the first: nothing to go on
        wait_for(lambda: len(commands) == 1, 5.0, "the first set-point")
        assert commands[0].header.stamp.to_sec() == pytest.approx(t0)
        frame_at(1)
        robot.set_active_skill("reach")   # goes out with the next set-point, for its period
        robot.command_pose(Pose(home.position + step, home.orientation))
        wait_for(lambda: tags, 5.0, "the skill tag")
        assert tags[0].skill == "reach" and tags[0].header.stamp.to_sec() == pytest.approx(t0 + period)
        n = robot_client.EXTRAPOLATE
        wait_for(lambda: len(commands) == 2 + n, 5.0, f"a set-point and {n} continuations")
        stamps = [m.header.stamp.to_sec() - t0 for m in commands[1:]]
        assert stamps == pytest.approx([(1 + k) * period for k in range(n + 1)])
        positions = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                              for m in commands[1:]])
        np.testing.assert_allclose(positions, home.position + np.outer(np.arange(1, n + 2), step),
                                   atol=1e-9)
        np.testing.assert_array_equal(robot.setpoint.position, home.position + step)
        robot.hold()
        wait_for(lambda: len(commands) == 3 + n, 5.0, "the hold")
        assert commands[-1].header.stamp.to_sec() == 0.0
        assert commands[-1].pose.position.x == pytest.approx(home.position[0] + step[0])
    finally:
        robot.close()
        listener.unregister()
        tag_listener.unregister()
        frames.unregister()
