"""The Redis sample buffer: every sample of every stream kept for the last couple of
minutes, so that when an anomaly is flagged the diagnosis can ask for the window around
it, including the part after the anomaly that has not happened yet.

Writing. ``append`` only validates, encodes and queues (a few microseconds, never a
network call, never an exception about Redis): a monitor's control loop must not stall
or crash because Redis is slow or restarting. A background flusher sends what is queued
every ``flush_interval_s`` as one pipelined round trip of XADDs (hundreds of samples per
round trip instead of one), each ID derived from the sample time (see ``encoding``), with
MINID trimming for the retention.

Outages. When Redis goes away the flusher keeps everything locally (bounded per stream),
retries with backoff and, once connected again, first asks Redis what it still holds
(the stream's newest ID) and sends exactly what comes after, in order. A Redis that
restarted empty therefore gets back the recent samples the buffer still holds
(``local_horizon_s``), and one that kept its data gets nothing twice: Redis itself
refuses an ID that is not above the stream's newest.

Reading. ``window`` waits until the stream has passed the window's end, then serves it
from Redis merged with the samples of this process not yet written (or entirely from
local memory when that covers it, so a window is served while Redis is down), or raises
``WindowUnavailable`` saying why not.

One writer per stream (the stream's ID sequence lives in that writer); any number of
readers, in any process, through their own ``SampleBuffer``.
"""
from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from typing import NamedTuple

import numpy as np
import redis
from numpy.typing import ArrayLike
from redis.backoff import NoBackoff
from redis.connection import Connection, parse_url
from redis.exceptions import (
    ConnectionError as RedisConnectionError,
    OutOfMemoryError,
    ReadOnlyError,
    ResponseError,
    TimeoutError as RedisTimeoutError,
)
from redis.retry import Retry

from .config import BufferConfig, normalize_url
from .encoding import (
    FIELD,
    SampleCodec,
    SampleRejected,
    StreamIds,
    StreamMeta,
    format_id,
    make_id,
    pack_xadd,
    parse_id,
    time_ms,
)
from .errors import SampleBufferError, SampleFormatError, WindowUnavailable

log = logging.getLogger(__name__)

_COUNTERS = ("appended", "written", "replayed", "duplicates", "rejected", "dropped",
             "skipped_width", "skipped_nonfinite", "skipped_time")
# Server replies that mean "not now" rather than "never": the samples are kept and resent.
_TRANSIENT_PREFIXES = ("LOADING", "OOM", "READONLY", "MISCONF", "BUSY", "TRYAGAIN",
                       "MASTERDOWN", "NOREPLICAS", "CLUSTERDOWN")
_LINK_ERRORS = (RedisConnectionError, RedisTimeoutError, OSError)
_PAGE = 5000  # entries per XRANGE while reading a window
_IDLE_PING_S = 0.5  # an idle flusher checks the server this often: a restart that lost
                    # data is noticed (and repaired) even when no stream is appending
_Entry = tuple  # (t: float, id: int, payload: bytes)


class Window(NamedTuple):
    """Samples of one stream in a time range, oldest first."""

    times: np.ndarray  # (n,) s
    values: np.ndarray  # (n, width)


@dataclass(frozen=True)
class BufferStats:
    """Counters since the buffer was created (of one stream, or summed over all).

    ``appended`` samples were accepted; each is eventually ``written`` (once), dropped
    (``dropped``: the local bound was exceeded during an outage) or still ``pending``.
    ``replayed``: written again after Redis lost them. ``duplicates``: refused by Redis
    as already stored; ``rejected``: refused for another reason (logged). ``skipped_*``:
    not accepted (wrong width, NaN/inf, time not after the previous sample's).
    """

    appended: int = 0
    written: int = 0
    replayed: int = 0
    duplicates: int = 0
    rejected: int = 0
    dropped: int = 0
    skipped_width: int = 0
    skipped_nonfinite: int = 0
    skipped_time: int = 0
    pending: int = 0
    reconnects: int = 0
    connected: bool = False


