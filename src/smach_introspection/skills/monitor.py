"""The MONITOR of an introspective skill: wait for a flag, hold, sense the window after
it, diagnose. One state for both paths; what differs is plugged in:

- a :class:`FlagSource` says when the execution is flagged: :class:`FilterFlags` steps
  the skill's filters on the frames the tapped robot senses in this process;
  ``ros.live.EventFlags`` follows the introspection node's events;
- a :class:`Diagnoser` names the anomaly from the window around the flag:
  :class:`BundleDiagnoser` runs ``IntrospectionBundle.diagnose`` on the samples buffered
  here; ``ros.live.ServiceDiagnoser`` asks the diagnosis node, which runs the same call
  on the samples the multimodal node buffered in Redis.

At a flag the flag source preempts the motion (:meth:`SkillMonitorState.stop_motion`:
the monitor takes the skill's tag over first, so the hold after the flag belongs to the
same execution); the monitor waits for the motion to stop, holds the arm, still tagged,
until the diagnoser has sensed the window after the flag (:meth:`SkillMonitorState.hold`),
clears the tag and puts the diagnosis in an :class:`AnomalyReport`.
"""
from __future__ import annotations

import logging
import math
import queue
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping, Protocol

import numpy as np

import smach_introspection.core as smach
from smach_introspection.introspection.bundle import DiagnosisUnavailable, Verdict
from smach_introspection.robot.interface import SensorFrame

from .skill_state import FAILED

if TYPE_CHECKING:
    from .introspective import LiveIntrospection, Subscription

LOG = logging.getLogger(__name__)
ANOMALY, NOMINAL = "anomaly", "nominal"
#: the "detector" of a motion that ended without reaching its goal
GOAL_NOT_REACHED = "goal_not_reached"


@dataclass(frozen=True)
class AnomalyReport:
    """What the container puts in userdata ``anomaly``: the skill, the flag's time (the
    robot's clock), the detectors that flagged, and the diagnosis ("" and 0 without a
    diagnoser) with every class's probability."""
    skill: str
    time: float
    detectors: tuple[str, ...]
    label: str = ""
    probability: float = 0.0
    probabilities: Mapping[str, float] = field(default_factory=dict)
    at_end: bool = False  # flagged by an end-of-execution detector


@dataclass(frozen=True)
class Flag:
    """A flag of one execution: its ``time`` (the robot's clock), the ``detectors`` that
    raised it, whether an end-of-execution judgement did (``at_end``), and what the flag
    source keeps to report the diagnosis with (``evidence``: the node's events)."""
    time: float
    detectors: tuple[str, ...]
    at_end: bool = False
    evidence: tuple[Any, ...] = ()


class FlagSource(Protocol):
    """Where a monitor's flags come from."""

    #: whether the skill may be tagged again after an end-of-execution flag to sense the
    #: window after it (not when the flags' source judged the end because the tag changed)
    retag_after_end: bool

    def start(self, monitor: SkillMonitorState) -> None:
        """Before the motion starts: listen from now on, so that no flag is missed."""

    def stop(self) -> None:
        """Stop listening (idempotent)."""

    def wait(self, monitor: SkillMonitorState) -> Flag | None:
        """Block until the first flag of the execution (preempting the motion through
        ``monitor.stop_motion()``), or None once it has ended without one."""

    def diagnosed(self, flag: Flag, verdict: Verdict) -> None:
        """The diagnosis of ``flag``, to pass on."""


class Diagnoser(Protocol):
    """Who names the anomaly from the window around a flag."""

    def sense(self, frame: SensorFrame) -> None:
        """A frame the monitor stepped while holding after the flag."""

    def sensed_until(self) -> float:
        """The time of the newest sample the diagnosis can read."""

    def diagnose(self, skill: str, t: float, started: float) -> Verdict:
        """The diagnosis of the flag at ``t`` of the execution of ``skill`` that began at
        ``started``; ``Verdict()`` (logged) when there is none."""


