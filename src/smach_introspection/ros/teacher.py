"""The recovery manager's teacher (``recovery.manager.Teacher``) when the human is
reached through ROS.

Demonstrations: :meth:`RosTeacher.demonstrate` publishes a ``DemonstrationRequest``
(latched, ``/introspection/demonstration_request``: demo_id, behaviour, label, start and
goal pose, timeout) and assembles the answer from ``/introspection/kinesthetic_demo``
(``KinestheticDemo`` START, SAMPLE..., STOP with that demo_id; see ros/demonstration.py).
No START within ``start_timeout`` s, or no STOP within ``demo_timeout`` s (wall time),
raise :class:`DemonstrationTimeout`; a malformed stream raises ``DemoError``. Either
way the task fails with that message instead of waiting forever.

Re-entry choices (book 6.5: the human says which behaviour to re-enter while the counts
are few): from the parameter ``reentry`` (a mapping ``"label/behaviour": target`` or
``"label": target``, read when asked, so it can be changed while the task runs), else
from the person (``reentry_service``, a ``ChooseReentry`` service: the simulated
human's, or a user interface's), else the behaviour the anomaly happened in (re-run it
from its start) — always one of the candidates. A service that is not there, fails or
answers something that is no candidate is logged and passed over.
"""
from __future__ import annotations

import itertools
import logging
import os
import threading
import time
from collections.abc import Callable, Mapping
import numpy as np
import rospy

from smach_introspection.msg import DemonstrationRequest, KinestheticDemo
from smach_introspection.robot.interface import Pose
from smach_introspection.ros import conversions as conv
from smach_introspection.ros.demonstration import DemoAssembler
from smach_introspection.srv import ChooseReentry

LOG = logging.getLogger(__name__)


class DemonstrationTimeout(RuntimeError):
    """The demonstration did not come (or did not end) in time."""


def choose_reentry(choices: Mapping[str, str] | None, label: str, behaviour: str,
                   candidates: list[str]) -> str:
    """The configured target for ``label`` in ``behaviour`` (``"label/behaviour"``
    before ``"label"``), else ``behaviour`` (else the last candidate). A configured
    target that is no candidate raises ``ValueError`` (a typo must not go unnoticed)."""
    if not candidates:
        raise ValueError("no behaviour to re-enter")
    choices = choices or {}
    for key in (f"{label}/{behaviour}", label):
        if key in choices:
            target = str(choices[key])
            if target not in candidates:
                raise ValueError(f"re-entry choice {key!r} -> {target!r} is not one of {candidates}")
            return target
    return behaviour if behaviour in candidates else candidates[-1]


