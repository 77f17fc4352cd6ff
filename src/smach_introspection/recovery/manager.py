"""The recovery manager (book 6.3-6.6): what the robot does when an introspective skill
returns ``anomaly``, and how the task graph grows from it.

:meth:`RecoveryManager.install` wraps the task's skills (``skills.make_introspective``)
and adds one state, ``RECOVER``, that every ``anomaly`` outcome leads to. RECOVER reads
the :class:`~smach_introspection.skills.AnomalyReport` and the behaviour it came from
(the machine's last transition), then:

1. a recovery taught earlier for this (label, behaviour) — or, when the diagnosis was
   unsure, for another label it found likely: re-enter it, no human needed;
2. the same anomaly came back at the same behaviour after ``max_reverse_attempts``
   reverse executions (:class:`HumanInteractionPolicy`): first a recovery taught at
   this behaviour for another label, not yet tried in this episode (one cause is not
   always given one name); else ask the teacher for a kinesthetic demonstration from
   here to the behaviour's goal, learn its DMP, add it as a new state (and an
   exploring node of the :class:`TaskGraph`) and re-enter it. Ending at the
   behaviour's goal, it does the behaviour's job and the task goes on from there; its
   runs are recorded, and once it has ``watch_after`` of them, Gaussian copies of them
   train its introspection model, which watches it from then on;
3. otherwise reverse execution (:class:`ReverseExecutionPolicy`): re-enter one of the
   behaviours executed so far in this run (book 6.5: from the beginning to the current
   one; since the last ``episode_start`` state if one is set) — the teacher's choice
   while the counts are few, then the policy's; the policy learns from the teacher's
   choices and from its own choices that worked. The arm holds ``pause`` s (for the
   cause to go), the task's re-entry hook may redirect (look for the object again),
   and the arm moves back to where that behaviour started, so that it runs from the
   start its model knows.

After every change the graph and the policies are saved atomically under ``store``
(recovery/store.py), and the taught behaviours (DMP, goal, model) when one is added or
trained; a new manager on the same store loads them and re-creates the taught states,
so what was learned survives a restart or a crash. The arm's motions are in
recovery/motions.py, what a taught behaviour is and how its model is trained in
recovery/taught.py: this module decides.
"""
from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

import smach_introspection.core as smach
from smach_introspection.robot import Pose, SensorFrame, motion_start
from smach_introspection.skills import SkillState
from smach_introspection.skills.skill_state import FAILED
from smach_introspection.skills.introspective import (
    ANOMALY,
    GOAL_NOT_REACHED,
    IntrospectiveSkill,
    LiveIntrospection,
    make_introspective,
)

from . import motions
from .graph import TaskGraph
from .policies import HumanInteractionPolicy, ReverseExecutionPolicy
from .store import RecoveryStore
from .taught import TaughtBehaviour, TaughtRun, from_demonstration, taught_goal, train_model

LOG = logging.getLogger(__name__)
RECOVER = "RECOVER"
REENTER = "reenter:"
GIVE_UP = "give_up"


