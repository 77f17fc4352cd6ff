"""The simulator's ground truth survives the ROS path's timing: a SimNode in lockstep
(in this process, on the session's master) with the box's lid planned, driven by the
task's robot client (``RosRobot``) through a pass that drags the hand over the lid's
rim (or stops against it), with the skill tags late, bunched in one period, an
execution cut short, and the client stalled mid-pass (to the sim, a stopped process: no
commands, no StepDone). In every episode the lid must be raised once, and its contact
reported on ``~injected_anomalies`` exactly once, in the execution that touched it,
with the onset that a contact watch of this test's own sees in the physics."""
from __future__ import annotations

import itertools
import os
import threading
import time

import numpy as np
import pytest

from integration.rosutil import wait_for

pytestmark = pytest.mark.integration

SEED = 7
# the pass: from beside the box's near wall across it to over the box, the TCP a few mm
# below the top of the lid's rim (0.199 m in this cell): the fingers drag over it; at
# LOW the hand stops against the rim and stays there
START = np.array([0.45, -0.20, 0.195])
END = np.array([0.45, 0.05, 0.195])
LOW = 0.16
APPROACH_S, PASS_S = 2.0, 1.5
_namespaces = itertools.count()


class ContactWatch:
    """A step hook of the sim's world (added in the loop thread): the first period whose
    physics had the raised lid touch the robot, on the node's published clock."""

    def __init__(self, sim) -> None:
        self.sim = sim
        self.first: float | None = None

    def __call__(self, world) -> None:
        lid = self.sim.injector.obstacle
        if self.first is not None or lid is None or lid.body < 0:
            return
        if world.client.getContactPoints(bodyA=lid.body, bodyB=self.sim.robot.body_id):
            # contacts are those of the last period's physics, which began a period ago
            self.first = self.sim.episodes.time_offset + world.time - world.control_period


def _in_loop(sim, action):
    """Run ``action()`` in the sim's loop thread (between two periods)."""
    def run(_):
        action()
        return True
    answer = sim.calls.submit(run, None, lambda message: message)
    assert answer is True, answer


def _minimum_jerk(a, b, u):
    s = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
    return a + (b - a) * s


@pytest.fixture
def lid_cell(ros_node):
    """The sim in lockstep (its own namespace, the lid planned, no random anomalies),
    stepping in a thread of its own; a robot client; the injected anomalies received."""
    from smach_introspection.msg import InjectedAnomaly
    from smach_introspection.ros import sim_node
    from smach_introspection.ros.robot_client import RosRobot

    ns = f"/gt_test_{os.getpid()}_{next(_namespaces)}"
    settings = sim_node.SimNodeSettings(rate_factor=0.0, seed=SEED, persistent=True, objects=1,
                                        publish_clock=True, lockstep=True, lockstep_timeout=0.3)
    sim = sim_node.SimNode(settings, namespace=ns)
    got: list = []
    sub = ros_node.Subscriber(sim.topic("injected_anomalies"), InjectedAnomaly, got.append,
                              queue_size=100)
    thread = threading.Thread(target=sim.run, daemon=True)
    thread.start()
    robot = RosRobot(ns, stale_after=10.0)
    try:
        wait_for(lambda: sim.calls.running.is_set(), 10.0, "the sim loop")
        robot.wait_ready(20.0)
        wait_for(lambda: sub.get_num_connections() > 0, 10.0, "the ground truth topic")
        yield sim, robot, got
    finally:
        robot.close()
        sub.unregister()
        sim.stop()
        thread.join(5.0)
        sim.close()


def _episode(sim, robot, got, tags, height):
    """A fresh episode, then: to the pass's start (untagged), the pass at ``height``
    tagged as ``tags(event, robot, n, steps)`` says, a short hold. Returns the contact
    watch and the wall_collision reports of the episode."""
    from smach_introspection.robot.interface import Pose
    from smach_introspection.srv import ResetSim
    import rospy

    reset = rospy.ServiceProxy(sim.topic("reset"), ResetSim)
    assert reset(set_seed=True, seed=SEED).ok
    watch = ContactWatch(sim)
    _in_loop(sim, lambda: sim.robot.world.add_step_hook(watch))
    del got[:]
    frame = robot.step()
    here, orientation = frame.pose.position.copy(), frame.pose.orientation.copy()
    start, end = START.copy(), END.copy()
    start[2] = end[2] = height
    period = robot.control_period
    for n in range(1, int(APPROACH_S / period) + 1):
        robot.command_pose(Pose(_minimum_jerk(here, start, n * period / APPROACH_S), orientation))
        robot.step()
    steps = int(PASS_S / period)
    for n in range(1, steps + 1):
        tags("step", robot, n, steps)
        robot.command_pose(Pose(_minimum_jerk(start, end, n * period / PASS_S), orientation))
        robot.step()
    tags("end", robot, steps, steps)
    robot.hold()
    for _ in range(30):
        robot.step()
    time.sleep(0.3)   # the last reports in flight
    return watch, [m for m in got if m.label == "wall_collision"]


