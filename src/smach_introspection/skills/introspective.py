"""The introspection concurrency container (book 1.4, 6.3): a skill runs as a
Concurrence of its motion (MOTION, the SkillState) and a monitor (MONITOR) that follows
the skill's live samples in this process:

- every frame the arm senses becomes the model input (the bundle's FeaturePipeline) and
  one step of the skill's SkillMonitor (O(1) per sample);
- on a flag, the motion is preempted (it stops within one control period, holding the
  arm), the arm is held ``after`` s more so that the window after the flag is there (a
  live arm goes on streaming the same way), still under the skill's tag, which the
  monitor takes over from the motion before stopping it (``SkillState.keep_tag``: the
  hold is part of the execution, never a second one), the window is diagnosed, and the
  container returns ``anomaly`` with an :class:`AnomalyReport` in userdata key
  ``anomaly``;
- when the motion ends first, the monitor judges the whole execution (``finish``: the
  end-state detectors) and the container returns the motion's outcome, or ``anomaly``.

Wrapping is automatic and needs no change to a task's code: :func:`make_introspective`
replaces every SkillState of a state machine tree (``StateMachine.replace``) by an
:class:`IntrospectiveSkill` around it, and sends ``anomaly`` where the caller says.
Under ROS the same container follows the introspection node's topic instead
(``ros/``); the monitor here is the in-process equivalent for experiments.
"""
from __future__ import annotations

import logging
import math
import queue
import threading
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import smach_introspection.core as smach
from smach_introspection.features.raw import RAW_CHANNELS, frame_vector
from smach_introspection.robot import Robot, RobotWrapper
from smach_introspection.robot.interface import SensorFrame

from .skill_state import FAILED, PREEMPTED, SkillState

LOG = logging.getLogger(__name__)
ANOMALY, NOMINAL = "anomaly", "nominal"
#: the "detector" of a motion that ended without reaching its goal
GOAL_NOT_REACHED = "goal_not_reached"
MOTION, MONITOR = "MOTION", "MONITOR"


class Subscription:
    """One subscriber's frames. In lockstep, :meth:`SampleTap.step` returns only once
    the subscriber has :meth:`ack`-ed every frame it was given."""

    def __init__(self, lockstep: bool = True) -> None:
        self.lockstep = lockstep
        self._frames: queue.SimpleQueue = queue.SimpleQueue()
        self._cond = threading.Condition()
        self._given = self._acked = 0
        self._closed = False

    def get(self, timeout: float) -> SensorFrame:
        """The next frame (``queue.Empty`` after ``timeout`` s without one)."""
        return self._frames.get(timeout=timeout)

    def ack(self) -> None:
        with self._cond:
            self._acked += 1
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def _offer(self, frame: SensorFrame) -> None:
        with self._cond:
            if self._closed:
                return
            self._given += 1
        self._frames.put(frame)

    def _wait(self, timeout: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: self._closed or self._acked >= self._given, timeout)


