"""What can go wrong in the peg-in-hole cell, made to happen physically (forces, bodies,
friction; never the sensors), each with its onset: prototypes of the assembly task's
effects, to be fitted into the simulator's anomaly injector.

``AssemblyAnomalies`` is a step hook of the robot's world that follows the robot's skill
tag (it wraps ``set_active_skill``) and starts each planned effect when its skill has
run for ``at`` s; an effect that cannot start yet (a slip while nothing is carried)
tries again every period until its skill ends. Each effect logs ``onset``: the world
time of the first control period whose physics shows it (the first contact, for a part
that is run into)::

    scene = AssemblyScene.build(robot)
    anomalies = AssemblyAnomalies(robot, scene, [Planned(Jam(), "transfer", at=0.5)])
    build_assembly_task(robot, scene, skills).execute()
    anomalies.log       # [Happened("jam", onset=..., skill="align", params={...})]

The effects (ranges: each class's fields, drawn from ``rng``):

``human_collision`` (``HumanPush``)
    A person bumps into the arm: a half-sine push of 20-60 N peak over 0.1-0.4 s on a
    link from the elbow to the hand, horizontal at a random azimuth. A push above the
    wrist shows in the external joint torques, not in the wrist's F/T.
``tool_collision`` (``ToolInTheWay``)
    A tool left on the table in the moving hand's way: a box (30 % static, else
    0.5-3 kg, to be pushed or tipped over) appears 1-3 cm ahead of the hand (or of the
    peg it carries), its top 1-3 cm above their lowest point, and is taken away 0.3-0.8
    s after the first contact. A static one knocks the peg out of the fingers; a light
    one, tall and narrow, tips over at a few N.
``peg_slip`` (``PegSlip``)
    The grasp loses the carried peg: its friction falls to 10-40 % of what holds its
    weight in the measured grip, so it slides out of the fingers. (The pads let go of
    it for one period as it starts: a contact point keeps the friction it was made
    with while it persists, and one that sticks would hold the peg at any friction.)
``no_object`` (``MissingPeg``)
    A person takes the peg out of the holder while the robot approaches it: the grasp
    closes on air. ``onset``: when the closing fingers reach where the peg was.
``jam`` (``Jam``, the task's own)
    The fixture is knocked 8-12 mm out of place, along the fingers' closing axis, while
    the peg is carried; the robot still aims at where it was, the peg lands on the
    hole's rim and is pressed against it (60-200 N against the 40-48 N peak of a
    nominal insertion's final press) instead of sliding in; released there, it may
    still drop into the shifted hole. (Up to about 6 mm the hole's lead-in absorbs the
    shift, and knocked across the closing axis the peg slides across the pads into the
    hole: it goes in, with more force.)
``cable_across`` (``CableAcross``, persistent)
    A hose lies across the transfer's way, strung between two stands, its top 6-9 mm
    above the lowest point of the carried peg on the learned transfer: a soft contact
    (0.8-1.4 kN/m) that every transfer drags the peg through (10-30 N at the wrist; much
    deeper or stiffer and the drag twists the peg out of the pads), until the robot is
    taught a transfer that goes higher. It stays; each skill execution that touches it
    logs one entry.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pybullet

from .scene import AssemblyScene
from .task import AssemblyConfig, transfer_height

#: world-time comparisons' tolerance (s)
EPS = 1e-9


@dataclass
class Happened:
    """An anomaly that happened: its ``label``, ``onset`` (world time, s), the skill
    running then (and which execution of it), and its parameters."""

    label: str
    onset: float
    skill: str
    execution: int
    params: dict[str, Any] = field(default_factory=dict)


class Effect:
    """One anomaly's physics. ``start`` is called once it is due (False: not possible
    now, tried again next period) and does the period it starts in; then ``step`` once
    per later period while it returns True."""

    label = ""

    def start(self, run: "AssemblyAnomalies") -> bool:
        raise NotImplementedError

    def step(self, run: "AssemblyAnomalies") -> bool:
        return False

    def skill_ended(self, run: "AssemblyAnomalies") -> None:
        """The skill the effect started in has ended."""

    def draw(self, name: str, rng: np.random.Generator, low: float, high: float) -> float:
        """``self.<name>`` if set, else a uniform draw in [low, high] (kept)."""
        value = getattr(self, name)
        if value is None:
            value = float(rng.uniform(low, high))
            setattr(self, name, value)
        return float(value)


@dataclass
class Planned:
    """``effect`` to start ``at`` s into ``skill`` (its ``execution``-th run, 0-based;
    None: the first one it can start in)."""

    effect: Effect
    skill: str
    at: float = 0.0
    execution: int | None = None


@dataclass
class HumanPush(Effect):
    """human_collision: a half-sine push on an arm link (see the module)."""

    peak: float | None = None  # N
    duration: float | None = None  # s
    azimuth: float | None = None  # rad
    link: str | None = None
    links: tuple[str, ...] = ("panda_link4", "panda_link5", "panda_link6", "panda_link7", "panda_hand")
    label = "human_collision"

    def start(self, run: "AssemblyAnomalies") -> bool:
        rng = run.rng
        self.draw("peak", rng, 20.0, 60.0)
        self.draw("duration", rng, 0.1, 0.4)
        self.draw("azimuth", rng, 0.0, 2 * math.pi)
        if self.link is None:
            self.link = str(self.links[int(rng.integers(len(self.links)))])
        self.link_index = run.robot.link_index(self.link)
        self.began = run.world.time
        run.happened(self, self.began, peak=self.peak, duration=self.duration, azimuth=self.azimuth,
                     link=self.link)
        self.step(run)
        return True

    def step(self, run: "AssemblyAnomalies") -> bool:
        elapsed = run.world.time - self.began
        assert self.duration is not None and self.peak is not None and self.azimuth is not None
        if elapsed >= self.duration - EPS:
            return False
        # the force over this period: the half sine at its middle
        magnitude = self.peak * math.sin(math.pi * min(1.0, (elapsed + 0.5 * run.world.control_period) / self.duration))
        force = magnitude * np.array([math.cos(self.azimuth), math.sin(self.azimuth), 0.0])
        run.world.apply_force(run.robot.body_id, self.link_index, force, run.world.control_period)
        return True


@dataclass
class ToolInTheWay(Effect):
    """tool_collision: a static box in the moving hand's way (see the module)."""

    gap: float | None = None  # m between the hand (or peg) and the tool when it appears
    overlap: float | None = None  # m, the tool's top above the hand's lowest point
    linger: float | None = None  # s after the first contact until it is taken away
    mass: float | None = None  # kg; 0: static (screwed down, or too heavy to move)
    static_probability: float = 0.3
    size: float = 0.03  # m, its footprint's side
    min_speed: float = 0.05  # m/s: a hand slower than this is not going anywhere
    label = "tool_collision"

    def start(self, run: "AssemblyAnomalies") -> bool:
        rng = run.rng
        c = run.world.client
        state = c.getLinkState(run.robot.body_id, run.tcp_link, computeLinkVelocity=1, computeForwardKinematics=1)
        tcp, velocity = np.asarray(state[4]), np.asarray(state[6])
        speed = float(np.linalg.norm(velocity[:2]))
        if speed < self.min_speed:
            return False
        ahead = np.array([velocity[0] / speed, velocity[1] / speed, 0.0])
        gap = self.draw("gap", rng, 0.01, 0.03)
        overlap = self.draw("overlap", rng, 0.01, 0.03)
        self.draw("linger", rng, 0.3, 0.8)
        if self.mass is None:
            self.mass = 0.0 if rng.random() < self.static_probability else float(rng.uniform(0.5, 3.0))
        low, lead = math.inf, 0.0
        for body, link in run.hand_parts():
            lo, hi = (np.asarray(v) for v in (c.getAABB(body, link)))
            low = min(low, float(lo[2]))
            corners = np.array([[x, y] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])
            lead = max(lead, float(np.max((corners - tcp[:2]) @ ahead[:2])))
        top = low + overlap
        half = [self.size / 2, self.size / 2, top / 2]
        centre = tcp + ahead * (lead + gap + self.size / 2)
        centre[2] = top / 2 + 1e-4
        orientation = c.getQuaternionFromEuler([0.0, 0.0, math.atan2(ahead[1], ahead[0])])
        shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        for body in run.scene.bodies():
            if c.getClosestPoints(bodyA=-1, bodyB=body, distance=0.0, collisionShapeA=shape,
                                  collisionShapePositionA=centre.tolist(),
                                  collisionShapeOrientationA=orientation):
                return False  # a part is where the tool would stand: try again next period
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.3, 0.35, 1.0])
        self.body: int | None = c.createMultiBody(self.mass, shape, visual, centre.tolist(), orientation)
        c.changeDynamics(self.body, -1, lateralFriction=0.5)
        self.contact: float | None = None
        self.params = dict(position=centre.tolist(), height=top, gap=gap, overlap=overlap, mass=self.mass)
        self.spawned = run.world.time
        return True

    def step(self, run: "AssemblyAnomalies") -> bool:
        if self.body is None:
            return False
        now = run.world.time
        if self.contact is None:
            if run.touches_hand(self.body):
                self.contact = now - run.world.control_period  # touched in the last period
                run.happened(self, self.contact, **self.params)
            elif now - self.spawned > 2.0:
                self._take_away(run)
                run.skip(self, "the hand never reached the tool")
                return False
            return True
        assert self.linger is not None
        if now - self.contact >= self.linger:
            self._take_away(run)
            return False
        return True

    def skill_ended(self, run: "AssemblyAnomalies") -> None:
        if self.contact is not None:
            self._take_away(run)

    def _take_away(self, run: "AssemblyAnomalies") -> None:
        if self.body is not None:
            run.world.remove_body(self.body)
            self.body = None