class _Stream:
    """One stream's local state. Its samples are, oldest first: ``sent`` (acknowledged
    by the current server, kept for local windows and replay), ``inflight`` (in the
    round trip being made) and ``unsent``."""

    __slots__ = ("name", "meta", "codec", "key", "ids", "last_t", "sent", "inflight", "unsent",
                 "acked", "synced", "contacted", "replay_until", "lost", "losing", "counts")

    def __init__(self, name: str, meta: StreamMeta, key: bytes) -> None:
        self.name, self.meta, self.key = name, meta, key
        self.codec = SampleCodec(meta.width)
        self.ids = StreamIds()
        self.last_t = -math.inf
        self.sent: deque[_Entry] = deque()
        self.inflight: list[_Entry] = []
        self.unsent: deque[_Entry] = deque()
        self.acked: int | None = None  # newest ID the current server holds
        self.synced = False  # compared with the server since the last (re)connection
        self.contacted = False  # compared with a server at least once
        self.replay_until = -1  # entries up to this ID are being written a second time
        self.lost: deque[tuple[float, float]] = deque(maxlen=64)  # dropped time ranges
        self.losing = False  # the newest range in `lost` is still growing
        self.counts = dict.fromkeys(_COUNTERS, 0)

    def first(self) -> _Entry | None:
        for part in (self.sent, self.inflight, self.unsent):
            if part:
                return part[0]
        return None

    def newest(self) -> _Entry | None:
        for part in (self.unsent, self.inflight, self.sent):
            if part:
                return part[-1]
        return None

    def pending(self) -> int:
        return len(self.inflight) + len(self.unsent)


class _Transient(Exception):
    """The server is up but refused writes for now (loading, OOM, read-only)."""


class _Throttle:
    """At most one log line per key and period, so a stream of bad samples (100 Hz) does
    not become a stream of log lines."""

    def __init__(self, period: float = 10.0) -> None:
        self.period = period
        self._last: dict[object, float] = {}

    def ready(self, key: object) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self.period:
            self._last[key] = now
            return True
        return False


def _is_transient(error: ResponseError) -> bool:
    return isinstance(error, (OutOfMemoryError, ReadOnlyError)) or \
        str(error).startswith(_TRANSIENT_PREFIXES)


