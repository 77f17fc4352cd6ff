"""Per-execution state of the anomaly detectors: what changes from sample to sample of
one execution (the sample index, the samples settled, the run of samples beyond the
threshold, a detector's memory of the previous sample), kept apart from the fitted
thresholds (``detectors``), which never change after ``fit`` and so are shared by every
execution and every thread.

A fitted detector's ``start()`` gives a fresh ``DetectorRun``; ``update`` per sample,
``finish`` once the execution has ended.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .detectors import Detector, EndStateThreshold, LogLikelihoodDerivative

_NAN = float("nan")


class DetectorRun:
    """One execution followed by a fitted detector: ``settle`` ready samples neither
    flag nor count, then a flag after ``patience`` consecutive samples beyond the
    threshold."""

    __slots__ = ("detector", "_signal", "_patience", "_settle", "_beyond", "_index", "_settled")

    def __init__(self, detector: Detector) -> None:
        self.detector = detector
        self._signal = detector.signal_and_threshold
        self._patience = detector.patience
        self._settle = detector.settle
        self.reset()

    def reset(self) -> None:
        """Start the execution over (same as a fresh ``detector.start()``)."""
        self._beyond = 0
        self._index = 0
        self._settled = 0

    def update(self, loglik: float, increment: float, state: int,
               ready: bool = True) -> tuple[bool, float, float]:
        """(flag, signal, threshold) for the next sample of the execution."""
        index = self._index
        self._index = index + 1
        if not ready:
            return False, _NAN, _NAN
        value, threshold = self._signal(index, loglik, increment, state)
        if self._settled < self._settle:
            self._settled += 1
            return False, value, threshold
        self._beyond = self._beyond + 1 if value < threshold else 0
        return self._beyond >= self._patience, value, threshold

    def finish(self) -> tuple[bool, float, float]:
        """(flag, signal, threshold) when the execution has ended; only detectors that
        judge the whole execution (``end_state``) can flag here."""
        return False, _NAN, _NAN


class DerivativeRun(DetectorRun):
    """Remembers the previous ready sample's margin L - F1, whose difference is the
    signal (the first ready sample has none: +inf, never beyond)."""

    __slots__ = ("_previous",)

    def __init__(self, detector: LogLikelihoodDerivative) -> None:
        super().__init__(detector)
        self._signal = self._derivative

    def reset(self) -> None:
        super().reset()
        self._previous: float | None = None

    def _derivative(self, index: int, loglik: float, increment: float,
                    state: int) -> tuple[float, float]:
        detector = self.detector
        margin = loglik - detector.threshold_at(index)
        previous, self._previous = self._previous, margin
        if previous is None:
            return math.inf, detector.derivative_threshold_
        return margin - previous, detector.derivative_threshold_


class EndStateRun(DetectorRun):
    """Remembers the last filtered state: the end state is judged by ``finish``."""

    __slots__ = ("_last",)

    detector: EndStateThreshold

    def reset(self) -> None:
        super().reset()
        self._last = -1

    def update(self, loglik: float, increment: float, state: int,
               ready: bool = True) -> tuple[bool, float, float]:
        self._index += 1
        if not ready:
            return False, _NAN, _NAN
        self._last = int(state)
        return False, self.detector.share(self._last), self.detector.false_alarm

    def finish(self) -> tuple[bool, float, float]:
        if self._last < 0:
            return False, _NAN, _NAN
        share = self.detector.share(self._last)
        return share < self.detector.false_alarm, share, self.detector.false_alarm
