"""Anomaly samples for diagnosis: the signals in a window ``[t - before, t + after]``
around an anomaly flag at ``t`` (book 5.4, 5.5.2).

The book keeps equal halves (``before = after = window_size``; its 5.4 calls the whole
span ``win_len``) and does **not** extract a sample when the flag comes so early in the
skill that less than ``before`` seconds of signal precede it ("we deem a minimal
presence of signals before and after the detection crucial"). The same holds at the
end: a recording that stops less than ``after`` seconds past the flag gives no sample.
Both are skipped with a reason rather than padded, unless ``partial="pad"`` is asked.

``length`` resamples the window onto ``length`` equally spaced instants spanning
``[t - before, t + after]`` (linear interpolation per channel), so every sample of a
data set has the same shape whatever the exact flag time between two samples; without
it the raw samples inside the interval are returned (their count can differ by one).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Literal, NamedTuple

import numpy as np

from smach_introspection.dataset import FALSE_POSITIVE, Dataset

LOG = logging.getLogger(__name__)

#: slack on the interval ends, in sample periods: a flag 2.0 s into a 10 Hz skill whose
#: first sample is at 0.001 s still has its full 2 s window.
EDGE_TOLERANCE = 0.5


class Cut(NamedTuple):
    """What :func:`cut_window` returns: ``values`` (L, d) and their ``times``, or
    ``values is None`` and ``reason`` saying why the flag gives no window."""
    values: np.ndarray | None
    times: np.ndarray | None
    reason: str = ""

    @property
    def skipped(self) -> bool:
        return self.values is None


@dataclass(frozen=True)
class WindowSpec:
    """The diagnosis window: ``before`` and ``after`` s around a flag, resampled onto the
    grid of ``rate_hz``. Training cuts its windows with it and a bundle keeps it, so the
    diagnoser always reads windows of the length it was trained on."""
    before: float
    after: float
    rate_hz: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.before) and np.isfinite(self.after) and self.before >= 0
                and self.after >= 0 and self.before + self.after > 0):
            raise ValueError(f"a window needs before, after >= 0 s (not both 0), got "
                             f"{self.before!r}, {self.after!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"a window needs a rate > 0 Hz, got {self.rate_hz!r}")

    @classmethod
    def symmetric(cls, window: float, rate_hz: float) -> WindowSpec:
        """The book's +-``window`` s."""
        return cls(float(window), float(window), float(rate_hz))

    @property
    def length(self) -> int:
        """Samples on the grid spanning ``[t - before, t + after]``, both ends included."""
        return int(round((self.before + self.after) * self.rate_hz)) + 1

    def with_halves(self, before: float | None = None, after: float | None = None) -> WindowSpec:
        """This window with ``before`` / ``after`` replaced (None keeps them)."""
        return WindowSpec(self.before if before is None else float(before),
                          self.after if after is None else float(after), self.rate_hz)

    def cut(self, times, values, t_flag: float, partial: Literal["skip", "pad"] = "skip") -> Cut:
        """:func:`cut_window` of this window, resampled to :attr:`length`."""
        return cut_window(times, values, t_flag, self.before, self.after, length=self.length,
                          partial=partial)


