"""Kinesthetic demonstrations by the simulated human: how a person guides the arm.

``demonstrate`` makes the stream of timestamped poses (``DemoSample``, START ... SAMPLE
... STOP) of the hand guided from a start to a goal at a human pace, with slow wander and
tremor, over obstacles given as axis-aligned boxes (such as a task's persistent
obstacle); ``demo_arrays`` turns such a stream into the arrays a
``CartesianDMP`` is fitted to. ``SimulatedHuman.demonstrate`` (``human.py``) calls it
with its ``HumanConfig`` and its "human_demo" random stream. The path geometry and its
noise are a piece of their own, apart from the human's hand-overs and pushes.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterator, Sequence

import numpy as np

from ..interface import Pose
from .cell import SimCell

from smach_introspection.dmp.interpolation import minimum_jerk, slerp

if TYPE_CHECKING:
    from .human import HumanConfig


class DemoPhase(enum.Enum):
    START = "start"
    SAMPLE = "sample"
    STOP = "stop"


@dataclass(frozen=True)
class DemoSample:
    """One pose of a kinesthetic demonstration, as the arm streams it (``time`` in s)."""

    time: float
    pose: Pose
    phase: DemoPhase


def demo_arrays(samples: Sequence[DemoSample] | Iterator[DemoSample]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times from 0, positions, quaternions) of a demonstration's samples, for
    ``CartesianDMP.fit``."""
    samples = list(samples)
    if not samples:
        raise ValueError("an empty demonstration")
    times = np.array([s.time for s in samples]) - samples[0].time
    return (times, np.array([s.pose.position for s in samples]),
            np.array([s.pose.orientation for s in samples]))


AABB = tuple[np.ndarray, np.ndarray]


def _aabbs(avoid: Any) -> list[AABB]:
    """Obstacles as axis-aligned boxes: None, a (lower, upper) pair, anything with an
    ``aabb`` attribute (an ``effects.Obstacle``), or a sequence of those."""
    if avoid is None:
        return []
    if hasattr(avoid, "aabb"):
        box = avoid.aabb
        return [(np.asarray(box[0], float).reshape(3), np.asarray(box[1], float).reshape(3))]
    if (isinstance(avoid, (tuple, list)) and len(avoid) == 2
            and np.asarray(avoid[0], dtype=object).shape == (3,)
            and np.isscalar(np.asarray(avoid[0], dtype=object)[0])):
        low, high = np.asarray(avoid[0], float), np.asarray(avoid[1], float)
        if np.any(high < low):
            raise ValueError(f"an obstacle's upper corner is below its lower one: {avoid}")
        return [(low, high)]
    out: list[AABB] = []
    for item in avoid:
        out += _aabbs(item)
    return out


#: The hand around its TCP, for clearance checks (m, world axes with the top-down grasp:
#: the hand is 0.21 m long along y, its body starts 0.036 m above the TCP).
_HAND_HALF = np.array([0.04, 0.11, 0.0])
_HAND_BOTTOM = 0.036
_OBJECT_HALF = 0.04


def _clear(points: np.ndarray, boxes: list[AABB], hang: float, margin: float) -> bool:
    """Whether the hand (and an object hanging ``hang`` below its TCP) at each of
    ``points`` stays ``margin`` clear of every box."""
    for low, high in boxes:
        lo, hi = low - margin, high + margin
        # the carried object: a column under the TCP
        o_lo = points - np.array([_OBJECT_HALF, _OBJECT_HALF, hang])
        o_hi = points + np.array([_OBJECT_HALF, _OBJECT_HALF, 0.0])
        # the hand's body
        h_lo = points - _HAND_HALF + np.array([0.0, 0.0, _HAND_BOTTOM])
        h_hi = points + _HAND_HALF + np.array([0.0, 0.0, _HAND_BOTTOM + 0.08])
        for a, b in ((o_lo, o_hi), (h_lo, h_hi)):
            overlap = np.all((a < hi) & (b > lo), axis=1)
            if np.any(overlap):
                return False
    return True


def _rounded_polyline(points: list[np.ndarray], radius: float, step: float = 0.002) -> np.ndarray:
    """Densely sampled polyline through ``points`` with its corners rounded (a quadratic
    Bezier over ``radius`` either side of each inner corner)."""
    pts = [np.asarray(p, float) for p in points]
    out = [pts[0]]
    for i in range(1, len(pts)):
        a, b = pts[i - 1], pts[i]
        if i < len(pts) - 1:
            c = pts[i + 1]
            r = min(radius, 0.45 * np.linalg.norm(b - a), 0.45 * np.linalg.norm(c - b))
            enter = b + (a - b) / max(np.linalg.norm(a - b), 1e-12) * r
            leave = b + (c - b) / max(np.linalg.norm(c - b), 1e-12) * r
        else:
            enter = leave = b
        seg = np.linalg.norm(enter - out[-1])
        n = max(1, int(np.ceil(seg / step)))
        out += [out[-1] + (enter - out[-1]) * k / n for k in range(1, n + 1)]
        if i < len(pts) - 1:
            n = max(2, int(np.ceil(2 * r / step)))
            u = np.linspace(0.0, 1.0, n + 1)[1:, None]
            out += list((1 - u) ** 2 * enter + 2 * u * (1 - u) * b + u ** 2 * leave)
    return np.array(out)


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, band: tuple[float, float],
                  amplitude: float, dims: int, components: int = 4) -> np.ndarray:
    """A sum of random sinusoids in ``band`` (Hz): RMS about ``amplitude`` per axis."""
    out = np.zeros((len(t), dims))
    if amplitude <= 0:
        return out
    for d in range(dims):
        f = rng.uniform(*band, components)
        phase = rng.uniform(0.0, 2 * np.pi, components)
        weight = rng.uniform(0.5, 1.0, components)
        weight *= amplitude * np.sqrt(2.0 / np.sum(weight ** 2))
        out[:, d] = np.sum(weight * np.sin(2 * np.pi * f * t[:, None] + phase), axis=1)
    return out


