"""Anomaly detectors that follow a skill model's online filter, one sample at a time.

Each is fitted on the filter traces of nominal executions of the skill (ideally traces
of executions the model was *not* trained on: see ``introspector.py``) and then, per
sample, compares one signal with a threshold, in constant time and memory:

- ``LogLikelihoodThreshold`` (book eq. 4.3): the cumulative log-likelihood L_t against
  F1(t) = mu(L_t) - c sigma(L_t) over the nominal traces at the same sample index.
- ``LogLikelihoodDerivative`` (book eq. 4.4): the derivative of the margin L_t - F1(t).
  The book writes d|L - F1|/dt; the sign matters (the margin shrinks when an anomaly
  starts and grows again once L is below F1), so the signed derivative is compared with
  a threshold.
- ``GradientThreshold`` (book eq. 4.23): the increment dL_t = L_t - L_{t-1}.
- ``HiddenStateThreshold`` (book eq. 4.47-4.48): the increment against a threshold per
  filtered state z_t = argmax p(z_t | y_1..t). The book groups "the log-likelihoods" by
  state without saying which; the cumulative L grows with time and cannot share one
  threshold per state, so the per-sample increment is used.
- ``EndStateThreshold`` (not in the book): whether the execution *ends* in a hidden
  state that nominal executions end in. Some anomalies are a missing event, not an odd
  sample: fingers that close on nothing keep closing as they always do, just past where
  the object would have stopped them, and end open-handed. Every sample is likely; only
  the end is not. It flags the last sample, when ``finish()`` is called.

Where the thresholds come from (``rule``):

- ``"book"``: min - (max - min) / 2 over all nominal samples (per state for
  hidden_state), c = 3 for loglik. This is set by the single worst nominal sample, so
  one outlier in the calibration data can loosen a threshold far beyond real anomalies.
- ``"extreme"`` (default): what the evaluation judges is whether a nominal *execution*
  is flagged at all, i.e. the law of each execution's most extreme score. So every
  calibration trace gives one number (its min increment; its max z_t = (mu - L_t) /
  sigma, which makes c data-driven; its min normalised increment (dL - m_z) / s_z with a
  robust location and scale per state; its min margin derivative), a Gumbel law is
  fitted to those numbers from their median and interquartile range (so a few odd
  executions do not move it) and the threshold is its ``false_alarm`` quantile: the
  probability that a nominal execution is flagged. With fewer than
  ``MIN_EXTREME_TRACES`` usable executions there is nothing to fit and the book rule is
  used (with a warning) and ``fallback_`` says so.

A ``patience`` of n flags only after n consecutive samples beyond the threshold (1 = the
book's rule); the extreme rule calibrates the level that n consecutive samples pass.

``settle`` (default 1): the first ready samples of an execution that a detector neither
flags nor calibrates on. The first one scores the hand-over from the previous skill (its
last command, the controller switching) under the initial-state distribution, not under
a filtered state, so a flag there says more about the hand-over than about the skill.
"""
from __future__ import annotations

import logging
import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass

import numpy as np

from .detector_runs import DerivativeRun, DetectorRun, EndStateRun

LOG = logging.getLogger(__name__)
DETECTORS: dict[str, type["Detector"]] = {}
RULES = ("book", "extreme")
MIN_EXTREME_TRACES = 3       # fewer per-execution extremes: no Gumbel fit, book rule

# Standard Gumbel law of maxima, F(x) = exp(-exp(-x)), quantile q(p) = -ln(-ln p):
# median q(1/2) = -ln ln 2 and IQR q(3/4) - q(1/4) = ln ln 4 - ln ln(4/3).
_GUMBEL_MEDIAN = -math.log(math.log(2.0))                          # 0.3665
_GUMBEL_IQR = math.log(math.log(4.0)) - math.log(math.log(4.0 / 3.0))  # 1.5725
_MAD_TO_SIGMA = 1.482602218505602     # 1 / Phi^-1(3/4): MAD -> sigma for a normal law
_STATE_SCALE_FLOOR = 0.1             # a state's scale >= this fraction of the pooled one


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


