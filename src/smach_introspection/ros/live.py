"""The introspection container's ROS variant: the MONITOR of a skill follows the
introspection node (``/introspection/anomaly``) and asks the diagnosis node
(``/introspection/classify``) instead of running the models in the task's process.

:class:`RosIntrospection` is a :class:`~smach_introspection.skills.LiveIntrospection`
(the recovery manager reads its bundle, robot and features as before), whose
``monitor()`` returns a :class:`RosMonitorState` for the skills the nodes watch (those of
the models directory they loaded). A behaviour taught while the task runs gets its
model in the task's process only (the nodes never hear of it): it is monitored in
process, from the frames the tapped robot steps, as without ROS.

An event counts for a monitor when it is for its skill, from a watched detector and
stamped at or after the execution's start (an end-of-execution event of the previous
execution of the same skill may arrive late). The motion is preempted from the
subscriber's callback, so it stops within one control period of the event's arrival;
the arm then holds, still tagged with the skill (the tag taken over from the motion:
one execution), until the window after the flag has been sensed (the diagnosis node
reads it from Redis), and the classify service names the anomaly; the events go out
again with that name on ``/introspection/diagnosis``. A failed diagnosis is logged and
reported with label "" (the manager treats it as "unknown"); it never stops the task.
"""
from __future__ import annotations

import logging
import math
import queue
import threading
import time
from typing import Any

import rospy

from smach_introspection.msg import AnomalyEvent, MultimodalSample
from smach_introspection.skills.introspective import (
    ANOMALY,
    NOMINAL,
    AnomalyReport,
    IntrospectionSettings,
    LiveIntrospection,
    SampleTap,
    SkillMonitorState,
)
from smach_introspection.srv import Classify

LOG = logging.getLogger(__name__)
END_DETECTORS = ("end_state", "level.end_state")


class RosIntrospection(LiveIntrospection):
    """``bundle``: the models the nodes loaded (``load_bundle`` of the same directory);
    ``robot``: the SampleTap around a :class:`~smach_introspection.ros.robot_client.RosRobot`.
    ``end_wait``: wall s the monitor waits, after the motion ended, for the node's
    end-of-execution events (only if an end detector is watched); ``classify_timeout``:
    wall s for the classify call."""

    def __init__(self, bundle: Any, robot: SampleTap, settings: IntrospectionSettings | None = None,
                 anomaly_topic: str = "/introspection/anomaly",
                 classify_service: str = "/introspection/classify",
                 end_wait: float = 0.5, classify_timeout: float = 5.0,
                 diagnosis_topic: str = "/introspection/diagnosis") -> None:
        super().__init__(bundle, robot, settings)
        self.remote_skills = frozenset(bundle.introspectors)  # what the nodes loaded
        self.classify_service = classify_service
        self.end_wait = end_wait
        self.classify_timeout = classify_timeout
        self.events_received = 0
        self._monitors: list[RosMonitorState] = []
        self._lock = threading.Lock()
        self._classify = rospy.ServiceProxy(classify_service, Classify)
        self._sub = rospy.Subscriber(anomaly_topic, AnomalyEvent, self._on_event, queue_size=100)
        self._diagnosis_pub = rospy.Publisher(diagnosis_topic, AnomalyEvent, queue_size=20) \
            if diagnosis_topic else None

    def monitor(self, skill: str, motion_done: threading.Event) -> SkillMonitorState:
        if skill in self.remote_skills:
            return RosMonitorState(skill, self, motion_done)
        return SkillMonitorState(skill, self, motion_done)   # a taught behaviour: in process

    def wait_ready(self, timeout: float = 60.0, sample_topic: str = "/introspection/sample",
                   steady: float = 1.0) -> None:
        """Wait for the classify service, the introspection node's anomaly topic, and
        for ``steady`` s of samples on ``sample_topic`` that keep up with the robot's
        clock (the multimodal node has started and caught up: a skill run before that
        is watched by nobody)."""
        rospy.wait_for_service(self.classify_service, timeout=timeout)
        deadline = time.monotonic() + timeout
        stamps: list[float] = []
        sub = rospy.Subscriber(sample_topic, MultimodalSample,
                               lambda m: stamps.append(m.header.stamp.to_sec()), queue_size=100)
        try:
            while True:
                behind = self.robot.now() - stamps[-1] if stamps else math.inf
                recent = [t for t in stamps if t >= self.robot.now() - steady]
                if (self._sub.get_num_connections() and behind < 0.1
                        and len(recent) >= 0.8 * steady / self.robot.control_period):
                    return
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"after {timeout:.0f} s: {self._sub.get_num_connections()} publishers of "
                        f"{self._sub.resolved_name}, samples on {sample_topic} "
                        f"{behind:.2f} s behind the robot: are the introspection nodes running?")
                time.sleep(0.05)
        finally:
            sub.unregister()

    def _on_event(self, msg: AnomalyEvent) -> None:
        self.events_received += 1
        with self._lock:
            monitors = list(self._monitors)
        for monitor in monitors:
            monitor.offer(msg)

    def _attach(self, monitor: "RosMonitorState") -> None:
        with self._lock:
            self._monitors.append(monitor)

    def _detach(self, monitor: "RosMonitorState") -> None:
        with self._lock:
            if monitor in self._monitors:
                self._monitors.remove(monitor)

    def classify(self, skill: str, t: float, skill_start: float = 0.0) -> tuple[str, float, dict[str, float]]:
        """The diagnosis node's (label, probability, all probabilities) of the window
        around ``t`` (cut at ``skill_start``, when the execution began, if > 0);
        ("", 0, {}) with a warning when it cannot say."""
        try:
            rospy.wait_for_service(self.classify_service, timeout=self.classify_timeout)
            answer = self._classify(skill=skill, anomaly_time=t, before=self.before, after=self.after,
                                    skill_start=max(0.0, min(skill_start, t)))
        except (rospy.ServiceException, rospy.ROSException) as error:
            LOG.warning("skill %s: no diagnosis of the anomaly at t=%.3f (%s)", skill, t, error)
            return "", 0.0, {}
        return str(answer.label), float(answer.probability), dict(
            zip((str(x) for x in answer.labels), (float(p) for p in answer.probabilities)))

    def publish_diagnosis(self, events: list[AnomalyEvent], label: str, probability: float) -> None:
        """The events that stopped a skill, again with their diagnosis (the viewer's
        anomaly table shows it; the monitors do not listen here)."""
        if self._diagnosis_pub is None or not label:
            return
        for event in events:
            self._diagnosis_pub.publish(AnomalyEvent(
                header=event.header, skill=event.skill, task_path=event.task_path,
                detector=event.detector, score=event.score, threshold=event.threshold,
                label=label, probability=float(probability)))

    def close(self) -> None:
        self._sub.unregister()
        if self._diagnosis_pub is not None:
            self._diagnosis_pub.unregister()


