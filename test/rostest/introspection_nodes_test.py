#!/usr/bin/env python3
"""rostest node for introspection.test: the simulator + the introspection nodes (redis,
multimodal, introspection, diagnosis) on a real master, with models trained beforehand
(test/integration/test_introspection_nodes.py records a dataset of the skills below in
the simulator, runs `smach-introspection train` and then this rostest).

The skills. This file defines the two scripted skills both sides use, so that the
models were trained on exactly what the driver makes the sim node do: ``reach`` moves the
hand from home by ``REACH_OFFSET`` (forward and down), ``back`` returns; each is a
minimum-jerk Cartesian path of ``DURATION`` s with the home orientation. The driver runs
a skill like a task would: it tags it on /sim/command/skill_tag and streams one pose
set-point per control period on /sim/command/pose, computed from /clock (the sim runs
with use_sim_time).

The tests, in order:
1. a nominal execution during which redis-server is SIGKILLed (the redis node restarts
   it): samples flow, loglik/threshold are published, each skill is identified, and the
   windows served from Redis afterwards hold every grid sample (count = fixed rate);
2. a human collision injected in ``reach``: an AnomalyEvent within 0.5 s of its onset,
   and /introspection/classify names the anomaly, with its probability;
3. a (static) tool collision: the same.
"""
import json
import math
import os
import signal
import threading
import time
import unittest

import numpy as np

DURATION = 2.0  # s per skill
REACH_OFFSET = (0.22, 0.0, -0.16)  # m from home: forward (+x) and down
SKILLS = ("reach", "back")
PERIOD = 0.01  # the sim's control period
LOOKAHEAD = 20  # control periods of set-points sent ahead of the sim's clock
RATE = 100.0
EVENT_LATENCY = 0.5  # s from the anomaly's onset to its AnomalyEvent (the requirement)
WINDOW = 0.5  # s before/after for classify (the models are trained with --window 0.5)


