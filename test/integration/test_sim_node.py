"""The simulator node (ros/sim_node.py): its rostest (launch file, every topic's rate,
/clock, commands, services) and, in this process on the session's master, the parts a
rostest cannot see (bad commands counted and skipped, stale streams, services through
the loop, parameters)."""
from __future__ import annotations

import itertools
import math
import os
import re
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from integration.rosutil import REPO, wait_for

pytestmark = pytest.mark.integration


def test_sim_topics_rostest(rostest, ros_env, record_property):
    started = time.monotonic()
    out = rostest("smach_introspection", "sim_topics.test")
    assert out.returncode == 0, out.stdout[-4000:]
    assert "SUMMARY" in out.stdout and "* RESULT: SUCCESS" in out.stdout
    assert "* TESTS: 6" in out.stdout, out.stdout[-2000:]
    # the test node logs the rates it measured: show them (pytest -rA, junit property)
    logs = sorted(Path(ros_env["ROS_HOME"], "log").glob("*/sim_topics-*-stdout.log"),
                  key=lambda p: p.stat().st_mtime)
    rates = re.findall(r"measured rates over .*", logs[-1].read_text()) if logs else []
    assert rates, "the rostest node logged no rates"
    record_property("rates", rates[-1])
    print(f"{rates[-1]} (rostest {time.monotonic() - started:.1f} s)")


# --- in process ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def sim_module(ros_node):
    from smach_introspection.ros import sim_node
    return sim_node


_namespaces = itertools.count()


@pytest.fixture
def sim(sim_module):
    """A SimNode under a namespace of its own (no connection left over from another
    test), not stepping until the test says so."""
    settings = sim_module.SimNodeSettings(rate_factor=0.0, seed=5, command_timeout=0.3)
    node = sim_module.SimNode(settings, namespace=f"/sim_test_{os.getpid()}_{next(_namespaces)}")
    yield node
    node.close()


def _step_until(sim, predicate, what, timeout=10.0):
    """Step the sim (one period at a time) until ``predicate(frame)``."""
    deadline = time.monotonic() + timeout
    while not predicate(sim.step_once()):
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.002)  # let rospy's threads deliver


def _publisher(rospy, topic, cls):
    pub = rospy.Publisher(topic, cls, queue_size=10)
    wait_for(lambda: pub.get_num_connections() > 0, 10.0, f"a subscriber on {topic}")
    return pub


def _pose_command(position, orientation=(1.0, 0.0, 0.0, 0.0), frame_id="world"):
    from geometry_msgs.msg import PoseStamped
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = position
    q.x, q.y, q.z, q.w = orientation
    return msg


def test_bad_commands_are_counted_and_skipped(ros_node, sim):
    from geometry_msgs.msg import PoseStamped
    from smach_introspection.msg import GripperCommand
    poses = _publisher(ros_node, sim.topic("command/pose"), PoseStamped)
    gripper = _publisher(ros_node, sim.topic("command/gripper"), GripperCommand)
    home = sim.robot.read().pose
    q = home.orientation.tolist()
    bad = [_pose_command((math.nan, 0.0, 0.3), q), _pose_command((0.4, 0.0, math.inf), q),
           _pose_command((0.4, 0.0, 0.3), (0.0, 0.0, 0.0, 0.0)),  # unset quaternion
           _pose_command((0.4, 0.0, 0.3), (0.0, 0.0, 0.0, 3.0)),  # not a unit quaternion
           _pose_command((0.4, 0.0, 0.3), q, frame_id="camera")]
    for msg in bad:
        poses.publish(msg)
    for msg in (GripperCommand(command="squeeze"), GripperCommand(command="close", force=-1.0),
                GripperCommand(command="close", force=math.nan)):
        gripper.publish(msg)
    wait_for(lambda: sim.stats.bad_pose_commands == 5 and sim.stats.bad_gripper_commands == 3,
             10.0, "5 bad pose and 3 bad gripper commands counted")
    for _ in range(20):
        frame = sim.step_once()
    assert sim.stats.pose_commands == 0 and sim.stats.bad_commands == 8
    assert np.linalg.norm(frame.pose.position - home.position) < 2e-3  # it did not move
    assert frame.gripper_width > 0.07  # and did not close
    assert sim.stats.frames == 20