class RosMonitorState(SkillMonitorState):
    """MONITOR of ``skill``: follows the introspection node's events for it."""

    def __init__(self, skill: str, live: RosIntrospection, motion_done: threading.Event) -> None:
        super().__init__(skill, live, motion_done)
        self.live: RosIntrospection = live
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        self._start = math.inf
        self._fired = threading.Event()
        self._watched = frozenset(live.detectors(skill))

    # the container's hooks: attach before the motion starts, so no event is missed
    def prepare(self) -> None:
        self._tag_kept = False
        self._events = queue.SimpleQueue()
        self._fired.clear()
        self._start = self.live.robot.now()
        self.live._attach(self)

    def release(self) -> None:
        self._release_tag()
        self.live._detach(self)

    def offer(self, msg: AnomalyEvent) -> None:
        """From the subscriber's thread: keep the events that count, and preempt the
        motion at the first one."""
        if msg.skill != self.skill or msg.detector not in self._watched:
            return
        if msg.header.stamp.to_sec() < self._start - 1e-6:
            return   # the previous execution's
        if not self._fired.is_set():
            self._fired.set()
            self._stop_motion()
        self._events.put(msg)

    def execute(self, ud: Any) -> str:
        if not math.isfinite(self._start):
            self.prepare()   # run outside an IntrospectiveSkill
        try:
            return self._follow_events(ud)
        finally:
            self.release()

    def _follow_events(self, ud: Any) -> str:
        period = self.live.robot.control_period
        ends = [n for n in self._watched if n in END_DETECTORS]
        while not self.motion_done.is_set():
            try:
                event = self._events.get(timeout=period)
            except queue.Empty:
                if self.preempt_requested():
                    self.service_preempt()
                    return NOMINAL
                continue
            return self._anomaly_from(ud, [event], at_end=False)
        deadline = time.monotonic() + (self.live.end_wait if ends else 0.0)
        while True:
            try:
                event = self._events.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return NOMINAL
            # a flag that arrived just as the motion ended counts as during it
            return self._anomaly_from(ud, [event], at_end=event.detector in END_DETECTORS)

    def _anomaly_from(self, ud: Any, events: list[AnomalyEvent], at_end: bool) -> str:
        live, robot = self.live, self.live.robot
        if not self.motion_done.wait(timeout=max(1.0, 10 * robot.control_period)):
            raise RuntimeError(f"skill {self.skill}: the motion did not stop after the flag")
        t = min(e.header.stamp.to_sec() for e in events)
        # collect the other detectors that flagged the same moment (they arrive together)
        deadline = time.monotonic() + 2 * robot.control_period
        while time.monotonic() < deadline:
            try:
                events.append(self._events.get(timeout=max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                break
        fired = tuple(dict.fromkeys(e.detector for e in events))
        robot.hold()
        if not at_end:
            # hold on, still tagged: the diagnosis node's window after the flag is sensed,
            # and one period more: the multimodal node's grid sample at the window's end
            # may only be made (still tagged) from the frame after it
            self._hold_tagged()
            try:
                while robot.now() < t + live.after + robot.control_period:
                    robot.step()
            finally:
                self._release_tag()
        else:
            self._release_tag()   # the flag came as the motion ended: no hold
        label, probability, probabilities = live.classify(self.skill, t, self._start)
        live.publish_diagnosis(events, label, probability)
        ud.anomaly = AnomalyReport(self.skill, t, fired, label, probability, probabilities, at_end)
        LOG.info("skill %s: anomaly at t=%.3f (%s)%s", self.skill, t, ", ".join(fired),
                 f": {label} p={probability:.2f}" if label else "")
        return ANOMALY


__all__ = ["END_DETECTORS", "RosIntrospection", "RosMonitorState"]