@dataclass(frozen=True)
class Gumbel:
    """Gumbel law of per-execution maxima (``tail="max"``) or minima (``"min"``)."""
    location: float
    scale: float
    tail: str
    executions: int

    @classmethod
    def fit(cls, extremes, tail: str) -> "Gumbel | None":
        """Robust fit to one extreme per execution: scale = IQR / 1.5725 and location
        from the median. NaN (no value) is dropped and +-inf clipped to the finite
        range (only the order of the values matters to the quartiles); a zero IQR falls
        back to the moment estimate sqrt(6) std / pi, and equal values to a tiny scale.
        None when fewer than ``MIN_EXTREME_TRACES`` values are finite."""
        if tail not in ("max", "min"):
            raise ValueError(f"tail must be 'max' or 'min', got {tail!r}")
        values = np.asarray(extremes, dtype=float)
        values = values[~np.isnan(values)]
        finite = values[np.isfinite(values)]
        if finite.size < MIN_EXTREME_TRACES:
            return None
        sign = 1.0 if tail == "max" else -1.0
        values = sign * np.clip(values, finite.min(), finite.max())   # as maxima
        q1, median, q3 = np.percentile(values, [25.0, 50.0, 75.0])
        scale = float(q3 - q1) / _GUMBEL_IQR
        if not scale > 0:
            scale = float(np.std(values)) * math.sqrt(6.0) / math.pi
        if not scale > 0:
            scale = 1e-9 * max(1.0, abs(float(median)))
        location = float(median) - scale * _GUMBEL_MEDIAN
        return cls(sign * location, scale, tail, int(values.size))

    def quantile(self, false_alarm: float) -> float:
        """The level beyond which an execution's extreme falls with probability
        ``false_alarm``."""
        reduced = -math.log(-math.log1p(-false_alarm))       # standard maxima quantile
        sign = 1.0 if self.tail == "max" else -1.0
        return self.location + sign * self.scale * reduced

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> "Gumbel | None":
        if data is None:
            return None
        return cls(float(data["location"]), float(data["scale"]), str(data["tail"]),
                   int(data["executions"]))


def _run_extreme(values: np.ndarray, patience: int, tail: str) -> float:
    """The most extreme level that ``patience`` consecutive samples all pass: for
    minima, min over windows of the window's max (the detector flags at threshold x iff
    this is < x). NaN samples never count as beyond (as in ``Detector.update``); no full
    window gives +inf for minima (-inf for maxima): never flagged."""
    sign = 1.0 if tail == "min" else -1.0
    values = sign * np.asarray(values, dtype=float)              # as minima
    values = np.where(np.isnan(values), np.inf, values)
    if values.size < patience:
        return sign * np.inf
    if patience > 1:
        values = np.lib.stride_tricks.sliding_window_view(values, patience).max(axis=1)
    return sign * float(values.min())


def _robust_location_scale(values: np.ndarray) -> tuple[float, float]:
    """Median and MAD-based sigma of the finite values (std when the MAD is 0, e.g.
    when more than half of the values are equal)."""
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    median = float(np.median(values))
    scale = _MAD_TO_SIGMA * float(np.median(np.abs(values - median)))
    if not scale > 0:
        scale = float(np.std(values))
    return median, scale