@dataclass
class PegSlip(Effect):
    """peg_slip: the carried peg's friction fails (see the module)."""

    relative: float | None = None  # the friction left, as a share of what holds the peg
    timeout: float = 2.0  # s: the peg gets its friction back
    label = "peg_slip"

    def start(self, run: "AssemblyAnomalies") -> bool:
        scene = run.scene
        if not run.carrying():
            return False
        c = run.world.client
        assert scene.peg_id is not None
        grip = run.grip_force()
        finger = c.getDynamicsInfo(run.robot.body_id, scene.finger_links[0])[1]
        holds = scene.peg_spec.mass * run.world.config.gravity / max(2.0 * grip * finger, 1e-6)  # Coulomb, two pads
        relative = self.draw("relative", run.rng, 0.1, 0.4)
        self.before = float(c.getDynamicsInfo(scene.peg_id, -1)[1])
        # friction anchors (the pads' and the peg's) keep a sticking contact where it was
        # made: let go
        for link in scene.finger_links:
            c.changeDynamics(run.robot.body_id, link, frictionAnchor=0)
        c.changeDynamics(scene.peg_id, -1, lateralFriction=relative * holds, frictionAnchor=0)
        # a contact point keeps the friction it was made with while it persists: the pads
        # let go of the peg for one period, so that their contacts are made afresh
        self._pads_touch(run, False)
        self.regrip = True
        self.began = run.world.time
        self.left: float | None = None
        run.happened(self, self.began, grip_force=grip, friction_before=self.before,
                     friction_after=relative * holds, holding_friction=holds)
        return True

    def _pads_touch(self, run: "AssemblyAnomalies", enable: bool) -> None:
        for link in run.scene.finger_links:
            run.world.client.setCollisionFilterPair(run.robot.body_id, run.scene.peg_id, link, -1, int(enable))

    def step(self, run: "AssemblyAnomalies") -> bool:
        now = run.world.time
        scene = run.scene
        if scene.peg_id is None:
            return self._restore(run)
        if self.regrip:  # (the last period's contacts are without the pads)
            self._pads_touch(run, True)
            self.regrip = False
            return True
        if self.left is None and not run.touches_fingers(scene.peg_id):
            self.left = now
        if (self.left is not None and now - self.left >= 0.1) or now - self.began > self.timeout:
            return self._restore(run)
        return True

    def _restore(self, run: "AssemblyAnomalies") -> bool:
        c = run.world.client
        if run.scene.peg_id is not None:
            c.changeDynamics(run.scene.peg_id, -1, lateralFriction=self.before, frictionAnchor=1)
        for link in run.scene.finger_links:
            c.changeDynamics(run.robot.body_id, link, frictionAnchor=1)
        return False