class SampleBuffer:
    """Append samples of named streams to Redis; read windows of them back.

    ``url``: ``redis://host:port/db``, ``unix:///path.sock`` or a socket path (default
    ``redis://127.0.0.1:6379/0``). Thread-safe. Close it (or use it as a context
    manager) to write what is still queued.
    """

    def __init__(self, url: str | os.PathLike[str] | None = None,
                 config: BufferConfig | None = None) -> None:
        self.url = normalize_url(url)
        self.config = config if config is not None else BufferConfig()
        timeouts = dict(socket_timeout=self.config.socket_timeout_s,
                        socket_connect_timeout=self.config.socket_timeout_s,
                        retry=Retry(NoBackoff(), 0))  # we retry ourselves, knowingly
        # Readers (window) share a pool. The flusher owns one raw connection, so that a
        # broken link always surfaces as an error (redis-py's pool would silently reconnect
        # and the first batch would reach a restarted server before it is compared).
        self._reader = redis.Redis.from_url(self.url, **timeouts)
        params = parse_url(self.url)
        connection_class = params.pop("connection_class", Connection)
        self._writer = connection_class(**params, **timeouts)
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._waiters = 0
        self._streams: dict[str, _Stream] = {}
        self._order: list[_Stream] = []
        self._turn = 0
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self._connected = False
        self._down_since: float | None = None
        self._ever_connected = False
        self._reconnects = 0
        self._last_error = ""
        self._last_io = 0.0
        self._throttle = _Throttle()
        self._wake_at = max(1, self.config.max_batch // 2)

    # ------------------------------------------------------------------ writing

    def declare(self, stream: str, width: int, channels: Sequence[str] = (),
                rate: float | None = None) -> StreamMeta:
        """Declare a stream's width (and optional channel names and nominal rate, stored
        for readers). A stream appended without a declaration gets the width of its
        first sample. Re-declaring with another width is a ValueError."""
        if not isinstance(stream, str) or not stream:
            raise ValueError(f"stream name must be a non-empty string, got {stream!r}")
        meta = StreamMeta(width, tuple(channels), rate)
        with self._lock:
            if self._closed:
                raise SampleBufferError("the sample buffer is closed")
            existing = self._streams.get(stream)
            if existing is None:
                s = _Stream(stream, meta, self.config.stream_key(stream))
                self._streams[stream] = s
                self._order.append(s)
            elif existing.meta.width != meta.width:
                raise ValueError(f"stream {stream!r} is declared with width "
                                 f"{existing.meta.width}, not {meta.width}")
            elif existing.meta != meta:
                existing.meta, existing.synced = meta, False  # rewrite the metadata
        self._ensure_thread()
        return meta

    def append(self, stream: str, t: float, values: ArrayLike) -> bool:
        """Queue one sample; True if accepted. Never blocks on Redis and never raises
        because of it; a bad sample (wrong width, NaN/inf, time not after the previous
        sample's) is skipped, counted and logged, and gives False."""
        s = self._streams.get(stream)
        if s is None:
            s = self._declare_from(stream, values)
            if s is None:
                return False
        try:
            t = float(t)
            payload = s.codec.encode(t, values)
        except SampleRejected as rejected:
            self._skip(s, rejected.reason, str(rejected))
            return False
        except (TypeError, ValueError) as error:
            self._skip(s, "time", f"sample time is not a number ({error})")
            return False
        with self._lock:
            previous = s.last_t
            if t > previous:
                s.last_t = t
                s.unsent.append((t, s.ids.next(t), payload))
                s.counts["appended"] += 1
                dropped = self._bound(s) if len(s.sent) + len(s.unsent) + len(s.inflight) \
                    > self.config.max_local_samples else 0
                if self._waiters:
                    self._cond.notify_all()
                backlog = len(s.unsent)
        if t <= previous:
            self._skip(s, "time", f"time {t!r} is not after the previous sample's {previous!r}")
            return False
        if dropped and self._throttle.ready((stream, "dropped")):
            log.warning("stream %r: %d samples held locally (max_local_samples) while Redis at "
                        "%s is unreachable: dropping the oldest unwritten ones (%d so far)",
                        stream, self.config.max_local_samples, self.url, s.counts["dropped"])
        if backlog >= self._wake_at:
            self._wake.set()
        return True

    def flush(self, timeout: float | None = 10.0) -> bool:
        """Wait until every sample appended before this call is in Redis (or dropped);
        False if that did not happen within ``timeout`` s (None: no limit)."""
        with self._lock:
            targets = [(s, s.ids.last) for s in self._order if s.ids.last is not None]
        if not targets:
            return True
        self._ensure_thread()
        self._wake.set()
        deadline = math.inf if timeout is None else time.monotonic() + timeout
        with self._cond:
            self._waiters += 1
            try:
                while True:
                    if all(_done(s, target) for s, target in targets):
                        return True
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        return False
                    self._wake.set()
                    self._cond.wait(min(remaining, 0.05))
            finally:
                self._waiters -= 1

    def close(self, timeout: float = 5.0) -> bool:
        """Write what is queued (waiting up to ``timeout`` s), then stop. True if
        nothing was left unwritten."""
        if self._closed:
            return True
        flushed = self.flush(timeout) if self._thread is not None else True
        with self._lock:
            self._closed = True
            pending = sum(s.pending() for s in self._order)
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(self.config.socket_timeout_s + 1.0)
        self._writer.disconnect()
        self._reader.close()
        if pending:
            log.warning("sample buffer closed with %d samples not written to Redis at %s",
                        pending, self.url)
        return flushed and not pending

    def __enter__(self) -> SampleBuffer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ reading

    def window(self, stream: str, t: float, before: float, after: float,
               timeout: float | None = None, *, partial: bool = False) -> Window:
        """The samples of ``stream`` with times in ``[t - before, t + after]``.

        Blocks until the stream's newest sample reaches ``t + after`` (the window is
        then complete: samples arrive in time order), up to ``timeout`` wall seconds
        (default ``after + config.window_grace_s``). Raises WindowUnavailable
        (``reason``: ``expired`` / ``not_arrived`` / ``unreachable`` / ``lost``) rather
        than return a window with a part missing; with ``partial=True`` a window whose
        start is no longer (or not yet) held, or that has a hole, is returned as it is.
        """
        t, before, after = float(t), float(before), float(after)
        if not (math.isfinite(t) and math.isfinite(before) and math.isfinite(after)) \
                or before < 0 or after < 0:
            raise ValueError(f"window needs finite t and before, after >= 0; got "
                             f"{t}, {before}, {after}")
        start, end = t - before, t + after
        wait_s = after + self.config.window_grace_s if timeout is None else max(0.0, float(timeout))
        deadline = time.monotonic() + wait_s
        remote: _Remote | None = None
        while True:
            local = self._local_bounds(stream)
            if local is not None and local[0] <= start and local[1] >= end:
                return self._serve(stream, start, end, None, partial)
            error: Exception | None = None
            try:
                remote = self._remote_bounds(stream)
                newest = max(local[1] if local else -math.inf,
                             remote.newest_t if remote and remote.newest_t is not None
                             else -math.inf)
                if newest >= end:
                    return self._serve(stream, start, end, remote, partial)
            except _LINK_ERRORS as link_error:
                error = link_error
                newest = local[1] if local else -math.inf
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise self._unavailable(stream, start, end, local, remote, error, newest, wait_s)
            self._wait_for(stream, end, local, remote if error is None else None,
                           min(remaining, 0.25))

    def stream_info(self, stream: str) -> StreamMeta:
        """A stream's metadata, from this buffer or from Redis."""
        s = self._streams.get(stream)
        if s is not None:
            return s.meta
        raw = self._reader.hget(self.config.meta_key, stream)
        if raw is None:
            raise SampleBufferError(f"no stream {stream!r} in this buffer or in Redis at "
                                    f"{self.url}")
        return StreamMeta.from_json(raw, stream)

    def streams(self) -> list[str]:
        """Names of the streams of this buffer and (if reachable) of Redis."""
        names = set(self._streams)
        try:
            names.update(k.decode() for k in self._reader.hkeys(self.config.meta_key))
        except _LINK_ERRORS:
            pass
        return sorted(names)

    def stats(self, stream: str | None = None) -> BufferStats:
        with self._lock:
            chosen = self._order if stream is None else [self._streams[stream]]
            totals = dict.fromkeys(_COUNTERS, 0)
            for s in chosen:
                for name, value in s.counts.items():
                    totals[name] += value
            pending = sum(s.pending() for s in chosen)
        return BufferStats(**totals, pending=pending, reconnects=self._reconnects,
                           connected=self._connected)

    @property
    def connected(self) -> bool:
        """Whether the flusher's last contact with Redis succeeded."""
        return self._connected

    def __repr__(self) -> str:
        return (f"SampleBuffer({self.url!r}, streams={len(self._streams)}, "
                f"connected={self._connected})")

    # -------------------------------------------------------- writing internals

    def _declare_from(self, stream: str, values: ArrayLike) -> _Stream | None:
        if self._closed:
            return None
        try:
            width = int(np.asarray(values, dtype=np.float64).size)
        except (TypeError, ValueError):
            width = 0
        if width < 1:
            log.warning("stream %r: first sample has no usable values; not declared", stream)
            return None
        try:
            self.declare(stream, width)
        except SampleBufferError:
            return None
        log.info("stream %r declared by its first sample: width %d", stream, width)
        return self._streams[stream]

    def _skip(self, s: _Stream, reason: str, message: str) -> None:
        with self._lock:
            s.counts["skipped_" + reason] += 1
            count = s.counts["skipped_" + reason]
        if self._throttle.ready((s.name, reason)):
            log.warning("stream %r: sample skipped: %s (%d skipped for this reason so far)",
                        s.name, message, count)

    def _bound(self, s: _Stream) -> int:
        """Enforce max_local_samples (lock held): forget written samples first, then drop
        the oldest unwritten one. Returns how many unwritten were dropped."""
        excess = len(s.sent) + len(s.inflight) + len(s.unsent) - self.config.max_local_samples
        dropped = 0
        while excess > 0 and s.sent:
            s.sent.popleft()
            excess -= 1
        while excess > 0 and len(s.unsent) > 1:
            t = s.unsent.popleft()[0]
            # Drops take the oldest unwritten sample, so consecutive drops with no write
            # in between are consecutive samples: one range.
            if s.losing and s.lost:
                s.lost[-1] = (s.lost[-1][0], t)
            else:
                s.lost.append((t, t))
                s.losing = True
            excess -= 1
            dropped += 1
        s.counts["dropped"] += dropped
        return dropped

    def _forget_old(self, s: _Stream) -> None:
        horizon = s.last_t - self.config.local_horizon_s
        sent = s.sent
        while sent and sent[0][0] < horizon:
            sent.popleft()

    def _ensure_thread(self) -> None:
        if self._thread is None:
            with self._lock:
                if self._thread is None and not self._closed:
                    self._thread = threading.Thread(target=self._run, daemon=True,
                                                    name="sample-buffer-flusher")
                    self._thread.start()

    def _run(self) -> None:
        backoff = self.config.reconnect_min_s
        while not self._stop.is_set():
            self._wake.wait(self.config.flush_interval_s)
            self._wake.clear()
            try:
                if not self._connected:
                    self._connect()
                while self._send_batch() and not self._stop.is_set():
                    pass
                if time.monotonic() - self._last_io > _IDLE_PING_S:
                    self._roundtrip(b"*1\r\n$4\r\nPING\r\n", 1)
                backoff = self.config.reconnect_min_s
            except (*_LINK_ERRORS, _Transient) as error:
                self._disconnected(error)
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self.config.reconnect_max_s)
            except Exception as error:  # never let the flusher die: samples would pile up
                log.exception("sample buffer flusher: unexpected error; retrying")
                self._disconnected(error)
                self._stop.wait(self.config.reconnect_max_s)
        self._writer.disconnect()

    def _connect(self) -> None:
        self._writer.disconnect()
        self._writer.connect()
        with self._lock:
            for s in self._order:
                s.synced = False
            self._connected = True
        if self._down_since is not None:
            self._reconnects += self._ever_connected
            log.info("Redis at %s reachable%s after %.1f s: writing the %d samples held",
                        self.url, " again" if self._ever_connected else "",
                        time.monotonic() - self._down_since, sum(s.pending() for s in self._order))
        self._down_since = None
        self._ever_connected = True

    def _disconnected(self, error: BaseException) -> None:
        self._writer.disconnect()
        self._connected = False
        self._last_error = f"{type(error).__name__}: {error}"
        if self._down_since is None:
            self._down_since = time.monotonic()
            log.warning("Redis at %s %s (%s): keeping samples locally (up to %d per stream) "
                        "and retrying", self.url,
                        "refuses writes" if isinstance(error, _Transient) else "unreachable",
                        self._last_error, self.config.max_local_samples)

    def _roundtrip(self, packed: bytes, n: int) -> list:
        """Send ``n`` pipelined commands; their replies, errors as values."""
        self._writer.send_packed_command([packed], check_health=False)
        self._last_io = time.monotonic()
        replies = []
        for _ in range(n):
            try:
                replies.append(self._writer.read_response())
            except ResponseError as error:
                replies.append(error)
        return replies

    def _sync(self, streams: list[_Stream]) -> None:
        """Compare streams with what the server holds, after a (re)connection: fix stale
        or incompatible streams, (re)write metadata, and set what to send next."""
        conn, meta_key = self._writer, self.config.meta_key
        queries = []
        for s in streams:
            queries += [("HGET", meta_key, s.name), ("XREVRANGE", s.key, "+", "-", "COUNT", 1)]
        replies = self._roundtrip(b"".join(conn.pack_commands(queries)), len(queries))
        writes, tops, notes = [], [], []
        for i, s in enumerate(streams):
            raw_meta, newest = replies[2 * i], replies[2 * i + 1]
            for reply in (raw_meta, newest):
                if isinstance(reply, ResponseError) and _is_transient(reply):
                    raise _Transient(str(reply))
            reset = ""
            if isinstance(newest, ResponseError):
                reset, top = f"its key is not a stream ({newest})", None
            else:
                top = parse_id(newest[0][0]) if newest else None
            existing = None
            if isinstance(raw_meta, bytes):
                try:
                    existing = StreamMeta.from_json(raw_meta, s.name)
                except SampleFormatError as error:
                    reset = reset or str(error)
            if existing is not None and existing.width != s.meta.width:
                reset = reset or f"it holds width {existing.width}, now {s.meta.width}"
            with self._lock:
                first, contacted, acked = s.first(), s.contacted, s.acked
            if not contacted and top is not None and first is not None and top >= first[1]:
                reset = reset or (f"it holds samples up to ID {format_id(top).decode()}, after "
                                  f"this buffer's first one (t={first[0]:.3f}): a previous run's")
            if reset:
                writes.append(("DEL", s.key))
                notes.append((logging.WARNING, "stream %r in Redis at %s deleted: %s",
                              (s.name, self.url, reset)))
                top = None
            elif contacted and acked is not None and (top is None or top < acked):
                notes.append((logging.WARNING, "Redis at %s lost samples of stream %r (restarted "
                              "without them?): re-sending those still held locally",
                              (self.url, s.name)))
            writes.append(("HSET", meta_key, s.name, s.meta.to_json()))
            tops.append(top)
        for reply in self._roundtrip(b"".join(conn.pack_commands(writes)), len(writes)):
            if isinstance(reply, ResponseError):
                if _is_transient(reply):
                    raise _Transient(str(reply))
                log.error("sample buffer: Redis refused metadata: %s", reply)
        with self._lock:
            for s, top in zip(streams, tops):
                floor = -1 if top is None else top
                moved = None
                while s.sent and s.sent[-1][1] > floor:
                    entry = s.sent.pop()
                    moved = moved or entry
                    s.unsent.appendleft(entry)
                while s.unsent and s.unsent[0][1] <= floor:  # stored; the ack was lost
                    s.sent.append(s.unsent.popleft())
                if moved is not None and s.contacted:
                    s.replay_until = max(s.replay_until, moved[1])
                    notes.append((logging.INFO, "stream %r: re-sending samples from t=%.3f",
                                  (s.name, s.unsent[0][0])))
                s.acked, s.synced, s.contacted = top, True, True
        for level, message, args in notes:
            log.log(level, message, *args)

    def _send_batch(self) -> bool:
        """One pipelined round trip of queued samples; True if more may be queued."""
        with self._lock:  # after a reconnection, also idle streams: Redis may have lost them
            unsynced = [s for s in self._order if not s.synced and (s.unsent or s.sent)]
        if unsynced:
            self._sync(unsynced)
        budget = self.config.max_batch
        batch: list[_Stream] = []
        with self._lock:
            n = len(self._order)
            self._turn += 1
            for i in range(n):  # start at a different stream each time: fair catch-up
                s = self._order[(self._turn + i) % n]
                if not s.synced or not s.unsent:
                    continue
                take = min(len(s.unsent), budget)
                popleft = s.unsent.popleft
                s.inflight = [popleft() for _ in range(take)]
                batch.append(s)
                budget -= take
                if not budget:
                    break
        if not batch:
            return False
        parts = []
        retention = self.config.retention_s
        for s in batch:
            entries = s.inflight
            for entry in entries[:-1]:
                parts.append(pack_xadd(s.key, entry[1], entry[2]))
            last = entries[-1]
            minid = make_id(time_ms(max(0.0, last[0] - retention)), 0)
            parts.append(pack_xadd(s.key, last[1], last[2], minid))
        try:
            replies = self._roundtrip(b"".join(parts), len(parts))
        except BaseException:
            with self._lock:  # unknown which were stored: put back, compare on reconnect
                for s in batch:
                    s.unsent.extendleft(reversed(s.inflight))
                    s.inflight = []
                    s.synced = False
            raise
        refused: list[tuple[str, str]] = []
        transient = ""
        with self._lock:
            at = 0
            for s in batch:
                entries, counts = s.inflight, s.counts
                done = len(entries)
                for j, reply in enumerate(replies[at:at + len(entries)]):
                    if isinstance(reply, ResponseError):
                        if _is_transient(reply):
                            done, transient = j, str(reply)
                            break
                        if "equal or smaller" in str(reply):
                            counts["duplicates"] += 1
                        else:
                            counts["rejected"] += 1
                            refused.append((s.name, str(reply)))
                    elif entries[j][1] <= s.replay_until:
                        counts["replayed"] += 1
                    else:
                        counts["written"] += 1
                at += len(entries)
                if done:
                    s.sent.extend(entries[:done])
                    s.acked = entries[done - 1][1]
                    s.losing = False
                if done < len(entries):
                    s.unsent.extendleft(reversed(entries[done:]))
                    s.synced = False
                s.inflight = []
                self._forget_old(s)
            if self._waiters:
                self._cond.notify_all()
        for name, message in refused:
            if self._throttle.ready((name, "refused")):
                log.error("stream %r: Redis refused a sample: %s", name, message)
        if transient:
            raise _Transient(transient)
        return budget == 0

    # -------------------------------------------------------- reading internals

    def _local_bounds(self, stream: str) -> tuple[float, float] | None:
        s = self._streams.get(stream)
        if s is None:
            return None
        with self._lock:
            first, newest = s.first(), s.newest()
        return None if first is None else (first[0], newest[0])

    def _remote_bounds(self, stream: str) -> _Remote | None:
        key = self.config.stream_key(stream)
        with self._reader.pipeline(transaction=False) as pipe:
            pipe.hget(self.config.meta_key, stream)
            pipe.xrange(key, "-", "+", count=1)
            pipe.xrevrange(key, "+", "-", count=1)
            try:
                raw_meta, first, last = pipe.execute()
            except ResponseError as error:
                raise SampleFormatError(f"stream {stream!r}: {error}") from None
        if raw_meta is None:
            return None
        codec = SampleCodec(StreamMeta.from_json(raw_meta, stream).width)
        if not first or not last:
            return _Remote(codec, None, None, None)
        return _Remote(codec, codec.decode_time(_payload(first[0], stream), stream),
                       codec.decode_time(_payload(last[0], stream), stream), last[0][0])

    def _remote_entries(self, stream: str, start: float, end: float) -> list[tuple[int, bytes]]:
        if end < 0:
            return []
        key = self.config.stream_key(stream)
        low: bytes = format_id(make_id(max(0, time_ms(start)), 0))  # sample times are >= 0
        high = b"%d" % time_ms(end)
        found: list[tuple[int, bytes]] = []
        while True:
            page = self._reader.xrange(key, low, high, count=_PAGE)
            found += [(parse_id(ident), _payload((ident, fields), stream))
                      for ident, fields in page]
            if len(page) < _PAGE:
                return found
            low = b"(" + page[-1][0]

    def _serve(self, stream: str, start: float, end: float, remote: _Remote | None,
               partial: bool) -> Window:
        s = self._streams.get(stream)
        merged: dict[int, bytes] = {}
        oldest = math.inf
        codec: SampleCodec | None = None
        if remote is not None and remote.oldest_t is not None:
            codec, oldest = remote.codec, remote.oldest_t
            if remote.oldest_t <= end:
                merged.update(self._remote_entries(stream, start, end))
        lost: list[tuple[float, float]] = []
        if s is not None:
            with self._lock:
                first = s.first()
                entries = [e for e in chain(s.sent, s.inflight, s.unsent) if start <= e[0] <= end]
                lost = [r for r in s.lost if r[0] <= end and r[1] >= start]
            if first is not None:
                oldest = min(oldest, first[0])
            if codec is not None and codec.width != s.codec.width:
                raise SampleFormatError(f"stream {stream!r}: Redis holds width {codec.width}, "
                                        f"this buffer writes width {s.codec.width}")
            codec = s.codec
            merged.update((e[1], e[2]) for e in entries)
        if codec is None:
            raise SampleBufferError(f"stream {stream!r}: no metadata")
        if not partial:
            if oldest > start:
                held = ("no sample" if oldest == math.inf
                        else f"the oldest sample held is at {oldest:.3f}")
                raise WindowUnavailable(stream, start, end, "expired",
                                        f"{held} (Redis keeps {self.config.retention_s:g} s, this "
                                        f"process {self.config.local_horizon_s:g} s)")
            if lost:
                raise WindowUnavailable(stream, start, end, "lost",
                                        f"samples in [{lost[0][0]:.3f}, {lost[-1][1]:.3f}] were "
                                        f"dropped while Redis was unreachable (more than "
                                        f"max_local_samples={self.config.max_local_samples} held)")
        times, values = codec.decode([merged[k] for k in sorted(merged)], stream)
        keep = (times >= start) & (times <= end)
        return Window(times[keep], values[keep])

    def _wait_for(self, stream: str, end: float, local: tuple[float, float] | None,
                  remote: _Remote | None, timeout: float) -> None:
        """Wait (at most ``timeout`` s) for news: a local append that reaches ``end``, a
        new entry in Redis, or just time passing while Redis is away."""
        s = self._streams.get(stream)
        if s is not None and local is not None and local[1] < end:
            with self._cond:
                self._waiters += 1
                try:
                    self._cond.wait_for(
                        lambda: (e := s.newest()) is not None and e[0] >= end, timeout)
                finally:
                    self._waiters -= 1
            return
        if remote is None:
            time.sleep(min(timeout, 0.05))
            return
        block_ms = max(1, int(timeout * 1000))
        try:
            self._reader.xread({self.config.stream_key(stream): remote.newest_id or b"0-0"},
                               count=1, block=block_ms)
        except _LINK_ERRORS:
            time.sleep(min(timeout, 0.05))

    def _unavailable(self, stream: str, start: float, end: float,
                     local: tuple[float, float] | None, remote: _Remote | None,
                     error: Exception | None, newest: float, waited: float) -> WindowUnavailable:
        held = f"the local copy covers [{local[0]:.3f}, {local[1]:.3f}]" if local else \
            "this process holds none of it"
        if error is not None and not (local and local[0] <= start):  # Redis was needed
            return WindowUnavailable(stream, start, end, "unreachable",
                                     f"Redis at {self.url} unreachable ({type(error).__name__}: "
                                     f"{error}) for {waited:.2f} s and {held}")
        if newest == -math.inf:
            where = "no such stream in Redis" if remote is None else "the stream is empty"
            return WindowUnavailable(stream, start, end, "not_arrived",
                                     f"{where} at {self.url} (prefix {self.config.prefix!r}) "
                                     f"after waiting {waited:.2f} s")
        return WindowUnavailable(stream, start, end, "not_arrived",
                                 f"the newest sample is at {newest:.3f}, before the window's end, "
                                 f"after waiting {waited:.2f} s")


class _Remote(NamedTuple):
    codec: SampleCodec
    oldest_t: float | None
    newest_t: float | None
    newest_id: bytes | None


def _payload(entry: tuple, stream: str) -> bytes:
    fields = entry[1]
    payload = fields.get(FIELD) if isinstance(fields, dict) else None
    if payload is None:
        raise SampleFormatError(f"stream {stream!r}: entry {entry[0]!r} has no field {FIELD!r}")
    return payload


def _done(s: _Stream, target: int) -> bool:
    first = s.inflight[0] if s.inflight else (s.unsent[0] if s.unsent else None)
    return first is None or first[1] > target