class Detector(ABC):
    """Fitted on nominal traces, then unchanged: ``start()`` gives each execution its
    own ``DetectorRun`` (``update`` per sample, ``finish`` at the end).

    ``rule`` chooses how thresholds are set ("book" or "extreme", see the module);
    ``false_alarm`` is the extreme rule's target probability that a nominal execution is
    flagged."""
    name = ""
    run_class: type[DetectorRun] = DetectorRun

    def __init__(self, patience: int = 1, rule: str = "extreme", false_alarm: float = 0.01,
                 settle: int = 1):
        if patience < 1:
            raise ValueError(f"patience must be >= 1, got {patience}")
        if isinstance(settle, bool) or not isinstance(settle, (int, np.integer)) or settle < 0:
            raise ValueError(f"settle must be an integer >= 0, got {settle!r}")
        if rule not in RULES:
            raise ValueError(f"unknown threshold rule {rule!r} (known: {', '.join(RULES)})")
        try:
            probability = float(false_alarm)
        except (TypeError, ValueError):
            probability = float("nan")
        if not 0.0 < probability < 1.0:
            raise ValueError(f"false_alarm must be a probability in (0, 1), got {false_alarm!r}")
        self.patience = patience
        self.rule = rule
        self.false_alarm = probability
        self.settle = int(settle)
        self.gumbel_: Gumbel | None = None
        self.fallback_ = False

    @abstractmethod
    def fit(self, traces: list[Trace]) -> "Detector":
        ...

    @abstractmethod
    def signal_and_threshold(self, index: int, loglik: float, increment: float,
                             state: int) -> tuple[float, float]:
        """The monitored value and its threshold at sample ``index`` of the execution."""

    def start(self) -> DetectorRun:
        """Fresh per-execution state for one execution (the detector itself is shared)."""
        return self.run_class(self)

    def judged(self, trace: Trace) -> np.ndarray:
        """The indices of the samples of ``trace`` this detector judges: the ready ones
        after the first ``settle``."""
        return np.flatnonzero(trace.state >= 0)[self.settle:]

    def flags(self, trace: Trace) -> np.ndarray:
        """Offline: the flag of every sample of one execution's trace (a flag of
        ``finish()`` goes on the last ready sample)."""
        run = self.start()
        out = np.zeros(len(trace.loglik), dtype=bool)
        for t in range(len(out)):
            ready = trace.state[t] >= 0
            out[t] = run.update(trace.loglik[t], trace.increment[t], int(trace.state[t]),
                                ready)[0]
        ready = np.flatnonzero(trace.state >= 0)
        if ready.size and run.finish()[0]:
            out[ready[-1]] = True
        return out

    def _fit_extremes(self, extremes: list[float], tail: str) -> Gumbel | None:
        """The extreme rule's Gumbel fit (None, logged, and ``fallback_`` set: the
        caller uses the book rule, when there are too few)."""
        self.gumbel_ = Gumbel.fit(extremes, tail)
        if self.gumbel_ is None:
            self.fallback_ = True
            LOG.warning("%s: %d nominal executions give fewer than %d finite extremes; "
                        "using the book rule", self.name, len(extremes), MIN_EXTREME_TRACES)
        return self.gumbel_

    def to_dict(self) -> dict:
        return {"name": self.name, "patience": self.patience, "rule": self.rule,
                "false_alarm": self.false_alarm, "settle": self.settle,
                "gumbel": self.gumbel_.to_dict() if self.gumbel_ else None,
                "fallback": self.fallback_, **self._state()}

    @abstractmethod
    def _state(self) -> dict:
        ...

    @staticmethod
    def _params(data: dict) -> dict:
        """Constructor arguments saved by ``to_dict``; dicts saved before the extreme
        rule existed have no "rule" and were fitted with the book rule, and dicts saved
        before ``settle`` judged every ready sample."""
        return {"patience": int(data["patience"]), "rule": str(data.get("rule", "book")),
                "false_alarm": float(data.get("false_alarm", 0.01)),
                "settle": int(data.get("settle", 0))}

    def _restore_fit(self, data: dict) -> None:
        self.gumbel_ = Gumbel.from_dict(data.get("gumbel"))
        self.fallback_ = bool(data.get("fallback", False))

    @classmethod
    def from_dict(cls, data: dict) -> "Detector":
        kind = DETECTORS.get(data.get("name"))
        if kind is None:
            raise ValueError(f"unknown detector {data.get('name')!r} (known: {sorted(DETECTORS)})")
        return kind._restore(data)