@dataclass
class MissingPeg(Effect):
    """no_object: the peg is taken out of the holder before the grasp (see the module)."""

    label = "no_object"

    def start(self, run: "AssemblyAnomalies") -> bool:
        scene = run.scene
        if not scene.peg_in_holder() or run.touches_hand(scene.peg_id):
            return False
        c = run.world.client
        assert scene.peg_id is not None
        spec = scene.peg_spec
        self.where = c.getBasePositionAndOrientation(scene.peg_id)
        # the peg's place as a bare shape: the scene is as without it
        self.shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[spec.width / 2, spec.width / 2,
                                                                             spec.height / 2])
        scene.remove_peg()
        self.removed = run.world.time
        self.removed_in = run.current_skill
        return True

    def step(self, run: "AssemblyAnomalies") -> bool:
        c = run.world.client
        for link in run.scene.finger_links:
            if c.getClosestPoints(bodyA=-1, bodyB=run.robot.body_id, distance=0.0, linkIndexB=link,
                                  collisionShapeA=self.shape, collisionShapePositionA=self.where[0],
                                  collisionShapeOrientationA=self.where[1]):
                # a finger got where the peg's side was in the last period's physics
                run.happened(self, run.world.time - run.world.control_period, removed_at=self.removed,
                             removed_in=self.removed_in)
                return False
        return True


