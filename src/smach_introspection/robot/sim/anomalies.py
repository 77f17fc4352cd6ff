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
``TaskProfile``: the simulator knows no task; ``tasks/kitting_sim.injector_task`` gives
kitting's); ``inject`` starts one now (``injections.py`` queues requests for a world
time). Never two at once: an anomaly whose time has come waits while another is going
on (and for ``guard`` s after it, and while the robot touches the raised lid), and one
whose preconditions do not hold (carrying or not, a moving hand for a tool, an object
to take back) waits for them until its skill ends. What never started is in
``injector.skipped`` with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pybullet

from . import panda
from .robot import SimRobot
from .world import SimWorld

HUMAN_COLLISION = "human_collision"
HUMAN_COLLISION_WITH_OBJECT = "human_collision_with_object"
TOOL_COLLISION = "tool_collision"
OBJECT_SLIP = "object_slip"
NO_OBJECT = "no_object"
WALL_COLLISION = "wall_collision"
LABELS: tuple[str, ...] = (HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT, TOOL_COLLISION,
                           OBJECT_SLIP, NO_OBJECT, WALL_COLLISION)
#: The effects that pass by themselves (a person steps back, a tool is taken away, the
#: object is let go of): what a random schedule draws and reverse execution recovers.
ACCIDENTAL: tuple[str, ...] = tuple(label for label in LABELS if label != WALL_COLLISION)
#: The effect that stays until the task changes (the lid over the box): what a human teaches.
PERSISTENT = WALL_COLLISION

#: The kitting skills each label may be injected in (``RandomSchedule`` default).
DEFAULT_SKILLS: dict[str, tuple[str, ...]] = {
    HUMAN_COLLISION: ("home", "pre_pick", "pick", "retract"),
    HUMAN_COLLISION_WITH_OBJECT: ("lift", "pre_place"),
    TOOL_COLLISION: ("home", "pre_pick", "pre_place"),
    OBJECT_SLIP: ("lift", "pre_place"),
    NO_OBJECT: ("pre_pick",),
    # the lid is raised while the hand is away from the box; it shows in pre_place
    WALL_COLLISION: ("pre_pick", "pick", "lift"),
}
#: Where in a skill (fractions of its duration) a random anomaly starts.
DEFAULT_WINDOWS: dict[str, tuple[float, float]] = {
    HUMAN_COLLISION: (0.1, 0.9),
    HUMAN_COLLISION_WITH_OBJECT: (0.1, 0.9),
    TOOL_COLLISION: (0.1, 0.4),  # while the way ahead is still outside the box
    OBJECT_SLIP: (0.1, 0.8),
    NO_OBJECT: (0.1, 0.8),
    WALL_COLLISION: (0.0, 1.0),
}
#: Labels that need the hand to carry an object (True) or to be empty (False).
_CARRYING: dict[str, bool] = {HUMAN_COLLISION: False, HUMAN_COLLISION_WITH_OBJECT: True,
                              OBJECT_SLIP: True}
_EPS = 1e-9


def _check_label(label: str) -> None:
    if label not in LABELS:
        raise ValueError(f"unknown anomaly label {label!r}; known: {LABELS}")


@dataclass(frozen=True)
class InjectedAnomaly:
    """One anomaly that happened: its label, the world time of its physical onset, the
    skill running then ("" for none) and which execution of it (0: the first; -1: none),
    and its parameters (plain Python values)."""

    label: str
    time: float
    skill: str
    skill_index: int
    params: dict[str, Any] = field(default_factory=dict)

    def as_label(self) -> dict[str, Any]:
        """The entry of a dataset trial's JSON (``docs/dataset-format.md``): label and time."""
        return {"label": self.label, "time": float(self.time)}


