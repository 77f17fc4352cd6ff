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
The MONITOR is ``monitor.SkillMonitorState`` with the in-process flag source and
diagnoser; under ROS the same state follows the introspection node's events and asks the
diagnosis node instead (``ros/live.py``).
"""
from __future__ import annotations

import logging
import math
import queue
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

import smach_introspection.core as smach
from smach_introspection.features.raw import RAW_CHANNELS, frame_vector
from smach_introspection.introspection.windows import WindowSpec
from smach_introspection.robot import Robot, RobotWrapper
from smach_introspection.robot.interface import SensorFrame

from .monitor import (
    ANOMALY,
    GOAL_NOT_REACHED,
    NOMINAL,
    AnomalyReport,
    BundleDiagnoser,
    FilterFlags,
    SampleWindow,
    SkillMonitorState,
)
from .skill_state import FAILED, PREEMPTED, SkillState

LOG = logging.getLogger(__name__)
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
        #: the diagnosis window: the bundle's, with the settings' halves (at the robot's
        #: rate for models without one)
        self.window = WindowSpec(
            float(self.settings.before if self.settings.before is not None else bundle.window or 0.2),
            float(self.settings.after if self.settings.after is not None else bundle.window or 0.2),
            float(rate if rate is not None else 1.0 / robot.control_period))

    @property
    def before(self) -> float:
        return self.window.before

    @property
    def after(self) -> float:
        return self.window.after

    def watches(self, skill: str) -> bool:
        return skill in self.bundle.introspectors

    def monitor(self, skill: str, motion_done: threading.Event) -> SkillMonitorState:
        """The MONITOR state of ``skill``'s container: the skill's filters and the bundle's
        diagnosis, in this process, on one buffer of samples (a ROS variant plugs in the
        introspection node's events and the diagnosis service instead)."""
        samples = SampleWindow(int(math.ceil((self.before + self.after)
                                             / self.robot.control_period)) + 2)
        return SkillMonitorState(skill, self, motion_done, FilterFlags(self, skill, samples),
                                 BundleDiagnoser(self, samples))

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


__all__ = ["ANOMALY", "AnomalyReport", "GOAL_NOT_REACHED", "IntrospectionSettings",
           "IntrospectiveSkill", "LiveIntrospection", "NOMINAL", "SampleTap", "SkillMonitorState",
           "Subscription", "make_introspective"]