@dataclass
class Jam(Effect):
    """jam: the fixture is knocked out of place while the peg is carried (see the module)."""

    distance: float | None = None  # m
    #: rad, of the shift in the table's plane: within ``spread`` of the fingers' closing
    #: axis (either way), where the grasp holds the peg stiffly; knocked the other way,
    #: the peg pressed on the rim slides across the pads into the hole
    direction: float | None = None
    spread: float = 0.3
    label = "jam"

    def start(self, run: "AssemblyAnomalies") -> bool:
        rng = run.rng
        distance = self.draw("distance", rng, 0.008, 0.012)
        # the top-down grasp of yaw 0 closes the fingers along y
        closing = run.scene.layout.grasp_yaw + math.pi / 2 + (math.pi if rng.random() < 0.5 else 0.0)
        direction = self.draw("direction", rng, closing - self.spread, closing + self.spread)
        run.scene.shift_fixture(distance * math.cos(direction), distance * math.sin(direction))
        self.shifted = run.world.time
        self.params = dict(distance=distance, direction=direction, shifted_at=self.shifted,
                           shifted_in=run.current_skill)
        return True

    def step(self, run: "AssemblyAnomalies") -> bool:
        peg = run.scene.peg_id
        if peg is None:
            return False
        c = run.world.client
        if c.getContactPoints(bodyA=peg, bodyB=run.scene.fixture_id):
            run.happened(self, run.world.time - run.world.control_period, **self.params)
            return False
        return True


