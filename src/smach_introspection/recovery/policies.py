"""Recovery policies of SPAIR (book 6.5, 6.6).

:class:`ReverseExecutionPolicy` (6.5, eq. 6.2-6.3): after an accidental anomaly of type
F in behaviour B_i, the robot re-enters one of the behaviours executed so far (B_i
included). Which one is a multinomial θ over those candidates, learned from counts
N = (N_1 .. N_K) of successful re-entries: the human's choices while the counts are
few, then the robot's own successful ones. We estimate θ by its posterior mean under a
symmetric Dirichlet(α) prior, θ_k = (N_k + α) / (N + K α) — the book states the
multinomial likelihood (6.3) without an estimator; the prior keeps a candidate that
was never chosen possible and makes θ defined before the first count.

:class:`HumanInteractionPolicy` (6.6): an anomaly that comes back at the same behaviour
after ``max_reverse_attempts`` (2) reverse executions is persistent: stop reversing and
ask for a demonstration. A behaviour that is passed resets its count.

Both are plain data (``to_dict`` / ``from_dict``, JSON) so that the recovery manager
can save them atomically after every change.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .graph import count as _count

FORMAT = "smach_introspection.recovery_policies"
VERSION = 1


class PolicyError(ValueError):
    """A bad argument or a corrupt policy document."""


@dataclass(frozen=True)
class ReverseDecision:
    """``action`` "ask": the human should choose (too few counts; ``behaviour`` is the
    policy's best guess so far); "act": re-enter ``behaviour``. ``probabilities``
    follow ``candidates``; ``counts``: the re-entries counted for this case."""
    action: Literal["ask", "act"]
    behaviour: str
    candidates: tuple[str, ...]
    probabilities: tuple[float, ...]
    counts: int


@dataclass
class ReverseExecutionPolicy:
    """``alpha``: the Dirichlet prior's pseudo-count per candidate; ``min_counts``: ask
    the human until (label, behaviour) has this many counted re-entries."""
    alpha: float = 0.5
    min_counts: int = 3
    #: (label, behaviour) -> {re-entered behaviour: successful re-entries}
    counts: dict[tuple[str, str], dict[str, int]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.alpha) and self.alpha > 0):
            raise PolicyError(f"alpha must be > 0, got {self.alpha!r}")
        if isinstance(self.min_counts, bool) or not isinstance(self.min_counts, int) \
                or self.min_counts < 0:
            raise PolicyError(f"min_counts must be an integer >= 0, got {self.min_counts!r}")

    def probabilities(self, label: str, behaviour: str, candidates: Sequence[str]) -> np.ndarray:
        """θ over ``candidates`` for anomaly ``label`` in ``behaviour`` (eq. 6.3, posterior
        mean)."""
        candidates = _candidates(candidates, behaviour)
        seen = self.counts.get((label, behaviour), {})
        weights = np.array([seen.get(c, 0) + self.alpha for c in candidates], dtype=float)
        return weights / weights.sum()

    def decide(self, label: str, behaviour: str, candidates: Sequence[str]) -> ReverseDecision:
        """Ask while there are fewer than ``min_counts`` counts, else act on the most
        probable candidate (ties: the latest one, the cheapest to redo)."""
        candidates = _candidates(candidates, behaviour)
        p = self.probabilities(label, behaviour, candidates)
        best = len(candidates) - 1 - int(np.argmax(p[::-1]))
        total = sum(self.counts.get((label, behaviour), {}).values())
        return ReverseDecision("ask" if total < self.min_counts else "act", candidates[best],
                               candidates, tuple(float(x) for x in p), total)

    def learn(self, label: str, behaviour: str, reentered: str) -> None:
        """Count one successful re-entry of ``reentered`` after ``label`` in ``behaviour``
        (the human's choice, or the robot's that worked)."""
        if not label or not behaviour or not reentered:
            raise PolicyError("learn needs a label, a behaviour and the re-entered behaviour")
        row = self.counts.setdefault((label, behaviour), {})
        row[reentered] = row.get(reentered, 0) + 1

    def table(self) -> list[dict[str, Any]]:
        """The learned distribution, like the book's Table 6.1: one row per (label,
        behaviour), its counts, and θ over the behaviours counted there plus the
        behaviour itself."""
        rows = []
        for (label, behaviour), seen in sorted(self.counts.items()):
            names = _candidates(sorted(seen), behaviour)
            p = self.probabilities(label, behaviour, names)
            rows.append({"label": label, "behaviour": behaviour, "counts": dict(seen),
                         "probabilities": dict(zip(names, p.round(4).tolist()))})
        return rows

    def to_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha, "min_counts": self.min_counts,
                "counts": [[label, b, dict(seen)] for (label, b), seen in self.counts.items()]}

    @classmethod
    def from_dict(cls, data: Any) -> "ReverseExecutionPolicy":
        try:
            counts = {}
            for label, behaviour, seen in data["counts"]:
                if not isinstance(seen, dict):
                    raise TypeError("counts rows hold {behaviour: count}")
                counts[(str(label), str(behaviour))] = {str(k): _count(v) for k, v in seen.items()}
            return cls(float(data["alpha"]), _count(data["min_counts"]), counts)
        except (KeyError, TypeError, ValueError) as error:
            raise PolicyError(f"reverse policy: malformed ({type(error).__name__}: {error})") from None


@dataclass
class HumanInteractionPolicy:
    """Counts the reverse executions tried for (label, behaviour) since the behaviour
    was last passed; at ``max_reverse_attempts`` the next recurrence asks for a
    demonstration."""
    max_reverse_attempts: int = 2
    attempts: dict[tuple[str, str], int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.max_reverse_attempts, bool) or not isinstance(self.max_reverse_attempts, int) \
                or self.max_reverse_attempts < 1:
            raise PolicyError(f"max_reverse_attempts must be an integer >= 1, got "
                              f"{self.max_reverse_attempts!r}")

    def needs_demonstration(self, label: str, behaviour: str) -> bool:
        """Whether anomaly ``label``, back again in ``behaviour``, is persistent."""
        return self.attempts.get((label, behaviour), 0) >= self.max_reverse_attempts

    def reversed(self, label: str, behaviour: str) -> int:
        """Count one reverse execution for ``label`` in ``behaviour``; returns the count."""
        key = (label, behaviour)
        self.attempts[key] = self.attempts.get(key, 0) + 1
        return self.attempts[key]

    def passed(self, behaviour: str) -> None:
        """``behaviour`` succeeded: its anomalies start counting afresh."""
        for key in [k for k in self.attempts if k[1] == behaviour]:
            del self.attempts[key]

    def to_dict(self) -> dict[str, Any]:
        return {"max_reverse_attempts": self.max_reverse_attempts,
                "attempts": [[label, b, n] for (label, b), n in self.attempts.items()]}

    @classmethod
    def from_dict(cls, data: Any) -> "HumanInteractionPolicy":
        try:
            attempts = {(str(label), str(b)): _count(n) for label, b, n in data["attempts"]}
            return cls(_count(data["max_reverse_attempts"]), attempts)
        except (KeyError, TypeError, ValueError) as error:
            raise PolicyError(f"human interaction policy: malformed ({type(error).__name__}: "
                              f"{error})") from None


def policies_to_dict(reverse: ReverseExecutionPolicy, human: HumanInteractionPolicy) -> dict[str, Any]:
    return {"format": FORMAT, "version": VERSION, "reverse": reverse.to_dict(),
            "human": human.to_dict()}


def policies_from_dict(data: Any) -> tuple[ReverseExecutionPolicy, HumanInteractionPolicy]:
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PolicyError(f"not a {FORMAT} document")
    if data.get("version") != VERSION:
        raise PolicyError(f"version {data.get('version')!r} is not supported (reads {VERSION})")
    return ReverseExecutionPolicy.from_dict(data.get("reverse")), \
        HumanInteractionPolicy.from_dict(data.get("human"))


def _candidates(candidates: Sequence[str], behaviour: str) -> tuple[str, ...]:
    """The behaviours executed so far, in order, ending with ``behaviour`` (appended if
    missing); duplicates dropped, keeping the first."""
    out = tuple(dict.fromkeys(str(c) for c in candidates))
    if behaviour not in out:
        out = (*out, behaviour)
    return out
