"""Anomaly detectors that follow a skill model's online filter, one sample at a time.

Each is fitted on the filter traces of nominal executions of the skill (ideally traces
of executions the model was *not* trained on: see ``introspector.py``) and then, per
sample, compares one signal with a threshold, in constant time and memory:

- ``LogLikelihoodThreshold`` (book eq. 4.3): the cumulative log-likelihood L_t against
  F1(t) = mu(L_t) - c sigma(L_t) over the nominal traces at the same sample index.
- ``LogLikelihoodDerivative`` (book eq. 4.4): the derivative of the margin L_t - F1(t).
  The book writes d|L - F1|/dt; the sign matters (the margin shrinks when an anomaly
  starts and grows again once L is below F1), so the signed derivative is compared with
  the nominal rule below.
- ``GradientThreshold`` (book eq. 4.23): the increment dL_t = L_t - L_{t-1} against
  dL_min - dL_range / 2 over all nominal samples.
- ``HiddenStateThreshold`` (book eq. 4.47-4.48): the same rule per filtered state z_t =
  argmax p(z_t | y_1..t), rho(z) = L_min(z) - L_range(z) / 2. The book groups "the
  log-likelihoods" by state without saying which; the cumulative L grows with time and
  cannot share one threshold per state, so the per-sample increment is used.

A ``patience`` of n flags only after n consecutive samples beyond the threshold (1 = the
book's rule).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

DETECTORS: dict[str, type["Detector"]] = {}


@dataclass(frozen=True)
class Trace:
    """What the online filter gave on one execution: L_t, dL_t and argmax z_t per sample
    (NaN / -1 while the model waits for its first r samples)."""
    loglik: np.ndarray
    increment: np.ndarray
    state: np.ndarray

    @classmethod
    def of(cls, model, sequence: np.ndarray) -> "Trace":
        """Run ``model``'s online filter over ``sequence`` (exactly what runs live)."""
        online = model.online_filter()
        n = len(sequence)
        loglik, increment = np.full(n, np.nan), np.full(n, np.nan)
        state = np.full(n, -1, dtype=np.int64)
        for t, sample in enumerate(sequence):
            step = online.step(sample)
            if step.ready:
                loglik[t], increment[t], state[t] = step.loglik, step.increment, step.state
        return cls(loglik, increment, state)


def _register(cls):
    DETECTORS[cls.name] = cls
    return cls


def _outlier_rule(values: np.ndarray) -> float:
    """The book's empirical rule (eq. 4.23, 4.48): min - (max - min) / 2."""
    low, high = float(np.min(values)), float(np.max(values))
    return low - 0.5 * (high - low)


class Detector(ABC):
    """Fitted on nominal traces; ``reset()`` per execution; ``update`` per sample."""
    name = ""

    def __init__(self, patience: int = 1):
        if patience < 1:
            raise ValueError(f"patience must be >= 1, got {patience}")
        self.patience = patience
        self._beyond = 0
        self._index = 0

    @abstractmethod
    def fit(self, traces: list[Trace]) -> "Detector":
        ...

    @abstractmethod
    def signal_and_threshold(self, index: int, loglik: float, increment: float,
                             state: int) -> tuple[float, float]:
        """The monitored value and its threshold at sample ``index`` of the execution."""

    def reset(self) -> None:
        self._beyond = 0
        self._index = 0

    def update(self, loglik: float, increment: float, state: int,
               ready: bool = True) -> tuple[bool, float, float]:
        """(flag, signal, threshold) for the next sample of the execution."""
        index = self._index
        self._index += 1
        if not ready:
            return False, float("nan"), float("nan")
        value, threshold = self.signal_and_threshold(index, loglik, increment, state)
        self._beyond = self._beyond + 1 if value < threshold else 0
        return self._beyond >= self.patience, value, threshold

    def flags(self, trace: Trace) -> np.ndarray:
        """Offline: the flag of every sample of one execution's trace."""
        self.reset()
        out = np.zeros(len(trace.loglik), dtype=bool)
        for t in range(len(out)):
            ready = trace.state[t] >= 0
            out[t] = self.update(trace.loglik[t], trace.increment[t], int(trace.state[t]),
                                 ready)[0]
        self.reset()
        return out

    def to_dict(self) -> dict:
        return {"name": self.name, "patience": self.patience, **self._state()}

    @abstractmethod
    def _state(self) -> dict:
        ...

    @classmethod
    def from_dict(cls, data: dict) -> "Detector":
        kind = DETECTORS.get(data.get("name"))
        if kind is None:
            raise ValueError(f"unknown detector {data.get('name')!r} (known: {sorted(DETECTORS)})")
        return kind._restore(data)


def _ready(traces: list[Trace]) -> list[Trace]:
    if not traces:
        raise ValueError("a detector needs the traces of at least one nominal execution")
    return traces


@_register
class GradientThreshold(Detector):
    name = "gradient"

    def fit(self, traces: list[Trace]) -> "GradientThreshold":
        values = np.concatenate([t.increment[t.state >= 0] for t in _ready(traces)])
        self.threshold_ = _outlier_rule(values)
        return self

    def signal_and_threshold(self, index, loglik, increment, state):
        return increment, self.threshold_

    def _state(self) -> dict:
        return {"threshold": self.threshold_}

    @classmethod
    def _restore(cls, data: dict) -> "GradientThreshold":
        out = cls(patience=int(data["patience"]))
        out.threshold_ = float(data["threshold"])
        return out


