#!/usr/bin/env python3
"""rostest node for recovery.test: the live path of recovery (issue #6).

On rostest's master: the sim node, the introspection nodes (redis, multimodal,
introspection, diagnosis), the task runner node (tasks/reach_back.py: REACH then BACK,
inside introspection containers, with the recovery manager; 2 reverse executions before a
demonstration),
and this node, which plays the human: it injects the anomalies through the sim's
~inject_anomaly when the runner tags ``reach`` on /sim/command/skill_tag, and
answers demonstration requests with a kinesthetic demonstration over the obstacle on
/introspection/kinesthetic_demo.

Run 0: a human pushes the hand 0.7 s into reach: an AnomalyEvent, the diagnosis
``human_collision``, a reverse execution (re-enter REACH), and the task succeeds.
Run 1: a static tool stands in the way of the executions of reach: the
anomaly comes back after two reverse executions, a demonstration is requested for
REACH/tool_collision, the demonstrator publishes it, the runner learns it as a new
node (REACH_TOOL_COLLISION), runs it and finishes the task.

Robust to one false alarm per run (a loaded machine that misses the arm's period): the
assertions are on the first recovery of run 0 and on the demonstration of run 1.
"""
import json
import os
import threading
import time
import unittest

HUMAN = "{target: panda_hand, peak_force: 50.0, duration: 0.3, direction: [0.0, 1.0, 0.0]}"
TOOL = "{static: true}"
#: s after the reach tag (as in the training data); the diagnosis window reaches 0.5 s
#: back from the flag, into the skill's own samples
HUMAN_DELAY = 0.7
TOOL_DELAY = 0.6
RUN_TIMEOUT = 60.0  # wall s per run