@dataclass(frozen=True)
class Planned:
    """An anomaly to inject in ``skill``: ``at`` s after the skill starts, or at
    ``fraction`` of its duration (default: half way); in its ``execution``-th execution
    (0: the first) or, with None, in the first execution in which it can happen.
    ``params`` fix parameters that are otherwise drawn (the names in ``params`` of the
    ``InjectedAnomaly`` it gives, e.g. ``peak_force``, ``target``, ``static``, ``pull``,
    ``penetration``)."""

    label: str
    skill: str
    at: float | None = None
    fraction: float | None = None
    execution: int | None = None
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_label(self.label)
        if self.at is not None and self.fraction is not None:
            raise ValueError("give at most one of at (s) and fraction")
        for name in ("at", "fraction"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Planned.{name} must be >= 0, got {value}")
        if self.execution is not None and self.execution < 0:
            raise ValueError(f"Planned.execution must be >= 0, got {self.execution}")

    def delay(self, durations: Mapping[str, float]) -> float:
        """Seconds from the skill's start to the anomaly."""
        if self.at is not None:
            return float(self.at)
        fraction = 0.5 if self.fraction is None else float(self.fraction)
        if self.skill not in durations:
            raise ValueError(f"no duration known for skill {self.skill!r}; give at= instead")
        return fraction * float(durations[self.skill])


@dataclass
class RandomSchedule:
    """Random anomalies: at the start of each skill execution, with probability
    ``rate``, one anomaly of a label allowed in that skill (``skills``) and in the
    robot's state (carrying or not), chosen by ``weights`` (equal by default), at a
    uniform fraction of the skill within the label's ``windows``; at most
    ``max_anomalies`` in all (None: no limit). While the lid is raised, pre_place gets
    none (the lid is hit there). Each execution draws the same amount from ``rng``, so
    the same seed and the same run give the same schedule."""

    rng: np.random.Generator
    rate: float
    labels: tuple[str, ...] = LABELS
    skills: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: dict(DEFAULT_SKILLS))
    windows: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_WINDOWS))
    weights: Mapping[str, float] | None = None
    max_anomalies: int | None = None
    drawn: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate <= 1.0:
            raise ValueError(f"rate is a probability per skill execution, got {self.rate}")
        self.labels = tuple(self.labels)
        for label in self.labels:
            _check_label(label)
            if label not in self.skills or label not in self.windows:
                raise ValueError(f"no skills / window given for label {label!r}")
        if self.weights is not None and any(w < 0 for w in self.weights.values()):
            raise ValueError(f"weights must be >= 0, got {dict(self.weights)}")

    def draw(self, skill: str, execution: int, carrying: bool, wall_raised: bool) -> Planned | None:
        u, pick, where = self.rng.random(3)
        if u >= self.rate or (self.max_anomalies is not None and self.drawn >= self.max_anomalies):
            return None
        if wall_raised and skill == "pre_place":
            return None
        options = [label for label in self.labels if skill in self.skills[label]
                   and _CARRYING.get(label, carrying) == carrying
                   and not (label == WALL_COLLISION and wall_raised)]
        weights = np.array([1.0 if self.weights is None else float(self.weights.get(label, 0.0))
                            for label in options])
        if not options or weights.sum() <= 0:
            return None
        cumulative = np.cumsum(weights / weights.sum())
        label = options[min(int(np.searchsorted(cumulative, pick, side="right")), len(options) - 1)]
        low, high = self.windows[label]
        self.drawn += 1
        return Planned(label, skill, fraction=float(low + where * (high - low)), execution=execution)


