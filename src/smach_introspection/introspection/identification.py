"""Which skill is running: every skill model follows the same samples (one FilterBank
step per sample) and the best one wins —

- ``method="loglik"`` (book eq. 3.10): the largest cumulative log-likelihood L_t;
- ``method="gradient"`` (book eq. 4.22): the largest increment dL_t, optionally smoothed
  by an exponential moving average (``smoothing`` in (0, 1); 0 = the book's raw
  increment), which reacts faster after a skill change than L_t that carries the past.

The models must share one feature space (one scaler for all skills): log-likelihoods
under different scalings are densities of different variables and cannot be compared.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from smach_introspection.models.base import HMMBase
from smach_introspection.models.online import FilterBank

METHODS = ("loglik", "gradient")


class SkillIdentifier:
    def __init__(self, models: Mapping[str, HMMBase], method: str = "loglik",
                 smoothing: float = 0.0):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not 0.0 <= smoothing < 1.0:
            raise ValueError(f"smoothing must be in [0, 1), got {smoothing}")
        self.bank = FilterBank(dict(models))
        self.skills = list(self.bank.names)
        self.method = method
        self.smoothing = smoothing
        self._average = np.zeros(len(self.skills))
        self._seen = 0

    def reset(self) -> None:
        self.bank.reset()
        self._average[:] = 0.0
        self._seen = 0

    def step(self, sample) -> str | None:
        """The identified skill after this sample (None until some model is ready)."""
        increments = self.bank.step(sample)
        ready = self.bank.ready
        if not ready.any():
            return None
        if self.method == "loglik":
            scores = self.bank.loglik
        else:
            if self._seen == 0 or self.smoothing == 0.0:
                self._average[:] = increments
            else:
                self._average = self.smoothing * self._average + (1 - self.smoothing) * increments
            self._seen += 1
            scores = self._average
        return self.skills[int(np.argmax(np.where(ready, scores, -np.inf)))]

    def identify(self, sequence: np.ndarray) -> list[str | None]:
        """Offline: the identified skill after every sample of one execution."""
        self.reset()
        out = [self.step(sample) for sample in sequence]
        self.reset()
        return out


@dataclass(frozen=True)
class IdentificationResult:
    skill: str
    final: str | None          # identified at the last sample
    sample_accuracy: float     # fraction of samples identified correctly
    reaction: float            # % of the duration before the identification is right for good

    @property
    def correct(self) -> bool:
        return self.final == self.skill


def score_identification(skill: str, identified: Sequence[str | None]) -> IdentificationResult:
    """Book Table 4.2's measures for one execution of ``skill``."""
    right = np.array([name == skill for name in identified])
    if not len(right):
        raise ValueError("no samples to score")
    wrong = np.flatnonzero(~right)
    settled = 0 if not wrong.size else int(wrong[-1]) + 1   # first index right for good
    return IdentificationResult(skill, identified[-1], float(right.mean()),
                                100.0 * settled / len(right))


def summarise(results: Sequence[IdentificationResult]) -> dict:
    """Overall and per-skill accuracy (final identification) and mean reaction time, and
    the confusion of the final identifications (true skill -> identified -> count; None
    is "no model ready")."""
    def block(items):
        return {"executions": len(items),
                "accuracy": float(np.mean([r.correct for r in items])),
                "sample_accuracy": float(np.mean([r.sample_accuracy for r in items])),
                "reaction_percent": float(np.mean([r.reaction for r in items]))}
    skills = sorted({r.skill for r in results})
    confusion: dict[str, dict[str, int]] = {s: {} for s in skills}
    for r in results:
        row = confusion[r.skill]
        row[str(r.final)] = row.get(str(r.final), 0) + 1
    return {**block(list(results)),
            "per_skill": {s: block([r for r in results if r.skill == s]) for s in skills},
            "confusion": {s: dict(sorted(row.items())) for s, row in confusion.items()}}
