"""When anomalies are to happen, and the record of one that did.

``Planned`` names an anomaly for a skill (a time into it, an execution); a
``RandomSchedule`` draws one per skill execution (``random_schedule``);
``InjectedAnomaly`` is the injector's log entry. Plain data and random draws, with no
scene in them: the ``AnomalyInjector`` (``anomalies.py``) times them by the task's
numbers and the effects (``effects.py``) make them happen. ``anomalies.py``
re-exports the public names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .labels import (
    HUMAN_COLLISION,
    HUMAN_COLLISION_WITH_OBJECT,
    LABELS,
    NO_OBJECT,
    OBJECT_SLIP,
    TOOL_COLLISION,
    WALL_COLLISION,
    check_label,
)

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
        check_label(self.label)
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
    ``anomaly_rate``, one anomaly of a label allowed in that skill (``skills``) and in
    the robot's state (carrying or not), chosen by ``weights`` (equal by default), at a
    uniform fraction of the skill within the label's ``windows``; at most
    ``max_anomalies`` in all (None: no limit). While the lid is raised, pre_place gets
    none (the lid is hit there). Each execution draws the same amount from ``rng``, so
    the same seed and the same run give the same schedule."""

    rng: np.random.Generator
    anomaly_rate: float
    labels: tuple[str, ...] = LABELS
    skills: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: dict(DEFAULT_SKILLS))
    windows: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_WINDOWS))
    weights: Mapping[str, float] | None = None
    max_anomalies: int | None = None
    drawn: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.anomaly_rate <= 1.0:
            raise ValueError(f"anomaly_rate is a probability per skill execution, got {self.anomaly_rate}")
        self.labels = tuple(self.labels)
        for label in self.labels:
            check_label(label)
            if label not in self.skills or label not in self.windows:
                raise ValueError(f"no skills / window given for label {label!r}")
        if self.weights is not None and any(w < 0 for w in self.weights.values()):
            raise ValueError(f"weights must be >= 0, got {dict(self.weights)}")

    def draw(self, skill: str, execution: int, carrying: bool, wall_raised: bool) -> Planned | None:
        u, pick, where = self.rng.random(3)
        if u >= self.anomaly_rate or (self.max_anomalies is not None and self.drawn >= self.max_anomalies):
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


def random_schedule(rng: np.random.Generator | int, anomaly_rate: float,
                    labels: Sequence[str] = LABELS, **options: Any) -> RandomSchedule:
    """A ``RandomSchedule`` drawing from ``rng`` (a Generator or a seed), with
    probability ``anomaly_rate`` of an anomaly per skill execution, of the ``labels``
    allowed (``options``: the other ``RandomSchedule`` fields)."""
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    return RandomSchedule(rng, anomaly_rate, tuple(labels), **options)