def _ready(detector: Detector, traces: list[Trace]) -> list[Trace]:
    """Checks the traces and starts a fit (no Gumbel fit, no fallback yet)."""
    if not traces:
        raise ValueError("a detector needs the traces of at least one nominal execution")
    if not any(np.any(t.state >= 0) for t in traces):
        raise ValueError("the nominal traces have no sample where the model is ready")
    detector.gumbel_, detector.fallback_ = None, False
    return traces


@_register
class GradientThreshold(Detector):
    name = "gradient"

    def fit(self, traces: list[Trace]) -> "GradientThreshold":
        traces = _ready(self, traces)
        if self.rule == "extreme":
            extremes = [_run_extreme(t.increment[self.judged(t)], self.patience, "min")
                        for t in traces]
            if self._fit_extremes(extremes, "min") is not None:
                self.threshold_ = self.gumbel_.quantile(self.false_alarm)
                return self
        values = np.concatenate([t.increment[self.judged(t)] for t in traces])
        self.threshold_ = _outlier_rule(values) if values.size else -np.inf
        return self

    def signal_and_threshold(self, index, loglik, increment, state):
        return increment, self.threshold_

    def _state(self) -> dict:
        return {"threshold": self.threshold_}

    @classmethod
    def _restore(cls, data: dict) -> "GradientThreshold":
        out = cls(**cls._params(data))
        out._restore_fit(data)
        out.threshold_ = float(data["threshold"])
        return out


@_register
class HiddenStateThreshold(Detector):
    """Extreme rule: state k's threshold is m_k + t s_k (median and MAD-based scale of
    its nominal increments, s_k floored at a tenth of the pooled scale so a state with
    near-constant increments does not get a threshold glued to its median); one t for
    all states, from the per-execution min of (dL - m_z) / s_z."""
    name = "hidden_state"

    def fit(self, traces: list[Trace]) -> "HiddenStateThreshold":
        traces = _ready(self, traces)
        judged = [self.judged(t) for t in traces]
        increments = np.concatenate([t.increment[j] for t, j in zip(traces, judged)])
        states = np.concatenate([t.state[j] for t, j in zip(traces, judged)])
        if not states.size:
            raise ValueError(f"the nominal traces have no sample after the first {self.settle}")
        n_states = int(states.max()) + 1
        if self.rule == "extreme" and self._fit_extreme(traces, increments, states, n_states):
            return self
        self.default_ = _outlier_rule(increments)   # for a state nominal runs never showed
        self.thresholds_ = np.full(n_states, self.default_)
        for k in np.unique(states):
            self.thresholds_[k] = _outlier_rule(increments[states == k])
        return self

    def _fit_extreme(self, traces, increments, states, n_states) -> bool:
        pooled_location, pooled_scale = _robust_location_scale(increments)
        if not np.isfinite(pooled_location):
            return False
        floor = max(_STATE_SCALE_FLOOR * pooled_scale, 1e-9 * max(1.0, abs(pooled_location)))
        location = np.full(n_states, pooled_location)
        scale = np.full(n_states, max(pooled_scale, floor))
        for k in np.unique(states):
            m, s = _robust_location_scale(increments[states == k])
            if np.isfinite(m):
                location[k], scale[k] = m, max(s, floor)
        extremes = []
        for trace in traces:
            judged = self.judged(trace)
            k = trace.state[judged]
            extremes.append(_run_extreme((trace.increment[judged] - location[k]) / scale[k],
                                         self.patience, "min"))
        if self._fit_extremes(extremes, "min") is None:
            return False
        self.level_ = self.gumbel_.quantile(self.false_alarm)     # t, in state scales
        self.location_, self.scale_ = location, scale
        self.thresholds_ = location + self.level_ * scale
        self.default_ = float(pooled_location + self.level_ * max(pooled_scale, floor))
        return True

    def signal_and_threshold(self, index, loglik, increment, state):
        known = 0 <= state < len(self.thresholds_)
        return increment, float(self.thresholds_[state]) if known else self.default_

    def _state(self) -> dict:
        out = {"thresholds": self.thresholds_.tolist(), "default": self.default_}
        if self.gumbel_ is not None:
            out.update(level=self.level_, location=self.location_.tolist(),
                       scale=self.scale_.tolist())
        return out

    @classmethod
    def _restore(cls, data: dict) -> "HiddenStateThreshold":
        out = cls(**cls._params(data))
        out._restore_fit(data)
        out.thresholds_ = np.asarray(data["thresholds"], dtype=float)
        out.default_ = float(data["default"])
        if out.gumbel_ is not None:
            out.level_ = float(data["level"])
            out.location_ = np.asarray(data["location"], dtype=float)
            out.scale_ = np.asarray(data["scale"], dtype=float)
        return out


