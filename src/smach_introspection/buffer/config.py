"""Settings of the sample buffer, and where its Redis is."""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields

DEFAULT_URL = "redis://127.0.0.1:6379/0"  # loopback: the buffer is node-local by default
_SCHEMES = ("redis://", "rediss://", "unix://")


def normalize_url(url_or_socket: str | os.PathLike[str] | None) -> str:
    """A redis-py URL from ``redis://host:port/db``, ``rediss://...``, ``unix:///path``
    or a bare socket path; ``None`` gives ``DEFAULT_URL``."""
    if url_or_socket is None:
        return DEFAULT_URL
    text = os.fspath(url_or_socket)
    if text.lower().startswith(_SCHEMES):
        return text
    if "://" in text or not text:
        raise ValueError(f"not a Redis URL or socket path: {text!r} (use redis://host:port/db, "
                         f"unix:///path/to.sock or a socket path)")
    return "unix://" + os.path.abspath(text)


@dataclass(frozen=True)
class BufferConfig:
    """How the buffer trades memory, latency and robustness. Times in seconds; sample
    times (retention, horizon) are in the streams' own clock, the rest in wall time."""

    prefix: str = "smach_introspection:buffer"  # Redis keys: <prefix>:meta, <prefix>:stream:<name>
    retention_s: float = 120.0  # Redis keeps at least this much of each stream (MINID ~)
    flush_interval_s: float = 0.005  # the flusher sends what is queued this often
    max_batch: int = 2000  # samples per pipelined round trip (bounds one catch-up step)
    # After being written, samples stay in local memory this long (sample time): windows
    # inside it are served without Redis, and a Redis that restarts empty gets them again.
    local_horizon_s: float = 30.0
    # Per stream, the most samples held locally (written or not). Only during a long
    # outage does this drop anything: the oldest unwritten samples, counted and logged.
    max_local_samples: int = 30_000
    reconnect_min_s: float = 0.02  # first retry after a lost connection; doubles ...
    reconnect_max_s: float = 1.0  # ... up to this
    socket_timeout_s: float = 2.0  # a Redis that answers nothing for this long is gone
    window_grace_s: float = 5.0  # default window timeout: `after` plus this (wall s)

    def __post_init__(self) -> None:
        if not isinstance(self.prefix, str) or not self.prefix:
            raise ValueError("prefix must be a non-empty string")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "prefix":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise ValueError(f"BufferConfig.{f.name} must be a finite number > 0, "
                                 f"got {value!r}")
        for name in ("max_batch", "max_local_samples"):
            if not isinstance(getattr(self, name), int):
                raise ValueError(f"BufferConfig.{name} must be an int")
        if self.reconnect_min_s > self.reconnect_max_s:
            raise ValueError("reconnect_min_s must be <= reconnect_max_s")

    @property
    def meta_key(self) -> bytes:
        return f"{self.prefix}:meta".encode()

    def stream_key(self, stream: str) -> bytes:
        return f"{self.prefix}:stream:{stream}".encode()
