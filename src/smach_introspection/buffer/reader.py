"""Reading windows: wait until a stream has passed the window's end, then serve it from
Redis merged with the samples of this process not yet written (or entirely from local
memory when that covers it, so a window is served while Redis is down), or raise
``WindowUnavailable`` saying why not."""
from __future__ import annotations

import math
import time
from itertools import chain
from typing import NamedTuple

import numpy as np
import redis
from redis.exceptions import ResponseError

from .config import BufferConfig
from .encoding import FIELD, SampleCodec, StreamMeta, format_id, make_id, parse_id, time_ms
from .errors import SampleBufferError, SampleFormatError, WindowUnavailable
from .streams import StreamTable
from .wire import LINK_ERRORS

_PAGE = 5000  # entries per XRANGE while reading a window


class Window(NamedTuple):
    """Samples of one stream in a time range, oldest first."""

    times: np.ndarray  # (n,) s
    values: np.ndarray  # (n, width)


class _Remote(NamedTuple):
    """What Redis holds of a stream: its codec and the range of its samples."""

    codec: SampleCodec
    oldest_t: float | None
    newest_t: float | None
    newest_id: bytes | None


class WindowReader:
    """Serves windows and metadata through a pooled client (any number of threads)."""

    def __init__(self, url: str, config: BufferConfig, table: StreamTable,
                 **connection_options: object) -> None:
        self.url, self.config, self.table = url, config, table
        self.client = redis.Redis.from_url(url, **connection_options)

    def close(self) -> None:
        self.client.close()

    def window(self, stream: str, t: float, before: float, after: float,
               timeout: float | None, partial: bool) -> Window:
        """See ``SampleBuffer.window``."""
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
            except LINK_ERRORS as link_error:
                error = link_error
                newest = local[1] if local else -math.inf
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise self._unavailable(stream, start, end, local, remote, error, newest, wait_s)
            self._wait_for(stream, end, local, remote if error is None else None,
                           min(remaining, 0.25))

    def stream_info(self, stream: str) -> StreamMeta:
        s = self.table.by_name.get(stream)
        if s is not None:
            return s.meta
        raw = self.client.hget(self.config.meta_key, stream)
        if raw is None:
            raise SampleBufferError(f"no stream {stream!r} in this buffer or in Redis at "
                                    f"{self.url}")
        return StreamMeta.from_json(raw, stream)

    def streams(self) -> list[str]:
        names = set(self.table.by_name)
        try:
            names.update(k.decode() for k in self.client.hkeys(self.config.meta_key))
        except LINK_ERRORS:
            pass
        return sorted(names)

    # ---------------------------------------------------------------- internals

    def _local_bounds(self, stream: str) -> tuple[float, float] | None:
        s = self.table.by_name.get(stream)
        if s is None:
            return None
        with self.table.lock:
            first, newest = s.first(), s.newest()
        return None if first is None else (first.t, newest.t)

    def _remote_bounds(self, stream: str) -> _Remote | None:
        key = self.config.stream_key(stream)
        with self.client.pipeline(transaction=False) as pipe:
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
            page = self.client.xrange(key, low, high, count=_PAGE)
            found += [(parse_id(ident), _payload((ident, fields), stream))
                      for ident, fields in page]
            if len(page) < _PAGE:
                return found
            low = b"(" + page[-1][0]

    def _serve(self, stream: str, start: float, end: float, remote: _Remote | None,
               partial: bool) -> Window:
        s = self.table.by_name.get(stream)
        merged: dict[int, bytes] = {}
        oldest = math.inf
        codec: SampleCodec | None = None
        if remote is not None and remote.oldest_t is not None:
            codec, oldest = remote.codec, remote.oldest_t
            if remote.oldest_t <= end:
                merged.update(self._remote_entries(stream, start, end))
        lost: list[tuple[float, float]] = []
        if s is not None:
            with self.table.lock:
                first = s.first()
                entries = [e for e in chain(s.sent, s.inflight, s.unsent) if start <= e.t <= end]
                lost = [r for r in s.lost if r[0] <= end and r[1] >= start]
            if first is not None:
                oldest = min(oldest, first.t)
            if codec is not None and codec.width != s.codec.width:
                raise SampleFormatError(f"stream {stream!r}: Redis holds width {codec.width}, "
                                        f"this buffer writes width {s.codec.width}")
            codec = s.codec
            merged.update((e.ident, e.payload) for e in entries)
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
        s = self.table.by_name.get(stream)
        if s is not None and local is not None and local[1] < end:
            table = self.table
            with table.cond:
                table.waiters += 1
                try:
                    table.cond.wait_for(
                        lambda: (e := s.newest()) is not None and e.t >= end, timeout)
                finally:
                    table.waiters -= 1
            return
        if remote is None:
            time.sleep(min(timeout, 0.05))
            return
        block_ms = max(1, int(timeout * 1000))
        try:
            self.client.xread({self.config.stream_key(stream): remote.newest_id or b"0-0"},
                              count=1, block=block_ms)
        except LINK_ERRORS:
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


def _payload(entry: tuple, stream: str) -> bytes:
    fields = entry[1]
    payload = fields.get(FIELD) if isinstance(fields, dict) else None
    if payload is None:
        raise SampleFormatError(f"stream {stream!r}: entry {entry[0]!r} has no field {FIELD!r}")
    return payload
