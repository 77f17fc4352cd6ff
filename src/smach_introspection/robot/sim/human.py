"""The simulated human co-worker of the cell: the one who gets in the robot's way and
teaches it, in any task's scene.

- ``push(...)`` bumps into the arm (or the object it carries): a half-sine force on one
  link, applied by the human's own step hook (``human_collision`` and
  ``human_collision_with_object`` of ``robot.sim.anomalies`` call it);
- ``take_away(body)`` takes an object out of the cell (``no_object``); whoever keeps
  track of the objects (a task's world) hears of it through ``on_take_away``;
- ``demonstrate(start, goal, avoid)`` guides the arm kinesthetically: a stream of
  timestamped poses (``DemoSample``, START ... SAMPLE ... STOP) at a human speed with hand
  tremor, over whatever it is told to avoid (e.g. a task's persistent obstacle); the
  path itself is made in ``demonstration.py``;
- ``choose_reentry(label, behaviour, candidates)`` says which behaviour the robot should
  go back to after an anomaly, drawn from a ``ReentryPreference`` (the task gives its
  own: the default re-enters where the anomaly happened).

What a task's human does besides (handing objects over, in kitting) is the task's: its
world wraps this human (``tasks/kitting/scene.py``).

Each of these draws from its own random stream of the world's seed ("human_push",
"human_demo", "human_reentry"), so using them never changes the rest of the scene: a
run with a push is the nominal run, bit for bit, until the push.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from ..interface import Pose
from . import demonstration
from .cell import SimCell
from .demonstration import DemoSample
from .world import SimWorld

#: Targets of a push: the Panda links from the elbow to the hand, and the carried object.
PUSH_LINKS: tuple[str, ...] = ("panda_link4", "panda_link5", "panda_link6", "panda_link7", "panda_hand")
OBJECT = "object"

#: In ``ReentryPreference`` weights: the behaviour the anomaly happened in.
SAME = "@same"
#: In ``ReentryPreference`` keys: any label / any behaviour.
ANY = "*"


@dataclass(frozen=True)
class HumanConfig:
    """How the human pushes and demonstrates (m, rad, s, N)."""

    # --- pushes (human collisions) ----------------------------------------------------
    push_force: tuple[float, float] = (5.0, 60.0)  # N, peak of the half-sine (uniform)
    push_duration: tuple[float, float] = (0.1, 0.5)  # s, length of the half-sine (uniform)
    push_elevation: float = 0.25  # rad, std of the direction's angle above the horizontal
    push_max_elevation: float = 0.6  # rad, clipped
    push_offset: float = 0.02  # m, uniform ± point of contact around the link's centre of mass
    #: Relative chances of each target (``OBJECT``: the carried object, only when carrying).
    #: (The wrist sensor is between the flange and the hand: it feels pushes on the hand
    #: and the object; pushes on the arm above it show in the joint torques.)
    push_targets: Mapping[str, float] = field(default_factory=lambda: {
        "panda_link4": 0.05, "panda_link5": 0.1, "panda_link6": 0.1, "panda_link7": 0.15,
        "panda_hand": 0.6, OBJECT: 0.3})
    # --- kinesthetic demonstrations ---------------------------------------------------
    demo_speed: tuple[float, float] = (0.15, 0.28)  # m/s, mean speed along the path
    demo_rest: tuple[float, float] = (0.1, 0.3)  # s still after START and before STOP
    demo_clearance: tuple[float, float] = (0.04, 0.07)  # m over an obstacle (uniform)
    demo_corner: float = 0.06  # m, radius the path rounds its corners with
    demo_wander: float = 0.002  # m, slow deviation from the intended path (amplitude)
    demo_tremor: float = 0.0003  # m, physiological tremor (8-12 Hz) amplitude per axis
    demo_tremor_rotation: float = 0.001  # rad
    demo_end_error: float = 0.001  # m, std of where the hand stops around the goal


# --- pushes ----------------------------------------------------------------------------

@dataclass
class HumanPush:
    """One push in progress: a force along ``direction`` (unit, world) on ``link`` of
    ``body`` at ``point`` (the link's centre-of-mass frame), rising and falling as a half
    sine of ``peak`` N over ``duration`` s from ``start`` (world time). ``target`` names
    the link (or ``OBJECT``)."""

    body: int
    link: int
    target: str
    direction: np.ndarray
    peak: float
    duration: float
    start: float
    point: np.ndarray
    _applied_until: float = -1.0

    @property
    def end(self) -> float:
        return self.start + self.duration

    def magnitude(self, t: float) -> float:
        """The push's force (N) at world time ``t``."""
        u = (t - self.start) / self.duration
        return self.peak * math.sin(math.pi * u) if 0.0 <= u <= 1.0 else 0.0

    def params(self) -> dict[str, Any]:
        return {"target": self.target, "link": self.link, "peak_force": self.peak,
                "duration": self.duration, "direction": [float(v) for v in self.direction],
                "point": [float(v) for v in self.point]}

    def apply(self, world: SimWorld) -> bool:
        """Push for the coming control period (once per period, however often called):
        each physics step gets the half sine's value at its middle. False once over."""
        now = world.time
        if now >= self.end - 1e-9:
            return False
        if now < self._applied_until - 1e-9:
            return True
        n = world.substeps
        dt = world.physics_dt
        mags = [self.magnitude(now + (i + 0.5) * dt) for i in range(n)] + [0.0]
        # world forces all start now: a stack of forces ending after 1..n physics steps
        # adds up to mags[i] on step i
        for k in range(n):
            step = mags[k] - mags[k + 1]
            if step != 0.0:
                world.apply_force(self.body, self.link, self.direction * step, (k + 1) * dt,
                                  position=self.point, frame="world")
        self._applied_until = now + world.control_period
        return True


# --- re-entry preference -----------------------------------------------------------------

@dataclass(frozen=True)
class ReentryPreference:
    """Which behaviour the human wants the robot to re-enter after an anomaly:
    ``weights[(label, behaviour)]`` maps candidate behaviours (or ``SAME``, the
    behaviour the anomaly happened in) to relative weights. Keys may use ``ANY`` for
    the label or the behaviour; the most specific key wins ((label, behaviour), then
    (label, ANY), (ANY, behaviour), (ANY, ANY)). Names compare case-insensitively, so
    "carry" matches the state "CARRY"."""

    weights: Mapping[tuple[str, str], Mapping[str, float]] = field(
        default_factory=lambda: {(ANY, ANY): {SAME: 1.0}})

    def __post_init__(self) -> None:
        for key, table in self.weights.items():
            if not (isinstance(key, tuple) and len(key) == 2):
                raise ValueError(f"ReentryPreference keys are (label, behaviour) pairs, got {key!r}")
            if any((not math.isfinite(w)) or w < 0 for w in table.values()):
                raise ValueError(f"weights must be finite and >= 0, got {dict(table)} for {key}")

    def lookup(self, label: str, behaviour: str) -> Mapping[str, float]:
        table = {(str(k[0]).lower(), str(k[1]).lower()): v for k, v in self.weights.items()}
        label, behaviour = label.lower(), behaviour.lower()
        for key in ((label, behaviour), (label, ANY), (ANY, behaviour), (ANY, ANY)):
            if key in table:
                return table[key]
        return {SAME: 1.0}

    def distribution(self, label: str, behaviour: str, candidates: Sequence[str]) -> dict[str, float]:
        """Probabilities over ``candidates`` (the weights of the ones named, normalised;
        uniform if none of them has a weight)."""
        if not candidates:
            raise ValueError("choose_reentry needs at least one candidate")
        weights = dict.fromkeys(candidates, 0.0)
        by_name = {c.lower(): c for c in candidates}
        for name, weight in self.lookup(label, behaviour).items():
            key = behaviour.lower() if name == SAME else name.lower()
            if key in by_name:
                weights[by_name[key]] += float(weight)
        total = sum(weights.values())
        if total <= 0:
            return {c: 1.0 / len(candidates) for c in candidates}
        return {c: w / total for c, w in weights.items()}


# --- the human -----------------------------------------------------------------------------

class SimulatedHuman:
    """Bumps into the robot, takes objects away, demonstrates motions and says where to
    resume after an anomaly, in ``cell``."""

    def __init__(self, cell: SimCell, config: HumanConfig | None = None, *,
                 reentry: ReentryPreference | None = None) -> None:
        self.cell = cell
        self.config = config or HumanConfig()
        seeds = cell.world.config
        self.push_rng = seeds.rng("human_push")
        self.demo_rng = seeds.rng("human_demo")
        self.reentry_rng = seeds.rng("human_reentry")
        self.reentry = reentry or ReentryPreference()
        #: names of the objects the human took away, in order
        self.taken_away: list[str] = []
        #: called with (name, body) of each object taken away, before it is removed
        self.on_take_away: list[Callable[[str, int], object]] = []
        #: every push the human made (``HumanPush``), in order
        self.pushes: list[HumanPush] = []
        self._active_pushes: list[HumanPush] = []
        self._hooked = False

    # -- taking an object away --------------------------------------------------------------
    def take_away(self, body: int) -> str:
        """Take the object ``body`` out of the cell; its name."""
        if body not in self.cell.objects:
            raise ValueError(f"body {body} is not one of the cell's objects")
        name = self.cell.objects[body].name
        for listener in self.on_take_away:
            listener(name, body)
        self.cell.remove_object(body)
        self.taken_away.append(name)
        return name

    # -- pushing the arm ----------------------------------------------------------------------
    def push(self, *, carried: int | None = None, target: str | None = None,
             peak_force: float | None = None, duration: float | None = None,
             direction: Sequence[float] | None = None, point: Sequence[float] | None = None,
             rng: np.random.Generator | None = None) -> HumanPush:
        """Bump into the arm now: a half-sine push on a link between the elbow and the
        hand (or on ``carried``, the object in the hand, if given). Anything not given is
        drawn from ``HumanConfig`` (``rng``: the human's "human_push" stream): the target
        by ``push_targets``, the peak force and duration uniformly in ``push_force`` and
        ``push_duration``, the direction at a uniform azimuth and a small elevation
        (mostly horizontal), the point within ``push_offset`` of the link's centre of
        mass. Returns the push (it is applied by the human's step hook until it ends)."""
        cfg = self.config
        rng = rng if rng is not None else self.push_rng
        world = self.cell.world
        if target is None:
            names = [n for n in cfg.push_targets if n != OBJECT or carried is not None]
            weights = np.array([cfg.push_targets[n] for n in names], float)
            target = str(names[int(rng.choice(len(names), p=weights / weights.sum()))])
        if target == OBJECT:
            if carried is None:
                raise ValueError("push target 'object' needs the carried object's body")
            body, link = carried, -1
        else:
            body, link = self.cell.robot_id, _link_index(world, self.cell.robot_id, target)
        peak = float(rng.uniform(*cfg.push_force)) if peak_force is None else float(peak_force)
        length = float(rng.uniform(*cfg.push_duration)) if duration is None else float(duration)
        if direction is None:
            azimuth = rng.uniform(0.0, 2 * np.pi)
            elevation = float(np.clip(rng.normal(0.0, cfg.push_elevation),
                                      -cfg.push_max_elevation, cfg.push_max_elevation))
            unit = np.array([np.cos(azimuth) * np.cos(elevation),
                             np.sin(azimuth) * np.cos(elevation), np.sin(elevation)])
        else:
            unit = np.asarray(direction, float).reshape(3)
            norm = float(np.linalg.norm(unit))
            if not norm > 0:
                raise ValueError(f"push direction must be non-zero, got {direction}")
            unit = unit / norm
        if point is None:
            where = rng.uniform(-cfg.push_offset, cfg.push_offset, 3)
        else:
            where = np.asarray(point, float).reshape(3)
        if not (peak >= 0 and length > 0 and math.isfinite(peak) and math.isfinite(length)):
            raise ValueError(f"push peak force must be >= 0 and duration > 0, got {peak}, {length}")
        push = HumanPush(body, link, target, unit, peak, length, world.time, where)
        self.pushes.append(push)
        self._active_pushes.append(push)
        if not self._hooked:
            world.add_step_hook(self._apply_pushes)
            self._hooked = True
        push.apply(world)
        return push

    def _apply_pushes(self, world: SimWorld) -> None:
        if self._active_pushes:
            self._active_pushes = [p for p in self._active_pushes
                                   if p.body in self._live_bodies() and p.apply(world)]

    def _live_bodies(self) -> set[int]:
        return {self.cell.robot_id, *self.cell.objects}

    @property
    def pushing(self) -> bool:
        """Whether a push is still going on."""
        now = self.cell.world.time
        return any(now < p.end - 1e-9 for p in self._active_pushes)

    # -- kinesthetic demonstration ----------------------------------------------------------
    def demonstrate(self, start: Pose, goal: Pose, avoid: Any = None, rate_hz: float = 100.0,
                    *, hang: float | None = None, t0: float = 0.0) -> Iterator[DemoSample]:
        """Guide the arm from ``start`` to ``goal`` kinesthetically, over ``avoid``:
        ``demonstration.demonstrate`` in this human's cell, with its ``HumanConfig`` and
        its "human_demo" stream (the samples arrive one by one, START ... STOP)."""
        return demonstration.demonstrate(self.cell, self.config, self.demo_rng, start, goal, avoid,
                                         rate_hz, hang=hang, t0=t0)

    # -- re-entry -------------------------------------------------------------------------------
    def choose_reentry(self, label: str, behaviour: str, candidates: list[str]) -> str:
        """The behaviour (one of ``candidates``) the robot should re-enter after
        ``label`` happened in ``behaviour``: drawn from ``self.reentry``'s weights with
        the human's "human_reentry" stream."""
        probabilities = self.reentry.distribution(label, behaviour, list(candidates))
        names = list(probabilities)
        p = np.array([probabilities[n] for n in names])
        return names[int(self.reentry_rng.choice(len(names), p=p))]


def _link_index(world: SimWorld, body: int, name: str) -> int:
    c = world.client
    for j in range(c.getNumJoints(body)):
        if c.getJointInfo(body, j)[12].decode() == name:
            return j
    raise KeyError(f"no link {name!r} on body {body}")