def random_schedule(rng: np.random.Generator | int, rate: float,
                    labels: Sequence[str] = LABELS, **options: Any) -> RandomSchedule:
    """A ``RandomSchedule`` drawing from ``rng`` (a Generator or a seed), with
    probability ``rate`` of an anomaly per skill execution, of the ``labels`` allowed
    (``options``: the other ``RandomSchedule`` fields)."""
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    return RandomSchedule(rng, rate, tuple(labels), **options)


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
    makes it from its own configuration: ``tasks/kitting_sim.injector_task``): each
    skill's duration (s), for ``Planned.fraction`` and the random schedule's windows;
    the approach height above a release pose and the transfer's clearance over it (m),
    which place the raised lid's rim just below the carried object. None: not known
    (a lid then needs ``AnomalyConfig.transfer_bottom``)."""

    durations: Mapping[str, float] = field(default_factory=dict)
    approach_height: float | None = None
    transfer_clearance: float | None = None


# --- the raised lid (wall_collision) ---------------------------------------------------------

@dataclass
class RaisedLid:
    """The box's lid standing open over the box's near wall (the one the transfer from
    the collection area crosses), hinged at the wall's outer top edge and leaning out
    over the robot's way, its rim (a horizontal cylinder along x) at ``rim_y``,
    ``rim_z`` (its top). Static, with soft contact of ``stiffness`` N/m and ``damping``
    N s/m (the cardboard gives). ``aabb`` is its bounding box, for
    ``SimulatedHuman.demonstrate(avoid=...)``."""

    world: SimWorld
    body: int
    rim_y: float
    rim_z: float
    stiffness: float
    damping: float
    raised_at: float

    @classmethod
    def build(cls, world: SimWorld, cell: Any, rim_y: float, rim_z: float, stiffness: float,
              damping: float, config: AnomalyConfig, avoid: Sequence[int] = ()) -> "RaisedLid | None":
        """Make the lid, unless it would overlap one of the bodies ``avoid`` (None then:
        the scene is left as it was)."""
        c = world.client
        parts = {name: (centre, half) for name, centre, half in cell.box_geometry.parts()}
        centre, half = parts["wall_right"]
        outer = cell.box_geometry.inner_size[0] / 2 + cell.box_geometry.wall_thickness
        hinge = np.array([centre[0], centre[1] - half[1], centre[2] + half[2]])
        if rim_y >= hinge[1] - 0.01:
            raise ValueError(f"the lid's rim must stand out of the box (y < {hinge[1] - 0.01:.3f}), got {rim_y}")
        r = config.lid_rim_radius
        rim = np.array([centre[0], rim_y, rim_z - r])
        span = rim - hinge
        length = float(np.linalg.norm(span))
        tilt = float(np.arctan2(-span[1], span[2]))  # about x, from vertical
        orientation = c.getQuaternionFromEuler([tilt, 0.0, 0.0])
        along_x = c.getQuaternionFromEuler([0.0, np.pi / 2, 0.0])
        kinds = [pybullet.GEOM_BOX, pybullet.GEOM_CYLINDER]
        shapes = dict(halfExtents=[[outer, config.lid_thickness / 2, length / 2], [0, 0, 0]],
                      radii=[0.0, r], lengths=[0.0, 2 * outer])
        collision = c.createCollisionShapeArray(
            kinds, collisionFramePositions=[[0, 0, 0], [0, 0, length / 2]],
            collisionFrameOrientations=[[0, 0, 0, 1], along_x], **shapes)
        visual = c.createVisualShapeArray(
            kinds, visualFramePositions=[[0, 0, 0], [0, 0, length / 2]],
            visualFrameOrientations=[[0, 0, 0, 1], along_x],
            rgbaColors=[[0.7, 0.55, 0.35, 1.0]] * 2, **shapes)
        position = ((hinge + rim) / 2).tolist()
        if any(_shape_distance(c, collision, position, orientation, b, 0.0) < 0.0 for b in avoid):
            return None
        body = c.createMultiBody(0.0, collision, visual, position, orientation)
        c.changeDynamics(body, -1, lateralFriction=config.lid_friction,
                         contactStiffness=stiffness, contactDamping=damping)
        c.setCollisionFilterPair(body, cell.box_id, -1, -1, 0)
        return cls(world, body, float(rim_y), float(rim_z), float(stiffness), float(damping),
                   world.time)

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.world.client.getAABB(self.body)
        return np.asarray(low), np.asarray(high)

    def params(self) -> dict[str, Any]:
        return {"rim_y": self.rim_y, "rim_z": self.rim_z, "stiffness": self.stiffness,
                "damping": self.damping, "raised_at": self.raised_at}

    def remove(self) -> None:
        if self.body >= 0:
            self.world.remove_body(self.body)
            self.body = -1


# --- effects in progress ------------------------------------------------------------------------

class _Effect:
    """An anomaly being injected. ``start`` returns False while its preconditions do
    not hold (it is tried again next period); ``step`` is called once per control
    period until it returns False."""

    def __init__(self, injector: "AnomalyInjector", planned: Planned) -> None:
        self.injector = injector
        self.planned = planned
        self.params: dict[str, Any] = {}

    def start(self) -> bool:
        raise NotImplementedError

    def step(self) -> bool:
        return False

    def skill_ended(self) -> None:
        """A skill has ended."""

    entry: InjectedAnomaly | None = None

    def note(self, name: str, value: Any) -> None:
        """Add a parameter known only later (also to the logged entry, if any)."""
        self.params[name] = value
        if self.entry is not None:
            self.entry.params[name] = _plain(value)

    def option(self, name: str, draw: Callable[[], Any]) -> Any:
        """``planned.params[name]`` if given, else ``draw()`` (once: kept in ``params``)."""
        if name in self.params:
            return self.params[name]
        value = self.planned.params[name] if name in self.planned.params else draw()
        self.params[name] = value
        return value


class _PushEffect(_Effect):
    """human_collision / human_collision_with_object: the human pushes."""

    def start(self) -> bool:
        inj = self.injector
        carried = inj.carried_object()
        with_object = self.planned.label == HUMAN_COLLISION_WITH_OBJECT
        if (carried is not None) != with_object:
            return False
        keys = ("target", "peak_force", "duration", "direction", "point")
        overrides = {k: self.planned.params[k] for k in keys if k in self.planned.params}
        self.push = inj.human.push(carried=carried, **overrides)
        self.params.update(self.push.params())
        if carried is not None:
            self.params["object"] = inj.cell.objects[carried].name
        inj.record(self, inj.world.time)
        return True

    def step(self) -> bool:
        return self.injector.world.time < self.push.end - _EPS


class _ToolEffect(_Effect):
    """tool_collision: a tool on the table, in the way of the moving hand."""

    body: int | None = None
    contact: float | None = None

    def _draw(self) -> None:
        cfg, rng = self.injector.config, self.injector.rng
        self.gap = self.option("gap", lambda: float(rng.uniform(*cfg.tool_gap)))
        self.size = self.option("size", lambda: [float(v) for v in rng.uniform(*cfg.tool_size, 2)])
        self.overlap = self.option("overlap", lambda: float(rng.uniform(*cfg.tool_overlap)))
        static = self.option("static", lambda: bool(rng.random() < cfg.tool_static_probability))
        self.mass = 0.0 if static else float(self.option("mass", lambda: float(rng.uniform(*cfg.tool_mass))))
        self.friction = self.option("friction", lambda: float(rng.uniform(*cfg.tool_friction)))
        self.linger = self.option("linger", lambda: float(rng.uniform(*cfg.tool_linger)))

    def start(self) -> bool:
        inj = self.injector
        cfg = inj.config
        c = inj.world.client
        if not hasattr(self, "linger"):
            self._draw()
        state = c.getLinkState(inj.robot.body_id, panda.TCP_LINK, computeLinkVelocity=1,
                               computeForwardKinematics=1)
        tcp, velocity = np.asarray(state[4]), np.asarray(state[6])
        horizontal = float(np.linalg.norm(velocity[:2]))
        if horizontal < cfg.tool_min_speed:
            return False  # the hand is not going anywhere: wait
        ahead = velocity[:2] / horizontal
        gap, size = float(self.gap), self.size
        speed = float(np.linalg.norm(velocity))
        # the TCP's height when it gets there, at its current velocity (to 5 mm)
        arrive = tcp[2] + velocity[2] * (gap + 0.05) / max(speed, 1e-6)
        top = math.ceil((max(tcp[2], arrive) + float(self.overlap)) / 0.005) * 0.005
        if top > cfg.tool_max_height:
            return False
        half = [size[0] / 2, size[1] / 2, top / 2]
        shape = inj.box_shape(half)
        yaw = math.atan2(ahead[1], ahead[0])
        orientation = c.getQuaternionFromEuler([0.0, 0.0, yaw])
        carried = inj.carried_object()
        hand = [inj.robot.body_id] + ([carried] if carried is not None else [])
        # slide it along the way ahead until ``gap`` is left between it and the hand
        # (a bare shape: the scene does not change until it is placed)
        distance = gap + size[0] / 2 + 0.12
        placed = False
        centre = [0.0, 0.0, 0.0]
        for _ in range(8):
            centre = [float(tcp[0] + ahead[0] * distance), float(tcp[1] + ahead[1] * distance),
                      top / 2 + 1e-4]
            free = min(_shape_distance(c, shape, centre, orientation, b, gap + 0.2) for b in hand)
            if abs(free - gap) < 0.002:
                placed = True
                break
            distance += gap - free
            if distance < size[0] / 2:
                break
        if not placed or any(_shape_distance(c, shape, centre, orientation, b, 0.0) < 0.0
                             for b in inj.scene_bodies() if b not in hand):
            return False  # no room here now: try again next period
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.3, 0.35, 1.0])
        body = c.createMultiBody(self.mass, shape, visual, centre, orientation)
        c.changeDynamics(body, -1, lateralFriction=float(self.friction))
        self.body = body
        self.params.update(position=centre, yaw=yaw, height=top, mass=self.mass)
        self.spawned = inj.world.time
        return True

    def step(self) -> bool:
        inj = self.injector
        now = inj.world.time
        if self.body is None:
            return False
        if self.contact is None:
            if inj.touching(self.body):
                self.contact = now - inj.world.control_period
                inj.record(self, self.contact, previous_period=True)
            elif now - self.spawned > inj.config.tool_timeout:
                self._take_away()
                inj.skip(self.planned, "the hand never reached the tool")
                return False
            return True
        if now - self.contact >= self.linger:
            self._take_away()
            return False
        return True

    def skill_ended(self) -> None:
        if self.contact is not None:
            self._take_away()

    def _take_away(self) -> None:
        if self.body is not None:
            self.injector.world.remove_body(self.body)
            self.body = None
            self.note("removed_at", self.injector.world.time)


class _SlipEffect(_Effect):
    """object_slip: the carried object's friction fails."""

    def start(self) -> bool:
        inj = self.injector
        body = inj.carried_object()
        if body is None:
            return False
        cfg = inj.config
        rng = inj.rng
        c = inj.world.client
        spec = inj.cell.objects[body]
        gravity = inj.world.config.gravity
        grip = inj.grip_force(body)
        finger = c.getDynamicsInfo(inj.robot.body_id, panda.LEFT_FINGER)[1]
        holds = spec.mass * gravity / max(2.0 * grip * finger, 1e-6)  # Coulomb, two pads
        relative = self.option("relative_friction", lambda: float(rng.uniform(*cfg.slip_friction)))
        self.ramp = self.option("ramp", lambda: float(rng.uniform(*cfg.slip_ramp)))
        pulls = self.option("pull", lambda: bool(rng.random() < cfg.slip_pull_probability))
        pull = np.zeros(3)
        if pulls:
            factor = self.option("pull_factor", lambda: float(rng.uniform(*cfg.slip_pull)))
            sideways = self.option("pull_sideways", lambda: bool(rng.random() < 0.5))
            if sideways:  # in the finger plane: along the hand's x axis, either way
                sign = self.option("pull_sign", lambda: 1.0 if rng.random() < 0.5 else -1.0)
                direction = float(sign) * _tcp_rotation(inj)[:, 0]
            else:
                direction = np.array([0.0, 0.0, -1.0])
            pull = direction * float(factor) * spec.mass * gravity
        self.body = body
        self.start_friction = float(c.getDynamicsInfo(body, -1)[1])
        self.end_friction = float(relative) * holds
        self.pull = pull
        self.params.update(object=spec.name, mass=spec.mass, grip_force=grip,
                           friction_before=self.start_friction, friction_after=self.end_friction,
                           holding_friction=holds, pull_force=pull)
        self.began = inj.world.time
        self.left: float | None = None
        self.restored = False
        self.slipping = False
        # The friction ramps from start_friction to end_friction over ``ramp``; nothing
        # changes until it passes what holds the object (or a pull starts): then the
        # pads' friction anchors (which keep a sticking contact at the friction it was
        # made with) are let go, so the contacts take the object's falling friction, and
        # it slides.
        falls = self.start_friction - self.end_friction
        fraction = 0.0 if falls <= 0 else (self.start_friction - holds) / falls
        self.lets_go = self.began + (0.0 if np.any(pull) else max(0.0, fraction) * self.ramp)
        self._set_friction()
        return True

    def _set_friction(self) -> None:
        inj = self.injector
        c = inj.world.client
        now = inj.world.time
        if not self.slipping:
            if now < self.lets_go - _EPS:
                # while it still holds, a lower friction changes nothing: the object
                # keeps its friction until the ramp passes what holds it
                return
            self.slipping = True
            for link in panda.FINGER_JOINTS:
                c.changeDynamics(inj.robot.body_id, link, frictionAnchor=0)
            inj.record(self, now)
        u = min(1.0, (now + inj.world.control_period - self.began) / max(self.ramp, 1e-6))
        friction = self.start_friction + (self.end_friction - self.start_friction) * u
        c.changeDynamics(self.body, -1, lateralFriction=float(friction))
        if self.slipping and np.any(self.pull) and self.left is None:
            inj.world.apply_force(self.body, -1, self.pull, inj.world.control_period)

    def step(self) -> bool:
        inj = self.injector
        now = inj.world.time
        if self.body not in inj.cell.objects:
            self._restore()
            return False
        if self.slipping and self.left is None and not inj.touches_fingers(self.body):
            self.left = now
            self.note("left_hand_at", now)
        if self.left is not None and now - self.left >= 0.1:
            self._restore()
            return False
        if now - self.began > inj.config.slip_timeout:
            self._restore()
            return False
        self._set_friction()
        return True

    def _restore(self) -> None:
        if self.restored:
            return
        c = self.injector.world.client
        if self.body in self.injector.cell.objects:
            c.changeDynamics(self.body, -1, lateralFriction=self.start_friction)
        for link in panda.FINGER_JOINTS:
            c.changeDynamics(self.injector.robot.body_id, link, frictionAnchor=1)
        self.restored = True