def test_a_pose_stream_moves_the_arm_and_a_stale_one_holds_it(ros_node, sim):
    from geometry_msgs.msg import PoseStamped
    poses = _publisher(ros_node, sim.topic("command/pose"), PoseStamped)
    home = sim.robot.read().pose
    target = home.position + [0.0, 0.0, -0.04]
    poses.publish(_pose_command(target, home.orientation.tolist()))
    _step_until(sim, lambda _: sim.stats.pose_commands == 1, "the command applied")
    frames = [sim.step_once() for _ in range(25)]  # 0.25 s < command_timeout 0.3 s
    assert np.linalg.norm(frames[-1].pose.position - target) < 3e-3
    assert sim.stats.stale_holds == 0
    frames = [sim.step_once() for _ in range(10)]
    assert sim.stats.stale_holds == 1  # 0.3 s without a new set-point: holding
    assert np.linalg.norm(sim.robot.setpoint.position - frames[-1].pose.position) < 3e-3
    assert sim.stats.bad_commands == 0


def test_stamped_set_points_wait_for_their_time(ros_node, sim):
    """A set-point stamped ahead is applied at the first period at or after its stamp
    (of those due together the latest stamp wins); stamp 0 applies at once and drops
    what was scheduled; a stamp too far ahead is refused."""
    from geometry_msgs.msg import PoseStamped
    poses = _publisher(ros_node, sim.topic("command/pose"), PoseStamped)
    home = sim.robot.read().pose
    q = home.orientation.tolist()
    sim.step_once()  # the node knows its time

    def stamped(position, stamp):
        msg = _pose_command(position, q)
        msg.header.stamp = ros_node.Time.from_sec(stamp)
        return msg

    due = ros_node.get_time() + 0.4  # no /clock here: stamps are ROS (wall) time
    early, late = home.position + [0.0, 0.0, -0.004], home.position + [0.0, 0.0, -0.008]  # < 1 cm: one period
    poses.publish(stamped(early, due - 0.01))
    poses.publish(stamped(late, due))
    wait_for(lambda: sim._commands.scheduled[0] == 2, 5.0, "two set-points scheduled")
    while ros_node.get_time() < due - 0.05:
        sim.step_once()
        time.sleep(0.01)
    assert sim.stats.pose_commands == 0  # not yet
    time.sleep(max(0.0, due - ros_node.get_time()) + 0.01)
    sim.step_once()
    assert sim.stats.pose_commands == 1 and sim.stats.superseded_pose_commands == 1
    np.testing.assert_allclose(sim.robot.setpoint.position, late)

    poses.publish(stamped(early, ros_node.get_time() + 5.0))
    wait_for(lambda: sim._commands.scheduled[0] == 1, 5.0, "one set-point scheduled")
    poses.publish(_pose_command(home.position, q))  # stamp 0: now, and the plan is dropped
    _step_until(sim, lambda _: sim.stats.pose_commands == 2, "the unstamped command applied")
    assert sim._commands.scheduled[0] == 0
    np.testing.assert_allclose(sim.robot.setpoint.position, home.position)

    poses.publish(stamped(early, ros_node.get_time() + 60.0))
    wait_for(lambda: sim.stats.bad_pose_commands == 1, 5.0, "a stamp a minute ahead refused")
    assert sim._commands.scheduled[0] == 0


def test_of_set_points_for_one_period_the_last_to_arrive_wins(ros_node, sim):
    """A continuation stamped (frame time + a period, in floats) a nanosecond after the
    set-point that replaces it (stamped with the next frame's time) must not win: in the
    live recovery test it did, every few periods, and the arm jolted. (Stamps of long
    ago, due at once: a nanosecond is lost in a float of today's wall time.)"""
    from geometry_msgs.msg import PoseStamped
    poses = _publisher(ros_node, sim.topic("command/pose"), PoseStamped)
    home = sim.robot.read().pose
    q = home.orientation.tolist()
    sim.step_once()
    older, newer = home.position + [0.0, 0.0, -0.004], home.position + [0.0, 0.0, -0.006]
    for k, (position, nanoseconds) in enumerate(((older, 1), (newer, 0)), start=1):
        msg = _pose_command(position, q)
        msg.header.stamp = ros_node.Time(5, nanoseconds)
        poses.publish(msg)
        wait_for(lambda: sim._commands.scheduled[0] == k, 5.0, f"set-point {k} scheduled")
    sim.step_once()
    assert sim.stats.pose_commands == 1 and sim.stats.superseded_pose_commands == 1
    np.testing.assert_allclose(sim.robot.setpoint.position, newer)