class SkillMonitorState(smach.State):
    """MONITOR of ``skill``: ``anomaly`` at the first flag of ``flags`` (diagnosed by
    ``diagnoser``), ``nominal`` when the motion ends without one."""

    def __init__(self, skill: str, live: LiveIntrospection, motion_done: threading.Event,
                 flags: FlagSource, diagnoser: Diagnoser) -> None:
        super().__init__(outcomes=[ANOMALY, NOMINAL], output_keys=["anomaly"])
        self.skill = skill
        self.live = live
        self.motion_done = motion_done
        self.flags = flags
        self.diagnoser = diagnoser
        self.motion: Any = None       # the container's _Motion, set by IntrospectiveSkill
        self.started = math.nan       # the robot's clock when the execution began
        self._prepared = False
        self._tag_kept = False        # the motion's tag is this monitor's to clear

    # the container's hooks
    def prepare(self) -> None:
        """Called by the container before the motion starts."""
        self._tag_kept = False
        self.started = self.live.robot.now()
        self.flags.start(self)
        self._prepared = True

    def release(self) -> None:
        """Called by the container when it ends (the monitor may never have run)."""
        self._release_tag()
        self.flags.stop()
        self._prepared = False

    def stop_motion(self) -> None:
        """At a flag (from the flag source): take the motion's tag over (the hold after
        the flag belongs to the same execution), then preempt the motion."""
        if self.motion is None:
            return
        self._tag_kept = self.motion.keep_tag()
        self.motion.request_preempt()

    def _hold_tagged(self) -> None:
        """Before the hold after a flag: the arm is under the skill's tag (kept from the
        motion, or set again if the motion had already ended and cleared it)."""
        if not self._tag_kept:
            self.live.robot.set_active_skill(self.skill)
            self._tag_kept = True

    def _release_tag(self) -> None:
        """Clear the tag this monitor holds (after the hold, or when it ends early)."""
        if self._tag_kept:
            self._tag_kept = False
            self.live.robot.set_active_skill("")

    def execute(self, ud: Any) -> str:
        if not self._prepared:
            self.prepare()   # run outside an IntrospectiveSkill
        try:
            flag = self.flags.wait(self)
            return NOMINAL if flag is None else self._anomaly(ud, flag)
        finally:
            self.release()

    def hold(self, t: float) -> None:
        """Step the held arm until the diagnoser has sensed the window after the flag at
        ``t``: its newest sample at ``t + after``, within half a control period.

        Why the diagnoser's samples and not the robot's clock: they can lag the clock.
        In process the samples are the frames themselves; the multimodal node makes its
        grid sample at ``g`` only from the first frame after ``g``, so the ROS diagnoser
        needs one frame more, still under the skill's tag, or the window's last sample is
        tagged with what comes next and the diagnosis node finds the window incomplete.
        The half period absorbs the clock's rounding (a frame at ``t + after - 1e-12``
        is the one at ``t + after``). At most a few periods beyond the window are stepped
        (a sensor that only gives non-finite samples must not hold the arm forever)."""
        robot = self.live.robot
        period = robot.control_period
        end = t + self.live.window.after - 0.5 * period
        budget = int(math.ceil(max(0.0, end - robot.now()) / period)) + 4
        while self.diagnoser.sensed_until() < end:
            if budget <= 0:
                LOG.warning("skill %s: the window after the flag at t=%.3f was not sensed "
                            "(newest sample at t=%.3f)", self.skill, t,
                            self.diagnoser.sensed_until())
                return
            budget -= 1
            self.diagnoser.sense(robot.step())

    def _anomaly(self, ud: Any, flag: Flag) -> str:
        robot = self.live.robot
        if not self.motion_done.wait(timeout=max(1.0, 10 * robot.control_period)):
            raise RuntimeError(f"skill {self.skill}: the motion did not stop after the flag")
        robot.hold()
        if flag.at_end and not self.flags.retag_after_end:
            self._release_tag()      # the execution is over for the flag's source
        else:
            self._hold_tagged()
            try:
                self.hold(flag.time)
            finally:
                self._release_tag()
        verdict = self.diagnoser.diagnose(self.skill, flag.time, self.started)
        self.flags.diagnosed(flag, verdict)
        ud.anomaly = AnomalyReport(self.skill, flag.time, flag.detectors, verdict.label,
                                   verdict.probability, verdict.probabilities, flag.at_end)
        LOG.info("skill %s: anomaly at t=%.3f, %.2f s into it%s (%s)%s", self.skill, flag.time,
                 flag.time - self.started, ", at its end" if flag.at_end else "",
                 ", ".join(flag.detectors),
                 f": {verdict.label} p={verdict.probability:.2f}" if verdict.label else "")
        return ANOMALY


