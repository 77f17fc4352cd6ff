"""The introspection node (``introspection``): follows the multimodal samples, monitors the
running skill with its model and detectors, identifies the skill, and flags anomalies.

In:
    ~sample_topic    smach_introspection/MultimodalSample   /introspection/sample
Out:
    ~anomaly_topic   smach_introspection/AnomalyEvent   /introspection/anomaly
    ~loglik_topic    std_msgs/Float64   /introspection/loglik: L_t, the cumulative
                     log-likelihood of the current execution under its skill's model
    ~threshold_topic std_msgs/Float64   /introspection/loglik_threshold: the ``loglik``
                     detector's threshold at this sample (mu - c sigma of L_t over the
                     nominal executions; NaN while the model is not ready, or when the
                     bundle has no loglik detector). Both are published once per sample
                     while a known skill runs, in sample order.
    ~identified_topic std_msgs/String   /introspection/identified_skill: the skill the
                     SkillIdentifier names over all skills' models (``~identify_method``:
                     loglik, the largest L_t, or gradient, the largest dL_t smoothed by
                     ``~identify_smoothing``), restarted at every execution, published
                     when it changes.
    ~step_done_topic smach_introspection/StepDone  "" (none): after each sample, that it is
                     done with it, for a sim node in lockstep (``/sim/step_done``): the
                     simulator then waits for the monitors instead of running ahead of them.

Executions. An execution is a run of samples with the same skill tag: when the tag
changes, the new skill gets a fresh ``SkillMonitor`` (filter and detectors restarted,
so the loglik threshold is indexed from the execution's first sample) and the
identifier restarts. A tag "" means no skill: nothing is monitored. A tag the models do
not know is logged once per tag and its samples are skipped (counted).

Events. Each detector raises at most one AnomalyEvent per execution: the first sample
it flags (``header.stamp`` = that sample's time, ``score``/``threshold`` = the
detector's signal and threshold there, ``label`` "" until diagnosed). Later flags of the
same detector in the same execution are counted only (``stats.repeat_flags``): an
anomaly flags many consecutive samples, and the task reacts to the first one. Detectors
that judge how an execution ends (``end_state``, ``level.end_state``) raise theirs when
the skill tag changes, stamped with the execution's last sample.

Samples whose ``feature_names`` differ from the models' (another pipeline upstream),
whose features have the wrong length or are not finite are skipped and counted, with a
throttled warning. Parameters: ``~models`` (the bundle directory), ``~task_path`` (put
into the events; default ""), the topic names above, ``~identify`` (true),
``~identify_method`` ("loglik") and ``~identify_smoothing`` (0).
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rospy
from std_msgs.msg import Float64, String

from smach_introspection.msg import AnomalyEvent, MultimodalSample, StepDone
from smach_introspection.introspection.identification import METHODS
from smach_introspection.ros.params import RosParams, param, run_node

_WARN_PERIOD = 5.0


@dataclass(frozen=True)
class IntrospectionNodeSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    models: str = param("", "models directory written by `smach-introspection train`",
                        required=True, expect="name a models directory (smach-introspection train)")
    sample_topic: str = param("/introspection/sample", "MultimodalSample in", required=True)
    anomaly_topic: str = param("/introspection/anomaly", "AnomalyEvent out", required=True)
    loglik_topic: str = param("/introspection/loglik", "Float64 out: the cumulative log-likelihood",
                              required=True)
    threshold_topic: str = param("/introspection/loglik_threshold",
                                 "Float64 out: the loglik detector's threshold", required=True)
    identified_topic: str = param("/introspection/identified_skill",
                                  "String out: the skill the identifier names", required=True)
    step_done_topic: str = param("", "StepDone out after each sample, for a sim in lockstep; "
                                     "empty: none")
    task_path: str = param("", "task path put into the anomaly events")
    identify: bool = param(True, "identify the running skill over all skills' models")
    identify_method: str = param("loglik", "how the identifier scores", choices=METHODS)
    identify_smoothing: float = param(0.0, "exponential smoothing of the identifier's scores",
                                      low=0.0, high=1.0, high_open=True)


@dataclass
class IntrospectionStats:
    samples: int = 0  # monitored
    idle: int = 0  # tagged "" (no skill)
    unknown_skill: int = 0  # samples of skills the models do not know
    bad_samples: int = 0  # wrong feature names / length, non-finite
    executions: int = 0
    events: int = 0
    repeat_flags: int = 0
    unknown_skills: set[str] = field(default_factory=set)


class IntrospectionNode:
    """Monitors the sample stream with a bundle (default: loaded from
    ``settings.models``). rospy must be initialised."""

    def __init__(self, settings: IntrospectionNodeSettings, bundle: Any = None) -> None:
        from smach_introspection.introspection.model_store import load_bundle

        self.settings = s = settings
        self.bundle = bundle if bundle is not None else load_bundle(s.models)
        self.feature_names = list(self.bundle.feature_names)
        self.stats = IntrospectionStats()
        self._lock = threading.Lock()
        self._identifier = (self.bundle.identifier(s.identify_method, float(s.identify_smoothing))
                            if s.identify else None)
        self._skill = ""
        self._monitor: Any = None
        self._last_stamp: Any = None
        self._flagged: set[str] = set()
        self._identified: str | None = None
        self._warned: dict[str, float] = {}
        self._x = np.zeros(len(self.feature_names))
        self._anomaly_pub = rospy.Publisher(s.anomaly_topic, AnomalyEvent, queue_size=100)
        self._loglik_pub = rospy.Publisher(s.loglik_topic, Float64, queue_size=100)
        self._threshold_pub = rospy.Publisher(s.threshold_topic, Float64, queue_size=100)
        self._identified_pub = rospy.Publisher(s.identified_topic, String, queue_size=10, latch=True)
        self._done_stamp = -1.0  # stamp of the last sample acknowledged
        self._done_pub = (rospy.Publisher(s.step_done_topic, StepDone, queue_size=100, tcp_nodelay=True)
                          if s.step_done_topic else None)
        self._subscriber = rospy.Subscriber(s.sample_topic, MultimodalSample, self._on_sample,
                                            queue_size=1000)

    def _warn(self, key: str, message: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= _WARN_PERIOD:
            self._warned[key] = now
            rospy.logwarn(f"introspection: {message}")

    def _end_execution(self) -> list[AnomalyEvent]:
        """The end-of-execution verdicts of the execution that just ended."""
        if self._monitor is None or self._last_stamp is None:
            return []
        return [self._publish(detector, signal, threshold, self._last_stamp)
                for detector, (flagged, signal, threshold) in self._monitor.finish().items()
                if flagged and detector not in self._flagged]

    def _start_execution(self, skill: str) -> list[AnomalyEvent]:
        events = self._end_execution()
        self._skill = skill
        self._flagged = set()
        self._monitor = None
        self._last_stamp = None
        self._identified = None
        if self._identifier is not None:
            self._identifier.reset()
        if not skill:
            return events
        intro = self.bundle.introspectors.get(skill)
        if intro is None:
            if skill not in self.stats.unknown_skills:
                self.stats.unknown_skills.add(skill)
                rospy.logwarn(f"introspection: no model for skill {skill!r} (models: "
                              f"{', '.join(self.bundle.skills)}): its samples are skipped")
            return events
        self._monitor = intro.monitor()
        self.stats.executions += 1
        rospy.loginfo(f"introspection: monitoring {skill!r}")
        return events

    def _publish(self, detector: str, score: float, threshold: float, stamp: Any) -> AnomalyEvent:
        self._flagged.add(detector)
        event = AnomalyEvent(skill=self._skill, task_path=self.settings.task_path,
                             detector=detector, score=float(score), threshold=float(threshold),
                             label="", probability=0.0)
        event.header.stamp = stamp
        self._anomaly_pub.publish(event)
        self.stats.events += 1
        rospy.logwarn(f"introspection: {detector} flagged {self._skill!r} at "
                      f"t={stamp.to_sec():.3f} s (score {event.score:.4g}, "
                      f"threshold {event.threshold:.4g})")
        return event

    def _on_sample(self, msg: MultimodalSample) -> None:
        with self._lock:
            self.step(msg)
        if self._done_pub is not None:  # after the events: they go out before the next frame
            stamp = msg.header.stamp.to_sec()
            interval = stamp - self._done_stamp if 0.0 < stamp - self._done_stamp < 1.0 else 0.0
            self._done_stamp = stamp
            done = StepDone(interval=interval)
            done.header.stamp = msg.header.stamp
            self._done_pub.publish(done)

    def step(self, msg: MultimodalSample) -> list[AnomalyEvent]:
        """Monitor one sample (call with the lock held or from one thread); returns the
        events it raised (already published)."""
        events = self._start_execution(msg.skill) if msg.skill != self._skill else []
        if not msg.skill:
            self.stats.idle += 1
            return events
        if self._monitor is None:
            self.stats.unknown_skill += 1
            return events
        if list(msg.feature_names) != self.feature_names:
            self.stats.bad_samples += 1
            self._warn("names", f"a sample's feature_names {list(msg.feature_names)[:3]}... are "
                       f"not the models' {self.feature_names[:3]}...: skipped "
                       f"({self.stats.bad_samples} so far; is the multimodal node using these models?)")
            return []
        x = np.asarray(msg.features, dtype=float)
        if x.shape != self._x.shape or not np.all(np.isfinite(x)):
            self.stats.bad_samples += 1
            self._warn("values", f"a sample with {x.size} features (expected {self._x.size}) or "
                       f"non-finite values: skipped ({self.stats.bad_samples} so far)")
            return events
        self.stats.samples += 1
        step = self._monitor.step(x)
        self._last_stamp = msg.header.stamp
        self._loglik_pub.publish(Float64(step.loglik if step.ready else math.nan))
        threshold = step.thresholds.get("loglik", math.nan)
        self._threshold_pub.publish(Float64(threshold))
        for detector, flagged in step.flags.items():
            if not flagged:
                continue
            if detector in self._flagged:
                self.stats.repeat_flags += 1
                continue
            events.append(self._publish(detector, step.signals[detector],
                                        step.thresholds[detector], msg.header.stamp))
        if self._identifier is not None:
            identified = self._identifier.step(x)
            if identified is not None and identified != self._identified:
                self._identified = identified
                self._identified_pub.publish(String(identified))
        return events

    @property
    def anomaly_topic(self) -> str:
        return self._anomaly_pub.resolved_name

    def summary(self) -> str:
        s = self.stats
        return (f"{s.samples} samples monitored in {s.executions} executions, {s.events} "
                f"events ({s.repeat_flags} repeated flags not published), {s.idle} idle, "
                f"{s.unknown_skill} of unknown skills {sorted(s.unknown_skills) or ''}, "
                f"{s.bad_samples} bad samples")

    def close(self) -> None:
        self._subscriber.unregister()
        for pub in (self._anomaly_pub, self._loglik_pub, self._threshold_pub, self._identified_pub,
                    self._done_pub):
            if pub is not None:
                pub.unregister()


def main() -> int:
    def started(node, settings) -> str:
        detectors = sorted({d for i in node.bundle.introspectors.values() for d in i.detector_names})
        return (f"skills {', '.join(node.bundle.skills)}; detectors {', '.join(detectors)}; "
                f"events on {node.anomaly_topic}")

    return run_node("introspection", IntrospectionNodeSettings, IntrospectionNode, started,
                    stopped=lambda node: node.summary())


__all__ = ["IntrospectionNode", "IntrospectionNodeSettings", "IntrospectionStats"]
