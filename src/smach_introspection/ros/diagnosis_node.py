"""The diagnosis node (``diagnosis``): classifies an anomaly from the samples buffered in
Redis around it.

Service ``~service`` (default ``/introspection/classify``), smach_introspection/Classify:
reads the window ``[anomaly_time - before, anomaly_time + after]`` of the feature stream
``<robot>/features/<skill>`` (``multimodal_node.feature_stream``; ``~robot`` as the
multimodal node's), waiting for the part after the anomaly to arrive (at most ``after``
+ ``~timeout`` s of wall time), checks it for holes and diagnoses it with
``IntrospectionBundle.diagnose`` -- the call the in-process monitor makes on its own
samples (one diagnoser for all skills: the features share one scaler). ``before`` and
``after`` both 0 mean the training window (the bundle's ``window_spec``).

Answers: the most probable label, its probability, and every label with its
probability. Failures are service errors (``rospy.ServiceException`` on the caller's
side) saying what is wrong: no diagnoser in the models (it needs training windows of at
least two anomaly classes), a bad request, a window Redis cannot serve (expired, not
arrived in time, Redis unreachable, samples lost: ``buffer.WindowUnavailable``), or a
window with a hole longer than ``~max_gap`` s (sensor data that went stale upstream:
the multimodal node drops those samples instead of inventing them).

Parameters: ``DiagnosisSettings`` (``docs/ros.md``).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
import rospy

from smach_introspection.ros.params import RosParams, param, run_node
from smach_introspection.srv import Classify, ClassifyResponse


@dataclass(frozen=True)
class DiagnosisSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    models: str = param("", "models directory written by `smach-introspection train`",
                        required=True, expect="name a models directory (smach-introspection train)")
    robot: str = param("robot", "robot name: the windows come from ROBOT/features/SKILL",
                       required=True, plain=True)
    timeout: float = param(2.0, "wall s a request waits beyond the window's end for its samples",
                           low=0.0)
    max_gap: float = param(0.0, "s of a hole in a window that makes it undiagnosable; 0: 2.5 "
                                "sample periods", low=0.0)
    service: str = param("/introspection/classify", "the Classify service offered", required=True)
    redis_url: str = param("", "the Redis to read; empty: the URL published on ~redis_url_topic")
    redis_url_topic: str = param("/introspection/redis/url", "latched topic with the Redis URL",
                                 required=True)
    redis_timeout: float = param(30.0, "s to wait for the Redis URL", low=0.0, low_open=True)


class DiagnosisError(Exception):
    """A request that cannot be answered; the message says why."""


@dataclass(frozen=True)
class Diagnosis:
    label: str
    probability: float
    labels: list[str]
    probabilities: list[float]
    samples: int  # samples of the window read from Redis
    start: float
    end: float


class DiagnosisNode:
    """The Classify service over a bundle and a SampleBuffer. rospy must be initialised."""

    def __init__(self, settings: DiagnosisSettings, bundle: Any = None, buffer: Any = None) -> None:
        from smach_introspection.introspection.model_store import load_bundle

        self.settings = s = settings
        self.bundle = bundle if bundle is not None else load_bundle(s.models)
        self.requests = 0
        self.failures = 0
        self._lock = threading.Lock()  # one classification at a time
        if self.bundle.diagnoser is None:
            rospy.logwarn("diagnosis: the models have no diagnoser (training needs windows of at "
                          "least two anomaly classes): every request will fail")
        self._owns_buffer = buffer is None
        if buffer is None:
            from smach_introspection.buffer import SampleBuffer
            from smach_introspection.ros.redis_node import redis_url
            buffer = SampleBuffer(redis_url(s.redis_url, s.redis_url_topic, s.redis_timeout))
        self.buffer = buffer
        self._service = rospy.Service(s.service, Classify, self._handle)

    @property
    def service_name(self) -> str:
        return self._service.resolved_name

    def classify(self, skill: str, t: float, before: float, after: float,
                 skill_start: float = 0.0) -> Diagnosis:
        """The diagnosis of the window around ``t`` in ``skill``'s feature stream;
        ``skill_start`` (> 0): the execution began then, and the window is cut there."""
        from smach_introspection.buffer import SampleBufferError, WindowUnavailable
        from smach_introspection.introspection.bundle import DiagnosisUnavailable
        from smach_introspection.ros.multimodal_node import feature_stream

        if self.bundle.diagnoser is None:
            raise DiagnosisError("no diagnoser was trained with these models (it needs windows "
                                 "of at least two anomaly classes): retrain with more anomalies")
        spec = self.bundle.window_spec
        if spec is None:
            raise DiagnosisError("the models' features have no rate: no diagnosis window")
        if not skill or "/" in skill:
            raise DiagnosisError(f"skill must be a skill tag, got {skill!r}")
        values = (t, before, after, skill_start)
        if (not all(math.isfinite(v) for v in values) or t <= 0 or before < 0 or after < 0
                or skill_start < 0 or skill_start > t):
            raise DiagnosisError(f"need anomaly_time > 0, before, after >= 0 and 0 <= skill_start "
                                 f"<= anomaly_time (finite), got {t!r}, {before!r}, {after!r}, "
                                 f"{skill_start!r}")
        if before or after:
            spec = spec.with_halves(before, after)
        before, after = spec.before, spec.after
        stream = feature_stream(self.settings.robot, skill)
        start, end = t - before, t + after
        try:
            # knowing when the execution began, a start the stream does not hold is no
            # error (the skill's first execution: nothing before it); holes are checked here
            window = self.buffer.window(stream, t, before, after, timeout=after + self.settings.timeout,
                                        partial=skill_start > 0)
        except WindowUnavailable as error:
            raise DiagnosisError(f"the window [{start:.3f}, {end:.3f}] s of {stream} is "
                                 f"unavailable ({error.reason}): {error.detail}") from None
        except (SampleBufferError, OSError) as error:
            raise DiagnosisError(f"cannot read {stream} from Redis: {error}") from None
        times, data = window.times, window.values
        period = 1.0 / spec.rate_hz
        began = start
        if skill_start > 0:
            # the execution's first tagged sample comes when its motion starts, which
            # may be well after it began (a skill that waits for the arm to rest, the
            # tag's delivery): a window reaching before it is cut there, not a hole
            keep = times >= skill_start - 1e-6
            times, data = times[keep], data[keep]
            began = times[0] if len(times) else skill_start
        if len(times) < 2:
            raise DiagnosisError(f"the window [{start:.3f}, {end:.3f}] s of {stream} holds "
                                 f"{len(times)} samples")
        max_gap = self.settings.max_gap or 2.5 * period
        edges = np.diff(np.concatenate([[began], times, [end]]))
        worst = int(np.argmax(edges))
        if edges[worst] > max_gap:
            where = start if worst == 0 else times[worst - 1]
            raise DiagnosisError(f"the window [{start:.3f}, {end:.3f}] s of {stream} has a hole "
                                 f"of {edges[worst]:.3f} s after t={where:.3f} (stale sensor "
                                 f"data upstream?): not classified")
        try:
            with self._lock:
                verdict = self.bundle.diagnose(times, data, t, spec)
        except DiagnosisUnavailable as error:
            raise DiagnosisError(str(error)) from None
        return Diagnosis(verdict.label, verdict.probability, list(verdict.probabilities),
                         list(verdict.probabilities.values()), len(times), start, end)

    def _handle(self, request: Any) -> ClassifyResponse:
        self.requests += 1
        try:
            result = self.classify(request.skill, float(request.anomaly_time),
                                   float(request.before), float(request.after),
                                   float(request.skill_start))
        except DiagnosisError as error:
            self.failures += 1
            rospy.logwarn(f"diagnosis: classify failed: {error}")
            raise rospy.ServiceException(str(error)) from None
        except Exception as error:  # a service must answer, not die
            self.failures += 1
            rospy.logerr(f"diagnosis: classify failed: {type(error).__name__}: {error}")
            raise rospy.ServiceException(f"{type(error).__name__}: {error}") from None
        rospy.loginfo(f"diagnosis: {request.skill} at t={request.anomaly_time:.3f}: "
                      f"{result.label} ({result.probability:.2f}) from {result.samples} samples")
        return ClassifyResponse(label=result.label, probability=result.probability,
                                labels=result.labels, probabilities=result.probabilities)

    def close(self) -> None:
        self._service.shutdown("diagnosis node closed")
        if self._owns_buffer:
            self.buffer.close(timeout=1.0)


def main() -> int:
    return run_node(
        "diagnosis", DiagnosisSettings, DiagnosisNode,
        started=lambda node, settings: (
            f"{node.service_name} over {settings.robot}/features/<skill>"
            + (f"; classes {', '.join(node.bundle.classes)}" if node.bundle.diagnoser
               is not None else "; no diagnoser")),
        stopped=lambda node: f"{node.requests} requests, {node.failures} failed")