# --- in process ------------------------------------------------------------------------------
class SampleWindow:
    """The newest model-input samples of one execution, as many as the diagnosis window
    spans (plus two): :class:`FilterFlags` appends those it judged, :class:`BundleDiagnoser`
    those sensed during the hold."""

    def __init__(self, size: int) -> None:
        self.times: deque[float] = deque(maxlen=size)
        self.values: deque[np.ndarray] = deque(maxlen=size)

    def clear(self) -> None:
        self.times.clear()
        self.values.clear()

    def append(self, t: float, x: np.ndarray) -> None:
        self.times.append(t)
        self.values.append(np.array(x, dtype=float))

    @property
    def latest(self) -> float:
        """The newest sample's time (-inf without one)."""
        return self.times[-1] if self.times else -math.inf


class FilterFlags:
    """Flags from the skill's filters (its SkillMonitor: O(1) per sample), stepped on the
    frames of ``skill`` that the tapped robot senses; the judged samples go to
    ``samples``. When the motion ends first, the end-state detectors judge the whole
    execution, and a motion that ended ``failed`` counts as flagged by
    ``goal_not_reached`` if the settings say so."""

    retag_after_end = True   # the filters judge the end themselves, nobody else sees the tag

    def __init__(self, live: LiveIntrospection, skill: str, samples: SampleWindow) -> None:
        self.live = live
        self.skill = skill
        self.samples = samples
        self.frames: Subscription | None = None

    def start(self, monitor: SkillMonitorState) -> None:
        self.frames = self.live.robot.subscribe()

    def stop(self) -> None:
        if self.frames is not None:
            self.live.robot.unsubscribe(self.frames)
            self.frames = None

    def wait(self, monitor: SkillMonitorState) -> Flag | None:
        live = self.live
        if self.frames is None:
            self.start(monitor)
        frames = self.frames
        filters = live.bundle.introspectors[self.skill].monitor()
        watched = live.detectors(self.skill)
        self.samples.clear()
        waited, last = 0.0, math.nan
        while True:
            try:
                frame = frames.get(timeout=0.05)
            except queue.Empty:
                if monitor.motion_done.is_set():
                    break
                waited += 0.05
                if waited > live.settings.frame_timeout:
                    raise RuntimeError(f"skill {self.skill}: no frame for {waited:.1f} s while "
                                       f"the motion runs (is the robot stepping?)") from None
                continue
            waited = 0.0
            x = live.features(frame) if frame.skill == self.skill else None
            if x is None:
                frames.ack()
                continue
            step = filters.step(x)
            self.samples.append(frame.time, x)
            last = frame.time
            fired = tuple(n for n in watched if step.flags.get(n))
            if fired:
                monitor.stop_motion()   # before the ack: the motion sees it next
                frames.ack()
                self.stop()             # the hold steps the robot itself
                return Flag(frame.time, fired)
            frames.ack()
        self.stop()
        ended = filters.finish()
        fired = tuple(n for n in watched if n in ended and ended[n][0])
        if getattr(monitor.motion, "outcome", None) == FAILED and live.settings.failure_is_anomaly:
            fired = (*fired, GOAL_NOT_REACHED)
        return Flag(last, fired, at_end=True) if fired and math.isfinite(last) else None

    def diagnosed(self, flag: Flag, verdict: Verdict) -> None:
        pass


class BundleDiagnoser:
    """The bundle's diagnosis (``IntrospectionBundle.diagnose``) of ``samples``, in the
    window ``live.window``."""

    def __init__(self, live: LiveIntrospection, samples: SampleWindow) -> None:
        self.live = live
        self.samples = samples

    def sense(self, frame: SensorFrame) -> None:
        x = self.live.features(frame)
        if x is not None:
            self.samples.append(frame.time, x)

    def sensed_until(self) -> float:
        return self.samples.latest

    def diagnose(self, skill: str, t: float, started: float) -> Verdict:
        bundle = self.live.bundle
        if bundle.diagnoser is None:
            return Verdict()
        try:
            return bundle.diagnose(np.array(self.samples.times), np.array(self.samples.values), t,
                                   self.live.window)
        except DiagnosisUnavailable as error:
            LOG.warning("skill %s: no diagnosis at t=%.3f: %s", skill, t, error)
            return Verdict()


__all__ = ["ANOMALY", "AnomalyReport", "BundleDiagnoser", "Diagnoser", "FilterFlags", "Flag",
           "FlagSource", "GOAL_NOT_REACHED", "NOMINAL", "SampleWindow", "SkillMonitorState"]