def test_a_stamped_skill_tag_waits_for_its_time(ros_node, sim):
    from smach_introspection.msg import SkillTag
    tags = _publisher(ros_node, sim.topic("command/skill_tag"), SkillTag)
    sim.step_once()
    due = ros_node.get_time() + 0.3  # no /clock here: stamps are ROS (wall) time
    msg = SkillTag(skill="grasp")
    msg.header.stamp = ros_node.Time.from_sec(due)
    tags.publish(msg)
    wait_for(lambda: sim._commands.scheduled[1] == 1, 5.0, "the tag scheduled")
    frames = []
    while ros_node.get_time() < due - 0.05:
        frames.append(sim.step_once())
        time.sleep(0.01)
    assert frames and all(f.skill == "" for f in frames)  # not yet
    time.sleep(max(0.0, due - ros_node.get_time()) + 0.01)
    assert sim.step_once().skill == "grasp"
    now = SkillTag(skill="")  # stamp 0: from the next period
    tags.publish(now)
    _step_until(sim, lambda frame: frame.skill == "", "the unstamped tag applied")


def test_gripper_and_skill_commands(ros_node, sim):
    from std_msgs.msg import String
    from smach_introspection.msg import GripperCommand
    gripper = _publisher(ros_node, sim.topic("command/gripper"), GripperCommand)
    skill = _publisher(ros_node, sim.topic("command/active_skill"), String)
    gripper.publish(GripperCommand(command="close", force=20.0))
    skill.publish(String("grasp"))
    _step_until(sim, lambda frame: frame.skill == "grasp", "frames tagged 'grasp'")
    frames = [sim.step_once() for _ in range(60)]
    assert frames[-1].gripper_width < frames[0].gripper_width - 0.02  # closing
    assert sim.stats.bad_commands == 0


def test_topics_carry_the_frames(ros_node, sim):
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState
    from smach_introspection.msg import MultimodalSample
    got = {}
    subs = [ros_node.Subscriber(sim.topic(name), cls, lambda m, n=name: got.__setitem__(n, m))
            for name, cls in (("wrench", WrenchStamped), ("joint_states", JointState),
                              ("sample", MultimodalSample))]
    try:
        wait_for(lambda: all(s.get_num_connections() for s in subs), 10.0, "connections")
        _step_until(sim, lambda _: len(got) == 3, "a message on each topic")
        frame = sim.step_once()  # then no more: the last messages are this frame's
        wait_for(lambda: list(got["joint_states"].position) == frame.joint_positions.tolist()
                 and got["sample"].wrench.force.z == frame.wrench.force[2]
                 and got["wrench"].wrench.force.z == frame.wrench.force[2], 5.0,
                 "the last frame's messages")
        assert got["wrench"].header.frame_id == "ft_sensor"
        assert list(got["joint_states"].name) == [f"panda_joint{i}" for i in range(1, 8)]
        assert got["sample"].header.frame_id == "world" and got["sample"].skill == ""
        np.testing.assert_allclose(got["sample"].tactile_left, frame.tactile_left.ravel(), atol=1e-6)
        np.testing.assert_allclose(got["sample"].pose.position.x, frame.pose.position[0])
    finally:
        for s in subs:
            s.unregister()


def test_services_are_served_by_the_loop(ros_node, sim, sim_module):
    from smach_introspection.srv import InjectAnomaly, ResetSim
    inject = ros_node.ServiceProxy(sim.topic("inject_anomaly"), InjectAnomaly)
    reset = ros_node.ServiceProxy(sim.topic("reset"), ResetSim)
    ros_node.wait_for_service(sim.topic("reset"), timeout=10.0)
    idle = reset(set_seed=False, seed=0)  # the loop is not running yet
    assert not idle.ok and "not running" in idle.message
    sim.start()
    try:
        wait_for(lambda: sim.stats.frames > 10, 10.0, "the loop to run")
        bad = inject(label="tool_collision", delay=-1.0, at_time=0.0, params="")
        assert not bad.ok
        answer = inject(label="tool_collision", delay=0.1, at_time=0.0, params="")
        assert answer.ok, answer.message
        before = sim.sim_time()
        done = reset(set_seed=True, seed=9)
        assert done.ok, done.message
        assert sim.config.seed == 9 and sim.stats.resets == 1
        assert sim.sim_time() > before  # time goes on across a reset
        frames = sim.stats.frames
        wait_for(lambda: sim.stats.frames > frames + 10, 10.0, "frames after the reset")
    finally:
        sim.stop()
    assert sim.stats.step_errors == 0


