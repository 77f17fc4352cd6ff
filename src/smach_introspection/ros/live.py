"""The introspection container's ROS variant: the MONITOR of a skill follows the
introspection node (``/introspection/anomaly``) and asks the diagnosis node
(``/introspection/classify``) instead of running the models in the task's process.

:class:`RosIntrospection` is a :class:`~smach_introspection.skills.LiveIntrospection`
(the recovery manager reads its bundle, robot and features as before), whose
``monitor()`` returns a :class:`RosMonitorState` for the skills the nodes watch (those of
the models directory they loaded). A behaviour taught while the task runs gets its
model in the task's process only (the nodes never hear of it): it is monitored in
process, from the frames the tapped robot steps, as without ROS.

:class:`RosMonitorState` is ``skills.monitor.SkillMonitorState`` (the hold, the sensing
and the diagnosis after a flag) with two plug-ins: :class:`EventFlags`, the node's
events as its flags, and :class:`ServiceDiagnoser`, the classify service as its
diagnosis. The diagnosed events go out again with their label on
``/introspection/diagnosis``. A failed diagnosis is logged and reported with label ""
(the manager treats it as "unknown"); it never stops the task.
"""
from __future__ import annotations

import logging
import math
import queue
import threading
import time
from typing import Any

import rospy

from smach_introspection.introspection.bundle import Verdict
from smach_introspection.msg import AnomalyEvent, MultimodalSample
from smach_introspection.robot.interface import SensorFrame
from smach_introspection.skills.introspective import (
    IntrospectionSettings,
    LiveIntrospection,
    SampleTap,
)
from smach_introspection.skills.monitor import Flag, SkillMonitorState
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
        self._sources: list[EventFlags] = []
        self._lock = threading.Lock()
        self._classify = rospy.ServiceProxy(classify_service, Classify)
        self._sub = rospy.Subscriber(anomaly_topic, AnomalyEvent, self._on_event, queue_size=100)
        self._diagnosis_pub = rospy.Publisher(diagnosis_topic, AnomalyEvent, queue_size=20) \
            if diagnosis_topic else None

    def monitor(self, skill: str, motion_done: threading.Event) -> SkillMonitorState:
        if skill in self.remote_skills:
            return RosMonitorState(skill, self, motion_done)
        return super().monitor(skill, motion_done)   # a taught behaviour: in process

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
            sources = list(self._sources)
        for source in sources:
            source.offer(msg)

    def _attach(self, source: EventFlags) -> None:
        with self._lock:
            self._sources.append(source)

    def _detach(self, source: EventFlags) -> None:
        with self._lock:
            if source in self._sources:
                self._sources.remove(source)

    def classify(self, skill: str, t: float, skill_start: float = 0.0) -> Verdict:
        """The diagnosis node's verdict on the window around ``t`` (cut at
        ``skill_start``, when the execution began, if > 0); ``Verdict()`` with a warning
        when it cannot say."""
        try:
            rospy.wait_for_service(self.classify_service, timeout=self.classify_timeout)
            answer = self._classify(skill=skill, anomaly_time=t, before=self.before, after=self.after,
                                    skill_start=max(0.0, min(skill_start, t)))
        except (rospy.ServiceException, rospy.ROSException) as error:
            LOG.warning("skill %s: no diagnosis of the anomaly at t=%.3f (%s)", skill, t, error)
            return Verdict()
        return Verdict(str(answer.label), float(answer.probability), dict(
            zip((str(x) for x in answer.labels), (float(p) for p in answer.probabilities))))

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


class EventFlags:
    """Flags from the introspection node's events (:meth:`RosIntrospection._on_event`
    offers each to every attached source): an event counts when it is for the skill,
    from a watched detector and stamped at or after the execution's start; the first one
    preempts the motion from the subscriber's thread. The detectors that flagged the
    same moment arrive together: those within two control periods join the flag."""

    #: an end-of-execution event comes because the tag changed: tagging the skill again
    #: would start a new execution for the introspection node
    retag_after_end = False

    def __init__(self, live: RosIntrospection, skill: str) -> None:
        self.live = live
        self.skill = skill
        self.watched = frozenset(live.detectors(skill))
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        self._fired = threading.Event()
        self._monitor: SkillMonitorState | None = None
        self._start = math.inf

    def start(self, monitor: SkillMonitorState) -> None:
        self._events = queue.SimpleQueue()
        self._fired.clear()
        self._start = monitor.started
        self._monitor = monitor
        self.live._attach(self)

    def stop(self) -> None:
        self.live._detach(self)

    def offer(self, msg: AnomalyEvent) -> None:
        """From the subscriber's thread: keep the events that count, and preempt the
        motion at the first one."""
        if msg.skill != self.skill or msg.detector not in self.watched:
            return
        if msg.header.stamp.to_sec() < self._start - 1e-6:
            return   # the previous execution's
        if not self._fired.is_set():
            self._fired.set()
            if self._monitor is not None:
                self._monitor.stop_motion()
        self._events.put(msg)

    def wait(self, monitor: SkillMonitorState) -> Flag | None:
        period = self.live.robot.control_period
        while not monitor.motion_done.is_set():
            try:
                event = self._events.get(timeout=period)
            except queue.Empty:
                if monitor.preempt_requested():
                    monitor.service_preempt()
                    return None
                continue
            return self._flag(event, at_end=False)
        ends = [n for n in self.watched if n in END_DETECTORS]
        deadline = time.monotonic() + (self.live.end_wait if ends else 0.0)
        try:
            event = self._events.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            return None
        # a flag that arrived just as the motion ended counts as during it
        return self._flag(event, at_end=event.detector in END_DETECTORS)

    def _flag(self, first: AnomalyEvent, at_end: bool) -> Flag:
        events = [first]
        deadline = time.monotonic() + 2 * self.live.robot.control_period
        while time.monotonic() < deadline:
            try:
                events.append(self._events.get(timeout=max(0.0, deadline - time.monotonic())))
            except queue.Empty:
                break
        return Flag(min(e.header.stamp.to_sec() for e in events),
                    tuple(dict.fromkeys(e.detector for e in events)), at_end, tuple(events))

    def diagnosed(self, flag: Flag, verdict: Verdict) -> None:
        self.live.publish_diagnosis(list(flag.evidence), verdict.label, verdict.probability)


class ServiceDiagnoser:
    """The diagnosis node's answer (:meth:`RosIntrospection.classify`), on the samples the
    multimodal node buffered in Redis."""

    def __init__(self, live: RosIntrospection) -> None:
        self.live = live

    def sense(self, frame: SensorFrame) -> None:
        pass   # the multimodal node hears of the frame through the robot's topics

    def sensed_until(self) -> float:
        """The multimodal node's newest possible grid sample: it makes the one at ``g``
        from the first frame after ``g``, one period behind the robot's clock."""
        return self.live.robot.now() - self.live.robot.control_period

    def diagnose(self, skill: str, t: float, started: float) -> Verdict:
        return self.live.classify(skill, t, started)


class RosMonitorState(SkillMonitorState):
    """MONITOR of ``skill``: the introspection node's events, the diagnosis service."""

    def __init__(self, skill: str, live: RosIntrospection, motion_done: threading.Event) -> None:
        super().__init__(skill, live, motion_done, EventFlags(live, skill), ServiceDiagnoser(live))


__all__ = ["END_DETECTORS", "EventFlags", "RosIntrospection", "RosMonitorState", "ServiceDiagnoser"]
