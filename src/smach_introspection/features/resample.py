"""Resampling and synchronising sensor streams onto a fixed-rate grid (10 or 100 Hz).

Offline (:func:`resample`, :func:`synchronise`) works on whole recorded arrays; online
(:class:`StreamSynchronizer`) receives messages one at a time, in any interleaving of
the streams, and emits grid samples as soon as they are fully known. Both use the same
rules, so that features computed on a recording equal those computed live from the same
messages:

* **Grid.** ``g_k = start + k / rate_hz`` offline (``start`` defaults to the first
  sample of the common span); ``g_k = k / rate_hz`` on the absolute clock online, so
  the grid does not depend on which message happened to arrive first.
* **Interpolation.** ``"linear"`` (the default, for continuous channels) between the
  two samples that bracket a grid time; ``"hold"`` (zero-order hold: the last sample at
  or before the grid time) for discrete or piecewise-constant channels.
* **Edges.** No extrapolation: the grid covers only the span of the data (the common
  span of all streams). Offline, the grid's length allows 0.1 % of a period of
  floating-point noise (10 Hz epoch stamps such as 1526716120.58 + 0.1 k are not exact
  in binary), and a grid time that falls within it past the last sample takes the
  last sample's value. Online, a stream covers a grid time only once a message at or
  after it has arrived (exact comparison).
* **Gaps.** By default a gap between two samples is interpolated across. With
  ``max_gap`` (offline) / ``stale_after`` (online) a grid time that falls strictly inside
  a longer gap is not invented: offline it becomes NaN (counted in ``gap_samples``),
  online the grid sample is not emitted (counted as stale).
* **Bad samples.** Rows with a NaN or infinite time or value are dropped and counted;
  repeated timestamps keep the first sample and count the others; times that go
  backwards are an error offline (a recording that is out of order is broken) and a
  counted skip online (a late or replayed message).
"""
from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Literal, Mapping, NamedTuple

import numpy as np

LOG = logging.getLogger(__name__)

Method = Literal["linear", "hold"]
METHODS: tuple[str, ...] = ("linear", "hold")
#: Grid times this close past a sample (in periods) count as at the sample.
_TOL = 1e-3


class ResampleError(ValueError):
    """Input that cannot be put on a grid: unordered times, no overlap, bad rate."""


class Resampled(NamedTuple):
    """One stream on the grid: ``values[k]`` at ``times[k]``, with what was dropped."""

    times: np.ndarray
    values: np.ndarray
    duplicates: int  # samples dropped because their timestamp repeated the previous one
    nonfinite: int  # samples dropped for a NaN or infinite time or value
    gap_samples: int  # grid samples set to NaN inside gaps longer than max_gap


@dataclass(frozen=True)
class Synchronised:
    """Several streams on one grid: ``values[name][k]`` at ``times[k]``."""

    times: np.ndarray
    values: dict[str, np.ndarray]
    duplicates: dict[str, int]
    nonfinite: dict[str, int]
    gap_samples: dict[str, int]

    def stack(self, names: list[str] | tuple[str, ...] | None = None) -> np.ndarray:
        """The streams side by side, (T, sum of widths), in ``names`` order (default:
        the order they were given in)."""
        names = list(self.values) if names is None else list(names)
        return np.column_stack([self.values[n].reshape(len(self.times), -1) for n in names])


def _check_rate(rate_hz: float) -> float:
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.number)) \
            or not math.isfinite(rate_hz) or rate_hz <= 0:
        raise ResampleError(f"rate_hz must be a positive number, got {rate_hz!r}")
    return float(rate_hz)


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ResampleError(f"method must be one of {METHODS}, got {method!r}")


