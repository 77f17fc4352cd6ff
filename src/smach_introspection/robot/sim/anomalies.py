"""Anomalies injected into the simulated kitting cell, with exact ground truth.

An ``AnomalyInjector`` is a step hook of the cell's world that knows which skill the
robot is running (it wraps ``SimRobot.set_active_skill``: each call with a skill's name
starts one execution of that skill) and makes anomalies happen physically, by pybullet
forces and changes to the scene; it never touches the robot's sensors or commands. Each
one that happened is logged as an ``InjectedAnomaly(label, time, skill, skill_index,
params)``::

    robot = SimRobot(SimConfig(seed=3))
    human = SimulatedHuman(robot.cell, n_objects=2)
    injector = AnomalyInjector(robot, human, plan=[
        Planned("human_collision", "pre_pick", at=0.8),                  # 0.8 s into pre_pick
        Planned("object_slip", "pre_place", fraction=0.4, execution=1),  # in the 2nd pre_place
    ], task=injector_task())             # or schedule=random_schedule(seed, 0.1)
    task = build_kitting_task(robot, human, learn_kitting_skills(robot, human))
    task.execute()
    injector.log                         # [InjectedAnomaly(...), ...]

``time`` is the world time at which the anomaly physically starts: the beginning of the
first control period whose physics it changes, so the first sensor frame that can show
it is the first one stamped after ``time`` (frames are stamped at the end of their
period). ``skill`` / ``skill_index`` are the skill running then ("" and -1 for none) and
which execution of it that is (0: its first). Until the first anomaly starts, a run is
the nominal run of the same seed bit for bit: the injector only reads the scene and
draws from its own random stream ("anomalies"; the human's pushes from "human_push").

Labels and their physics (ranges in ``AnomalyConfig`` and ``HumanConfig``):

``human_collision``
    The human bumps into the arm while it carries nothing: ``SimulatedHuman.push`` on a
    link from the elbow to the hand, a half-sine force of 5-60 N peak over 0.1-0.5 s, at
    a uniform azimuth and mostly horizontal. The wrist sensor sits between the flange
    and the hand: a push on the hand goes through it; one on the arm above it shows in
    the joint torques and their external torque estimate (the arm is a stiff
    position-controlled one: it hardly gives).
``human_collision_with_object``
    The same while carrying (lift, pre_place); the push may land on the object itself.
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
    The human takes the waiting object back during pre_pick, so pick closes on air.
    Nothing in the robot's signals changes until the closing fingers reach where the
    object's side was: ``time`` is then (in pick, when the nominal grasp would have
    touched it); ``params["removed_at"]`` is the removal.
``wall_collision``
    Persistent. From its onset the box's lid stands open on the box's near side (the
    one the transfer from the collection area crosses), hinged at the near wall and
    leaning out over the way, its rim (a compliant cardboard edge: soft contact of
    400-1500 N/m) 2-10 mm above the lowest point of a carried object on the learned
    transfer. So every pre_place that carries an object drags it over the rim, until
    the robot is taught a motion that goes higher (``SimulatedHuman.demonstrate(start,
    goal, avoid=injector.wall)``). Other low passes over the near wall touch it too
    (pre_pick from a short object's slot). Each skill execution that touches the lid
    logs one entry (``time``: the first contact; ``params["hit"]``: 1, 2, ...); a
    contact outside skills, one per fresh contact, but not the one that goes on after a
    skill's tag is cleared.
    ``injector.undo_wall()`` takes the lid away.

Scheduling: ``Planned`` anomalies (a skill, a time into it in seconds or as a fraction
of its duration, an execution index or any) and/or a ``RandomSchedule`` (a probability
per skill execution, the labels allowed), timed by the task's numbers (a
``TaskProfile``: the simulator knows no task; ``tasks/kitting/sim.injector_task`` gives
kitting's); ``inject`` starts one now (``injections.py`` queues requests for a world
time). Never two at once: an anomaly whose time has come waits while another is going
on (and for ``guard`` s after it, and while the robot touches the raised lid), and one
whose preconditions do not hold (carrying or not, a moving hand for a tool, an object
to take back) waits for them until its skill ends. What never started is in
``injector.skipped`` with the reason.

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
from .effects import EFFECTS, EPS, Effect, RaisedLid, plain
from .labels import (
    ACCIDENTAL,
    HUMAN_COLLISION,
    HUMAN_COLLISION_WITH_OBJECT,
    LABELS,
    NO_OBJECT,
    OBJECT_SLIP,
    PERSISTENT,
    TOOL_COLLISION,
    WALL_COLLISION,
)
from .robot import SimRobot
from .schedules import DEFAULT_SKILLS, DEFAULT_WINDOWS, InjectedAnomaly, Planned, RandomSchedule, random_schedule
from .world import SimWorld

__all__ = [
    "ACCIDENTAL", "DEFAULT_SKILLS", "DEFAULT_WINDOWS", "HUMAN_COLLISION", "HUMAN_COLLISION_WITH_OBJECT",
    "LABELS", "NO_OBJECT", "OBJECT_SLIP", "PERSISTENT", "TOOL_COLLISION", "WALL_COLLISION",
    "AnomalyConfig", "AnomalyInjector", "InjectedAnomaly", "Planned", "RaisedLid", "RandomSchedule",
    "TaskProfile", "random_schedule",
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
    # wall_collision: the raised lid
    lid_penetration: tuple[float, float] = (0.002, 0.010)  # rim above the carried bottom
    lid_rim_y: tuple[float, float] = (-0.06, 0.03)  # world y of the rim
    lid_stiffness: tuple[float, float] = (400.0, 1500.0)  # N/m of the rim's soft contact
    lid_damping_ratio: float = 0.5  # of the soft contact (with a 0.5 kg object)
    lid_thickness: float = 0.003
    lid_rim_radius: float = 0.012  # its folded edge
    lid_friction: float = 0.4
    #: The lowest point of a carried object on the learned transfer (m above the table);
    #: None: from the injector's ``TaskProfile`` and the cell (approach height + transfer
    #: clearance + box floor + place clearance), which is where the kitting skills'
    #: demonstration carries every object (the skills shift their paths with the
    #: object's height).
    transfer_bottom: float | None = None
    # pacing
    guard: float = 0.3  # s after an anomaly ends before the next may start


@dataclass(frozen=True)
class TaskProfile:
    """What the injector knows of the task it disturbs, as plain numbers (the task side
    makes it from its own configuration: ``tasks/kitting/sim.injector_task``): each
    skill's duration (s), for ``Planned.fraction`` and the random schedule's windows;
    the approach height above a release pose and the transfer's clearance over it (m),
    which place the raised lid's rim just below the carried object. None: not known
    (a lid then needs ``AnomalyConfig.transfer_bottom``)."""

    durations: Mapping[str, float] = field(default_factory=dict)
    approach_height: float | None = None
    transfer_clearance: float | None = None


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
    ``SimulatedHuman`` (it pushes and takes objects back). ``plan``: ``Planned``
    anomalies; ``schedule``: a ``RandomSchedule``; ``task``: the skills' durations (for
    ``Planned.fraction`` and the schedule) and the transfer's height (for the lid);
    ``rng``: parameter draws (default: the world's "anomalies" stream).

    ``log`` lists what happened (``InjectedAnomaly``), ``skipped`` the (planned, reason)
    that never could, ``events`` other changes (the lid raised / removed), ``wall`` the
    raised lid (or None). ``current_skill``, ``skill_index``, ``skill_start`` and
    ``execution`` (executions of any skill so far, from 0) follow the robot's skill tag."""

    def __init__(self, robot: SimRobot, human: Any, plan: Sequence[Planned] = (),
                 schedule: RandomSchedule | None = None, *, config: AnomalyConfig | None = None,
                 rng: np.random.Generator | None = None, task: TaskProfile | None = None) -> None:
        self.robot = robot
        self.human = human
        self.world: SimWorld = robot.world
        self.cell = robot.cell
        self.config = config or AnomalyConfig()
        self.task = task or TaskProfile()
        self.durations = dict(self.task.durations)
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
        self.wall: RaisedLid | None = None
        self._wall_hits = 0
        self._wall_logged = (-2, "")  # (execution, skill) of the last logged lid contact
        self._wall_last = -math.inf  # the last period with a lid contact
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
        missing = sorted(needs - set(self.durations))
        if missing:
            raise ValueError(f"no duration known for skills {missing}: give task=TaskProfile(durations=...)")
        if WALL_COLLISION in labels:
            self.transfer_bottom()

    # --- installation ---------------------------------------------------------------------
    def remove(self) -> None:
        """Stop injecting (a raised lid and anything already placed stay)."""
        if self._installed:
            self.world.remove_step_hook(self)
            if self.robot.__dict__.get("set_active_skill") == self._on_skill:
                del self.robot.__dict__["set_active_skill"]
            self._installed = False

    def undo_wall(self) -> None:
        """Take the raised lid away (the cell is as before ``wall_collision``)."""
        if self.wall is not None:
            self.wall.remove()
            self.events.append(("wall_removed", self.world.time, {}))
            self.wall = None

    # --- injecting now ------------------------------------------------------------------------
    def inject(self, label: str, **params: Any) -> bool:
        """Start ``label`` now, outside the schedule (``params`` as for ``Planned``);
        False if its preconditions do not hold now or another anomaly is going on."""
        planned = Planned(label, self.current_skill, at=0.0,
                          execution=self.skill_index if self.current_skill else None, params=params)
        if self.busy:
            return False
        effect = EFFECTS[label](self, planned)
        if not effect.start():
            return False
        if label != WALL_COLLISION:
            self._effects.append(effect)
        return True

    def raise_wall(self, **params: Any) -> RaisedLid:
        """Raise the lid now (``wall_collision``; ``params``: penetration, rim_y,
        stiffness, rim_z, damping) and return it."""
        if self.wall is None and not self.inject(WALL_COLLISION, **params):
            raise RuntimeError("the lid cannot be raised now (something is in its way)")
        assert self.wall is not None
        return self.wall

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
                                       self.wall is not None)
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
        if self.wall is not None:
            self._watch_wall(now)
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
                first.effect = EFFECTS[first.planned.label](self, first.planned)
            if first.effect.start():  # else the earliest due one waits for its preconditions
                self._pending.remove(first)
                if first.planned.label != WALL_COLLISION:
                    self._effects.append(first.effect)

    def _watch_wall(self, now: float) -> None:
        assert self.wall is not None
        if self.wall.body < 0 or not self.touching(self.wall.body):
            return
        skill, index, execution = self._previous
        key = (execution, skill)
        # one entry per skill execution that touches it (one that starts touching it
        # too: a re-entry into the lid meets it again); outside skills, per fresh
        # contact, 0.5 s apart: a contact that goes on as a skill's tag is cleared (the
        # arm held against the lid after a flag) is the entry already made
        if skill:
            new = key != self._wall_logged
        else:
            continuing = self._wall_last >= now - self.world.control_period - EPS
            new = not continuing and (key != self._wall_logged or self._wall_last < now - 0.5)
        if new:
            self._wall_logged = key
            self._wall_hits += 1
            self.log.append(InjectedAnomaly(WALL_COLLISION, now - self.world.control_period, skill,
                                            index if skill else -1,
                                            plain({**self.wall.params(), "hit": self._wall_hits})))
        self._wall_last = now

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
        """Whether an anomaly is going on now (or the robot touches the raised lid)."""
        return bool(self._effects) or self._wall_last >= self.world.time - EPS

    # --- scene queries ------------------------------------------------------------------------
    def scene_bodies(self) -> list[int]:
        """Bodies a new thing must not overlap: the robot, the box, the objects, the lid."""
        lid = [self.wall.body] if self.wall is not None and self.wall.body >= 0 else []
        return [self.robot.body_id, self.cell.box_id, *self.cell.objects, *lid]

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

    def transfer_bottom(self) -> float:
        """The height of a carried object's lowest point on the learned transfer."""
        if self.config.transfer_bottom is not None:
            return float(self.config.transfer_bottom)
        task = self.task
        if task.approach_height is None or task.transfer_clearance is None:
            raise ValueError("the lid needs the transfer's height: give task=TaskProfile(approach_height=..., "
                             "transfer_clearance=...) or AnomalyConfig(transfer_bottom=...)")
        layout = self.cell.layout
        return float(task.approach_height + task.transfer_clearance
                     + layout.box.floor_top + layout.place_clearance)