def _inject(sim, ros_node, **request):
    """Call ~inject_anomaly while stepping the sim here (the service waits for the loop)."""
    import threading
    from smach_introspection.srv import InjectAnomaly
    proxy = ros_node.ServiceProxy(sim.topic("inject_anomaly"), InjectAnomaly)
    ros_node.wait_for_service(sim.topic("inject_anomaly"), timeout=10.0)
    request = {"delay": 0.0, "at_time": 0.0, "params": "", **request}
    answer = []
    sim.calls.running.set()  # step_once serves the requests, as run() would
    caller = threading.Thread(target=lambda: answer.append(proxy(**request)))
    caller.start()
    _step_until(sim, lambda _: bool(answer), "the service's answer")
    caller.join()
    sim.calls.running.clear()
    return answer[0]


def test_injected_anomalies_happen_and_are_reported(ros_node, sim):
    from smach_introspection.msg import InjectedAnomaly
    got = []
    sub = ros_node.Subscriber(sim.topic("injected_anomalies"), InjectedAnomaly, got.append)
    try:
        wait_for(lambda: sub.get_num_connections() > 0, 10.0, "a connection")
        for label, params, match in (("no_such", "", "unknown anomaly label"),
                                     ("human_collision", "{target: nose}", "the human pushes one of"),
                                     ("human_collision", "{peak_force: .nan}", "not finite"),
                                     ("human_collision", "[1, 2]", "mapping"),
                                     ("human_collision", "{a: [", "YAML")):
            answer = _inject(sim, ros_node, label=label, params=params)
            assert not answer.ok and match in answer.message, answer.message
        past = _inject(sim, ros_node, label="human_collision", at_time=0.01)
        assert not past.ok and "in the past" in past.message
        asked = sim.sim_time()
        answer = _inject(sim, ros_node, label="human_collision", delay=0.1, params=(
            "{target: panda_hand, peak_force: 40.0, duration: 0.2, direction: [1.0, 0.0, 0.0]}"))
        assert answer.ok, answer.message
        assert asked + 0.1 - 1e-9 <= answer.start_time <= sim.sim_time() + 0.1 + 1e-9
        frames = [sim.step_once() for _ in range(40)]
        assert sim.stats.injected == 1 and sim.stats.rejected_injections == 6
        peak = max(np.linalg.norm(f.wrench.force) for f in frames)
        assert peak > 10.0  # a 40 N push on the hand goes through the wrist sensor
        wait_for(lambda: got, 5.0, "the ground truth message")
        truth = got[0]
        assert truth.label == "human_collision" and truth.skill == ""
        assert truth.header.stamp.to_sec() == pytest.approx(answer.start_time, abs=0.011)
        assert "peak_force: 40.0" in truth.params and "panda_hand" in truth.params
    finally:
        sub.unregister()


def test_an_anomaly_that_cannot_start_is_dropped(ros_node, sim):
    # a zero push direction passes the request's checks but fails when the push starts
    answer = _inject(sim, ros_node, label="human_collision", params="{direction: [0, 0, 0]}")
    assert answer.ok, answer.message
    [sim.step_once() for _ in range(3)]
    assert sim.stats.skipped_injections == 1 and sim.stats.injected == 0
    assert sim.stats.step_errors == 0 and sim.stats.resets == 0


def test_an_anomaly_waits_for_its_preconditions_until_its_skill_ends(ros_node, sim):
    from std_msgs.msg import String
    skill = _publisher(ros_node, sim.topic("command/active_skill"), String)
    skill.publish(String("lift"))
    _step_until(sim, lambda frame: frame.skill == "lift", "frames tagged 'lift'")
    answer = _inject(sim, ros_node, label="object_slip")  # needs a carried object: none
    assert answer.ok and "unless 'lift' ends first" in answer.message, answer.message
    [sim.step_once() for _ in range(10)]
    assert sim.stats.injected == 0 and sim.stats.skipped_injections == 0  # waiting
    skill.publish(String("place"))
    _step_until(sim, lambda frame: frame.skill == "place", "frames tagged 'place'")
    sim.step_once()
    assert sim.stats.skipped_injections == 1 and sim.stats.injected == 0