class _NoObjectEffect(_Effect):
    """no_object: the human takes the waiting object back."""

    def start(self) -> bool:
        inj = self.injector
        human = inj.human
        name = human.object_in_area()
        if name is None or inj.touching(human.placed[name]):
            return False
        c = inj.world.client
        body = human.placed[name]
        spec = inj.cell.objects[body]
        # where it was, as a bare collision shape (no body: the scene is as without it),
        # to tell when the closing fingers reach it
        self.where = c.getBasePositionAndOrientation(body)
        x, y, z = spec.size
        self.shape = (c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[x / 2, y / 2, z / 2])
                      if spec.shape == "box" else
                      c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=x / 2, height=z))
        human.take_back(name)
        self.params.update(object=name, removed_at=inj.world.time, removed_in=inj.current_skill,
                           object_position=list(self.where[0]))
        self.execution = inj.execution
        return True

    def _reached(self) -> bool:
        """Whether a finger is where the object's side was (after the last physics step)."""
        c = self.injector.world.client
        for link in panda.FINGER_JOINTS:
            points = c.getClosestPoints(bodyA=-1, bodyB=self.injector.robot.body_id, distance=0.0,
                                        linkIndexB=link, collisionShapeA=self.shape,
                                        collisionShapePositionA=self.where[0],
                                        collisionShapeOrientationA=self.where[1])
            if points:
                return True
        return False

    def step(self) -> bool:
        inj = self.injector
        if inj.current_skill == "pre_pick" and inj.execution != self.execution:
            inj.skip(self.planned, "the robot never closed the gripper where the object was")
            return False
        if inj.current_skill in ("pick", "lift") and (self._reached() or inj.robot.gripper_width < 0.002):
            # the fingers would have touched it in the last period's physics
            self.params["width"] = inj.robot.gripper_width
            inj.record(self, inj.world.time - inj.world.control_period, previous_period=True)
            return False
        return True