@_register
class HiddenStateThreshold(Detector):
    name = "hidden_state"

    def fit(self, traces: list[Trace]) -> "HiddenStateThreshold":
        traces = _ready(traces)
        increments = np.concatenate([t.increment[t.state >= 0] for t in traces])
        states = np.concatenate([t.state[t.state >= 0] for t in traces])
        self.default_ = _outlier_rule(increments)   # for a state nominal runs never showed
        n_states = int(states.max()) + 1
        self.thresholds_ = np.full(n_states, self.default_)
        for k in np.unique(states):
            self.thresholds_[k] = _outlier_rule(increments[states == k])
        return self

    def signal_and_threshold(self, index, loglik, increment, state):
        known = 0 <= state < len(self.thresholds_)
        return increment, float(self.thresholds_[state]) if known else self.default_

    def _state(self) -> dict:
        return {"thresholds": self.thresholds_.tolist(), "default": self.default_}

    @classmethod
    def _restore(cls, data: dict) -> "HiddenStateThreshold":
        out = cls(patience=int(data["patience"]))
        out.thresholds_ = np.asarray(data["thresholds"], dtype=float)
        out.default_ = float(data["default"])
        return out


@_register
class LogLikelihoodThreshold(Detector):
    """F1(t) = mu(t) - c sigma(t). Beyond the longest nominal execution the mean goes on
    at its average slope of the last ``tail`` samples and sigma stays at its last value;
    sigma is floored at one sample's spread of dL (the book's F1 fired falsely at the start
    of a skill, where sigma over executions is tiny)."""
    name = "loglik"

    def __init__(self, c: float = 3.0, patience: int = 1, tail: int = 20):
        super().__init__(patience)
        self.c = c
        self.tail = tail

    def fit(self, traces: list[Trace]) -> "LogLikelihoodThreshold":
        traces = _ready(traces)
        length = max(len(t.loglik) for t in traces)
        stacked = np.full((len(traces), length), np.nan)
        for row, trace in zip(stacked, traces):
            row[:len(trace.loglik)] = trace.loglik
        counts = np.sum(~np.isnan(stacked), axis=0)
        usable = counts >= min(2, len(traces))
        mean, std = np.full(length, np.nan), np.full(length, np.nan)
        filled = np.where(np.isnan(stacked), 0.0, stacked)
        total = filled.sum(axis=0)
        mean[usable] = total[usable] / counts[usable]
        spread = (np.where(np.isnan(stacked), 0.0, (filled - np.where(usable, mean, 0.0)) ** 2)
                  .sum(axis=0))
        std[usable] = np.sqrt(spread[usable] / counts[usable])
        increments = np.concatenate([t.increment[t.state >= 0] for t in traces])
        floor = float(np.std(increments)) if increments.size > 1 else 1.0
        last = int(np.flatnonzero(usable).max()) if usable.any() else -1
        if last < 0:
            raise ValueError("the nominal traces have no sample where the model is ready")
        mean, std = mean[:last + 1], np.maximum(std[:last + 1], floor)
        first = int(np.flatnonzero(~np.isnan(mean)).min())
        mean[:first] = mean[first]
        std[:first] = std[first]
        head = max(first, last + 1 - self.tail)
        self.slope_ = float(np.mean(np.diff(mean[head:]))) if last > head else 0.0
        self.mean_, self.std_ = mean, std
        return self

    def threshold_at(self, index: int) -> float:
        last = len(self.mean_) - 1
        if index <= last:
            return float(self.mean_[index] - self.c * self.std_[index])
        return float(self.mean_[last] + self.slope_ * (index - last) - self.c * self.std_[last])

    def signal_and_threshold(self, index, loglik, increment, state):
        return loglik, self.threshold_at(index)

    def _state(self) -> dict:
        return {"c": self.c, "tail": self.tail, "mean": self.mean_.tolist(),
                "std": self.std_.tolist(), "slope": self.slope_}

    @classmethod
    def _restore(cls, data: dict) -> "LogLikelihoodThreshold":
        out = cls(c=float(data["c"]), patience=int(data["patience"]), tail=int(data["tail"]))
        out.mean_ = np.asarray(data["mean"], dtype=float)
        out.std_ = np.asarray(data["std"], dtype=float)
        out.slope_ = float(data["slope"])
        return out


@_register
class LogLikelihoodDerivative(LogLikelihoodThreshold):
    """d(L_t - F1(t)) against the nominal outlier rule (book eq. 4.4, signed)."""
    name = "loglik_derivative"
    _previous: float | None = None

    def fit(self, traces: list[Trace]) -> "LogLikelihoodDerivative":
        super().fit(traces)
        derivatives = []
        for trace in traces:
            ready = np.flatnonzero(trace.state >= 0)
            margin = trace.loglik[ready] - np.array([self.threshold_at(i) for i in ready])
            derivatives.append(np.diff(margin))
        values = np.concatenate(derivatives)
        self.derivative_threshold_ = _outlier_rule(values) if values.size else -np.inf
        self._previous = None
        return self

    def reset(self) -> None:
        super().reset()
        self._previous = None

    def signal_and_threshold(self, index, loglik, increment, state):
        margin = loglik - self.threshold_at(index)
        previous, self._previous = self._previous, margin
        if previous is None:
            return np.inf, self.derivative_threshold_
        return margin - previous, self.derivative_threshold_

    def _state(self) -> dict:
        return {**super()._state(), "derivative_threshold": self.derivative_threshold_}

    @classmethod
    def _restore(cls, data: dict) -> "LogLikelihoodDerivative":
        out = super()._restore(data)
        out.derivative_threshold_ = float(data["derivative_threshold"])
        out._previous = None
        return out


def make_detector(name: str, **params) -> Detector:
    """A fresh detector by name: loglik, loglik_derivative, gradient, hidden_state."""
    if name not in DETECTORS:
        raise ValueError(f"unknown detection method {name!r} (known: {sorted(DETECTORS)})")
    return DETECTORS[name](**params)
