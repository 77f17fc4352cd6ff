"""The flusher: a background thread that sends what ``append`` queued to Redis.

Every ``flush_interval_s`` (or sooner, when a stream's backlog reaches half a batch) it
sends the queued samples as one pipelined round trip of XADDs, each ID derived from the
sample time (see ``encoding``), with MINID trimming for the retention.

When Redis goes away it keeps everything locally (bounded per stream, see
``StreamState.bound``), retries with backoff and, once connected again, first asks
Redis what it still holds (each stream's newest ID) and sends exactly what comes after,
in order. A Redis that restarted empty therefore gets back the recent samples still held
(``local_horizon_s``), and one that kept its data gets nothing twice: Redis itself
refuses an ID that is not above the stream's newest.
"""
from __future__ import annotations

import logging
import threading
import time

from redis.exceptions import ResponseError

from .config import BufferConfig
from .encoding import StreamMeta, format_id, make_id, parse_id, time_ms
from .errors import SampleFormatError
from .streams import StreamState, StreamTable
from .throttle import LogThrottle
from .wire import LINK_ERRORS, PING, Transient, WireLink, is_transient, pack_xadd

log = logging.getLogger(__name__)

_IDLE_PING_S = 0.5  # an idle flusher checks the server this often: a restart that lost
                    # data is noticed (and repaired) even when no stream is appending