@dataclass
class CableAcross(Effect):
    """cable_across: a soft hose across the transfer's way, which stays (see the module)."""

    penetration: float | None = None  # m, its top above the carried peg's lowest point
    stiffness: float | None = None  # N/m
    radius: float = 0.01  # m
    length: float = 0.3  # m, along x
    damping_ratio: float = 1.0
    config: AssemblyConfig = field(default_factory=AssemblyConfig)
    label = "cable_across"

    def start(self, run: "AssemblyAnomalies") -> bool:
        c = run.world.client
        scene = run.scene
        rng = run.rng
        penetration = self.draw("penetration", rng, 0.006, 0.009)
        stiffness = self.draw("stiffness", rng, 800.0, 1400.0)
        poses = scene.poses
        bottom = transfer_height(poses, self.config) - (scene.peg_spec.height - scene.layout.grasp_depth)
        top = bottom + penetration
        y = 0.5 * (float(poses.extracted.position[1]) + float(poses.mouth.position[1]))
        x = 0.5 * (float(poses.extracted.position[0]) + float(poses.mouth.position[0]))
        along_x = c.getQuaternionFromEuler([0.0, math.pi / 2, 0.0])
        shape = c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=self.radius, height=self.length)
        visual = c.createVisualShape(pybullet.GEOM_CYLINDER, radius=self.radius, length=self.length,
                                     rgbaColor=[0.15, 0.5, 0.2, 1.0])
        self.body = c.createMultiBody(0.0, shape, visual, [x, y, top - self.radius], along_x)
        mass = scene.peg_spec.mass
        c.changeDynamics(self.body, -1, lateralFriction=0.6, contactStiffness=stiffness,
                         contactDamping=2 * self.damping_ratio * math.sqrt(stiffness * mass))
        self.params = dict(top=top, y=y, penetration=penetration, stiffness=stiffness, transfer_bottom=bottom)
        self.execution = -1
        run.events.append(("cable_laid", run.world.time, dict(self.params)))
        return True

    def step(self, run: "AssemblyAnomalies") -> bool:
        if run.execution != self.execution and run.current_skill and run.touches_hand(self.body):
            self.execution = run.execution  # one entry per skill execution that touches it
            run.happened(self, run.world.time - run.world.control_period, **self.params)
        return True  # it stays


#: the effect of each label, made with its default ranges
EFFECTS: dict[str, Callable[[], Effect]] = {
    "human_collision": HumanPush, "tool_collision": ToolInTheWay, "peg_slip": PegSlip,
    "no_object": MissingPeg, "jam": Jam, "cable_across": CableAcross,
}


@dataclass
class RandomAnomalies:
    """Random anomalies: at the start of each skill execution, with probability
    ``rate``, one of the ``labels`` allowed in that skill (``skills[label]``), at a
    uniform fraction of the skill's duration within the label's ``windows``. Each
    execution draws the same amount from ``rng``, so a seed gives one schedule."""

    rng: np.random.Generator
    rate: float
    labels: tuple[str, ...]
    skills: Mapping[str, tuple[str, ...]]
    windows: Mapping[str, tuple[float, float]]
    durations: Mapping[str, float]

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate <= 1.0:
            raise ValueError(f"the anomaly rate is a probability per skill execution, got {self.rate}")
        unknown = [label for label in self.labels if label not in EFFECTS or label not in self.skills]
        if unknown:
            raise ValueError(f"unknown anomaly labels {unknown}: known {sorted(EFFECTS)}")

    def draw(self, skill: str) -> Planned | None:
        u, pick, where = self.rng.random(3)
        options = [label for label in self.labels if skill in self.skills[label]]
        if u >= self.rate or not options:
            return None
        label = options[min(int(pick * len(options)), len(options) - 1)]
        low, high = self.windows.get(label, (0.0, 1.0))
        return Planned(EFFECTS[label](), skill, at=(low + where * (high - low)) * self.durations[skill])