class SampleTap(RobotWrapper):
    """A Robot that hands every frame ``step`` returns to its subscribers, so that
    monitors in other threads see what the motion senses. ``lockstep`` (default):
    ``step`` waits until every subscriber has handled the frame (at most
    ``ack_timeout`` s, then a warning), so a simulated arm that runs faster than real
    time cannot move on before its monitor has judged the last sample — as a real arm,
    which waits for nobody, gets a monitor that keeps up with it."""

    def __init__(self, robot: Robot, lockstep: bool = True, ack_timeout: float = 5.0) -> None:
        super().__init__(robot)
        self.lockstep = lockstep
        self.ack_timeout = ack_timeout
        self._subscribers: list[Subscription] = []
        self._lock = threading.Lock()

    def subscribe(self, lockstep: bool = True) -> Subscription:
        """A new subscription; ``lockstep=False``: ``step`` never waits for it (a
        recorder that reads the frames afterwards)."""
        subscription = Subscription(lockstep)
        with self._lock:
            self._subscribers.append(subscription)
        return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        subscription.close()
        with self._lock:
            if subscription in self._subscribers:
                self._subscribers.remove(subscription)

    def step(self) -> SensorFrame:
        frame = self.inner.step()
        with self._lock:
            subscribers = list(self._subscribers)
        for subscription in subscribers:
            subscription._offer(frame)
        if self.lockstep:
            for subscription in subscribers:
                if subscription.lockstep and not subscription._wait(self.ack_timeout):
                    LOG.warning("a monitor did not handle the frame at t=%.3f within %.1f s",
                                frame.time, self.ack_timeout)
        return frame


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
class IntrospectionSettings:
    """``detectors``: the detectors whose flags count (None: every detector of each
    skill's introspector); ``before``/``after``: the diagnosis window around the flag,
    s (None: the bundle's training window); ``frame_timeout``: s without a frame, while
    the motion runs, before the monitor gives up with an error (a stalled robot);
    ``failure_is_anomaly``: a motion that ends ``failed`` (its goal not reached: a
    blocked arm the detectors missed) is reported as an anomaly too (detector
    ``goal_not_reached``, diagnosed on the window before its end), so that a recovery
    gets the chance a plain failure would not."""
    detectors: tuple[str, ...] | None = None
    before: float | None = None
    after: float | None = None
    frame_timeout: float = 2.0
    failure_is_anomaly: bool = True

    def __post_init__(self) -> None:
        for name in ("before", "after"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0 s, got {value!r}")
        if not (math.isfinite(self.frame_timeout) and self.frame_timeout > 0):
            raise ValueError(f"frame_timeout must be > 0 s, got {self.frame_timeout!r}")


class LiveIntrospection:
    """What the monitors of one task share: the trained bundle (``train``'s output),
    the tapped robot and the settings. Counts skipped samples (non-finite values)."""

    def __init__(self, bundle: Any, robot: SampleTap,
                 settings: IntrospectionSettings | None = None) -> None:
        if not isinstance(robot, SampleTap):
            raise TypeError("LiveIntrospection needs the SampleTap that the skills step")
        self.bundle = bundle
        self.robot = robot
        self.settings = settings or IntrospectionSettings()
        rate = bundle.rate_hz
        if rate is not None and abs(rate * robot.control_period - 1.0) > 0.01:
            raise ValueError(f"the models were trained at {rate:g} Hz, the robot steps at "
                             f"{1.0 / robot.control_period:g} Hz: retrain at the robot's rate")
        position = {c: i for i, c in enumerate(RAW_CHANNELS)}
        missing = [c for c in bundle.pipeline.input_channels if c not in position]
        if missing:
            raise ValueError(f"the models read channels the robot's frames lack: {missing}")
        self._inputs = np.array([position[c] for c in bundle.pipeline.input_channels])
        self.skipped_samples = 0
        self.before = float(self.settings.before if self.settings.before is not None
                            else bundle.window or 0.2)
        self.after = float(self.settings.after if self.settings.after is not None
                           else bundle.window or 0.2)

    def watches(self, skill: str) -> bool:
        return skill in self.bundle.introspectors

    def monitor(self, skill: str, motion_done: threading.Event) -> "SkillMonitorState":
        """The MONITOR state of ``skill``'s container (a ROS variant returns one that
        follows the introspection node's topics instead)."""
        return SkillMonitorState(skill, self, motion_done)

    def features(self, frame: SensorFrame) -> np.ndarray | None:
        """The model input of one frame; None (counted, logged) when a value the models
        read is NaN or infinite (a NaN in a channel they do not read does not matter)."""
        x = self.bundle.pipeline.transform_sample(frame_vector(frame)[self._inputs])
        if not np.all(np.isfinite(x)):
            self.skipped_samples += 1
            LOG.warning("skill %s: a frame with non-finite values at t=%.3f skipped (%d so far)",
                        frame.skill, frame.time, self.skipped_samples)
            return None
        return x

    def detectors(self, skill: str) -> tuple[str, ...]:
        names = self.bundle.introspectors[skill].detector_names
        wanted = self.settings.detectors
        return tuple(names) if wanted is None else tuple(n for n in names if n in wanted)

    def diagnose(self, times: np.ndarray, values: np.ndarray, t: float) -> tuple[str, float, dict]:
        """(label, probability, all probabilities) of the window around ``t`` of the
        model-input samples ``values`` taken at ``times``; ("", 0, {}) without a diagnoser."""
        from smach_introspection.introspection.windows import cut_window

        diagnoser = self.bundle.diagnoser
        if diagnoser is None or len(times) < 2:
            return "", 0.0, {}
        length = int(round((self.before + self.after) / self.robot.control_period)) + 1
        cut = cut_window(times, values, t, self.before, self.after, length=length, partial="pad")
        if cut.skipped:
            LOG.warning("diagnosis at t=%.3f: %s", t, cut.reason)
            return "", 0.0, {}
        p = diagnoser.predict_proba([self.bundle.diagnosis_window(cut.values)])[0]
        labels = [str(c) for c in diagnoser.classes_]
        best = int(np.argmax(p))
        return labels[best], float(p[best]), dict(zip(labels, (float(x) for x in p)))


class SkillMonitorState(smach.State):
    """MONITOR: follows the frames of ``skill`` until a flag (``anomaly``) or until the
    motion has ended and the execution is judged (``nominal`` or ``anomaly``)."""

    def __init__(self, skill: str, live: LiveIntrospection, motion_done: threading.Event) -> None:
        super().__init__(outcomes=[ANOMALY, NOMINAL], output_keys=["anomaly"])
        self.skill = skill
        self.live = live
        self.motion_done = motion_done
        self.motion: _Motion | None = None  # set by IntrospectiveSkill
        #: subscribed by IntrospectiveSkill before the motion starts: no frame is missed
        self.frames: Subscription | None = None
        self._tag_kept = False  # the motion's tag is this monitor's to clear

    def prepare(self) -> None:
        """Called by the container before the motion starts: subscribe now, so that no
        frame is missed."""
        self._tag_kept = False
        self.frames = self.live.robot.subscribe()

    def release(self) -> None:
        """Called by the container when it ends (the monitor may never have run)."""
        self._release_tag()
        if self.frames is not None:
            self.live.robot.unsubscribe(self.frames)
            self.frames = None

    def _stop_motion(self) -> None:
        """At a flag: take the motion's tag over (the hold after the flag belongs to
        the same execution), then preempt the motion."""
        if self.motion is None:
            return
        self._tag_kept = self.motion.keep_tag()
        self.motion.request_preempt()

    def _hold_tagged(self) -> None:
        """Before the hold after a flag: the arm is under the skill's tag (kept from
        the motion, or set again if the motion had already ended and cleared it)."""
        if not self._tag_kept:
            self.live.robot.set_active_skill(self.skill)
            self._tag_kept = True

    def _release_tag(self) -> None:
        """Clear the tag this monitor holds (after the hold, or when it ends early)."""
        if self._tag_kept:
            self._tag_kept = False
            self.live.robot.set_active_skill("")

    def execute(self, ud: Any) -> str:
        frames = self.frames if self.frames is not None else self.live.robot.subscribe()
        try:
            return self._follow(ud, frames)
        finally:
            self.live.robot.unsubscribe(frames)
            self.frames = None

    def _follow(self, ud: Any, frames: Subscription) -> str:
        live = self.live
        monitor = live.bundle.introspectors[self.skill].monitor()
        watched = live.detectors(self.skill)
        keep = int(math.ceil((live.before + live.after) / live.robot.control_period)) + 2
        times: deque[float] = deque(maxlen=keep)
        values: deque[np.ndarray] = deque(maxlen=keep)
        waited, last, first = 0.0, math.nan, math.nan
        while True:
            try:
                frame = frames.get(timeout=0.05)
            except queue.Empty:
                if self.motion_done.is_set():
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
            step = monitor.step(x)
            times.append(frame.time)
            values.append(x.copy())
            last = frame.time
            if math.isnan(first):
                first = last
            fired = tuple(n for n in watched if step.flags.get(n))
            if fired:
                self._stop_motion()   # before the ack: the motion sees it next
                frames.ack()
                live.robot.unsubscribe(frames)
                return self._anomaly(ud, times, values, frame.time, fired, at_end=False,
                                     started=first)
            frames.ack()
        live.robot.unsubscribe(frames)
        ended = monitor.finish()
        fired = tuple(n for n in watched if n in ended and ended[n][0])
        if getattr(self.motion, "outcome", None) == FAILED and live.settings.failure_is_anomaly:
            fired = (*fired, GOAL_NOT_REACHED)
        if fired and math.isfinite(last):
            return self._anomaly(ud, times, values, last, fired, at_end=True, started=first)
        return NOMINAL

    def _anomaly(self, ud, times, values, t, fired, at_end, started) -> str:
        """Hold, sense the window after the flag, diagnose; ``started``: the time of the
        skill's first sample (for the log)."""
        live, robot = self.live, self.live.robot
        if not self.motion_done.wait(timeout=max(1.0, 10 * robot.control_period)):
            raise RuntimeError(f"skill {self.skill}: the motion did not stop after the flag")
        # the motion has stopped (holding): hold on and sense the window after the flag
        robot.hold()
        self._hold_tagged()
        try:
            while times and times[-1] < t + live.after - 0.5 * robot.control_period:
                frame = robot.step()
                x = live.features(frame)
                if x is not None:
                    times.append(frame.time)
                    values.append(x.copy())
        finally:
            self._release_tag()
        label, probability, probabilities = live.diagnose(np.array(times), np.array(values), t)
        ud.anomaly = AnomalyReport(self.skill, t, fired, label, probability, probabilities, at_end)
        LOG.info("skill %s: anomaly at t=%.3f, %.2f s into it%s (%s)%s", self.skill, t,
                 t - started, ", at its end" if at_end else "",
                 ", ".join(fired), f": {label} p={probability:.2f}" if label else "")
        return ANOMALY


class _Motion(smach.State):
    """MOTION: the wrapped skill, signalling when it has ended."""

    def __init__(self, skill: SkillState, done: threading.Event) -> None:
        super().__init__(outcomes=skill.get_registered_outcomes(),
                         input_keys=skill.get_registered_input_keys(),
                         output_keys=skill.get_registered_output_keys())
        self.skill = skill
        self.done = done
        self.outcome: str | None = None   # of the last run, for the monitor

    def execute(self, ud: Any) -> str:
        self.outcome = None
        try:
            outcome = self.skill.execute(ud)
            if outcome == PREEMPTED and self.preempt_requested():
                self.service_preempt()          # the skill stopped because of it
            self.outcome = outcome
            return outcome
        finally:
            self.done.set()

    def request_preempt(self) -> None:
        super().request_preempt()
        self.skill.request_preempt()

    def keep_tag(self) -> bool:
        """``SkillState.keep_tag`` of the wrapped skill."""
        return self.skill.keep_tag()

    def recall_preempt(self) -> None:
        super().recall_preempt()
        self.skill.recall_preempt()


class IntrospectiveSkill(smach.Concurrence):
    """``skill`` (a SkillState) with its monitor: outcomes are the skill's plus
    ``anomaly``; userdata ``anomaly`` holds the :class:`AnomalyReport`."""

    def __init__(self, skill: SkillState, live: LiveIntrospection) -> None:
        if not live.watches(skill.name):
            raise ValueError(f"no model of skill {skill.name!r} in the bundle (it has "
                             f"{sorted(live.bundle.introspectors)})")
        outcomes = [*skill.get_registered_outcomes(), ANOMALY]
        super().__init__(outcomes=outcomes, default_outcome=FAILED if FAILED in outcomes else outcomes[0],
                         input_keys=skill.get_registered_input_keys(),
                         output_keys=[*skill.get_registered_output_keys(), "anomaly"],
                         outcome_cb=self._outcome, child_termination_cb=self._terminated)
        self.skill = skill
        self._done = threading.Event()
        self._motion = _Motion(skill, self._done)
        self._monitor = live.monitor(skill.name, self._done)
        self._monitor.motion = self._motion
        self.add(MOTION, self._motion)
        self.add(MONITOR, self._monitor)

    def execute(self, ud: Any) -> str:
        self._done.clear()
        self._monitor.prepare()
        try:
            return super().execute(ud)
        finally:
            self._monitor.release()

    @staticmethod
    def _terminated(outcomes: dict[str, str | None]) -> bool | list[str]:
        if outcomes.get(MONITOR) == ANOMALY:
            return True
        return [MONITOR] if outcomes.get(MOTION) is not None else False

    @staticmethod
    def _outcome(outcomes: dict[str, str | None]) -> str | None:
        if outcomes.get(MONITOR) == ANOMALY:
            return ANOMALY
        return outcomes.get(MOTION)


def make_introspective(root: smach.Container, live: LiveIntrospection,
                       anomaly: str | Callable[[smach.StateMachine, str], str]) -> list[str]:
    """Wrap every SkillState of the tree under ``root`` whose skill the bundle models in
    an :class:`IntrospectiveSkill`, in place. ``anomaly``: where its ``anomaly`` outcome
    goes — a label or outcome of the state's machine, or ``anomaly(machine, label)``
    returning one. Skills without a model run unwatched (logged). Returns the paths
    of the wrapped states."""
    wrapped: list[str] = []
    for machine in _machines(root):
        for label, state in list(machine.get_children().items()):
            if not isinstance(state, SkillState):
                continue
            if not live.watches(state.name):
                LOG.warning("skill %s (%s): no model in the bundle, runs unwatched",
                            state.name, smach.state_path(state))
                continue
            target = anomaly(machine, label) if callable(anomaly) else anomaly
            machine.replace(label, IntrospectiveSkill(state, live), transitions={ANOMALY: target})
            wrapped.append(smach.state_path(machine.get_children()[label]))
    return wrapped


def _machines(root: smach.Container) -> Iterable[smach.StateMachine]:
    if isinstance(root, smach.StateMachine):
        yield root
    for child in root.get_children().values():
        if isinstance(child, smach.Container) and not isinstance(child, IntrospectiveSkill):
            yield from _machines(child)


__all__ = ["ANOMALY", "AnomalyReport", "IntrospectionSettings", "IntrospectiveSkill",
           "LiveIntrospection", "NOMINAL", "SampleTap", "SkillMonitorState", "Subscription",
           "make_introspective"]