class RosTeacher:
    """``reentry``: a callable returning the current choices mapping (default: the
    private parameter ``~reentry``)."""

    def __init__(self, request_topic: str = "/introspection/demonstration_request",
                 demo_topic: str = "/introspection/kinesthetic_demo",
                 start_timeout: float = 30.0, demo_timeout: float = 120.0,
                 reentry: Callable[[], Mapping[str, str] | None] | None = None,
                 frame_id: str = "world", reentry_service: str = "",
                 service_timeout: float = 2.0) -> None:
        if not (start_timeout > 0 and demo_timeout > 0):
            raise ValueError("start_timeout and demo_timeout must be > 0 s")
        self.start_timeout, self.demo_timeout = start_timeout, demo_timeout
        self.frame_id = frame_id
        self._reentry = reentry or (lambda: rospy.get_param("~reentry", {}))
        self._ask = rospy.ServiceProxy(reentry_service, ChooseReentry) if reentry_service else None
        self.service_timeout = service_timeout
        self._ids = itertools.count(1)
        self._prefix = f"{rospy.get_name().strip('/').replace('/', '_') or 'teacher'}-{os.getpid()}"
        self._cond = threading.Condition()
        self._assembler: DemoAssembler | None = None
        self._error: Exception | None = None
        self.requests = 0
        self._pub = rospy.Publisher(request_topic, DemonstrationRequest, queue_size=1, latch=True)
        self._sub = rospy.Subscriber(demo_topic, KinestheticDemo, self._on_demo, queue_size=10000)

    def choose_reentry(self, label: str, behaviour: str, candidates: list[str]) -> str:
        choices = self._reentry()
        if choices is not None and not isinstance(choices, Mapping):
            raise ValueError(f"~reentry must be a mapping 'label[/behaviour]': target, got {choices!r}")
        configured = any(key in (choices or {}) for key in (f"{label}/{behaviour}", label))
        answer = "" if configured else self._ask_person(label, behaviour, list(candidates))
        target = answer or choose_reentry(choices, label, behaviour, list(candidates))
        LOG.info("teacher: re-enter %s after %s in %s (candidates %s)", target, label, behaviour,
                 candidates)
        return target

    def _ask_person(self, label: str, behaviour: str, candidates: list[str]) -> str:
        """The ``reentry_service``'s answer, or "" when it gives none."""
        if self._ask is None:
            return ""
        try:
            self._ask.wait_for_service(timeout=self.service_timeout)
            target = str(self._ask(label=label, behaviour=behaviour, candidates=candidates).target)
        except (rospy.ServiceException, rospy.ROSException) as error:
            LOG.warning("teacher: no re-entry answer from %s (%s)", self._ask.resolved_name, error)
            return ""
        if target and target not in candidates:
            LOG.warning("teacher: %s answered %r, not one of %s", self._ask.resolved_name, target, candidates)
            return ""
        return target

    def _on_demo(self, msg: KinestheticDemo) -> None:
        with self._cond:
            if self._assembler is None or self._error is not None:
                return
            try:
                self._assembler.add(msg)
            except ValueError as error:
                self._error = error
            self._cond.notify_all()

    def demonstrate(self, behaviour: str, label: str, start: Pose,
                    goal: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        demo_id = f"{self._prefix}-{next(self._ids)}"
        assembler = DemoAssembler(demo_id)
        with self._cond:
            self._assembler, self._error = assembler, None
        request = DemonstrationRequest(demo_id=demo_id, behaviour=behaviour, label=label,
                                       start=conv.pose_to_msg(start), goal=conv.pose_to_msg(goal),
                                       timeout=float(self.demo_timeout))
        request.header.stamp, request.header.frame_id = rospy.Time.now(), self.frame_id
        self._pub.publish(request)
        self.requests += 1
        LOG.info("teacher: demonstration %s requested: %s after %s, to %s", demo_id, behaviour,
                 label, np.round(goal.position, 3).tolist())
        began = time.monotonic()
        try:
            self._wait(lambda: assembler.started, self.start_timeout,
                       f"no START of demonstration {demo_id} on {self._sub.resolved_name} "
                       f"within {self.start_timeout:g} s (is anybody there to teach?)")
            self._wait(lambda: assembler.done, max(0.0, self.demo_timeout - (time.monotonic() - began)),
                       f"demonstration {demo_id} started but did not STOP within "
                       f"{self.demo_timeout:g} s")
        finally:
            with self._cond:
                self._assembler = None
        times, positions, quaternions = assembler.arrays()
        LOG.info("teacher: demonstration %s: %d poses over %.2f s", demo_id, len(times), times[-1])
        return times, positions, quaternions

    def _wait(self, predicate: Callable[[], bool], timeout: float, message: str) -> None:
        with self._cond:
            ok = self._cond.wait_for(lambda: predicate() or self._error is not None
                                     or rospy.is_shutdown(), timeout)
            if self._error is not None:
                raise self._error
            if not ok or not predicate():
                raise DemonstrationTimeout(message)

    def close(self) -> None:
        self._pub.unregister()
        self._sub.unregister()
        if self._ask is not None:
            self._ask.close()


__all__ = ["DemonstrationTimeout", "RosTeacher", "choose_reentry"]