def test_a_failing_step_starts_a_fresh_episode(sim):
    calls = []

    def broken_hook(world):  # e.g. an injected anomaly failing inside the physics step
        calls.append(world.time)
        raise RuntimeError("broken hook")

    sim.robot.world.add_step_hook(broken_hook)
    before = sim.sim_time()
    [sim.step_once() for _ in range(5)]
    assert len(calls) == 1 and sim.stats.step_errors == 1 and sim.stats.resets == 1
    assert sim.sim_time() > before and sim.stats.frames == 5  # time went on, nothing lost


@pytest.mark.parametrize("rate_factor", [1.0, 1000.0])
def test_pacing_follows_the_wall_clock_and_counts_misses(ros_node, sim_module, rate_factor):
    settings = sim_module.SimNodeSettings(rate_factor=rate_factor, seed=1)
    node = sim_module.SimNode(settings, namespace=f"/sim_test_{os.getpid()}_{next(_namespaces)}")
    try:
        start = time.monotonic()
        node.start()
        time.sleep(0.5)
        node.stop()
        elapsed = time.monotonic() - start
        sim_seconds = node.stats.frames * node.robot.control_period
        if rate_factor == 1.0:  # real time: 100 frames per s, (almost) nothing late
            assert sim_seconds == pytest.approx(elapsed, rel=0.25)
            # a busy machine may delay a step or two; a steady lag would fail this
            assert node.stats.late_steps <= max(2, 0.05 * node.stats.frames), node.stats
            assert node.stats.resyncs <= 1, node.stats
        else:  # 1000 x real time cannot be kept up: counted, and the backlog dropped
            assert node.stats.late_steps > 0.5 * node.stats.frames
            assert node.stats.resyncs >= 1
    finally:
        node.close()


def test_settings_are_checked(sim_module):
    Settings = sim_module.SimNodeSettings
    params = {"~rate_factor": "2.5", "~seed": "", "~gui": "false", "~publish_clock": True}
    settings = Settings.from_params(lambda name, default: params.get(name, default))
    assert (settings.rate_factor, settings.seed, settings.gui, settings.publish_clock) == (2.5, None, False, True)
    assert Settings(seed="4").seed == 4 and Settings(seed=4).sim_config().seed == 4
    assert Settings().sim_config().realtime is False
    assert Settings(objects=2).sim_config().objects == 2
    assert Settings(anomaly_labels=" tool_collision, object_slip ").labels() == ("tool_collision", "object_slip")
    assert "wall_collision" not in Settings().labels() and len(Settings().labels()) == 5
    for bad in ({"rate_factor": -1.0}, {"rate_factor": math.nan}, {"rate_factor": "fast"},
                {"seed": "abc"}, {"seed": 1.5}, {"gui": "maybe"}, {"command_timeout": 0.0},
                {"anomaly_rate": 1.5}, {"anomaly_rate": "often"}, {"anomaly_labels": "tool_collision,wall_collision"},
                {"anomaly_labels": "nonsense"}, {"objects": 0}, {"objects": 2.5}, {"persistent": "maybe"},
                {"simulated_teacher": 3}, {"task": "no_such_task"}, {"task": "json:dumps"}):
        with pytest.raises(ValueError, match="~"):
            Settings(**bad)
    with pytest.raises(OSError):
        Settings(config="/nonexistent/sim.yaml").sim_config()