class Flusher:
    """Owns the write connection and the thread that uses it."""

    def __init__(self, url: str, config: BufferConfig, table: StreamTable,
                 throttle: LogThrottle, **connection_options: object) -> None:
        self.url, self.config, self.table, self._throttle = url, config, table, throttle
        self._link = WireLink(url, **connection_options)
        self.wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.connected = False
        self.reconnects = 0
        self._down_since: float | None = None
        self._ever_connected = False
        self._last_error = ""
        self._turn = 0  # round-robin: each batch starts one stream later

    @property
    def started(self) -> bool:
        return self._thread is not None

    def start(self) -> None:
        """Start the thread (lock held by the caller, which checks it is not closed)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, daemon=True,
                                            name="sample-buffer-flusher")
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.wake.set()
        if self._thread is not None:
            self._thread.join(self.config.socket_timeout_s + 1.0)
        self._link.disconnect()

    # ------------------------------------------------------------------ the loop

    def _run(self) -> None:
        backoff = self.config.reconnect_min_s
        while not self._stop.is_set():
            self.wake.wait(self.config.flush_interval_s)
            self.wake.clear()
            try:
                if not self.connected:
                    self._connect()
                while self._send_batch() and not self._stop.is_set():
                    pass
                if time.monotonic() - self._link.last_io > _IDLE_PING_S:
                    self._link.roundtrip(PING, 1)
                backoff = self.config.reconnect_min_s
            except (*LINK_ERRORS, Transient) as error:
                self._disconnected(error)
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self.config.reconnect_max_s)
            except Exception as error:  # never let the flusher die: samples would pile up
                log.exception("sample buffer flusher: unexpected error; retrying")
                self._disconnected(error)
                self._stop.wait(self.config.reconnect_max_s)
        self._link.disconnect()

    def _connect(self) -> None:
        self._link.connect()
        with self.table.lock:
            for s in self.table.order:
                s.synced = False
            self.connected = True
        if self._down_since is not None:
            self.reconnects += self._ever_connected
            log.info("Redis at %s reachable%s after %.1f s: writing the %d samples held",
                     self.url, " again" if self._ever_connected else "",
                     time.monotonic() - self._down_since,
                     sum(s.pending() for s in self.table.order))
        self._down_since = None
        self._ever_connected = True

    def _disconnected(self, error: BaseException) -> None:
        self._link.disconnect()
        self.connected = False
        self._last_error = f"{type(error).__name__}: {error}"
        if self._down_since is None:
            self._down_since = time.monotonic()
            log.warning("Redis at %s %s (%s): keeping samples locally (up to %d per stream) "
                        "and retrying", self.url,
                        "refuses writes" if isinstance(error, Transient) else "unreachable",
                        self._last_error, self.config.max_local_samples)

    # ------------------------------------------------------- resynchronisation

    def _sync(self, streams: list[StreamState]) -> None:
        """Compare streams with what the server holds, after a (re)connection: fix stale
        or incompatible streams, (re)write metadata, and set what to send next."""
        link, meta_key = self._link, self.config.meta_key
        queries = []
        for s in streams:
            queries += [("HGET", meta_key, s.name), ("XREVRANGE", s.key, "+", "-", "COUNT", 1)]
        replies = link.roundtrip(link.pack(queries), len(queries))
        writes, tops, notes = [], [], []
        for i, s in enumerate(streams):
            raw_meta, newest = replies[2 * i], replies[2 * i + 1]
            for reply in (raw_meta, newest):
                if isinstance(reply, ResponseError) and is_transient(reply):
                    raise Transient(str(reply))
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
            with self.table.lock:
                first, contacted, acked = s.first(), s.contacted, s.acked
            if not contacted and top is not None and first is not None and top >= first.ident:
                reset = reset or (f"it holds samples up to ID {format_id(top).decode()}, after "
                                  f"this buffer's first one (t={first.t:.3f}): a previous run's")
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
        for reply in link.roundtrip(link.pack(writes), len(writes)):
            if isinstance(reply, ResponseError):
                if is_transient(reply):
                    raise Transient(str(reply))
                log.error("sample buffer: Redis refused metadata: %s", reply)
        with self.table.lock:
            for s, top in zip(streams, tops):
                floor = -1 if top is None else top
                moved = None
                while s.sent and s.sent[-1].ident > floor:
                    entry = s.sent.pop()
                    moved = moved or entry
                    s.unsent.appendleft(entry)
                while s.unsent and s.unsent[0].ident <= floor:  # stored; the ack was lost
                    s.sent.append(s.unsent.popleft())
                if moved is not None and s.contacted:
                    s.replay_until = max(s.replay_until, moved.ident)
                    notes.append((logging.INFO, "stream %r: re-sending samples from t=%.3f",
                                  (s.name, s.unsent[0].t)))
                s.acked, s.synced, s.contacted = top, True, True
        for level, message, args in notes:
            log.log(level, message, *args)

    # ------------------------------------------------------------------ writing

    def _send_batch(self) -> bool:
        """One pipelined round trip of queued samples; True if more may be queued."""
        table = self.table
        with table.lock:  # after a reconnection, also idle streams: Redis may have lost them
            unsynced = [s for s in table.order if not s.synced and (s.unsent or s.sent)]
        if unsynced:
            self._sync(unsynced)
        budget = self.config.max_batch
        batch: list[StreamState] = []
        with table.lock:
            order = table.order
            n = len(order)
            self._turn += 1
            for i in range(n):  # start at a different stream each time: fair catch-up
                s = order[(self._turn + i) % n]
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
                parts.append(pack_xadd(s.key, entry.ident, entry.payload))
            last = entries[-1]
            minid = make_id(time_ms(max(0.0, last.t - retention)), 0)
            parts.append(pack_xadd(s.key, last.ident, last.payload, minid))
        try:
            replies = self._link.roundtrip(b"".join(parts), len(parts))
        except BaseException:
            with table.lock:  # unknown which were stored: put back, compare on reconnect
                for s in batch:
                    s.unsent.extendleft(reversed(s.inflight))
                    s.inflight = []
                    s.synced = False
            raise
        refused: list[tuple[str, str]] = []
        transient = ""
        horizon_s = self.config.local_horizon_s
        with table.lock:
            at = 0
            for s in batch:
                entries, counts = s.inflight, s.counts
                done = len(entries)
                for j, reply in enumerate(replies[at:at + len(entries)]):
                    if isinstance(reply, ResponseError):
                        if is_transient(reply):
                            done, transient = j, str(reply)
                            break
                        if "equal or smaller" in str(reply):
                            counts["duplicates"] += 1
                        else:
                            counts["rejected"] += 1
                            refused.append((s.name, str(reply)))
                    elif entries[j].ident <= s.replay_until:
                        counts["replayed"] += 1
                    else:
                        counts["written"] += 1
                at += len(entries)
                if done:
                    s.sent.extend(entries[:done])
                    s.acked = entries[done - 1].ident
                    s.losing = False
                if done < len(entries):
                    s.unsent.extendleft(reversed(entries[done:]))
                    s.synced = False
                s.inflight = []
                s.forget_before(s.last_t - horizon_s)
            table.notify()
        for name, message in refused:
            if self._throttle.ready((name, "refused")):
                log.error("stream %r: Redis refused a sample: %s", name, message)
        if transient:
            raise Transient(transient)
        return budget == 0
