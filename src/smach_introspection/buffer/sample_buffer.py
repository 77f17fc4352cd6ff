"""The Redis sample buffer: every sample of every stream kept for the last couple of
minutes, so that when an anomaly is flagged the diagnosis can ask for the window around
it, including the part after the anomaly that has not happened yet.

Writing. ``append`` only validates, encodes and queues (a few microseconds, never a
network call, never an exception about Redis): a monitor's control loop must not stall
or crash because Redis is slow or restarting. The ``flusher`` thread sends the queue in
pipelined batches and repairs a Redis that restarted.

Reading. ``window`` (see ``reader``) serves a time range of a stream from Redis merged
with what this process holds, waiting for the part that has not arrived yet.

One writer per stream (the stream's ID sequence lives in that writer); any number of
readers, in any process, through their own ``SampleBuffer``. The local state all parts
share is ``streams.StreamTable``.
"""
from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike
from redis.backoff import NoBackoff
from redis.retry import Retry

from .config import BufferConfig, normalize_url
from .encoding import SampleRejected, StreamMeta
from .errors import SampleBufferError
from .flusher import Flusher
from .reader import Window, WindowReader
from .streams import COUNTERS, BufferStats, Entry, StreamState, StreamTable
from .throttle import LogThrottle

log = logging.getLogger(__name__)

__all__ = ["BufferStats", "SampleBuffer", "Window"]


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
                        retry=Retry(NoBackoff(), 0))  # the flusher retries itself, knowingly
        self._table = StreamTable()
        self._lock = self._table.lock
        self._streams = self._table.by_name
        self._throttle = LogThrottle()
        self._reader = WindowReader(self.url, self.config, self._table, **timeouts)
        self._flusher = Flusher(self.url, self.config, self._table, self._throttle, **timeouts)
        self._closed = False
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
                self._table.add(StreamState(stream, meta, self.config.stream_key(stream)))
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
        table = self._table
        with self._lock:
            previous = s.last_t
            if t > previous:
                s.last_t = t
                s.unsent.append(Entry(t, s.ids.next(t), payload))
                s.counts["appended"] += 1
                max_local = self.config.max_local_samples
                dropped = s.bound(max_local) if s.held() > max_local else 0
                table.notify()
                backlog = len(s.unsent)
        if t <= previous:
            self._skip(s, "time", f"time {t!r} is not after the previous sample's {previous!r}")
            return False
        if dropped and self._throttle.ready((stream, "dropped")):
            log.warning("stream %r: %d samples held locally (max_local_samples) while Redis at "
                        "%s is unreachable: dropping the oldest unwritten ones (%d so far)",
                        stream, self.config.max_local_samples, self.url, s.counts["dropped"])
        if backlog >= self._wake_at:
            self._flusher.wake.set()
        return True

    def flush(self, timeout: float | None = 10.0) -> bool:
        """Wait until every sample appended before this call is in Redis (or dropped);
        False if that did not happen within ``timeout`` s (None: no limit)."""
        table = self._table
        with self._lock:
            targets = [(s, s.ids.last) for s in table.order if s.ids.last is not None]
        if not targets:
            return True
        self._ensure_thread()
        wake = self._flusher.wake
        wake.set()
        deadline = math.inf if timeout is None else time.monotonic() + timeout
        with table.cond:
            table.waiters += 1
            try:
                while True:
                    if all(s.written_through(target) for s, target in targets):
                        return True
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        return False
                    wake.set()
                    table.cond.wait(min(remaining, 0.05))
            finally:
                table.waiters -= 1

    def close(self, timeout: float = 5.0) -> bool:
        """Write what is queued (waiting up to ``timeout`` s), then stop. True if
        nothing was left unwritten."""
        if self._closed:
            return True
        flushed = self.flush(timeout) if self._flusher.started else True
        with self._lock:
            self._closed = True
            pending = sum(s.pending() for s in self._table.order)
        self._flusher.stop()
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
        return self._reader.window(stream, t, before, after, timeout, partial)

    def stream_info(self, stream: str) -> StreamMeta:
        """A stream's metadata, from this buffer or from Redis."""
        return self._reader.stream_info(stream)

    def streams(self) -> list[str]:
        """Names of the streams of this buffer and (if reachable) of Redis."""
        return self._reader.streams()

    def stats(self, stream: str | None = None) -> BufferStats:
        with self._lock:
            chosen = self._table.order if stream is None else [self._streams[stream]]
            totals = dict.fromkeys(COUNTERS, 0)
            for s in chosen:
                for name, value in s.counts.items():
                    totals[name] += value
            pending = sum(s.pending() for s in chosen)
        return BufferStats(**totals, pending=pending, reconnects=self._flusher.reconnects,
                           connected=self._flusher.connected)

    @property
    def connected(self) -> bool:
        """Whether the flusher's last contact with Redis succeeded."""
        return self._flusher.connected

    def __repr__(self) -> str:
        return (f"SampleBuffer({self.url!r}, streams={len(self._streams)}, "
                f"connected={self._flusher.connected})")

    # ---------------------------------------------------------------- internals

    def _declare_from(self, stream: str, values: ArrayLike) -> StreamState | None:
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

    def _skip(self, s: StreamState, reason: str, message: str) -> None:
        with self._lock:
            s.counts["skipped_" + reason] += 1
            count = s.counts["skipped_" + reason]
        if self._throttle.ready((s.name, reason)):
            log.warning("stream %r: sample skipped: %s (%d skipped for this reason so far)",
                        s.name, message, count)

    def _ensure_thread(self) -> None:
        if not self._flusher.started:
            with self._lock:
                if not self._closed:
                    self._flusher.start()
