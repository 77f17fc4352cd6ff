"""Anomalies injected into the simulated cell, with exact ground truth.

An ``AnomalyInjector`` is a step hook of the cell's world that knows which skill the
robot is running (it wraps ``SimRobot.set_active_skill``: each call with a skill's name
starts one execution of that skill) and makes anomalies happen physically, by pybullet
forces and changes to the scene; it never touches the robot's sensors or commands. Each
one that happened is logged as an ``InjectedAnomaly(label, time, skill, skill_index,
params)``::

    robot = SimRobot(SimConfig(seed=3), scene=scene)    # the task's SimScene
    profile = TaskProfile(durations={"reach": 2.0, "carry": 2.5}, ...)  # the task's numbers
    injector = AnomalyInjector(robot, SimulatedHuman(robot.cell), plan=[
        Planned("human_collision", "reach", at=0.8),                 # 0.8 s into reach
        Planned("object_slip", "carry", fraction=0.4, execution=1),  # in the 2nd carry
    ], task=profile)                     # or schedule=profile.schedule(seed, 0.1)
    ...                                  # run the task
    injector.log                         # [InjectedAnomaly(...), ...]

The simulator knows no task: what it needs of one is a ``TaskProfile`` (the skills'
durations, where each label may start, which skills approach and close on an object,
the task's own effects), made by the task (``tasks/simulation.py``'s
``SceneSimulation.profile``).

``time`` is the world time at which the anomaly physically starts: the beginning of the
first control period whose physics it changes, so the first sensor frame that can show
it is the first one stamped after ``time`` (frames are stamped at the end of their
period). ``skill`` / ``skill_index`` are the skill running then ("" and -1 for none) and
which execution of it that is (0: its first). Until the first anomaly starts, a run is
the nominal run of the same seed bit for bit: the injector only reads the scene and
draws from its own random stream ("anomalies"; the human's pushes from "human_push").

The generic labels and their physics (ranges in ``AnomalyConfig`` and ``HumanConfig``):

``human_collision``
    The human bumps into the arm while it carries nothing: ``SimulatedHuman.push`` on a
    link from the elbow to the hand, a half-sine force of 5-60 N peak over 0.1-0.5 s, at
    a uniform azimuth and mostly horizontal. The wrist sensor sits between the flange
    and the hand: a push on the hand goes through it; one on the arm above it shows in
    the joint torques and their external torque estimate (the arm is a stiff
    position-controlled one: it hardly gives).
``human_collision_with_object``
    The same while carrying; the push may land on the object itself.
``tool_collision``
    A tool left standing on the table, in the hand's way: a box on the table (30 %
    static, else 0.5-6 kg, to be pushed or tipped over) appears 3-8 cm ahead of the hand
    (or of the object it carries) along its horizontal direction of travel, its top 0-6
    cm above the TCP (from grazing the fingertips to meeting the hand), so the moving
    hand runs into it. ``time`` is the first contact. The human takes the tool away
    0.3-1 s after the contact, or when the skill ends. (The stiff arm has no collision
    reflex: against a static tool the wrist reads 100-400 N until it is gone.)
``object_slip``
    The grasp loses the object while carrying: its friction falls, over 0.02-0.3 s, to
    0-50 % of what holds its weight in the measured grip (in 30 % of slips with a pull of
    0.2-1 times its weight, down or sideways in the finger plane), so it slides out of
    the fingers: the weight leaves the wrist, then the tactile pads go quiet. ``time``
    is when the friction stops holding it (or the pull starts); the object gets its
    friction back once it has left the fingers.
``no_object``
    The human takes the object waiting to be picked (the scene's ``waiting_object``)
    away, so the hand closes on air. Nothing in the robot's signals changes until the
    closing fingers reach where the object's side was, in one of the task's ``closing``
    skills: ``time`` is then (when the nominal grasp would have touched it);
    ``params["removed_at"]`` is the removal.

A task's own effect (``TaskProfile.effects``) may be persistent: it puts an obstacle in
the scene that stays (``injector.obstacle``) until ``injector.remove_obstacle()``. Each
skill execution that touches it logs one entry under the effect's label (``time``: the
first contact; ``params["hit"]``: 1, 2, ...); a contact outside skills, one per fresh
contact, but not the one that goes on after a skill's tag is cleared.

Scheduling: ``Planned`` anomalies (a skill, a time into it in seconds or as a fraction
of its duration, an execution index or any) and/or a ``RandomSchedule`` (a probability
per skill execution, the labels allowed; ``TaskProfile.schedule`` makes one with the
task's skills and windows), timed by the task's durations; ``inject`` starts one now
(``injections.py`` queues requests for a world time). Never two at once: an anomaly
whose time has come waits while another is going on (and for ``guard`` s after it, and
while the robot touches the obstacle), and one whose preconditions do not hold
(carrying or not, a moving hand for a tool, an object to take away) waits for them
until its skill ends. What never started is in ``injector.skipped`` with the reason.

This module is the injector: its skill tracking, timing and log, with the parameter
ranges (``AnomalyConfig``) and the task's numbers (``TaskProfile``). The labels are in
``labels.py``, the plans and schedules in ``schedules.py``, what each anomaly does to
the scene in ``effects.py``; their public names are importable from here too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import pybullet

from . import panda
from .effects import EFFECTS, EPS, Effect, Obstacle, plain
from .labels import (
    ACCIDENTAL,
    HUMAN_COLLISION,
    HUMAN_COLLISION_WITH_OBJECT,
    LABELS,
    NO_OBJECT,
    OBJECT_SLIP,
    TOOL_COLLISION,
    check_label,
)
from .human import SimulatedHuman
from .robot import SimRobot
from .schedules import InjectedAnomaly, Planned, RandomSchedule, random_schedule
from .world import SimWorld

__all__ = [
    "ACCIDENTAL", "EFFECTS", "HUMAN_COLLISION", "HUMAN_COLLISION_WITH_OBJECT", "LABELS", "NO_OBJECT",
    "OBJECT_SLIP", "TOOL_COLLISION", "AnomalyConfig", "AnomalyInjector", "Effect", "InjectedAnomaly",
    "Obstacle", "Planned", "RandomSchedule", "TaskProfile", "random_schedule",
]


@dataclass(frozen=True)
class AnomalyConfig:
    """Ranges the anomalies' parameters are drawn from (uniformly; m, s, kg, N/m)."""

    # tool_collision: a box standing on the table in the hand's way
    tool_gap: tuple[float, float] = (0.03, 0.08)  # free way from the hand to the tool
    tool_size: tuple[float, float] = (0.05, 0.10)  # footprint sides
    tool_overlap: tuple[float, float] = (0.0, 0.06)  # its top above the TCP (fingertips: -8 mm)
    tool_static_probability: float = 0.3  # else a loose box that can be pushed or tipped
    tool_mass: tuple[float, float] = (0.5, 6.0)
    tool_friction: tuple[float, float] = (0.4, 0.8)
    tool_max_height: float = 0.6  # no tool taller than this (the hand is too high)
    tool_min_speed: float = 0.08  # m/s of horizontal hand speed needed to aim
    tool_timeout: float = 1.5  # s without contact: the tool is removed (skipped)
    tool_linger: tuple[float, float] = (0.3, 1.0)  # s from contact until it is taken away
    # object_slip
    slip_friction: tuple[float, float] = (0.0, 0.5)  # final friction / friction that holds
    slip_ramp: tuple[float, float] = (0.02, 0.3)
    slip_pull_probability: float = 0.3
    slip_pull: tuple[float, float] = (0.2, 1.0)  # times the object's weight
    slip_timeout: float = 2.0  # s: the object is given its friction back
    # pacing
    guard: float = 0.3  # s after an anomaly ends before the next may start