class _WallEffect(_Effect):
    """wall_collision: the lid is raised (and stays)."""

    def start(self) -> bool:
        inj = self.injector
        if inj.wall is not None:
            return False
        cfg = inj.config
        rng = inj.rng
        bottom = inj.transfer_bottom()
        depth = self.option("penetration", lambda: float(rng.uniform(*cfg.lid_penetration)))
        rim_y = self.option("rim_y", lambda: float(rng.uniform(*cfg.lid_rim_y)))
        stiffness = self.option("stiffness", lambda: float(rng.uniform(*cfg.lid_stiffness)))
        rim_z = float(self.planned.params.get("rim_z", bottom + float(depth)))
        # damping for a carried object of ~0.5 kg: 2 zeta sqrt(k m)
        damping = float(self.planned.params.get(
            "damping", 2 * cfg.lid_damping_ratio * math.sqrt(float(stiffness) * 0.5)))
        lid = RaisedLid.build(inj.world, inj.cell, float(rim_y), rim_z, float(stiffness), damping, cfg,
                              avoid=[b for b in inj.scene_bodies() if b != inj.cell.box_id])
        if lid is None:
            return False  # something is in the lid's way now
        inj.wall = lid
        self.params.update(lid.params(), transfer_bottom=bottom)
        inj.events.append(("wall_raised", inj.world.time, _plain(self.params)))
        return True


