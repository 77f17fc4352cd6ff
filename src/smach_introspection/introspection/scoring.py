"""Scoring detections per execution, by the evaluation protocol of docs/introspection.md:

- a held-out nominal execution (``false_positive`` labels count as nominal) with any flag
  is a false positive, else a true negative;
- an anomalous one is a true positive if a flag falls within +-tolerance s of a labelled
  anomaly time, else a false negative; a flag earlier than (first anomaly - tolerance)
  also counts a false positive.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np


@dataclass(frozen=True)
class DetectionOutcome:
    skill: str
    anomalous: bool
    tp: int = 0
    fp: int = 0
    tn: int = 0
    fn: int = 0
    delay: float | None = None        # first flag in tolerance - anomaly time (s)
    labels: tuple[str, ...] = ()      # the anomaly labels of an anomalous execution


def score_execution(skill: str, times: np.ndarray, flags: np.ndarray,
                    anomaly_times: Sequence[float], tolerance: float,
                    labels: Sequence[str] = ()) -> DetectionOutcome:
    """One execution's outcome from its per-sample flags."""
    flagged = np.asarray(times)[np.asarray(flags, dtype=bool)]
    if not len(anomaly_times):
        return DetectionOutcome(skill, False, fp=int(flagged.size > 0),
                                tn=int(flagged.size == 0))
    onset = min(anomaly_times)
    early = bool(np.any(flagged < onset - tolerance))
    best = None
    for when in sorted(anomaly_times):
        near = flagged[np.abs(flagged - when) <= tolerance]
        if near.size:
            delay = float(near.min() - when)
            best = delay if best is None else min(best, delay, key=abs)
    return DetectionOutcome(skill, True, tp=int(best is not None), fn=int(best is None),
                            fp=int(early), delay=best, labels=tuple(labels))


@dataclass
class DetectionTally:
    tp: int = 0
    fp: int = 0
    tn: int = 0
    fn: int = 0
    delays: list[float] = field(default_factory=list)
    nominal: int = 0
    anomalous: int = 0
    nominal_flagged: int = 0

    def add(self, outcome: DetectionOutcome) -> None:
        self.tp += outcome.tp
        self.fp += outcome.fp
        self.tn += outcome.tn
        self.fn += outcome.fn
        if outcome.anomalous:
            self.anomalous += 1
        else:
            self.nominal += 1
            self.nominal_flagged += outcome.fp
        if outcome.delay is not None:
            self.delays.append(outcome.delay)

    def summary(self) -> dict:
        precision = self.tp / (self.tp + self.fp) if self.tp + self.fp else 0.0
        recall = self.tp / (self.tp + self.fn) if self.tp + self.fn else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        total = self.tp + self.fp + self.tn + self.fn
        return {"tp": self.tp, "fp": self.fp, "tn": self.tn, "fn": self.fn,
                "precision": precision, "recall": recall, "f1": f1,
                "accuracy": (self.tp + self.tn) / total if total else 0.0,
                "mean_detection_delay": float(np.mean(self.delays)) if self.delays else None,
                "nominal_executions": self.nominal, "anomalous_executions": self.anomalous,
                "nominal_flagged_rate": self.nominal_flagged / self.nominal if self.nominal
                else 0.0}


def tally(outcomes: Iterable[DetectionOutcome]) -> dict:
    """Overall and per-skill counts and rates, and the recall per anomaly label."""
    outcomes = list(outcomes)
    overall, per_skill = DetectionTally(), {}
    caught: dict[str, list[int]] = {}
    for outcome in outcomes:
        overall.add(outcome)
        per_skill.setdefault(outcome.skill, DetectionTally()).add(outcome)
        for label in set(outcome.labels):
            caught.setdefault(label, []).append(outcome.tp)
    return {**overall.summary(),
            "per_skill": {s: t.summary() for s, t in sorted(per_skill.items())},
            "recall_per_label": {label: {"executions": len(v), "recall": float(np.mean(v))}
                                 for label, v in sorted(caught.items())}}