@_register
class LogLikelihoodThreshold(Detector):
    """F1(t) = mu(t) - c sigma(t). Beyond the longest nominal execution the mean goes on
    at its average slope of the last ``tail`` samples and sigma stays at its last value;
    sigma is floored at one sample's spread of dL (the book's F1 fired falsely at the start
    of a skill, where sigma over executions is tiny).

    ``c=None`` (default): 3 with the book rule, the Gumbel quantile of the per-execution
    max of z_t = (mu(t) - L_t) / sigma(t) with the extreme rule. A number fixes c under
    either rule (c = 0 gives mu(t) itself). The fitted value is ``c_``."""
    name = "loglik"
    BOOK_C = 3.0

    def __init__(self, c: float | None = None, patience: int = 1, tail: int = 20,
                 rule: str = "extreme", false_alarm: float = 0.01, settle: int = 1):
        super().__init__(patience, rule, false_alarm, settle)
        self.c = c
        self.tail = tail

    def fit(self, traces: list[Trace]) -> "LogLikelihoodThreshold":
        traces = _ready(self, traces)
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
        self.c_ = self.BOOK_C if self.c is None else float(self.c)
        if self.rule == "extreme" and self.c is None:
            extremes = []
            for trace in traces:
                judged = self.judged(trace)
                mu, sigma = self.mean_and_sigma(judged)
                extremes.append(_run_extreme((mu - trace.loglik[judged]) / sigma,
                                             self.patience, "max"))
            if self._fit_extremes(extremes, "max") is not None:
                self.c_ = self.gumbel_.quantile(self.false_alarm)
        return self

    def mean_and_sigma(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """mu(t) and sigma(t) at sample indices ``index`` (extended as in
        ``threshold_at`` beyond the longest nominal execution)."""
        index = np.asarray(index)
        last = len(self.mean_) - 1
        inside = np.minimum(index, last)
        mu = np.where(index <= last, self.mean_[inside],
                      self.mean_[last] + self.slope_ * (index - last))
        return mu, self.std_[inside]

    def threshold_at(self, index: int) -> float:
        last = len(self.mean_) - 1
        if index <= last:
            return float(self.mean_[index] - self.c_ * self.std_[index])
        return float(self.mean_[last] + self.slope_ * (index - last) - self.c_ * self.std_[last])

    def signal_and_threshold(self, index, loglik, increment, state):
        return loglik, self.threshold_at(index)

    def _state(self) -> dict:
        return {"c": self.c_, "c_fixed": self.c, "tail": self.tail,
                "mean": self.mean_.tolist(), "std": self.std_.tolist(), "slope": self.slope_}

    @classmethod
    def _restore(cls, data: dict) -> "LogLikelihoodThreshold":
        fixed = data["c_fixed"] if "c_fixed" in data else data["c"]   # older dicts: fixed c
        out = cls(c=None if fixed is None else float(fixed), tail=int(data["tail"]),
                  **cls._params(data))
        out._restore_fit(data)
        out.c_ = float(data["c"])
        out.mean_ = np.asarray(data["mean"], dtype=float)
        out.std_ = np.asarray(data["std"], dtype=float)
        out.slope_ = float(data["slope"])
        return out


@_register
class LogLikelihoodDerivative(LogLikelihoodThreshold):
    """d(L_t - F1(t)) against a threshold (book eq. 4.4, signed): the book's outlier
    rule, or with the extreme rule the Gumbel quantile of the per-execution min (F1
    then uses the calibrated c, and ``gumbel_`` is the derivative's fit)."""
    name = "loglik_derivative"
    run_class = DerivativeRun

    def fit(self, traces: list[Trace]) -> "LogLikelihoodDerivative":
        super().fit(traces)
        self.c_gumbel_ = self.gumbel_
        derivatives = []
        for trace in traces:
            ready = np.flatnonzero(trace.state >= 0)
            margin = trace.loglik[ready] - np.array([self.threshold_at(i) for i in ready])
            # the first difference comes at the second ready sample
            derivatives.append(np.diff(margin)[max(self.settle - 1, 0):])
        self.gumbel_ = None
        if self.rule == "extreme":
            extremes = [_run_extreme(d, self.patience, "min") for d in derivatives]
            if self._fit_extremes(extremes, "min") is not None:
                self.derivative_threshold_ = self.gumbel_.quantile(self.false_alarm)
                return self
        values = np.concatenate(derivatives)
        self.derivative_threshold_ = _outlier_rule(values) if values.size else -np.inf
        return self

    def signal_and_threshold(self, index, loglik, increment, state):
        raise TypeError("the margin derivative needs the previous sample's margin: "
                        "follow an execution with start() (DerivativeRun)")

    def _state(self) -> dict:
        c_gumbel = getattr(self, "c_gumbel_", None)
        return {**super()._state(), "derivative_threshold": self.derivative_threshold_,
                "c_gumbel": c_gumbel.to_dict() if c_gumbel else None}

    @classmethod
    def _restore(cls, data: dict) -> "LogLikelihoodDerivative":
        out = super()._restore(data)
        out.c_gumbel_ = Gumbel.from_dict(data.get("c_gumbel"))
        out.derivative_threshold_ = float(data["derivative_threshold"])
        return out


@_register
class EndStateThreshold(Detector):
    """Flags an execution whose last filtered state z_T is one that at most a share
    ``false_alarm`` of the nominal calibration executions ended in (with the default
    0.01 and tens of executions: one that none ended in). Per sample it never flags; its
    signal is the share of the current state (what the end would score now). The
    threshold rule does not apply: the share itself is the calibrated probability."""
    name = "end_state"
    run_class = EndStateRun

    def fit(self, traces: list[Trace]) -> "EndStateThreshold":
        traces = _ready(self, traces)
        ends = [int(t.state[t.state >= 0][-1]) for t in traces if np.any(t.state >= 0)]
        counts = np.bincount(ends, minlength=max(max(ends) + 1, 1))
        self.shares_ = counts / counts.sum()
        return self

    def share(self, state: int) -> float:
        return float(self.shares_[state]) if 0 <= state < len(self.shares_) else 0.0

    def signal_and_threshold(self, index, loglik, increment, state):
        return self.share(int(state)), self.false_alarm

    def _state(self) -> dict:
        return {"shares": self.shares_.tolist()}

    @classmethod
    def _restore(cls, data: dict) -> "EndStateThreshold":
        out = cls(**cls._params(data))
        out._restore_fit(data)
        out.shares_ = np.asarray(data["shares"], dtype=float)
        return out


def make_detector(name: str, **params) -> Detector:
    """A fresh detector by name: loglik, loglik_derivative, gradient, hidden_state,
    end_state."""
    if name not in DETECTORS:
        raise ValueError(f"unknown detection method {name!r} (known: {sorted(DETECTORS)})")
    return DETECTORS[name](**params)