_EFFECTS: dict[str, type[_Effect]] = {
    HUMAN_COLLISION: _PushEffect, HUMAN_COLLISION_WITH_OBJECT: _PushEffect,
    TOOL_COLLISION: _ToolEffect, OBJECT_SLIP: _SlipEffect, NO_OBJECT: _NoObjectEffect,
    WALL_COLLISION: _WallEffect,
}


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain Python (for YAML / JSON)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _shape_distance(c: Any, shape: int, position: Sequence[float], orientation: Sequence[float],
                    body: int, limit: float) -> float:
    """Closest distance between a bare collision ``shape`` at a pose and ``body``, or
    ``limit`` + 1 if further than ``limit``."""
    points = c.getClosestPoints(bodyA=-1, bodyB=body, distance=limit, collisionShapeA=shape,
                                collisionShapePositionA=list(position),
                                collisionShapeOrientationA=list(orientation))
    return min((p[8] for p in points), default=limit + 1.0)


def _tcp_rotation(inj: "AnomalyInjector") -> np.ndarray:
    state = inj.world.client.getLinkState(inj.robot.body_id, panda.TCP_LINK, computeForwardKinematics=1)
    return np.asarray(inj.world.client.getMatrixFromQuaternion(state[5])).reshape(3, 3)


# --- the injector ---------------------------------------------------------------------------------