@dataclass(frozen=True)
class TaskProfile:
    """What the injector knows of the task it disturbs, as plain data (the task side
    makes it from its own configuration: ``SceneSimulation.profile``):

    - ``durations``: each skill's duration (s), for ``Planned.fraction`` and the random
      schedule's windows;
    - ``skills`` / ``windows``: for each label a random schedule may draw, the skills it
      may start in and where in them (fractions of the skill's duration);
    - ``approach`` / ``closing``: the skills that go to the object waiting to be picked,
      and those that close the hand on it (``no_object``);
    - ``obstacle_skills``: the skills in which the persistent obstacle is met: they get
      no random anomaly while it stands (the obstacle is the anomaly there);
    - ``effects``: the task's own labels and their effects (``effects.Effect``
      subclasses), besides the generic ``EFFECTS``.

    A task's own effect may need more of its numbers: subclass this (a frozen
    dataclass) and read them from ``injector.task``."""

    durations: Mapping[str, float] = field(default_factory=dict)
    skills: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    windows: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    approach: tuple[str, ...] = ()
    closing: tuple[str, ...] = ()
    obstacle_skills: tuple[str, ...] = ()
    effects: Mapping[str, type[Effect]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        clash = sorted(set(self.effects) & set(EFFECTS))
        if clash:
            raise ValueError(f"the task's effects {clash} would replace generic ones: "
                             f"give them labels of their own")
        for label, effect in self.effects.items():
            if not (isinstance(effect, type) and issubclass(effect, Effect)):
                raise TypeError(f"the effect of {label!r} must be an Effect subclass, got {effect!r}")

    @property
    def table(self) -> dict[str, type[Effect]]:
        """Every label's effect: the generic ones, then the task's."""
        return {**EFFECTS, **self.effects}

    @property
    def labels(self) -> tuple[str, ...]:
        """Every label an injector of this task knows."""
        return tuple(self.table)

    @property
    def persistent(self) -> tuple[str, ...]:
        """The labels whose effect places an obstacle that stays."""
        return tuple(label for label, effect in self.table.items() if effect.persistent)

    def schedule(self, rng: np.random.Generator | int, anomaly_rate: float,
                 labels: Sequence[str] | None = None, **options: Any) -> RandomSchedule:
        """A ``RandomSchedule`` of ``labels`` (default: every label the task gives skills
        for) with the task's skills, windows and obstacle skills, and each effect's
        ``carrying`` (``options``: the other ``RandomSchedule`` fields)."""
        labels = tuple(self.skills) if labels is None else tuple(labels)
        for label in labels:
            check_label(label, self.labels)
        table = self.table
        carrying = {label: effect.carrying for label, effect in table.items() if effect.carrying is not None}
        return random_schedule(rng, anomaly_rate, labels, skills=self.skills, windows=self.windows,
                               carrying=carrying, obstacle_skills=self.obstacle_skills,
                               persistent=self.persistent, **options)


# --- the injector ---------------------------------------------------------------------------------

@dataclass
class _Pending:
    """An anomaly waiting for its time (``due``, world time). ``random``: drawn for this
    skill execution only (dropped when it ends, as a Planned with an execution index)."""

    planned: Planned
    due: float
    random: bool
    effect: "Effect | None" = None  # made at the first attempt, kept for the next ones


class AnomalyInjector:
    """Injects anomalies into ``robot``'s cell as a step hook of its world (added on
    construction; ``remove()`` takes it out). ``human`` is the cell's
    ``SimulatedHuman`` (it pushes and takes objects away). ``plan``: ``Planned``
    anomalies; ``schedule``: a ``RandomSchedule``; ``task``: the task's numbers and its
    own effects (``TaskProfile``); ``rng``: parameter draws (default: the world's
    "anomalies" stream).

    ``log`` lists what happened (``InjectedAnomaly``), ``skipped`` the (planned, reason)
    that never could, ``events`` other changes (an obstacle placed / removed),
    ``obstacle`` the persistent obstacle standing (or None). ``current_skill``,
    ``skill_index``, ``skill_start`` and ``execution`` (executions of any skill so far,
    from 0) follow the robot's skill tag; ``effects`` are the effects it knows by label
    (the generic ones and the task's)."""

    def __init__(self, robot: SimRobot, human: SimulatedHuman, plan: Sequence[Planned] = (),
                 schedule: RandomSchedule | None = None, *, config: AnomalyConfig | None = None,
                 rng: np.random.Generator | None = None, task: TaskProfile | None = None) -> None:
        self.robot = robot
        self.human = human
        self.world: SimWorld = robot.world
        self.cell = robot.cell
        self.config = config or AnomalyConfig()
        self.task = task or TaskProfile()
        self.durations = dict(self.task.durations)
        self.effects = self.task.table
        self.rng = rng if rng is not None else self.world.config.rng("anomalies")
        self.schedule = schedule
        self._plans: list[Planned] = list(plan)
        for p in self._plans:
            if not isinstance(p, Planned):
                raise TypeError(f"plan entries must be Planned, got {p!r}")
        self._check_task()
        self.log: list[InjectedAnomaly] = []
        self.skipped: list[tuple[Planned, str]] = []
        self.events: list[tuple[str, float, dict[str, Any]]] = []
        self.obstacle: Obstacle | None = None
        self._obstacle_label = ""  # the label of the effect that placed it
        self._obstacle_hits = 0
        self._obstacle_logged = (-2, "")  # (execution, skill) of the last logged contact
        self._obstacle_last = -math.inf  # the last period with a contact
        # skill tracking
        self.current_skill = ""
        self.execution = -1
        self.skill_index = -1
        self.skill_start = 0.0
        self._counts: dict[str, int] = {}
        self._period: tuple[str, int, int] = ("", -1, -1)  # skill at the last hook
        self._previous: tuple[str, int, int] = ("", -1, -1)  # ... and at the one before
        self._pending: list[_Pending] = []
        self._effects: list[Effect] = []
        self._free_from = -math.inf
        self._shapes: dict[tuple[float, ...], int] = {}
        self._original = robot.set_active_skill
        robot.set_active_skill = self._on_skill  # type: ignore[method-assign]
        self.world.add_step_hook(self)
        self._installed = True

    def _check_task(self) -> None:
        """Refuse a plan or schedule the task's numbers cannot time, before the run
        rather than as a skill starts."""
        needs = {p.skill for p in self._plans if p.at is None}
        labels = {p.label for p in self._plans}
        if self.schedule is not None:
            labels.update(self.schedule.labels)
            needs.update(s for label in self.schedule.labels for s in self.schedule.skills[label])
        for label in sorted(labels):
            check_label(label, self.effects)
        missing = sorted(needs - set(self.durations))
        if missing:
            raise ValueError(f"no duration known for skills {missing}: give task=TaskProfile(durations=...)")
        for label in sorted(labels):
            self.effects[label].check(self.task)

    # --- installation ---------------------------------------------------------------------
    def remove(self) -> None:
        """Stop injecting (an obstacle and anything already placed stay)."""
        if self._installed:
            self.world.remove_step_hook(self)
            if self.robot.__dict__.get("set_active_skill") == self._on_skill:
                del self.robot.__dict__["set_active_skill"]
            self._installed = False

    def place_obstacle(self, effect: Effect, obstacle: Obstacle) -> None:
        """What a persistent ``effect`` calls once its ``obstacle`` stands: contacts with
        it are logged under the effect's label from now on."""
        self.obstacle = obstacle
        self._obstacle_label = effect.planned.label
        self.events.append((f"{obstacle.name}_raised", self.world.time, plain(effect.params)))

    def remove_obstacle(self) -> None:
        """Take the obstacle away (the cell is as before its effect)."""
        if self.obstacle is not None:
            self.obstacle.remove()
            self.events.append((f"{self.obstacle.name}_removed", self.world.time, {}))
            self.obstacle = None

    # --- injecting now ------------------------------------------------------------------------
    def inject(self, label: str, **params: Any) -> bool:
        """Start ``label`` now, outside the schedule (``params`` as for ``Planned``);
        False if its preconditions do not hold now or another anomaly is going on."""
        check_label(label, self.effects)
        planned = Planned(label, self.current_skill, at=0.0,
                          execution=self.skill_index if self.current_skill else None, params=params)
        if self.busy:
            return False
        effect = self.effects[label](self, planned)
        if not effect.start():
            return False
        if not effect.persistent:
            self._effects.append(effect)
        return True

    def raise_obstacle(self, label: str | None = None, **params: Any) -> Obstacle:
        """Place the persistent obstacle of ``label`` now (None: the task's only
        persistent label; ``params`` as for ``Planned``) and return it."""
        if label is None:
            persistent = self.task.persistent
            if len(persistent) != 1:
                raise ValueError(f"give the persistent label: the task has {list(persistent) or 'none'}")
            label = persistent[0]
        if not self.effects[check_label(label, self.effects)].persistent:
            raise ValueError(f"{label!r} is not a persistent anomaly")
        if self.obstacle is None and not self.inject(label, **params):
            raise RuntimeError(f"the obstacle of {label} cannot be placed now (something is in its way)")
        assert self.obstacle is not None
        return self.obstacle

    # --- skill tracking -------------------------------------------------------------------
    def _on_skill(self, skill: str) -> None:
        self._original(skill)
        skill = str(skill)
        previous = self.current_skill
        if previous:
            self._skill_ended(previous)
        self.current_skill = skill
        if not skill:
            self.skill_index = -1
            return
        self.execution += 1
        self.skill_index = self._counts.get(skill, 0)
        self._counts[skill] = self.skill_index + 1
        self.skill_start = self.world.time
        for plan in list(self._plans):
            if plan.skill == skill and plan.execution in (None, self.skill_index):
                self._plans.remove(plan)
                self._pending.append(_Pending(plan, self.skill_start + plan.delay(self.durations), False))
        if self.schedule is not None:
            # (lift starts with the object grasped, still on the table)
            drawn = self.schedule.draw(skill, self.skill_index, self.held_object() is not None,
                                       self.obstacle is not None)
            if drawn is not None:
                self._pending.append(_Pending(drawn, self.skill_start + drawn.delay(self.durations), True))

    def _skill_ended(self, skill: str) -> None:
        for effect in self._effects:
            effect.skill_ended()
        keep = []
        for pending in self._pending:
            plan = pending.planned
            if not plan.skill:
                keep.append(pending)  # not tied to a skill: it still waits
            elif plan.execution is None and not pending.random:
                self._plans.append(plan)  # any execution: try the next one
            else:
                self.skip(plan, f"its time or preconditions did not come before {skill} ended")
        self._pending = keep

    # --- the hook ---------------------------------------------------------------------------
    def __call__(self, world: SimWorld) -> None:
        self._previous = self._period
        self._period = (self.current_skill, self.skill_index, self.execution)
        now = world.time
        if self.obstacle is not None:
            self._watch_obstacle(now)
        if self._effects:
            still = []
            for effect in self._effects:
                if effect.step():
                    still.append(effect)
                else:
                    self._free_from = now + self.config.guard
            self._effects = still
        if not self._pending or self.busy or now < self._free_from - EPS:
            return
        first = min(self._pending, key=lambda p: p.due)
        if now >= first.due - EPS:
            if first.effect is None:
                first.effect = self.effects[first.planned.label](self, first.planned)
            if first.effect.start():  # else the earliest due one waits for its preconditions
                self._pending.remove(first)
                if not first.effect.persistent:
                    self._effects.append(first.effect)

    def _watch_obstacle(self, now: float) -> None:
        assert self.obstacle is not None
        if self.obstacle.body < 0 or not self.touching(self.obstacle.body):
            return
        skill, index, execution = self._previous
        key = (execution, skill)
        # one entry per skill execution that touches it (one that starts touching it
        # too: a re-entry into the obstacle meets it again); outside skills, per fresh
        # contact, 0.5 s apart: a contact that goes on as a skill's tag is cleared (the
        # arm held against the obstacle after a flag) is the entry already made
        if skill:
            new = key != self._obstacle_logged
        else:
            continuing = self._obstacle_last >= now - self.world.control_period - EPS
            new = not continuing and (key != self._obstacle_logged or self._obstacle_last < now - 0.5)
        if new:
            self._obstacle_logged = key
            self._obstacle_hits += 1
            self.log.append(InjectedAnomaly(self._obstacle_label, now - self.world.control_period, skill,
                                            index if skill else -1,
                                            plain({**self.obstacle.params(), "hit": self._obstacle_hits})))
        self._obstacle_last = now

    # --- bookkeeping --------------------------------------------------------------------------
    def record(self, effect: Effect, time: float, previous_period: bool = False) -> InjectedAnomaly:
        """Log ``effect``'s onset at ``time``, in the current skill, or in the one of the
        last period's physics (``previous_period``: for what the last step showed)."""
        skill, index = self.current_skill, self.skill_index
        if previous_period:
            skill, index, _ = self._previous
        entry = InjectedAnomaly(effect.planned.label, float(time), skill, index if skill else -1,
                                plain(effect.params))
        self.log.append(entry)
        effect.entry = entry
        return entry

    def skip(self, planned: Planned, reason: str) -> None:
        self.skipped.append((planned, reason))

    @property
    def busy(self) -> bool:
        """Whether an anomaly is going on now (or the robot touches the obstacle)."""
        return bool(self._effects) or self._obstacle_last >= self.world.time - EPS

    # --- scene queries ------------------------------------------------------------------------
    def scene_bodies(self) -> list[int]:
        """Bodies a new thing must not overlap: the robot, the scene's fixtures, the
        objects, the obstacle."""
        obstacle = [self.obstacle.body] if self.obstacle is not None and self.obstacle.body >= 0 else []
        return [self.robot.body_id, *self.cell.fixtures.values(), *self.cell.objects, *obstacle]

    def touches_fingers(self, body: int) -> bool:
        c = self.world.client
        return any(c.getContactPoints(self.robot.body_id, body, link) for link in panda.FINGER_JOINTS)

    def held_object(self) -> int | None:
        """The object between both finger pads (lifted or not), or None."""
        c = self.world.client
        for body in self.cell.objects:
            if all(c.getContactPoints(self.robot.body_id, body, link) for link in panda.FINGER_JOINTS):
                return body
        return None

    def carried_object(self) -> int | None:
        """The object between both finger pads and off the table, or None."""
        body = self.held_object()
        if body is not None and self.world.client.getContactPoints(body, self.cell.table_id):
            return None
        return body

    def touching(self, body: int) -> bool:
        """Whether ``body`` touches the robot or an object in its fingers."""
        contacts = self.world.client.getContactPoints(bodyA=body)
        if not contacts:
            return False
        others = {c[2] for c in contacts}
        if self.robot.body_id in others:
            return True
        return any(self.touches_fingers(obj) for obj in others if obj in self.cell.objects)

    def box_shape(self, half: Sequence[float]) -> int:
        """A box collision shape of half extents ``half`` (made once per size)."""
        key = tuple(round(float(h), 6) for h in half)
        if key not in self._shapes:
            self._shapes[key] = self.world.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=list(key))
        return self._shapes[key]

    def grip_force(self, body: int) -> float:
        """The mean normal force (N) of the two pads on ``body``."""
        c = self.world.client
        forces = [sum(p[9] for p in c.getContactPoints(self.robot.body_id, body, link))
                  for link in panda.FINGER_JOINTS]
        return float(np.mean(forces))