def minimum_jerk(a, b, s):
    """The point at phase ``s`` (clipped to [0, 1]) of the minimum-jerk path a -> b."""
    s = min(max(float(s), 0.0), 1.0)
    return np.asarray(a, float) + (np.asarray(b, float) - np.asarray(a, float)) * (
        10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


def skill_path(skill, home):
    """(start, goal) positions of ``skill`` for the home position ``home``."""
    home = np.asarray(home, float)
    reached = home + np.asarray(REACH_OFFSET)
    if skill == "reach":
        return home, reached
    if skill == "back":
        return reached, home
    raise ValueError("unknown skill %r" % (skill,))


def setpoint(skill, home, elapsed):
    """The position set-point of ``skill`` ``elapsed`` s after it started."""
    start, goal = skill_path(skill, home)
    return minimum_jerk(start, goal, elapsed / DURATION)


def mean_pose(positions, orientations):
    """The mean of held pose measurements (position, unit quaternion): where a skill
    starts from. One measurement carries the sensor noise (0.1 mm, 1 mrad), and a first
    set-point that far from the held arm is a jolt of ~15 mm/s in one period."""
    q = np.mean(np.asarray(orientations, float), axis=0)
    return np.mean(np.asarray(positions, float), axis=0), q / np.linalg.norm(q)


HOME_SAMPLES = 20  # held measurements averaged for the start pose


def wait_until(predicate, timeout, what, clock=time.monotonic):
    deadline = clock() + timeout
    while not predicate():
        if clock() > deadline:
            raise AssertionError("timed out after %.1f s waiting for %s" % (timeout, what))
        time.sleep(0.005)


def between_grid(t, rate=RATE):
    """The time half-way between the grid time at or before ``t`` and the next one: a
    window edge there is not decided by floating-point rounding."""
    return (math.floor(t * rate + 1e-6) + 0.5) / rate


def grid_count(start, end, rate=RATE):
    """How many grid times k / rate lie in [start, end] (edges between grid times)."""
    return int(math.floor(end * rate)) - int(math.ceil(start * rate)) + 1


class Driver:
    """Runs the scripted skills on the sim node: the active skill tag, and the pose
    set-points, each stamped with the start of the control period it is for and sent
    ``LOOKAHEAD`` periods ahead (the sim applies a set-point at its stamp). A late /clock
    tick, a busy callback thread or a sim that catches up after a hiccup therefore cannot
    hold the arm for a period in the middle of a motion (a jolt the models flag)."""

    def __init__(self, rospy, home, orientation):
        from geometry_msgs.msg import PoseStamped
        from rosgraph_msgs.msg import Clock

        from smach_introspection.msg import SkillTag

        self.rospy, self.home, self.orientation = rospy, np.asarray(home, float), orientation
        self.SkillTag, self.PoseStamped = SkillTag, PoseStamped
        self.lock = threading.Lock()
        self.plan = None  # (skill, start time)
        self.sent = 0.0  # the stamp of the last set-point sent
        self.pose_pub = rospy.Publisher("/sim/command/pose", PoseStamped, queue_size=100)
        self.skill_pub = rospy.Publisher("/sim/command/skill_tag", SkillTag, queue_size=10)
        wait_until(lambda: self.pose_pub.get_num_connections() and self.skill_pub.get_num_connections(),
                   20.0, "the sim to subscribe its commands")
        self.ticks = 0
        self.clock_sub = rospy.Subscriber("/clock", Clock, self._tick, queue_size=1)
        # set-points come from the ticks: they must be flowing before a skill starts
        wait_until(lambda: self.ticks > 20, 20.0, "/clock ticks")

    def _tick(self, msg):
        with self.lock:
            self.ticks += 1
            if self.plan is not None:
                self._send_until(msg.clock.to_sec() + LOOKAHEAD * PERIOD)

    def _send_until(self, horizon):
        """The set-points after the last one sent, up to the period starting at
        ``horizon``; the one stamped ``t`` is the path's point at the end of that period."""
        skill, t0 = self.plan
        stamp = self.sent + PERIOD
        while stamp <= horizon + 1e-6:
            cmd = self.PoseStamped()
            cmd.header.frame_id = "world"
            cmd.header.stamp = self.rospy.Time.from_sec(round(stamp, 6))
            p = setpoint(skill, self.home, stamp + PERIOD - t0)
            cmd.pose.position.x, cmd.pose.position.y, cmd.pose.position.z = p.tolist()
            cmd.pose.orientation = self.orientation
            self.pose_pub.publish(cmd)
            self.sent = stamp
            stamp += PERIOD

    def start(self, skill):
        """Tag ``skill`` and start sending its path; returns its start (ROS time, the
        period the first set-point is for). The tag is stamped for that period too, so
        that the sim and the multimodal node switch tags in the period the motion starts,
        as the recording of the training data did (a path one period late against its
        tag shifts the start-up transient by one sample: a false alarm)."""
        t0 = round(self.rospy.get_time(), 6)
        self._tag(skill, t0)
        with self.lock:
            self.plan, self.sent = (skill, t0), t0 - PERIOD
            self._send_until(t0 + LOOKAHEAD * PERIOD)
        return t0

    def _tag(self, skill, stamp):
        msg = self.SkillTag(skill=skill)
        msg.header.stamp = self.rospy.Time.from_sec(stamp)
        self.skill_pub.publish(msg)

    def stop(self):
        with self.lock:
            self.plan = None
            # untagged from the period after the path's last set-point
            self._tag("", round(self.rospy.get_time(), 6))

    def sleep_until(self, t):
        while self.rospy.get_time() < t:
            time.sleep(0.002)


class IntrospectionNodesTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        import rospy
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import Float64, String

        from smach_introspection.msg import AnomalyEvent, InjectedAnomaly, MultimodalSample

        cls.rospy = rospy
        cls.robot = rospy.get_param("~robot", "sim")
        cls.lock = threading.Lock()
        cls.events, cls.samples, cls.truth, cls.identified = [], [], [], []
        cls.loglik, cls.threshold = [], []
        cls.status = []

        def keep(store):
            def callback(msg):
                with cls.lock:
                    store.append((rospy.get_time(), time.monotonic(), msg))
            return callback

        cls.subscribers = [
            rospy.Subscriber("/introspection/anomaly", AnomalyEvent, keep(cls.events), queue_size=100),
            rospy.Subscriber("/introspection/sample", MultimodalSample, keep(cls.samples), queue_size=1000),
            rospy.Subscriber("/sim/injected_anomalies", InjectedAnomaly, keep(cls.truth), queue_size=10),
            rospy.Subscriber("/introspection/identified_skill", String, keep(cls.identified), queue_size=10),
            rospy.Subscriber("/introspection/loglik", Float64, keep(cls.loglik), queue_size=1000),
            rospy.Subscriber("/introspection/loglik_threshold", Float64, keep(cls.threshold), queue_size=1000),
            rospy.Subscriber("/introspection/redis/status", String, keep(cls.status), queue_size=10),
        ]
        held = []
        pose_sub = rospy.Subscriber("/sim/pose", PoseStamped, lambda m: held.append(m), queue_size=100)
        wait_until(lambda: len(held) >= HOME_SAMPLES, 30.0, "%d /sim/pose messages" % HOME_SAMPLES)
        pose_sub.unregister()
        held = held[:HOME_SAMPLES]
        cls.home, q = mean_pose([(m.pose.position.x, m.pose.position.y, m.pose.position.z) for m in held],
                                [(m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                                  m.pose.orientation.w) for m in held])
        orientation = held[-1].pose.orientation
        orientation.x, orientation.y, orientation.z, orientation.w = q.tolist()
        rospy.wait_for_service("/sim/inject_anomaly", timeout=30.0)
        rospy.wait_for_service("/introspection/classify", timeout=60.0)
        wait_until(lambda: cls.status, 30.0, "the redis node's status")
        wait_until(lambda: cls.samples, 30.0, "a first /introspection/sample")
        cls.url = json.loads(cls.status[-1][2].data)["url"]
        cls.driver = Driver(rospy, cls.home, orientation)
        rospy.loginfo("introspection test: home %s, Redis %s", cls.home.round(3).tolist(), cls.url)

    def since(self, store, t):
        with self.lock:
            return [item for item in store if item[0] >= t]

    def execute(self, during_reach=None):
        """reach then back; ``during_reach(t0)`` is called in the main thread once reach
        is running. Returns {skill: (start, end)} in ROS time."""
        spans = {}
        for skill in SKILLS:
            t0 = self.driver.start(skill)
            if skill == "reach" and during_reach is not None:
                during_reach(t0)
            self.driver.sleep_until(t0 + DURATION)
            spans[skill] = (t0, self.rospy.get_time())
        self.driver.stop()
        self.rospy.sleep(0.3)
        return spans

    def classify(self, onset):
        from smach_introspection.srv import Classify
        proxy = self.rospy.ServiceProxy("/introspection/classify", Classify)
        return proxy(skill="reach", anomaly_time=onset, before=WINDOW, after=WINDOW)

    # ------------------------------------------------------------------------------------
    def test_1_nominal_execution_with_a_redis_crash(self):
        from smach_introspection.buffer import SampleBuffer

        status = json.loads(self.status[-1][2].data)
        self.assertTrue(status["managed"] and status["running"], status)
        old_pid = status["pid"]
        killed = {}

        def crash_redis(t0):
            self.driver.sleep_until(t0 + 0.6)
            os.kill(old_pid, signal.SIGKILL)
            killed["t"] = self.rospy.get_time()
            killed["wall"] = time.monotonic()

        begin = self.rospy.get_time()
        spans = self.execute(crash_redis)
        # the redis node restarted it, with a new process
        wait_until(lambda: json.loads(self.status[-1][2].data)["restarts"] >= 1, 10.0,
                   "the redis node to restart redis-server")
        status = json.loads(self.status[-1][2].data)
        self.assertTrue(status["running"])
        self.assertNotEqual(status["pid"], old_pid)
        restarted = [w for _, w, m in self.status if json.loads(m.data)["restarts"] >= 1][0]
        self.rospy.loginfo("introspection test: redis-server restarted %.3f s after the SIGKILL",
                           restarted - killed["wall"])

        # samples of both skills, on the grid, tagged; live loglik and threshold
        samples = [m for _, _, m in self.since(self.samples, begin)]
        for skill, (t0, t1) in spans.items():
            mine = [m.header.stamp.to_sec() for m in samples if m.skill == skill]
            self.assertGreater(len(mine), 0.9 * DURATION * RATE, "%s: %d samples" % (skill, len(mine)))
            steps = np.diff(mine)
            self.assertTrue(np.allclose(steps, 1.0 / RATE, atol=1e-6),
                            "%s samples are not on the 100 Hz grid: steps %s" % (skill, np.unique(steps.round(4))))
            self.assertEqual(len(samples[0].features), len(samples[0].feature_names))
        loglik = [m.data for _, _, m in self.since(self.loglik, begin)]
        threshold = [m.data for _, _, m in self.since(self.threshold, begin)]
        self.assertGreater(len(loglik), 1.8 * DURATION * RATE)
        self.assertTrue(np.isfinite(loglik[-50:]).all() and np.isfinite(threshold[-50:]).all())
        named = [(t, m.data) for t, _, m in self.since(self.identified, begin)]
        for skill, (t0, t1) in spans.items():
            # the identification restarts with each execution; it is published on change.
            # Judged from its first name on: on a loaded machine the node lags its samples
            # (up to ~1 s seen), and the time before the first name is no wrong answer.
            changes = [(t, name) for t, name in named if t0 <= t <= t1]
            self.assertTrue(changes and changes[0][0] < t1 - 0.5,
                            "%s was not identified within %.1f s: %s" % (skill, t1 - t0 - 0.5, changes))
            right = sum(min(t1, nxt) - t for (t, name), nxt in
                        zip(changes, [t for t, _ in changes[1:]] + [t1]) if name == skill)
            self.assertGreater(right / (t1 - changes[0][0]), 0.6,
                               "identified during %s: %s" % (skill, changes))
        events = [m for _, _, m in self.since(self.events, begin)]
        self.rospy.loginfo("introspection test: nominal execution events %s",
                           [(e.detector, e.skill, round(e.header.stamp.to_sec(), 2)) for e in events])
        self.assertFalse([e for e in events if e.detector == "gradient"],
                         "the gradient detector flagged a nominal execution")

        # every grid sample is in Redis, across the crash and the restart
        buffer = SampleBuffer(self.url)
        try:
            t_kill = between_grid(killed["t"])
            stream = "%s/features/reach" % self.robot
            window = buffer.window(stream, t_kill, 0.5, 1.0, timeout=10.0)
            expected = grid_count(t_kill - 0.5, t_kill + 1.0)
            self.assertEqual(len(window.times), expected,
                             "%s: %d samples around the crash, %d expected at %g Hz"
                             % (stream, len(window.times), expected, RATE))
            self.assertTrue(np.allclose(np.diff(window.times), 1.0 / RATE, atol=1e-6))
            self.assertEqual(window.values.shape[1], len(samples[0].features))
            start, end = between_grid(spans["reach"][0] + 0.1), between_grid(spans["back"][1] - 0.1)
            raw = buffer.window("%s/raw" % self.robot, start, 0.0, end - start, timeout=10.0)
            self.assertEqual(len(raw.times), grid_count(start, end))
            # the raw channels (76), and the 7 external torques if the models read them
            torques = any(n.startswith("joint.external_torque") for n in samples[0].feature_names)
            self.assertEqual(raw.values.shape[1], 83 if torques else 76)
            self.rospy.loginfo("introspection test: %d feature and %d raw samples served across "
                               "the Redis crash, none missing", len(window.times), len(raw.times))
        finally:
            buffer.close(timeout=1.0)

    def _inject_and_check(self, label, params, classes=("human_collision", "tool_collision")):
        """Inject ``label`` 0.7 s into reach; check the event and the diagnosis. The
        training data and this simulation are seeded, and the online features equal the
        offline ones, so the diagnosis is checked for the right label too (for these two
        clear cases: a push on the hand, a static tool; a light loose tool that gets
        shoved away looks like a push to the diagnoser)."""
        from smach_introspection.srv import InjectAnomaly

        answers = {}

        def inject(t0):
            self.driver.sleep_until(t0 + 0.7)
            answers["request"] = self.rospy.get_time()
            answers["reply"] = self.rospy.ServiceProxy("/sim/inject_anomaly", InjectAnomaly)(
                label=label, delay=0.0, at_time=0.0, params=params)

        begin = self.rospy.get_time()
        self.execute(inject)
        self.assertTrue(answers["reply"].ok, answers["reply"].message)
        wait_until(lambda: self.since(self.truth, begin), 5.0, "the sim to report the %s" % label)
        truth_at, truth_wall, truth = self.since(self.truth, begin)[0]
        self.assertEqual(truth.label, label)
        onset = truth.header.stamp.to_sec()
        events = self.since(self.events, begin)
        after = [(ros, wall, e) for ros, wall, e in events
                 if e.header.stamp.to_sec() >= onset - PERIOD - 1e-6]
        summary = [(e.detector, round(e.header.stamp.to_sec() - onset, 3), round(ros - onset, 3))
                   for ros, _, e in after]
        self.rospy.loginfo("introspection test: %s onset %.3f (requested %.3f); events (detector, "
                           "stamp - onset, arrival - onset): %s", label, onset,
                           answers["request"], summary)
        self.assertTrue(after, "no AnomalyEvent after the %s at %.3f" % (label, onset))
        ros, wall, first = after[0]
        self.assertEqual(first.skill, "reach")
        self.assertLessEqual(first.header.stamp.to_sec() - onset, EVENT_LATENCY)
        self.assertLessEqual(ros - onset, EVENT_LATENCY,
                             "the first AnomalyEvent arrived %.3f s after the onset" % (ros - onset))
        self.assertLess(first.score, first.threshold)
        # diagnosis from the Redis window around the onset
        answer = self.classify(onset)
        self.rospy.loginfo("introspection test: classify %s -> %s (%.3f); %s", label, answer.label,
                           answer.probability, dict(zip(answer.labels, answer.probabilities)))
        self.assertEqual(sorted(answer.labels), sorted(classes))
        self.assertIn(answer.label, classes)
        self.assertEqual(answer.label, label, "misdiagnosed: %s" % dict(zip(answer.labels, answer.probabilities)))
        self.assertTrue(0.0 < answer.probability <= 1.0)
        self.assertAlmostEqual(sum(answer.probabilities), 1.0, places=6)
        self.assertEqual(answer.probability, max(answer.probabilities))
        return answer

    def test_2_human_collision_is_flagged_and_classified(self):
        self._inject_and_check("human_collision",
                               "{target: panda_hand, peak_force: 40.0, duration: 0.3, direction: [0.0, 1.0, 0.0]}")

    def test_3_tool_collision_is_flagged_and_classified(self):
        self._inject_and_check("tool_collision", "{static: true}")


if __name__ == "__main__":
    import rospy
    import rostest

    rospy.init_node("introspection_nodes_test")
    rostest.rosrun("smach_introspection", "introspection_nodes", IntrospectionNodesTest)
