"""The buffer's local state: each stream's samples held in this process, its counters,
and the table of streams with the lock that the writer side (``append``, the flusher)
and the reader side (``window``) share."""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from .encoding import SampleCodec, StreamIds, StreamMeta

COUNTERS = ("appended", "written", "replayed", "duplicates", "rejected", "dropped",
            "skipped_width", "skipped_nonfinite", "skipped_time")


class Entry(NamedTuple):
    """One accepted sample: its time, its Redis stream ID (``encoding.make_id``) and its
    encoded payload."""

    t: float
    ident: int
    payload: bytes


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


class StreamState:
    """One stream's local state. Its samples are, oldest first: ``sent`` (acknowledged
    by the current server, kept for local windows and replay), ``inflight`` (in the
    round trip being made) and ``unsent``. Guarded by the ``StreamTable``'s lock."""

    __slots__ = ("name", "meta", "codec", "key", "ids", "last_t", "sent", "inflight", "unsent",
                 "acked", "synced", "contacted", "replay_until", "lost", "losing", "counts")

    def __init__(self, name: str, meta: StreamMeta, key: bytes) -> None:
        self.name, self.meta, self.key = name, meta, key
        self.codec = SampleCodec(meta.width)
        self.ids = StreamIds()
        self.last_t = -math.inf
        self.sent: deque[Entry] = deque()
        self.inflight: list[Entry] = []
        self.unsent: deque[Entry] = deque()
        self.acked: int | None = None  # newest ID the current server holds
        self.synced = False  # compared with the server since the last (re)connection
        self.contacted = False  # compared with a server at least once
        self.replay_until = -1  # entries up to this ID are being written a second time
        self.lost: deque[tuple[float, float]] = deque(maxlen=64)  # dropped time ranges
        self.losing = False  # the newest range in `lost` is still growing
        self.counts = dict.fromkeys(COUNTERS, 0)

    def first(self) -> Entry | None:
        for part in (self.sent, self.inflight, self.unsent):
            if part:
                return part[0]
        return None

    def newest(self) -> Entry | None:
        for part in (self.unsent, self.inflight, self.sent):
            if part:
                return part[-1]
        return None

    def pending(self) -> int:
        return len(self.inflight) + len(self.unsent)

    def held(self) -> int:
        return len(self.sent) + len(self.inflight) + len(self.unsent)

    def written_through(self, ident: int) -> bool:
        """Whether every sample up to ID ``ident`` left the queue (written or dropped)."""
        first = self.inflight[0] if self.inflight else (self.unsent[0] if self.unsent else None)
        return first is None or first.ident > ident

    def bound(self, max_samples: int) -> int:
        """Hold at most ``max_samples``: forget written samples first, then drop the
        oldest unwritten one. Returns how many unwritten were dropped."""
        excess = self.held() - max_samples
        dropped = 0
        while excess > 0 and self.sent:
            self.sent.popleft()
            excess -= 1
        while excess > 0 and len(self.unsent) > 1:
            t = self.unsent.popleft().t
            # Drops take the oldest unwritten sample, so consecutive drops with no write
            # in between are consecutive samples: one range.
            if self.losing and self.lost:
                self.lost[-1] = (self.lost[-1][0], t)
            else:
                self.lost.append((t, t))
                self.losing = True
            excess -= 1
            dropped += 1
        self.counts["dropped"] += dropped
        return dropped

    def forget_before(self, horizon: float) -> None:
        """Forget written samples older than ``horizon`` (sample time)."""
        sent = self.sent
        while sent and sent[0].t < horizon:
            sent.popleft()


class StreamTable:
    """The streams of one buffer, in declaration order, with the lock that guards them
    and a condition that readers and ``flush`` wait on for news."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.cond = threading.Condition(self.lock)
        self.waiters = 0  # threads waiting on `cond`: notified only when there are some
        self.by_name: dict[str, StreamState] = {}
        self.order: list[StreamState] = []

    def add(self, s: StreamState) -> None:
        self.by_name[s.name] = s
        self.order.append(s)

    def notify(self) -> None:
        """Wake the waiters (lock held)."""
        if self.waiters:
            self.cond.notify_all()