class Teacher(Protocol):
    """Who answers the robot: the simulated human, or a person through ROS topics."""

    def choose_reentry(self, label: str, behaviour: str, candidates: list[str]) -> str:
        """The behaviour (one of ``candidates``) to re-enter after ``label`` in ``behaviour``."""

    def demonstrate(self, behaviour: str, label: str, start: Pose,
                    goal: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A kinesthetic demonstration from ``start`` to ``goal``: (times from 0 s,
        positions (T, 3), quaternions (T, 4))."""


@dataclass(frozen=True)
class RecoveryConfig:
    """How RECOVER decides.

    - ``alpha``, ``min_counts``: the reverse policy's prior, and how many counts a case
      needs before the robot chooses alone;
    - ``pause``: s the arm holds before it re-enters a behaviour, for the cause of an
      accidental anomaly (a person who steps back, a tool taken away) to go;
    - ``return_speed``: m/s of the move back to the start of the re-entered behaviour;
    - ``teach_from``: where a demonstration, and a taught recovery later, starts:
      ``"start"``, the interrupted behaviour's start (book 6.6, eq. 6.4: the taught
      behaviour B_h shares the start node of B_j; the arm goes back there first, as in
      reverse execution), or ``"here"``, where the flag stopped the arm, backed off by
      ``back_off``. From the start, a taught motion runs from where it was taught;
      from wherever an anomaly stopped the arm it may go on into the obstacle it was
      taught to pass (its shape is learned relative to a start that moves);
    - ``back_off``: with ``teach_from`` "here", m the arm moves back towards where the
      interrupted behaviour started before a taught recovery or a demonstration (0: not
      at all). Held where the flag stopped it, the arm may still press on what it hit,
      harder or softer each time: the recovery then starts clear of it;
    - ``max_reverse_attempts``: reverse executions of one (label, behaviour) before it
      counts as persistent and the human is asked for a demonstration (book 6.6);
    - ``max_recoveries``: recoveries per episode (the run, or since the last
      ``episode_start``) before giving up (to ``give_up``): a guard against a loop,
      which a persistent anomaly met once per object must not trip;
    - ``episode_start``: states whose start begins a new episode: the behaviours to
      re-enter are those executed since, and the starts to return to are this episode's;
    - ``variants``/``noise``: Gaussian copies of a taught behaviour's runs and their
      noise, in multiples of a run's own noise (``recovery.taught.synthetic_variants``), to train its
      model on;
    - ``taught_runs``: the real runs of a taught behaviour its model is retrained on,
      one more after each that works (a model from one run knows one start, and a
      taught behaviour starts wherever the anomaly left the arm);
    - ``taught_settle``: s at the start of a taught behaviour its detectors do not
      judge (it starts right after an anomaly, from a state no two runs share);
    - ``watch_after``: real runs of a taught behaviour before its model watches it
      (until then a run that does not reach its goal is its only anomaly). The book
      watches it from its first run, on copies of that one; measured in simulation, a
      model of copies of one run flags the next run within 0.3 s of judging it;
    - ``taught_probability``: the diagnosis probability at which a recovery taught for
      another label is used (see :meth:`RecoveryManager._taught_for`);
    - ``taught_radius``: m from where a behaviour's taught recovery was needed (the
      hand's position at those anomalies) within which a new anomaly in that behaviour
      gets that recovery, whatever its diagnosis says (0: by label only). A persistent
      cause stays where it is, but its diagnosis varies from contact to contact (an
      obstacle's edge may look like a tool in one window and a slip in the next)."""
    alpha: float = 0.5
    min_counts: int = 3
    pause: float = 1.0
    return_speed: float = 0.15
    teach_from: str = "start"
    back_off: float = 0.02
    max_reverse_attempts: int = 2
    max_recoveries: int = 10
    episode_start: tuple[str, ...] = ()
    give_up: str = "failed"
    variants: int = 20
    noise: float = 3.0
    taught_runs: int = 5
    taught_settle: float = 0.3
    watch_after: int = 3
    taught_probability: float = 0.2
    taught_radius: float = 0.1

    def __post_init__(self) -> None:
        for name in ("min_counts", "max_reverse_attempts", "max_recoveries", "variants",
                     "taught_runs", "watch_after"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if name == "min_counts" else 1):
                raise ValueError(f"RecoveryConfig.{name} must be a positive integer, got {value!r}")
        if self.watch_after > self.taught_runs:
            raise ValueError(f"watch_after ({self.watch_after}) must be <= taught_runs "
                             f"({self.taught_runs})")
        if self.teach_from not in ("start", "here"):
            raise ValueError(f"RecoveryConfig.teach_from must be 'start' or 'here', got {self.teach_from!r}")
        for name in ("alpha", "pause", "return_speed", "back_off", "noise", "taught_settle",
                     "taught_probability", "taught_radius"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value >= 0 and value == value):
                raise ValueError(f"RecoveryConfig.{name} must be >= 0, got {value!r}")
        if self.alpha <= 0 or self.return_speed <= 0:
            raise ValueError("RecoveryConfig.alpha and return_speed must be > 0")


@dataclass
class RecoveryEvent:
    """One decision of RECOVER (``action``: asked, reversed, demonstrated, taught, gave_up)."""
    time: float
    behaviour: str
    label: str
    action: str
    target: str = ""
    #: the behaviour was passed afterwards, before another anomaly in it
    succeeded: bool = False


class RecoveryManager:
    """Install on a task machine with :meth:`install`, then run the machine."""

    def __init__(self, machine: smach.StateMachine, live: LiveIntrospection, teacher: Teacher,
                 config: RecoveryConfig | None = None, store: str | Path | None = None, *,
                 reentry: Callable[[Any, str], str] | None = None,
                 reentry_keys: Sequence[str] = (),
                 reentry_targets: Mapping[str, str | None] | None = None) -> None:
        """``reentry(ud, state)``: the task's last word before a state is re-entered
        (e.g. look again for the object); it returns the state to go to: the one given,
        another skill, or one of ``reentry_targets`` (state -> the skill whose start
        the arm goes back to before it, or None); ``reentry_keys``: the userdata it
        reads and writes."""
        self.reentry = reentry
        self.reentry_keys = tuple(reentry_keys)
        self.reentry_targets = dict(reentry_targets or {})
        self.machine = machine
        self.live = live
        self.teacher = teacher
        self.config = config or RecoveryConfig()
        self.store = RecoveryStore(store) if store is not None else None
        self.reverse = ReverseExecutionPolicy(self.config.alpha, self.config.min_counts)
        self.human = HumanInteractionPolicy(self.config.max_reverse_attempts)
        self.graph: TaskGraph | None = None
        self.events: list[RecoveryEvent] = []
        self.history: list[str] = []
        self.skills: dict[str, SkillState] = {}
        self.taught: dict[tuple[str, str], TaughtBehaviour] = {}
        self._pending: dict[str, tuple[str, str]] = {}   # behaviour -> (label, re-entered)
        #: the frame at which each behaviour of this run started (its start milestone)
        self.starts: dict[str, SensorFrame] = {}
        self._recoveries = 0
        self._tried: set[str] = set()   # taught states re-entered in this episode
        self._lock = threading.Lock()

    # -- installation -----------------------------------------------------------------
    def install(self) -> "RecoveryManager":
        machine = self.machine
        self.skills = {label: s for label, s in machine.get_children().items()
                       if isinstance(s, SkillState) and self.live.watches(s.name)}
        if not self.skills:
            raise ValueError("the machine has no skill state that the models know")
        self.graph = TaskGraph.chain(list(self.skills))
        keys = sorted({k for skill in self.skills.values() for k in skill.get_registered_input_keys()}
                      | set(self.reentry_keys))
        missing = [t for t in self.reentry_targets if t not in machine.get_children()]
        if missing:
            raise ValueError(f"re-entry targets {missing} are not states of the machine")
        targets = [*self.skills, *self.reentry_targets]
        self._recover = _RecoverState(self, targets, keys, self.reentry_keys)
        machine.add(RECOVER, self._recover, transitions={
            GIVE_UP: self.config.give_up, **{f"{REENTER}{s}": s for s in targets}})
        make_introspective(machine, self.live, anomaly=RECOVER)
        machine.register_start_cb(lambda ud, states: self._start_run())
        machine.register_transition_cb(lambda ud, states: self._transition())
        machine.register_termination_cb(lambda ud, states, outcome: self._transition())
        self._load()
        return self

    def _start_run(self) -> None:
        with self._lock:
            self._recoveries = 0
            self._tried.clear()
            self.history.clear()
            self._pending.clear()
            self.starts.clear()
            initial = self.machine.get_initial_states()
            if initial and initial[0] in self.skills:
                self.starts[initial[0]] = self.live.robot.read()

    def _transition(self) -> None:
        last = self.machine.get_last_transition()
        if last is None:
            return
        source, outcome, target = last
        with self._lock:
            if outcome == "succeeded":
                self._succeeded(source, target)
            if target in self.config.episode_start:
                self.history.clear()
                self.starts.clear()     # where this episode's behaviours start is not known yet
                self._tried.clear()
                self._recoveries = 0
            if target in self.skills and source != RECOVER:
                self.starts[target] = self.live.robot.read()   # its milestone: pose, gripper

    def _succeeded(self, source: str, target: str | None) -> None:
        taught = next((t for t in self.taught.values() if t.state == source), None)
        if taught is not None:
            self.graph.record_run(self._key(source))
            self._after_taught_run(taught)
            if target != taught.behaviour:   # it reached the behaviour's goal: done
                self._passed(taught.behaviour, self._continuation(taught))
            self._save()
        elif source in self.skills:
            self._passed(source, self._key(source))
            self._save()

    def _passed(self, behaviour: str, key: str) -> None:
        """``behaviour`` succeeded (``key``: the graph's behaviour that was traversed):
        count it, reset its persistence count, mark its last recovery as having worked,
        and learn from the re-entry the policy chose for it, if any."""
        if self.history:
            self.graph.record_transition(self._key(self.history[-1]), key)
        self.graph.record_run(key)
        if behaviour not in self.history:
            self.history.append(behaviour)
        self.human.passed(behaviour)
        for event in reversed(self.events):      # the latest recovery of it worked
            if event.behaviour == behaviour:
                event.succeeded = event.action != "gave_up"
                break
        pending = self._pending.pop(behaviour, None)
        if pending is not None:          # its own re-entry choice worked: learn from it
            self.reverse.learn(pending[0], behaviour, pending[1])

    def _continuation(self, taught: TaughtBehaviour) -> str:
        """The graph key of the interrupted behaviour from the taught one's node on."""
        node = self.graph.behaviour(self._key(taught.state)).goal
        return next(b.key for b in self.graph.behaviours.values()
                    if b.start == node and b.name == taught.behaviour)

    def _key(self, label: str) -> str:
        """The graph key of a state: the task's own behaviour for a skill's label (not
        the continuation of it on an exploring branch), the taught behaviour's else."""
        for b in self.graph.behaviours.values():
            if b.name == label and (b.kind == "demonstrated" or "." not in b.start):
                return b.key
        raise ValueError(f"no behaviour {label!r} in the task graph")

    # -- decisions --------------------------------------------------------------------
    def decide(self, ud: Any) -> str:
        """RECOVER's choice: an outcome ``reenter:<state>`` or ``give_up``."""
        last = self.machine.get_last_transition()
        report = ud.anomaly if "anomaly" in ud else None
        behaviour = last[0] if last is not None and last[1] in (ANOMALY, FAILED) else ""
        if last is not None and last[1] == FAILED:     # a taught motion that did not get there
            label, report = GOAL_NOT_REACHED, None     # (userdata holds an older report)
        else:
            label = report.label if report is not None and report.label else "unknown"
        t = self.live.robot.now()
        with self._lock:
            self._recoveries += 1
            if behaviour not in self.skills and not any(x.state == behaviour for x in self.taught.values()):
                return self._event(t, behaviour, label, "gave_up", GIVE_UP,
                                   f"an anomaly in {behaviour!r}, which RECOVER does not know")
            if self._recoveries > self.config.max_recoveries:
                return self._event(t, behaviour, label, "gave_up", GIVE_UP,
                                   f"more than {self.config.max_recoveries} recoveries in this episode")
            base = next((x.behaviour for x in self.taught.values() if x.state == behaviour), behaviour)
            known = self._taught_for(label, base, report)
            if known is not None and known.state != behaviour and self._would_reenter(ud, base):
                known.add_where(self._hand())
                self._save_taught(known)
                self._tried.add(known.state)
                self._make_way(base)
                return self._event(t, behaviour, label, "taught", known.state)
            if self.human.needs_demonstration(label, base):
                # before asking the human again, what was taught here for another label
                untried = [x for (_, b), x in self.taught.items()
                           if b == base and x.state not in self._tried and x.state != behaviour]
                if untried and not self._would_reenter(ud, base):
                    untried = []
                where = self._hand()
                self._make_way(base)
                if untried:
                    untried[0].add_where(where)
                    self._save_taught(untried[0])
                    self._tried.add(untried[0].state)
                    return self._event(t, behaviour, label, "taught", untried[0].state,
                                       "taught for another label, not tried in this episode")
                return self._event(t, behaviour, label, "demonstrated", self._teach(ud, base, label, where))
            candidates = [b for b in self.history if b in self.skills]
            if base not in candidates:
                candidates.append(base)
            decision = self.reverse.decide(label, base, candidates)
            if decision.action == "ask":
                target = self.teacher.choose_reentry(label, base, list(decision.candidates))
                if target not in decision.candidates:
                    raise ValueError(f"the teacher chose {target!r}, not one of {decision.candidates}")
                self.reverse.learn(label, base, target)
                action = "asked"
            else:
                target, action = decision.behaviour, "reversed"
                self._pending[base] = (label, target)
            self.human.reversed(label, base)
            self.graph.record_reversal(self._key(base), label, self._key(target))
            motions.hold_for(self.live.robot, self.config.pause)
            if self.reentry is not None:
                redirected = self.reentry(ud, target)
                if redirected != target:
                    if redirected not in (*self.skills, *self.reentry_targets):
                        raise ValueError(f"the re-entry hook chose {redirected!r}, which RECOVER "
                                         f"cannot go to")
                    LOG.info("re-entry of %s redirected to %s", target, redirected)
                    target = redirected
            motions.return_to(self.live.robot, self.starts.get(self.reentry_targets.get(target) or target),
                              self.config.return_speed)
            return self._event(t, behaviour, label, action, target)

    def _taught_for(self, label: str, behaviour: str, report: Any) -> TaughtBehaviour | None:
        """The recovery taught for ``label`` at ``behaviour``; else, when the diagnosis
        was unsure, the one taught for the likeliest other label that has at least
        ``taught_probability`` (one persistent cause is not always given one name: an
        obstacle's edge may be taken for a tool)."""
        known = self.taught.get((label, behaviour))
        if known is not None:
            return known
        probabilities = dict(getattr(report, "probabilities", {}) or {}) if report is not None else {}
        others = [(p, t) for (lbl, b), t in self.taught.items() if b == behaviour
                  for p in [probabilities.get(lbl, 0.0)] if p >= self.config.taught_probability]
        if others:
            return max(others, key=lambda pair: pair[0])[1]
        if self.config.taught_radius <= 0:
            return None
        here = self._hand()
        near = sorted((t.seen_near(here), t.state, t) for (_, b), t in self.taught.items() if b == behaviour)
        if near and near[0][0] <= self.config.taught_radius:
            LOG.info("%s in %s %.3f m from where %s was needed: that recovery", label, behaviour,
                     near[0][0], near[0][1])
            return near[0][2]
        return None

    def _would_reenter(self, ud: Any, behaviour: str) -> bool:
        """Whether the task's re-entry hook lets ``behaviour`` run again now. A taught
        recovery does that behaviour's job; when the task would go elsewhere instead
        (kitting: the object was lost, so LIFT has nothing to lift), it does not apply."""
        return self.reentry is None or self.reentry(ud, behaviour) == behaviour

    def _hand(self) -> np.ndarray:
        """Where the hand is (RECOVER runs with the arm held where the flag stopped it)."""
        return np.asarray(self.live.robot.read().pose.position, dtype=float)

    def _make_way(self, behaviour: str) -> None:
        """Before a demonstration or a taught recovery: back to ``behaviour``'s start
        (``teach_from`` "start", when it started in this episode), else back off."""
        start = self.starts.get(behaviour)
        if self.config.teach_from == "start" and start is not None:
            motions.return_to(self.live.robot, start, self.config.return_speed)
        else:
            motions.back_off(self.live.robot, start, self.config.back_off, self.config.return_speed)

    def _event(self, t, behaviour, label, action, target, why: str = "") -> str:
        self.events.append(RecoveryEvent(t, behaviour, label, action, "" if target == GIVE_UP else target))
        LOG.info("recovery at t=%.2f: %s in %s -> %s %s%s", t, label, behaviour or "?", action,
                 target, f" ({why})" if why else "")
        self._save()
        return GIVE_UP if target == GIVE_UP else f"{REENTER}{target}"

    # -- human interaction ------------------------------------------------------------
    def _teach(self, ud: Any, behaviour: str, label: str, where: np.ndarray) -> str:
        """Ask for a demonstration of ``behaviour`` from where the arm is now to its
        goal, and add it as a taught state (``where``: the hand at the anomaly)."""
        skill = self.skills[behaviour]
        start, goal = motion_start(self.live.robot), skill.goal(ud)
        demonstration = self.teacher.demonstrate(behaviour, label, start, goal)
        taught = from_demonstration(skill, goal, label, behaviour, demonstration, where,
                                    {t.name for t in self.taught.values()})
        self._add_taught(taught)
        return taught.state

    def _add_taught(self, taught: TaughtBehaviour) -> None:
        skill = self.skills[taught.behaviour]
        # a demonstration that ends at the behaviour's goal does the behaviour's job (with
        # its gripper action): the task goes on from there; one that stops short hands
        # over to the behaviour, which goes on from where it ends
        done = float(np.linalg.norm(taught.offset)) < skill.tolerance[0]
        motion = SkillState(taught.name, skill.robot, taught.dmp, taught_goal(skill, taught),
                            max(skill.duration, taught.duration / 2),
                            gripper=skill.gripper if done else None,
                            input_keys=tuple(skill.get_registered_input_keys()))
        after = self.machine.get_transitions(taught.behaviour).get("succeeded") if done else None
        transitions = {"succeeded": after or taught.behaviour, FAILED: RECOVER}
        if taught.name in self.live.bundle.introspectors:
            self.machine.add(taught.state, TaughtRun(IntrospectiveSkill(motion, self.live),
                                                     taught, self.live),
                             transitions={**transitions, ANOMALY: RECOVER})
        else:       # no model yet: its first execution is recorded to train one
            self.machine.add(taught.state, TaughtRun(motion, taught, self.live),
                             transitions=transitions)
        self._recover.register_outcomes([f"{REENTER}{taught.state}"])
        self.machine.set_transition(RECOVER, f"{REENTER}{taught.state}", taught.state)
        self.taught[(taught.label, taught.behaviour)] = taught
        if not any(b.name == taught.state for b in self.graph.behaviours.values()):
            self.graph.add_exploring_node(self._key(taught.behaviour), taught.state, taught.label)
        self._save(taught_too=True)

    def _after_taught_run(self, taught: TaughtBehaviour) -> None:
        """After its ``watch_after``-th successful run and each one more up to
        ``taught_runs``: (re)train the taught behaviour's model on Gaussian copies of
        every such run so far (book 6.6: of its first), and watch it from then on."""
        kept = len(taught.runs) <= self.config.taught_runs     # this run is one to keep
        del taught.runs[self.config.taught_runs:]
        runs = taught.runs
        if len(runs) <= taught.trained_on or len(runs) < self.config.watch_after:
            if kept:
                self._save(taught_too=True)
            return
        base = self.live.bundle.introspectors[self.skills[taught.behaviour].name]
        rng = np.random.default_rng([len(self.taught), len(runs)])
        settle = max(1, int(round(self.config.taught_settle / self.live.robot.control_period)))
        model, copies = train_model(base, runs, self.config.variants, self.config.noise, settle, rng)
        watched = taught.name in self.live.bundle.introspectors
        self.live.bundle.introspectors[taught.name] = model
        taught.trained_on = len(runs)
        if not watched:
            first = self.machine.get_children()[taught.state]
            self.machine.replace(taught.state, TaughtRun(IntrospectiveSkill(first.inner, self.live),
                                                         taught, self.live),
                                 transitions={ANOMALY: RECOVER})
        LOG.info("taught behaviour %s: introspection model trained on %d copies of %d real "
                 "runs", taught.name, copies, len(runs))
        self._save(taught_too=True)

    # -- persistence ------------------------------------------------------------------
    def _save(self, taught_too: bool = False) -> None:
        """The graph and the policies (small: after every change); with ``taught_too``
        the taught behaviours as well (their DMP, goal and model: when one is added or
        its model trained)."""
        if self.store is None:
            return
        self.store.save_learning(self.graph, self.reverse, self.human)
        for taught in self.taught.values() if taught_too else ():
            self._save_taught(taught, files=True)

    def _save_taught(self, taught: TaughtBehaviour, files: bool = False) -> None:
        """A taught behaviour's description; with ``files`` its runs and model too."""
        if self.store is not None:
            self.store.save_taught(taught, self.live.bundle.introspectors.get(taught.name), files)

    def _load(self) -> None:
        learned = self.store.load(set(self.skills)) if self.store is not None else None
        if learned is None:
            return
        self.graph = learned.graph
        if learned.reverse is not None:
            self.reverse, self.human = learned.reverse, learned.human
        for taught, model in learned.taught:
            if model is not None:
                self.live.bundle.introspectors[taught.name] = model
            self._add_taught(taught)
        LOG.info("recovery: loaded %d taught behaviours and %d reverse counts from %s",
                 len(self.taught), sum(sum(v.values()) for v in self.reverse.counts.values()),
                 self.store.root)


class _RecoverState(smach.State):
    def __init__(self, manager: RecoveryManager, targets: Sequence[str], keys: Sequence[str],
                 writes: Sequence[str] = ()) -> None:
        super().__init__(outcomes=[GIVE_UP, *(f"{REENTER}{s}" for s in targets)],
                         input_keys=["anomaly", *keys],      # the skills' keys: their goals
                         output_keys=list(writes))
        self.manager = manager

    def execute(self, ud: Any) -> str:
        return self.manager.decide(ud)


__all__ = ["GIVE_UP", "RECOVER", "REENTER", "RecoveryConfig", "RecoveryEvent",
           "RecoveryManager", "Teacher"]
