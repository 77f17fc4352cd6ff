"""When anomalies are to happen, and the record of one that did.

``Planned`` names an anomaly for a skill (a time into it, an execution); a
``RandomSchedule`` draws one per skill execution (``random_schedule``);
``InjectedAnomaly`` is the injector's log entry. Plain data and random draws, with no
scene and no task in them: which skills a label may start in, where in them, and which
skills get none while a persistent obstacle stands are the task's (its
``TaskProfile.schedule`` makes a ``RandomSchedule`` with them); the ``AnomalyInjector``
(``anomalies.py``) times them by the task's numbers and the effects (``effects.py``)
make them happen. ``anomalies.py`` re-exports the public names.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .labels import LABELS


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
        if not isinstance(self.label, str) or not self.label:
            raise ValueError(f"Planned.label must be an anomaly label, got {self.label!r}")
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
    the robot's state (``carrying``: the labels that need the hand to carry an object,
    True, or to be empty, False; the others either way), chosen by ``weights`` (equal by
    default), at a uniform fraction of the skill within the label's ``windows``; at most
    ``max_anomalies`` in all (None: no limit). While a persistent obstacle stands, the
    skills in which it is met (``obstacle_skills``) get none, and the ``persistent``
    labels are not drawn again. Each execution draws the same amount from ``rng``, so
    the same seed and the same run give the same schedule."""

    rng: np.random.Generator
    anomaly_rate: float
    labels: tuple[str, ...] = LABELS
    skills: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    windows: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    weights: Mapping[str, float] | None = None
    max_anomalies: int | None = None
    carrying: Mapping[str, bool] = field(default_factory=dict)
    obstacle_skills: tuple[str, ...] = ()
    persistent: tuple[str, ...] = ()
    drawn: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.anomaly_rate <= 1.0:
            raise ValueError(f"anomaly_rate is a probability per skill execution, got {self.anomaly_rate}")
        self.labels = tuple(self.labels)
        for label in self.labels:
            if label not in self.skills or label not in self.windows:
                raise ValueError(f"no skills / window given for label {label!r} (the task's "
                                 f"TaskProfile names them; known: {', '.join(self.skills) or 'none'})")
        if self.weights is not None and any(w < 0 for w in self.weights.values()):
            raise ValueError(f"weights must be >= 0, got {dict(self.weights)}")

    def draw(self, skill: str, execution: int, carrying: bool, obstacle: bool) -> Planned | None:
        """The anomaly of this execution of ``skill``, if any (``obstacle``: whether a
        persistent obstacle stands)."""
        u, pick, where = self.rng.random(3)
        if u >= self.anomaly_rate or (self.max_anomalies is not None and self.drawn >= self.max_anomalies):
            return None
        if obstacle and skill in self.obstacle_skills:
            return None
        options = [label for label in self.labels if skill in self.skills[label]
                   and self.carrying.get(label, carrying) == carrying
                   and not (label in self.persistent and obstacle)]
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