def _small_rotation(q: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """``q`` turned by the small world-frame rotation ``rotvec`` (first order)."""
    h = 0.5 * rotvec
    x, y, z, w = q
    out = np.array([x + w * h[0] + h[1] * z - h[2] * y,
                    y + w * h[1] + h[2] * x - h[0] * z,
                    z + w * h[2] + h[0] * y - h[1] * x,
                    w - (h[0] * x + h[1] * y + h[2] * z)])
    return out / np.linalg.norm(out)


def demonstrate(cell: SimCell, config: HumanConfig, rng: np.random.Generator, start: Pose,
                goal: Pose, avoid: Any = None, rate_hz: float = 100.0, *, hang: float | None = None,
                t0: float = 0.0) -> Iterator[DemoSample]:
    """Guide the arm from ``start`` to ``goal`` the way a person does in ``cell``, by
    ``config``'s ``demo_*`` numbers and drawing from ``rng``: the samples arrive one by
    one at ``rate_hz`` from ``t0`` (s), the first marked START and the last STOP, the
    hand still for a moment after START and before STOP, moving on a bell-shaped speed
    profile at a human pace (``demo_speed``), with slow wander and 8-12 Hz tremor. With
    ``avoid`` (an axis-aligned box ``(lower, upper)``, anything with an ``aabb`` such as
    an ``effects.Obstacle``, or a list of those) the path rises straight up, goes over
    the obstacles with ``demo_clearance`` to spare for an object hanging ``hang`` m
    under the TCP (default: the scene's tallest object held at the grasp depth) and comes
    straight down onto the goal; without, it is a straight line."""
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    boxes = _aabbs(avoid)
    if hang is None:
        hang = cell.carried_hang()
    p0, p1 = start.position, goal.position
    if boxes:
        margin = float(rng.uniform(*config.demo_clearance))
        cruise = max(max(float(b[1][2]) for b in boxes) + hang + margin, p0[2], p1[2])
        for _ in range(20):
            via = [p0, np.array([p0[0], p0[1], cruise]), np.array([p1[0], p1[1], cruise]), p1]
            path = _rounded_polyline(via, config.demo_corner)
            # the straight rise and fall need not clear (they start and end at the
            # caller's poses); the rest must
            if _clear(path[_away_from(path, p0, p1)], boxes, hang, 0.5 * margin):
                break
            cruise += 0.5 * margin
        else:
            raise RuntimeError(f"demonstrate: found no way over {boxes}")
    else:
        path = _rounded_polyline([p0, p1], config.demo_corner)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(arc[-1])
    speed = float(rng.uniform(*config.demo_speed))
    moving = max(1.0, length / speed)
    rest_a, rest_b = (float(v) for v in rng.uniform(*config.demo_rest, 2))
    total = rest_a + moving + rest_b
    dt = 1.0 / rate_hz
    t = np.arange(0.0, total + 0.5 * dt, dt)
    u = minimum_jerk((t - rest_a) / moving)  # progress 0..1, still at both ends
    s = u * length
    pos = np.column_stack([np.interp(s, arc, path[:, i]) for i in range(3)])
    quats = slerp(start.orientation, goal.orientation, u)
    # the person does not stop exactly on the goal; the deviations grow in and out
    end_error = rng.normal(0.0, config.demo_end_error, 3)
    window = np.sin(np.pi * u)[:, None]
    pos = (pos + window * _smooth_noise(rng, t, (0.2, 0.8), config.demo_wander, 3)
           + u[:, None] * end_error
           + _smooth_noise(rng, t, (8.0, 12.0), config.demo_tremor, 3))
    turn = _smooth_noise(rng, t, (8.0, 12.0), config.demo_tremor_rotation, 3)
    for i in range(len(t)):
        phase = DemoPhase.START if i == 0 else DemoPhase.STOP if i == len(t) - 1 else DemoPhase.SAMPLE
        yield DemoSample(t0 + float(t[i]), Pose(pos[i], _small_rotation(quats[i], turn[i])), phase)


def _away_from(path: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Mask of the path's points that are not on its first rise or last descent (the
    start's and the goal's verticals)."""
    d0 = np.linalg.norm(path[:, :2] - p0[:2], axis=1)
    d1 = np.linalg.norm(path[:, :2] - p1[:2], axis=1)
    return (d0 > 1e-3) & (d1 > 1e-3)