class AssemblyAnomalies:
    """Starts ``plan``'s effects in ``robot``'s world, and those ``schedule`` draws at
    each skill start (a step hook, added on construction; ``remove()`` takes it out).
    ``log``: what happened; ``skipped``: (effect label, reason) of what never could;
    ``events``: other changes (a cable laid). ``rng``: the effects' draws (default: the
    world's "assembly_anomalies" stream)."""

    def __init__(self, robot: Any, scene: AssemblyScene, plan: Sequence[Planned] = (),
                 rng: np.random.Generator | None = None, schedule: RandomAnomalies | None = None) -> None:
        self.robot = robot
        self.scene = scene
        self.world = robot.world
        self.rng = rng if rng is not None else self.world.config.rng("assembly_anomalies")
        self.tcp_link = robot.link_index("panda_grasptarget")
        self.log: list[Happened] = []
        self.skipped: list[tuple[str, str]] = []
        self.events: list[tuple[str, float, dict[str, Any]]] = []
        self.current_skill = ""
        self.execution = -1  # executions of any skill so far
        self.skill_index = -1  # ... of the current skill
        self._counts: dict[str, int] = {}
        self._plans = list(plan)
        self.schedule = schedule
        self._due: list[tuple[Planned, float]] = []
        self._active: list[Effect] = []
        self._original = robot.set_active_skill
        robot.set_active_skill = self._on_skill
        self.world.add_step_hook(self)

    def remove(self) -> None:
        self.world.remove_step_hook(self)
        if self.robot.__dict__.get("set_active_skill") == self._on_skill:
            del self.robot.__dict__["set_active_skill"]

    def inject(self, effect: Effect) -> bool:
        """Start ``effect`` now (False: it cannot start now)."""
        if not effect.start(self):
            return False
        self._active.append(effect)
        return True

    @property
    def busy(self) -> bool:
        """Whether an effect is going on (the cable, which stays, aside)."""
        return any(not isinstance(effect, CableAcross) for effect in self._active)

    # --- skill tracking -------------------------------------------------------------------
    def _on_skill(self, skill: str) -> None:
        self._original(skill)
        if self.current_skill:
            for effect in self._active:
                effect.skill_ended(self)
            for planned, _ in self._due:
                self.skip(planned.effect, f"not possible before {self.current_skill} ended")
            self._due = []
        self.current_skill = str(skill)
        if not skill:
            return
        self.execution += 1
        self.skill_index = self._counts.get(skill, 0)
        self._counts[skill] = self.skill_index + 1
        for planned in list(self._plans):
            if planned.skill == skill and planned.execution in (None, self.skill_index):
                self._plans.remove(planned)
                self._due.append((planned, self.world.time + planned.at))
        drawn = self.schedule.draw(skill) if self.schedule is not None else None
        if drawn is not None:
            self._due.append((drawn, self.world.time + drawn.at))

    def __call__(self, world: Any) -> None:
        now = world.time
        # an effect's start does its first period: it steps from the next one on
        self._active = [effect for effect in self._active if effect.step(self)]
        for item in list(self._due):
            planned, when = item
            # never two at once: a due effect waits while another is going on
            if now >= when - EPS and not self.busy and planned.effect.start(self):
                self._due.remove(item)
                self._active.append(planned.effect)

    # --- for the effects ------------------------------------------------------------------
    def happened(self, effect: Effect, onset: float, **params: Any) -> None:
        self.log.append(Happened(effect.label, float(onset), self.current_skill, self.skill_index, params))

    def skip(self, effect: Effect, reason: str) -> None:
        self.skipped.append((effect.label, reason))

    def hand_parts(self) -> list[tuple[int, int]]:
        """(body, link) of what leads the moving hand: the fingers, the hand, the peg if held."""
        robot = self.robot.body_id
        parts = [(robot, link) for link in (*self.scene.finger_links, self.robot.link_index("panda_hand"))]
        if self.carrying():
            parts.append((self.scene.peg_id, -1))
        return parts

    def touches_fingers(self, body: int) -> bool:
        c = self.world.client
        return any(c.getContactPoints(self.robot.body_id, body, link) for link in self.scene.finger_links)

    def touches_hand(self, body: int | None) -> bool:
        """Whether ``body`` touches the robot or the peg in its fingers."""
        if body is None:
            return False
        c = self.world.client
        if c.getContactPoints(bodyA=body, bodyB=self.robot.body_id):
            return True
        peg = self.scene.peg_id
        return peg is not None and self.carrying() and bool(c.getContactPoints(bodyA=body, bodyB=peg))

    def carrying(self) -> bool:
        """Whether both pads hold the peg."""
        return self.scene.peg_in_fingers()

    def grip_force(self) -> float:
        """The mean normal force (N) of the two pads on the peg."""
        c = self.world.client
        return float(np.mean([sum(p[9] for p in c.getContactPoints(self.robot.body_id, self.scene.peg_id, link))
                              for link in self.scene.finger_links]))