def wait_until(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out after %.1f s waiting for %s" % (timeout, what))
        time.sleep(0.01)


class Human:
    """Injects the planned anomaly into the next executions of ``reach``, and teaches."""

    def __init__(self, rospy):
        from smach_introspection.msg import DemonstrationRequest, KinestheticDemo, SkillTag

        self.rospy = rospy
        self.lock = threading.Lock()
        self.plan = []  # (label, params, delay) per coming reach execution
        self.injected = []  # (label, reply)
        self.requests = []
        self.skill = ""
        self.demo_pub = rospy.Publisher("/introspection/kinesthetic_demo", KinestheticDemo,
                                        queue_size=1000)
        self.skill_sub = rospy.Subscriber("/sim/command/skill_tag", SkillTag, self._on_skill,
                                          queue_size=100)
        self.request_sub = rospy.Subscriber("/introspection/demonstration_request",
                                            DemonstrationRequest, self._on_request, queue_size=10)

    def _on_skill(self, msg):
        started = msg.skill == "reach" and self.skill != "reach"
        self.skill = msg.skill
        if not started:
            return
        with self.lock:
            item = self.plan.pop(0) if self.plan else None
        if item is not None:
            threading.Thread(target=self._inject, args=item, daemon=True).start()

    def _inject(self, label, params, delay):
        from smach_introspection.srv import InjectAnomaly
        reply = self.rospy.ServiceProxy("/sim/inject_anomaly", InjectAnomaly)(
            label=label, delay=delay, at_time=0.0, params=params)
        with self.lock:
            self.injected.append((label, reply))
        self.rospy.loginfo("recovery test: injected %s (%s)", label, reply.message)

    def _on_request(self, msg):
        with self.lock:
            self.requests.append(msg)
        threading.Thread(target=self._teach, args=(msg,), daemon=True).start()

    def _teach(self, request):
        """Guide the arm from the request's start over the obstacle (5 cm up) onto its goal."""
        from smach_introspection.ros import conversions as conv
        from smach_introspection.ros.demonstration import demo_messages, detour_path

        start, goal = conv.pose_from_msg(request.start), conv.pose_from_msg(request.goal)
        times, positions, quaternions = detour_path(start, goal, clearance=0.05, duration=3.0)
        messages = demo_messages(request.demo_id, times, positions, quaternions,
                                 t0=self.rospy.get_time(), frame_id=request.header.frame_id)
        wait_until(lambda: self.demo_pub.get_num_connections() > 0, 10.0, "the teacher to subscribe")
        for msg in messages:  # a person's pace does not matter: the stamps carry the time
            self.demo_pub.publish(msg)
            time.sleep(0.0005)
        self.rospy.loginfo("recovery test: demonstration %s published (%d poses, %.1f s)",
                           request.demo_id, len(messages), times[-1])


class Dump:
    """With ``RECOVERY_TEST_DUMP=FILE``: every frame of /sim/sample (stamp, tag, position,
    wrench, twist) and every set-point on /sim/command/pose (ROS time received, stamp,
    x, z), written to FILE as JSON at the end, to compare the live arm with the recorded
    one."""

    def __init__(self, rospy):
        from geometry_msgs.msg import PoseStamped
        from smach_introspection.msg import MultimodalSample

        self.samples, self.commands = [], []
        self.subscribers = [
            rospy.Subscriber("/sim/sample", MultimodalSample, self._sample, queue_size=1000),
            rospy.Subscriber("/sim/command/pose", PoseStamped,
                             lambda m: self.commands.append((rospy.get_time(), m.header.stamp.to_sec(),
                                                             m.pose.position.x, m.pose.position.z)),
                             queue_size=1000)]

    def _sample(self, m):
        p, w, t = m.pose.position, m.wrench, m.twist
        self.samples.append((m.header.stamp.to_sec(), m.skill, p.x, p.y, p.z,
                             w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z,
                             t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z))

    def write(self, path):
        with open(path, "w") as f:
            json.dump({"samples": self.samples, "commands": self.commands}, f)


class RecoveryNodesTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        import rospy
        from std_msgs.msg import String

        from smach_introspection.msg import AnomalyEvent, InjectedAnomaly

        cls.rospy = rospy
        cls.lock = threading.Lock()
        cls.outcomes, cls.events, cls.truth = [], [], []

        def keep(store, parse=None):
            def callback(msg):
                with cls.lock:
                    store.append(parse(msg) if parse else msg)
            return callback

        cls.human = Human(rospy)
        cls.human.plan = [("human_collision", HUMAN, HUMAN_DELAY)]
        cls.subscribers = [
            rospy.Subscriber("/introspection/anomaly", AnomalyEvent, keep(cls.events), queue_size=100),
            rospy.Subscriber("/sim/injected_anomalies", InjectedAnomaly, keep(cls.truth), queue_size=10),
            # last: the runner starts once it has this subscriber
            rospy.Subscriber("/task_runner/outcome", String,
                             keep(cls.outcomes, lambda m: json.loads(m.data)), queue_size=10),
        ]
        rospy.wait_for_service("/sim/inject_anomaly", timeout=60.0)
        cls.dump = Dump(rospy) if os.environ.get("RECOVERY_TEST_DUMP") else None

    @classmethod
    def tearDownClass(cls):
        if cls.dump is not None:
            cls.dump.write(os.environ["RECOVERY_TEST_DUMP"])

    def outcome(self, run):
        wait_until(lambda: len(self.outcomes) > run, RUN_TIMEOUT * 2, "the outcome of run %d" % run)
        result = self.outcomes[run]
        self.rospy.loginfo("recovery test: run %d: %s in %.1f s (sim %.1f s); recoveries %s", run,
                           result["outcome"], result["wall_time"], result["sim_time"],
                           [(e["behaviour"], e["label"], e["action"], e["target"])
                            for e in result["events"]])
        self.assertEqual(result["run"], run)
        self.assertEqual(result["error"], "")
        return result

    def reach_events(self, result):
        """The recoveries of REACH. Those of other behaviours (a false alarm in BACK on a
        machine too loaded to keep the arm's period) are logged, and may not give up."""
        others = [e for e in result["events"] if e["behaviour"] != "REACH"]
        if others:
            self.rospy.logwarn("recovery test: run %d: recoveries outside REACH: %s", result["run"],
                               [(e["behaviour"], e["label"], e["action"]) for e in others])
        self.assertFalse([e for e in others if e["action"] == "gave_up"], others)
        return [e for e in result["events"] if e["behaviour"] == "REACH"]

    def test_1_human_collision_is_reversed(self):
        result = self.outcome(0)
        truth = [t for t in self.truth if t.label == "human_collision"]
        self.assertTrue(truth, "the sim did not push")
        onset = truth[0].header.stamp.to_sec()
        flags = [e for e in self.events if e.skill == "reach" and e.header.stamp.to_sec() >= onset - 0.01]
        self.assertTrue(flags, "no AnomalyEvent after the push at %.3f" % onset)
        self.rospy.loginfo("recovery test: push at %.3f, first event %s %.3f s later", onset,
                           flags[0].detector, flags[0].header.stamp.to_sec() - onset)
        self.assertLess(flags[0].header.stamp.to_sec() - onset, 0.5)
        events = self.reach_events(result)
        self.assertTrue(events, "no recovery in REACH")
        first = events[0]
        self.assertEqual((first["label"], first["target"]), ("human_collision", "REACH"))
        self.assertIn(first["action"], ("asked", "reversed"))
        self.assertFalse([e for e in events if e["action"] == "demonstrated"], events)
        self.assertTrue(events[-1]["succeeded"], "REACH did not pass after the recovery")
        self.assertEqual(result["outcome"], "succeeded")

    def test_2_persistent_tool_is_taught(self):
        with self.human.lock:
            # three reach executions with the tool are needed; more in the plan in case a
            # false alarm ends one before its tool appears (leftovers never run: the taught
            # behaviour has a tag of its own)
            self.human.plan = [("tool_collision", TOOL, TOOL_DELAY)] * 5
        result = self.outcome(1)
        tools = [label for label, reply in self.human.injected if label == "tool_collision" and reply.ok]
        self.assertGreaterEqual(len(tools), 2, self.human.injected)
        events = [(e["label"], e["action"], e["target"]) for e in self.reach_events(result)]
        self.assertGreaterEqual(len(events), 3, events)
        self.assertGreaterEqual([e[0] for e in events].count("tool_collision"), 3, events)
        self.assertEqual(events[-1], ("tool_collision", "demonstrated", "REACH_TOOL_COLLISION"))
        self.assertEqual([e[1] for e in events].count("demonstrated"), 1, events)
        requests = [r for r in self.human.requests if r.behaviour == "REACH"]
        self.rospy.loginfo("recovery test: demonstrations requested: %s",
                           [(r.behaviour, r.label) for r in self.human.requests])
        self.assertEqual(len(requests), 1)
        request = requests[0]
        self.assertEqual((request.behaviour, request.label), ("REACH", "tool_collision"))
        self.assertTrue(self.reach_events(result)[-1]["succeeded"], "the taught REACH did not pass")
        self.assertEqual(result["outcome"], "succeeded")


if __name__ == "__main__":
    import rospy
    import rostest

    rospy.init_node("recovery_nodes_test")
    rostest.rosrun("smach_introspection", "recovery_nodes", RecoveryNodesTest)