def _on_time(event, robot, n, steps):
    """The tag goes out with the pass's first set-point, stamped for its period."""
    if event == "step" and n == 1:
        robot.set_active_skill("pre_place")
    elif event == "end":
        robot.set_active_skill("")


def _cut_short(event, robot, n, steps):
    """The first pre_place stops after three periods (a flag on its first samples),
    the arm holds untagged, and pre_place runs again from there."""
    if event == "step" and n == 1:
        robot.set_active_skill("pre_place")
    elif event == "step" and n == 4:
        robot.set_active_skill("")
        robot.hold()
        for _ in range(40):
            robot.step()
        robot.set_active_skill("pre_place")
    elif event == "end":
        robot.set_active_skill("")


def _bunched(event, robot, n, steps):
    """An execution ends and the next of the same skill starts in one period: both tags
    go out together, stamped alike."""
    if event == "step" and n == 1:
        robot.set_active_skill("pre_place")
    elif event == "step" and n == 4:
        robot.set_active_skill("")
        robot.set_active_skill("pre_place")
    elif event == "end":
        robot.set_active_skill("")


class _Late:
    """The tags arrive late: published by hand, stamped 0 (applied when they arrive),
    ten periods after the pass started and ten after it ended."""

    def __init__(self, sim) -> None:
        import rospy
        from smach_introspection.msg import SkillTag
        self.pub = rospy.Publisher(sim.topic("command/skill_tag"), SkillTag, queue_size=10)
        self.SkillTag = SkillTag
        wait_for(lambda: self.pub.get_num_connections() > 0, 10.0, "the sim's tag topic")

    def __call__(self, event, robot, n, steps):
        if event == "step" and n == 10:
            self.pub.publish(self.SkillTag(skill="pre_place"))
        elif event == "end":
            for _ in range(10):
                robot.step()
            self.pub.publish(self.SkillTag(skill=""))


def _stalled(event, robot, n, steps):
    """On time, and the client stops for 1 s of wall time just before the rim (longer
    than the sim's lockstep timeout: the sim goes on without it, the arm holds)."""
    _on_time(event, robot, n, steps)
    if event == "step" and n == int(0.45 * steps):
        time.sleep(1.0)


@pytest.mark.timeout(240)
def test_the_lid_is_reported_once_with_its_onset_whatever_the_timing(lid_cell):
    sim, robot, got = lid_cell
    late = _Late(sim)
    cases = {"on time": (_on_time, 0, START[2]), "cut short": (_cut_short, 1, START[2]),
             "bunched": (_bunched, 1, START[2]), "late": (late, 0, START[2]),
             "stalled": (_stalled, 0, START[2]),
             # held against the rim while the tag is cleared (on time and late)
             "held": (_on_time, 0, LOW), "held, late": (late, 0, LOW)}
    for name, (tags, execution, height) in cases.items():
        watch, reports = _episode(sim, robot, got, tags, height)
        raised = [e for e in sim.injector.events if e[0] == "wall_raised"]
        assert len(raised) == 1, (name, sim.injector.events, sim.injector.skipped)
        assert watch.first is not None, f"{name}: the hand never touched the lid"
        assert len(reports) == 1, (name, reports, sim.injector.log)
        (report,) = reports
        assert report.skill == "pre_place", (name, report)
        assert report.skill_index == execution, (name, report)
        assert report.header.stamp.to_sec() == pytest.approx(watch.first, abs=1e-6), name
        assert not sim.injector.skipped, (name, sim.injector.skipped)
    assert sim.stats.lockstep_releases >= 1   # the stall was a stall