def _clean(times, values, name: str = "") -> tuple[np.ndarray, np.ndarray, int, int]:
    """Finite, strictly increasing samples; (times, values 2-D, duplicates, nonfinite)."""
    label = f"stream {name!r}: " if name else ""
    t = np.asarray(times, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1:
        raise ResampleError(f"{label}times must be 1-D, got shape {t.shape}")
    v2 = v.reshape(len(v), -1) if v.ndim == 1 else v
    if v2.ndim != 2 or len(v2) != len(t):
        raise ResampleError(f"{label}values must have one row per time ({len(t)}), got shape {v.shape}")
    good = np.isfinite(t) & np.all(np.isfinite(v2), axis=1)
    nonfinite = int(len(t) - np.count_nonzero(good))
    if nonfinite:
        t, v2 = t[good], v2[good]
    if len(t) == 0:
        raise ResampleError(f"{label}no finite samples")
    step = np.diff(t)
    back = np.flatnonzero(step < 0)
    if len(back):
        i = int(back[0])
        raise ResampleError(f"{label}times must not decrease: sample {i + 1} at {t[i + 1]!r} comes "
                            f"after {t[i]!r} ({len(back)} such steps); sort or fix the recording")
    dup = step == 0
    duplicates = int(np.count_nonzero(dup))
    if duplicates:
        keep = np.concatenate([[True], ~dup])
        t, v2 = t[keep], v2[keep]
    return t, v2, duplicates, nonfinite


def _grid(start: float, stop: float, rate: float) -> np.ndarray:
    n = int(math.floor((stop - start) * rate + _TOL)) + 1
    return start + np.arange(n) / rate


def _interpolate(t: np.ndarray, v: np.ndarray, grid: np.ndarray, rate: float, method: str,
                 max_gap: float | None) -> tuple[np.ndarray, int]:
    if len(t) == 1:
        return np.repeat(v, len(grid), axis=0), 0
    # j: the sample at or before each grid time, kept so that j + 1 exists (the grid may
    # start or end within the tolerance outside the samples: w is clipped there).
    j = np.searchsorted(t, grid, side="right") - 1
    j = np.clip(j, 0, len(t) - 2)
    t0, t1 = t[j], t[j + 1]
    if method == "linear":
        w = np.clip((grid - t0) / (t1 - t0), 0.0, 1.0)[:, None]
        out = v[j] * (1.0 - w) + v[j + 1] * w
    else:
        at_next = grid >= t1
        out = np.where(at_next[:, None], v[j + 1], v[j])
    gaps = 0
    if max_gap is not None:
        inside = (grid > t0) & (grid < t1) & ((t1 - t0) > max_gap)
        gaps = int(np.count_nonzero(inside))
        if gaps:
            out[inside] = np.nan
    return out, gaps


def resample(times, values, rate_hz: float, start: float | None = None, stop: float | None = None,
             *, method: Method = "linear", max_gap: float | None = None) -> Resampled:
    """``values`` (sampled at ``times``) on the grid ``start + k / rate_hz`` up to ``stop``.

    ``start`` and ``stop`` default to the first and last usable sample and must lie
    within them (no extrapolation). ``values`` may be 1-D (one channel: the result is
    1-D too) or (T, d). See the module docstring for edges, gaps and dropped samples.
    """
    rate = _check_rate(rate_hz)
    _check_method(method)
    if max_gap is not None and not max_gap > 0:
        raise ResampleError(f"max_gap must be positive, got {max_gap!r}")
    one_d = np.ndim(values) == 1
    t, v, duplicates, nonfinite = _clean(times, values)
    lo = float(t[0]) if start is None else float(start)
    hi = float(t[-1]) if stop is None else float(stop)
    tol = _TOL / rate
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ResampleError(f"start and stop must be finite, got {start!r}, {stop!r}")
    if lo < t[0] - tol or hi > t[-1] + tol:
        raise ResampleError(f"[{lo!r}, {hi!r}] is outside the data span [{t[0]!r}, {t[-1]!r}]; "
                            f"resampling does not extrapolate")
    if hi < lo:
        raise ResampleError(f"stop {hi!r} is before start {lo!r}")
    grid = _grid(lo, hi, rate)
    out, gaps = _interpolate(t, v, grid, rate, method, max_gap)
    if duplicates or nonfinite or gaps:
        LOG.info("resample: dropped %d duplicate and %d non-finite samples, %d grid samples in gaps",
                 duplicates, nonfinite, gaps)
    return Resampled(grid, out[:, 0] if one_d else out, duplicates, nonfinite, gaps)


def synchronise(streams: Mapping[str, tuple], rate_hz: float, start: float | None = None,
                stop: float | None = None, *, method: Method = "linear",
                max_gap: float | None = None) -> Synchronised:
    """Streams ``{name: (times, values)}``, each with its own timestamps, on one grid
    over their common span (from the latest first sample to the earliest last one)."""
    rate = _check_rate(rate_hz)
    _check_method(method)
    if not streams:
        raise ResampleError("no streams to synchronise")
    if max_gap is not None and not max_gap > 0:
        raise ResampleError(f"max_gap must be positive, got {max_gap!r}")
    cleaned = {}
    for name, pair in streams.items():
        try:
            times, values = pair
        except (TypeError, ValueError):
            raise ResampleError(f"stream {name!r}: expected a (times, values) pair") from None
        cleaned[name] = _clean(times, values, name)
    first = max(c[0][0] for c in cleaned.values())
    last = min(c[0][-1] for c in cleaned.values())
    tol = _TOL / rate
    if last < first - tol:
        spans = {n: (float(c[0][0]), float(c[0][-1])) for n, c in cleaned.items()}
        raise ResampleError(f"the streams do not overlap in time: {spans}")
    lo = float(first) if start is None else float(start)
    hi = float(last) if stop is None else float(stop)
    if lo < first - tol or hi > last + tol or hi < lo:
        raise ResampleError(f"[{lo!r}, {hi!r}] is not inside the common span [{first!r}, {last!r}]")
    grid = _grid(lo, hi, rate)
    values, gap_counts = {}, {}
    for name, (t, v, _, _) in cleaned.items():
        out, gaps = _interpolate(t, v, grid, rate, method, max_gap)
        one_d = np.ndim(streams[name][1]) == 1
        values[name] = out[:, 0] if one_d else out
        gap_counts[name] = gaps
    return Synchronised(grid, values, {n: c[2] for n, c in cleaned.items()},
                        {n: c[3] for n, c in cleaned.items()}, gap_counts)


# --------------------------------------------------------------------------- online


@dataclass(frozen=True)
class StaleEvent:
    """``stream`` had no message for longer than ``stale_after``: noticed when the newest
    stamp of any stream reached ``detected_at``; its last message was at ``last_stamp``
    (None: it never sent one)."""

    stream: str
    last_stamp: float | None
    detected_at: float


@dataclass
class _Stream:
    name: str
    columns: slice
    width: int
    last_t: float = -math.inf
    last_v: np.ndarray = field(default_factory=lambda: np.empty(0))
    diff: np.ndarray = field(default_factory=lambda: np.empty(0))
    has_data: bool = False
    filled: int = 0  # the last grid index this stream has written (valid once started)
    stale: bool = False
    outages: int = 0


SKIP_REASONS = ("nonfinite", "wrong_length", "out_of_order")


class StreamSynchronizer:
    """Online synchronisation of several streams onto one fixed-rate grid.

    ``streams`` maps each stream name to its vector length; the emitted vector is the
    streams' values side by side in that order (``layout[name]`` is each one's slice).
    Call :meth:`push` for every message, in whatever order they arrive; a grid sample at
    ``g_k = k / rate_hz`` is emitted once every stream has a message at or after
    ``g_k``, so each stream's value there is interpolated between the two messages
    that bracket it (``method="linear"``) or held from the one before (``"hold"``).

    Linear interpolation is the default because it equals :func:`synchronise` on the
    same messages (train offline, monitor online, same features) and does not add the
    up-to-one-message-period lag and staircase that a zero-order hold puts on a slow
    stream resampled at a faster rate. It costs no extra latency: a hold must also wait
    for a message past ``g_k`` to know no newer one before ``g_k`` is still coming.

    **Staleness.** The clock is the newest stamp received from any stream. If a stream
    has had no message for more than ``stale_after`` seconds of that clock, the grid
    samples it has not covered are dropped instead of being invented once they are
    ``stale_after`` old: one :class:`StaleEvent` is recorded (and logged) per outage,
    and the dropped grid samples are counted in ``stale_samples``. When the stream comes
    back after a gap longer than ``stale_after``, the gap is not interpolated across
    either. ``stale_after`` must be longer than the slowest stream's message period.

    **Bad messages** (NaN or infinite stamp or values, wrong length, a stamp not after
    the stream's previous one) are skipped and counted in ``skipped[(stream, reason)]``
    (reasons: ``SKIP_REASONS``); the first of each kind is logged as a warning.

    **Cost.** Each push is O(number of streams + grid samples it completes), with no
    history kept beyond a ring buffer of ``stale_after * rate_hz + 3`` grid rows.

    **Output.** Each emitted sample goes to ``on_sample(time, vector)`` if given (the
    vector is a view into the ring buffer, valid only during the call: copy it to keep
    it); otherwise a copy is queued (at most ``max_queue``, the oldest go first) and
    :meth:`drain` returns the queue. ``push`` returns the number of samples it emitted.
    """

    def __init__(self, streams: Mapping[str, int], rate_hz: float, stale_after: float = 0.5, *,
                 method: Method = "linear",
                 on_sample: Callable[[float, np.ndarray], None] | None = None,
                 max_events: int = 1000, max_queue: int = 100_000) -> None:
        self.rate_hz = _check_rate(rate_hz)
        _check_method(method)
        if not streams:
            raise ResampleError("no streams to synchronise")
        if not (isinstance(stale_after, (int, float)) and math.isfinite(stale_after) and stale_after > 0):
            raise ResampleError(f"stale_after must be a positive number of seconds, got {stale_after!r}")
        self.stale_after = float(stale_after)
        self.method = method
        self.on_sample = on_sample
        self._streams: dict[str, _Stream] = {}
        offset = 0
        for name, width in streams.items():
            if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 1:
                raise ResampleError(f"stream {name!r}: width must be a positive integer, got {width!r}")
            width = int(width)
            self._streams[name] = _Stream(name, slice(offset, offset + width), width,
                                          last_v=np.empty(width), diff=np.empty(width))
            offset += width
        self.width = offset
        self.layout: dict[str, slice] = {n: s.columns for n, s in self._streams.items()}
        self._capacity = int(math.ceil(self.stale_after * self.rate_hz)) + 3
        self._buffer = np.empty((self._capacity, self.width))
        self._queue: deque[tuple[float, np.ndarray]] = deque(maxlen=max_queue)
        self.events: deque[StaleEvent] = deque(maxlen=max_events)
        self.skipped: dict[tuple[str, str], int] = {}
        self.reset()

    def reset(self) -> None:
        """Forget all messages (counters and events too), e.g. between two skills."""
        for s in self._streams.values():
            s.last_t, s.has_data, s.filled, s.stale = -math.inf, False, 0, False
        self._started = False
        self._next = 0  # the next grid index to emit or drop
        self._clock = -math.inf
        self._first_clock = math.nan
        self._queue.clear()
        self.events.clear()
        self.skipped.clear()
        self.n_emitted = 0
        self.n_stale_events = 0
        self.stale_samples = 0

    # -- public -----------------------------------------------------------------------

    @property
    def n_skipped(self) -> int:
        return sum(self.skipped.values())

    @property
    def stale_streams(self) -> list[str]:
        """The streams currently considered stale."""
        return [s.name for s in self._streams.values() if s.stale]

    def drain(self) -> list[tuple[float, np.ndarray]]:
        """The queued (time, vector) samples, oldest first (only without ``on_sample``)."""
        out = list(self._queue)
        self._queue.clear()
        return out

    def push(self, stream: str, stamp: float, vector) -> int:
        """Take one message; returns how many grid samples it completed."""
        s = self._streams.get(stream)
        if s is None:
            raise KeyError(f"unknown stream {stream!r}; streams: {list(self._streams)}")
        v = vector if isinstance(vector, np.ndarray) and vector.dtype == np.float64 \
            else np.asarray(vector, dtype=float)
        if v.shape != (s.width,) and v.size == s.width and v.ndim > 1:
            v = v.reshape(s.width)
        if v.shape != (s.width,):
            return self._skip(s, "wrong_length", f"{v.size} values, expected {s.width}")
        try:
            t = float(stamp)
        except (TypeError, ValueError):
            return self._skip(s, "nonfinite", f"stamp {stamp!r}")
        if not math.isfinite(t) or not np.isfinite(v).all():
            return self._skip(s, "nonfinite", f"stamp {t!r}" if not math.isfinite(t) else "values")
        if t <= s.last_t:
            return self._skip(s, "out_of_order", f"stamp {t!r} not after {s.last_t!r}")
        if math.isnan(self._first_clock):
            self._first_clock = t
        if t > self._clock:
            self._clock = t
            # First, so that the ring buffer never holds more than stale_after of lag.
            self._check_stale()
        if self._started:
            self._fill(s, t, v)
        s.last_v[:] = v
        s.last_t = t
        if s.stale:
            s.stale = False
            LOG.info("stream %r is back at %.6f", s.name, t)
        if not s.has_data:
            s.has_data = True
            if not self._started and all(x.has_data for x in self._streams.values()):
                self._start()
        return self._emit() if self._started else 0

    def stats(self) -> dict:
        """Counters for a status report."""
        return {"emitted": self.n_emitted, "stale_events": self.n_stale_events,
                "stale_samples": self.stale_samples, "skipped": dict(self.skipped),
                "stale_streams": self.stale_streams}

    # -- internals --------------------------------------------------------------------

    def _skip(self, s: _Stream, reason: str, detail: str) -> int:
        key = (s.name, reason)
        count = self.skipped.get(key, 0) + 1
        self.skipped[key] = count
        if count == 1:
            LOG.warning("stream %r: skipped a message (%s: %s); further ones are counted only",
                        s.name, reason, detail)
        return 0

    def _index_at_or_before(self, t: float) -> int:
        """The largest grid index k with g_k = k / rate_hz <= t."""
        rate = self.rate_hz
        k = math.floor(t * rate)
        if (k + 1) / rate <= t:
            return k + 1
        return k - 1 if k / rate > t else k

    def _index_at_or_after(self, t: float) -> int:
        """The smallest grid index k with g_k >= t."""
        k = self._index_at_or_before(t)
        return k if k / self.rate_hz == t else k + 1

    def _start(self) -> None:
        # Every stream has one message; grid times after all of them are coverable by
        # interpolation from each stream's latest message onwards.
        latest = max(x.last_t for x in self._streams.values())
        self._next = self._index_at_or_before(latest) + 1
        for x in self._streams.values():
            x.filled = self._next - 1
        self._started = True

    def _drop_until(self, k: int) -> None:
        """Drop the undecided grid samples before index k (they cannot be completed)."""
        if k > self._next:
            self.stale_samples += k - self._next
            self._next = k

    def _fill(self, s: _Stream, t: float, v: np.ndarray) -> None:
        rate = self.rate_hz
        k_end = self._index_at_or_before(t)
        t0 = s.last_t
        if t - t0 > self.stale_after:
            # A gap longer than the staleness limit is not interpolated across: the grid
            # samples strictly inside it cannot be completed.
            if not s.stale:
                self._record_stale(s, t)
            self._drop_until(self._index_at_or_after(t))
            t0 = t
        k = max(s.filled + 1, self._next)
        if k > k_end:
            s.filled = max(s.filled, k_end)
            return
        if k_end - self._next >= self._capacity:  # cannot happen: staleness bounds the lag
            raise AssertionError("synchroniser ring buffer overrun")
        cols = s.columns
        buffer, cap = self._buffer, self._capacity
        if self.method == "linear":
            np.subtract(v, s.last_v, out=s.diff)
            span = t - t0
            while k <= k_end:
                row = buffer[k % cap, cols]
                w = 1.0 if span <= 0 else (k / rate - t0) / span
                np.multiply(s.diff, w, out=row)
                row += s.last_v
                k += 1
        else:
            while k <= k_end:
                g = k / rate
                buffer[k % cap, cols] = v if g >= t else s.last_v
                k += 1
        s.filled = k_end

    def _emit(self) -> int:
        done = min(x.filled for x in self._streams.values())
        n = 0
        rate, cap = self.rate_hz, self._capacity
        while self._next <= done:
            k = self._next
            row = self._buffer[k % cap]
            if self.on_sample is not None:
                self.on_sample(k / rate, row)
            else:
                self._queue.append((k / rate, row.copy()))
            self._next = k + 1
            n += 1
        self.n_emitted += n
        return n

    def _record_stale(self, s: _Stream, now: float) -> None:
        s.stale = True
        s.outages += 1
        self.n_stale_events += 1
        event = StaleEvent(s.name, s.last_t if s.has_data else None, now)
        self.events.append(event)
        # the first outage of a stream is news; the later ones are counted (n_stale_events,
        # events), not each logged: a node catching up on a queue has dozens in a second
        LOG.log(logging.WARNING if s.outages == 1 else logging.DEBUG,
                "stream %r is stale: no message since %s (now %.6f, limit %.3f s); grid "
                "samples are dropped, not invented%s", s.name,
                "its start" if event.last_stamp is None else f"{event.last_stamp:.6f}",
                now, self.stale_after, "" if s.outages == 1 else f" (outage {s.outages})")

    def _check_stale(self) -> None:
        horizon = self._clock - self.stale_after
        any_stale = False
        for x in self._streams.values():
            last = x.last_t if x.has_data else self._first_clock
            if last < horizon:
                any_stale = True
                if not x.stale:
                    self._record_stale(x, self._clock)
        if any_stale and self._started:
            # Grid samples older than the limit that are still incomplete are dropped.
            self._drop_until(self._index_at_or_after(horizon))