@dataclass
class _Pending:
    """An anomaly waiting for its time (``due``, world time). ``random``: drawn for this
    skill execution only (dropped when it ends, as a Planned with an execution index)."""

    planned: Planned
    due: float
    random: bool
    effect: "_Effect | None" = None  # made at the first attempt, kept for the next ones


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
        self._effects: list[_Effect] = []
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
        effect = _EFFECTS[label](self, planned)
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
        if not self._pending or self.busy or now < self._free_from - _EPS:
            return
        first = min(self._pending, key=lambda p: p.due)
        if now >= first.due - _EPS:
            if first.effect is None:
                first.effect = _EFFECTS[first.planned.label](self, first.planned)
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
            continuing = self._wall_last >= now - self.world.control_period - _EPS
            new = not continuing and (key != self._wall_logged or self._wall_last < now - 0.5)
        if new:
            self._wall_logged = key
            self._wall_hits += 1
            self.log.append(InjectedAnomaly(WALL_COLLISION, now - self.world.control_period, skill,
                                            index if skill else -1,
                                            _plain({**self.wall.params(), "hit": self._wall_hits})))
        self._wall_last = now

    # --- bookkeeping --------------------------------------------------------------------------
    def record(self, effect: _Effect, time: float, previous_period: bool = False) -> InjectedAnomaly:
        """Log ``effect``'s onset at ``time``, in the current skill, or in the one of the
        last period's physics (``previous_period``: for what the last step showed)."""
        skill, index = self.current_skill, self.skill_index
        if previous_period:
            skill, index, _ = self._previous
        entry = InjectedAnomaly(effect.planned.label, float(time), skill, index if skill else -1,
                                _plain(effect.params))
        self.log.append(entry)
        effect.entry = entry
        return entry

    def skip(self, planned: Planned, reason: str) -> None:
        self.skipped.append((planned, reason))

    @property
    def busy(self) -> bool:
        """Whether an anomaly is going on now (or the robot touches the raised lid)."""
        return bool(self._effects) or self._wall_last >= self.world.time - _EPS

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