def cut_window(times, values, t_flag: float, before: float, after: float | None = None, *,
               length: int | None = None, partial: Literal["skip", "pad"] = "skip",
               tolerance: float | None = None) -> Cut:
    """The samples of ``values`` (T, d) taken at ``times`` (T,) within
    ``[t_flag - before, t_flag + after]``.

    ``after`` defaults to ``before`` (the book's symmetric ±window). ``length`` resamples
    to that many points (linear interpolation; edges held when padding). A flag with
    less than ``before`` seconds of data before it (too close to the skill start, book
    5.4) or less than ``after`` seconds after it is skipped — ``Cut(None, None, reason)``
    — unless ``partial="pad"``, which repeats the first / last sample instead.
    ``tolerance`` (seconds) is the slack on both ends; default half the median sample
    period.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if times.ndim != 1 or values.ndim != 2 or len(times) != len(values):
        raise ValueError(f"times (T,) and values (T, d) must match, got {times.shape} and "
                         f"{values.shape}")
    after = before if after is None else after
    if not (np.isfinite(t_flag) and before >= 0 and after >= 0 and before + after > 0):
        raise ValueError(f"need a finite flag time and before, after >= 0 (not both 0), got "
                         f"t={t_flag}, before={before}, after={after}")
    if partial not in ("skip", "pad"):
        raise ValueError(f"partial must be 'skip' or 'pad', got {partial!r}")
    if length is not None and (not isinstance(length, (int, np.integer)) or length < 2):
        raise ValueError(f"length must be an integer >= 2, got {length!r}")
    if len(times) == 0:
        return Cut(None, None, "no samples")
    if np.any(np.diff(times) <= 0):
        raise ValueError("times must increase strictly")
    if tolerance is None:
        tolerance = EDGE_TOLERANCE * (float(np.median(np.diff(times))) if len(times) > 1 else 0.0)
    start, stop = t_flag - before, t_flag + after
    if partial == "skip":
        if start < times[0] - tolerance:
            return Cut(None, None, f"too close to the skill start: {t_flag - times[0]:.3f} s of "
                                   f"data before the flag, the window needs {before:g} s")
        if stop > times[-1] + tolerance:
            return Cut(None, None, f"too close to the end of the recording: "
                                   f"{times[-1] - t_flag:.3f} s of data after the flag, the "
                                   f"window needs {after:g} s")
    if stop < times[0] or start > times[-1]:
        return Cut(None, None, "the flag window does not overlap the recording")
    if length is None:
        inside = (times >= start - tolerance) & (times <= stop + tolerance)
        if not inside.any():
            return Cut(None, None, "no sample inside the window")
        return Cut(values[inside].copy(), times[inside].copy(), "")
    grid = np.linspace(start, stop, int(length))
    # np.interp holds the edge values outside [times[0], times[-1]]: that is the padding
    out = np.column_stack([np.interp(grid, times, values[:, j]) for j in range(values.shape[1])])
    return Cut(out, grid, "")


@dataclass
class WindowSet:
    """Diagnosis samples from a data set: ``X[i]`` (L, d) cut around a flag labelled
    ``y[i]`` in trial ``trials[i]`` ("<skill>/<trial name>") at ``flag_times[i]``;
    ``skipped`` lists (trial, label, time, reason) of the flags that gave no window.
    Unpacks as ``X, y, trials = windows_from_dataset(...)``."""
    X: list[np.ndarray]
    y: np.ndarray
    trials: np.ndarray
    flag_times: np.ndarray
    features: tuple[str, ...] = ()
    skipped: list[tuple[str, str, float, str]] = field(default_factory=list)

    def __iter__(self):
        return iter((self.X, self.y, self.trials))

    def __len__(self) -> int:
        return len(self.X)


def windows_from_dataset(dataset: Dataset | str | Path, skills: Iterable[str] | None = None,
                         window: float = 2.0, *, before: float | None = None,
                         after: float | None = None, length: int | Literal["auto"] | None = "auto",
                         false_positive: Literal["ignore", "class"] = "ignore",
                         partial: Literal["skip", "pad"] = "skip") -> WindowSet:
    """One window per labelled anomaly time of every anomalous trial of ``skills``
    (default: all), labels from the trial's JSON.

    ``window`` is the book's ±window_size in seconds (``before``/``after`` override
    either half). ``length="auto"`` resamples every window to the number of samples the
    interval spans at the data set's rate (:attr:`WindowSpec.length`); an integer gives
    that length; None keeps the raw samples. ``false_positive`` flags (raised on a nominal
    execution) are dropped by default (docs/dataset-format.md scores them as nominal);
    ``"class"`` keeps them as their own class ``"false_positive"``.
    """
    if false_positive not in ("ignore", "class"):
        raise ValueError(f"false_positive must be 'ignore' or 'class', got {false_positive!r}")
    data = dataset if isinstance(dataset, Dataset) else Dataset.open(dataset)
    before = window if before is None else before
    after = window if after is None else after
    if length == "auto":
        length = WindowSpec(before, after, data.info.rate_hz).length
    X, y, trials, flags, skipped = [], [], [], [], []
    for skill in (data.skills() if skills is None else [str(s) for s in skills]):
        for trial in data.trials(skill, "anomalous"):
            tid = f"{skill}/{trial.name}"
            for anomaly in trial.anomalies:
                if anomaly.label == FALSE_POSITIVE and false_positive == "ignore":
                    continue
                cut = cut_window(trial.times, trial.values, anomaly.time, before, after,
                                 length=length, partial=partial)
                if cut.skipped:
                    LOG.info("%s: %s at %.3f skipped (%s)", tid, anomaly.label, anomaly.time,
                             cut.reason)
                    skipped.append((tid, anomaly.label, anomaly.time, cut.reason))
                    continue
                X.append(cut.values)
                y.append(anomaly.label)
                trials.append(tid)
                flags.append(anomaly.time)
    return WindowSet(X, np.asarray(y, dtype=str), np.asarray(trials, dtype=str),
                     np.asarray(flags, dtype=float), tuple(data.info.features), skipped)


def as_window_list(X, *, n_channels: int | None = None, min_length: int = 1) -> list[np.ndarray]:
    """``X`` as a list of float (L_i, d) arrays.

    Accepts a list of 2-D arrays (lengths may differ), a 3-D array (n, L, d) — trailing
    all-NaN rows are stripped, as in tslearn's padded data sets — or a 2-D array (n, L)
    of univariate windows (tslearn's convention; a single window must be given as a
    list of one (L, d) array). Raises ValueError for NaN inside a window, a channel
    count that differs, or a window shorter than ``min_length``.
    """
    if isinstance(X, np.ndarray):
        if X.ndim == 3:
            items = list(X)
        elif X.ndim == 2:
            items = [row[:, None] for row in X]
        else:
            raise ValueError(f"expected windows (a list of (L, d) arrays or an (n, L, d) "
                             f"array), got an array of shape {X.shape}")
    else:
        items = list(X)
    out = []
    for index, item in enumerate(items):
        w = np.asarray(item, dtype=float)
        if w.ndim == 1:
            w = w[:, None]
        if w.ndim != 2:
            raise ValueError(f"window {index} must be 2-D (samples x channels), got {w.shape}")
        rows = np.isnan(w).all(axis=1)
        if rows.any():  # strip tslearn's NaN padding at the end
            last = len(rows) - int(np.argmin(rows[::-1])) if not rows.all() else 0
            w = w[:last]
        if not np.isfinite(w).all():
            raise ValueError(f"window {index} has NaN or infinite values inside it")
        if n_channels is None:
            n_channels = w.shape[1]
        if w.shape[1] != n_channels:
            raise ValueError(f"window {index} has {w.shape[1]} channels, expected {n_channels}")
        if len(w) < min_length:
            raise ValueError(f"window {index} has {len(w)} samples, at least {min_length} needed")
        out.append(w)
    return out


def to_time_series_array(X) -> np.ndarray:
    """Windows as tslearn's (n, L_max, d) array, shorter ones NaN-padded at the end."""
    windows = as_window_list(X)
    if not windows:
        raise ValueError("no windows given")
    longest = max(len(w) for w in windows)
    out = np.full((len(windows), longest, windows[0].shape[1]), np.nan)
    for i, w in enumerate(windows):
        out[i, :len(w)] = w
    return out


class WindowsInput:
    """scikit-learn tags for estimators that take a list of (T, d) windows (mix in first)."""

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.two_d_array = False
        tags.input_tags.three_d_array = True
        return tags