def test_the_node_refuses_bad_parameters(ros_master):
    # the script itself, as roslaunch starts it, on the session's master
    out = subprocess.run([str(REPO / "scripts" / "sim_node.py"), "__name:=sim_bad_params",
                          "_rate_factor:=-2"], env=ros_master.env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "~rate_factor must be a number >= 0, got -2" in out.stdout + out.stderr


@pytest.mark.parametrize("publish_clock", [False, True])
def test_a_hiccup_is_caught_up_in_wall_time_only(ros_node, sim_module, publish_clock):
    """A period 80 ms late (8 periods at 1 x real time, under MAX_LAG): with wall-clock
    stamps the loop catches up with back-to-back periods (the mean rate holds); under
    /clock it goes on at its pace: back-to-back frames would be too fast for the task to
    answer each one."""
    settings = sim_module.SimNodeSettings(rate_factor=1.0, seed=1, publish_clock=publish_clock)
    node = sim_module.SimNode(settings, namespace=f"/sim_test_{os.getpid()}_{next(_namespaces)}")
    starts: list[float] = []
    step_once = node.step_once

    def timed_step():
        starts.append(time.monotonic())
        if len(starts) == 20:
            time.sleep(0.08)
        return step_once()

    node.step_once = timed_step
    try:
        node.start()
        wait_for(lambda: len(starts) >= 40, 10.0, "40 periods")
        node.stop()
    finally:
        node.close()
    period = node.robot.control_period
    eight = starts[28] - starts[20]  # the 8 periods after the late one
    if publish_clock:  # at its pace
        assert eight > 0.9 * 8 * period, np.diff(starts)
        assert node.stats.resyncs >= 1
    else:  # the 8 periods it was behind, caught up (a period's step takes a few ms)
        assert eight < 0.75 * 8 * period, np.diff(starts)


def test_in_lockstep_the_sim_waits_for_a_slow_client_and_not_for_an_idle_one(ros_node, sim_module):
    """~lockstep at rate_factor 0 (as fast as possible): a task client (``RosRobot``) that
    takes 20 ms per period gets every frame, and every one of its set-points is applied in
    the period it is stamped for (no continuation used); once it stops stepping, the sim
    runs on after ``lockstep_timeout`` (released, counted). Before the sim has heard from
    it, it runs free: the first steps may skip frames."""
    from smach_introspection.robot import Pose
    from smach_introspection.ros.robot_client import RosRobot

    settings = sim_module.SimNodeSettings(rate_factor=0.0, seed=2, publish_clock=True,
                                          lockstep=True, lockstep_timeout=0.3)
    ns = f"/sim_test_{os.getpid()}_{next(_namespaces)}"
    node = sim_module.SimNode(settings, namespace=ns)
    robot = RosRobot(ns)
    try:
        wait_for(lambda: robot._done_pub.get_num_connections() > 0, 10.0, "the sim on step_done")
        node.start()
        robot.wait_ready()
        for _ in range(3):  # until the sim hears a first StepDone it runs free
            robot.step()
        home = robot.read().pose
        frames, missed, steps = node.stats.frames, robot.missed_frames, 30
        for k in range(steps):
            frame = robot.step()
            target = home.position + np.array([0.0005 * (k + 1), 0.0, 0.0])
            time.sleep(0.02)  # a slow task: 20 ms of thinking per 10 ms period
            robot.command_pose(Pose(target, home.orientation))
        robot.step()
        # one frame per step (and the one the first step() waited for), none missed
        assert node.stats.frames - frames <= steps + 3, node.stats
        assert robot.missed_frames == missed
        assert node.stats.lockstep_waits >= steps - 2, node.stats
        assert node.stats.late_steps == 0 and node.stats.lockstep_releases == 0, node.stats
        # the arm followed the set-points one period behind each: 14.5 mm commanded
        assert frame.pose.position[0] - home.position[0] > 0.010
        assert node.stats.superseded_pose_commands >= steps - 2  # continuations replaced in time
        # the client stops stepping: the sim goes on without it after the timeout
        idle_from = node.stats.frames
        wait_for(lambda: node.stats.frames > idle_from + 200, 10.0, "the sim running on")
        assert node.stats.lockstep_releases == 1, node.stats
    finally:
        robot.close()
        node.close()


def test_lockstep_needs_the_simulated_clock(sim_module):
    with pytest.raises(ValueError, match="~lockstep needs ~publish_clock"):
        sim_module.SimNodeSettings(lockstep=True)
    with pytest.raises(ValueError, match="~lockstep_timeout"):
        sim_module.SimNodeSettings(lockstep=True, publish_clock=True, lockstep_timeout=0)


# --- the cell's world and its human (ros/kitting_sim_world.py, ros/sim_world.py) ---------
@pytest.fixture
def running_sim(sim):
    """The ``sim`` fixture's node, stepping as fast as it can in a thread of its own."""
    thread = threading.Thread(target=sim.run, daemon=True)
    thread.start()
    wait_for(lambda: sim.calls.running.is_set(), 10.0, "the sim loop")
    yield sim
    sim.stop()
    thread.join(5.0)


def test_the_world_services_hand_objects_over_and_say_where_they_go(ros_node, running_sim):
    import rospy
    from smach_introspection.ros.kitting_world import RosKittingWorld, WorldUnavailable
    from smach_introspection.srv import ChooseReentry, LocateObject

    sim = running_sim
    world = RosKittingWorld(sim.topic("world"), timeout=10.0)
    try:
        world.wait_ready(10.0)
        human = sim.world
        assert world.n_slots == human.n_slots and world.objects_left() == len(human.specs)
        assert np.allclose(world.home_pose.position, human.home_pose.position)

        class Clocked:   # what next_object needs of a robot: time, steps, holds
            control_period = sim.robot.control_period
            def now(self):
                return sim.sim_time()
            def step(self):
                time.sleep(0.001)
            def hold(self):
                pass

        seen = world.next_object(Clocked(), timeout=10.0)
        assert seen is not None and seen.name == human.specs[0].name
        truth = human.cell.object_pose(human.placed[seen.name]).position
        assert np.linalg.norm(seen.grasp_pose.position[:2] - truth[:2]) < 0.02
        assert world.objects_left() == len(human.specs) - 1
        again = world.locate(seen)
        assert again is not None and not world.object_in_box(seen)
        release = world.release_pose(seen, 1)
        slot = human.scene.slot_poses[1].position
        assert np.linalg.norm(release.position[:2] - slot[:2]) < 0.01
        # the collection area is occupied: the next one waits
        assert world._call("next_object").status == "waiting"
        with pytest.raises(WorldUnavailable, match="slot 99"):
            world.release_pose(seen, 99)
        locate = rospy.ServiceProxy(sim.topic("world/locate"), LocateObject)
        answer = locate(name="no such object", look=True)
        assert not answer.ok and "no object 'no such object'" in answer.message
        choose = rospy.ServiceProxy(sim.topic("human/choose_reentry"), ChooseReentry)
        candidates = ["PRE_PICK", "PICK", "LIFT"]
        targets = {choose(label="human_collision", behaviour="LIFT", candidates=candidates).target
                   for _ in range(20)}
        assert targets and targets <= set(candidates)
        assert choose(label="x", behaviour="LIFT", candidates=[]).target == ""
        # the teacher asks the person's service unless its parameter says where to go,
        # and passes over a service that is not there
        from smach_introspection.ros.teacher import RosTeacher
        choices = {}
        teacher = RosTeacher(reentry=lambda: choices, reentry_service=sim.topic("human/choose_reentry"))
        gone = RosTeacher(reentry=lambda: {}, reentry_service="/no/such/service", service_timeout=0.2)
        try:
            homeward = ["HOME", "PRE_PICK", "LIFT"]   # after a tool: 0.7 the same, 0.3 home
            asked = [teacher.choose_reentry("tool_collision", "LIFT", homeward) for _ in range(30)]
            assert set(asked) == {"HOME", "LIFT"}, asked
            choices["human_collision/LIFT"] = "PICK"
            assert teacher.choose_reentry("human_collision", "LIFT", candidates) == "PICK"
            assert gone.choose_reentry("human_collision", "LIFT", candidates) == "LIFT"
        finally:
            teacher.close()
            gone.close()
    finally:
        world.close()


def test_the_simulated_human_teaches_over_the_kinesthetic_topic(ros_node, running_sim):
    from smach_introspection.robot.interface import Pose
    from smach_introspection.ros.sim_world import SimHumanServices
    from smach_introspection.ros.teacher import RosTeacher

    sim = running_sim
    base = f"/teach_test_{os.getpid()}_{next(_namespaces)}"
    services = SimHumanServices(sim, base + "/", teach=True, request_topic=base + "/request",
                                demo_topic=base + "/demo")
    teacher = RosTeacher(request_topic=base + "/request", demo_topic=base + "/demo",
                         start_timeout=20.0, demo_timeout=60.0)
    try:
        wait_for(lambda: teacher._pub.get_num_connections() > 0, 10.0, "the human listening")
        home = sim.world.home_pose
        goal = Pose(home.position + np.array([0.1, 0.05, -0.1]), home.orientation)
        times, positions, quaternions = teacher.demonstrate("PRE_PLACE", "wall_collision", home, goal)
        # (counted once its last message is out: the teacher may have it already)
        wait_for(lambda: services.demonstrations == 1, 5.0, "the demonstration counted")
        assert len(times) > 100 and times[0] == 0.0 and np.all(np.diff(times) > 0)
        assert np.linalg.norm(positions[0] - home.position) < 0.02
        assert np.linalg.norm(positions[-1] - goal.position) < 0.03   # a person stops near it
        assert np.allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-6)
    finally:
        teacher.close()
        services.close()
