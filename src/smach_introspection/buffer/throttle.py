"""Rate-limited logging keys: a stream of bad samples (100 Hz) must not become a stream
of log lines."""
from __future__ import annotations

import math
import time


class LogThrottle:
    """At most one log line per key and period."""

    def __init__(self, period: float = 10.0) -> None:
        self.period = period
        self._last: dict[object, float] = {}

    def ready(self, key: object) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self.period:
            self._last[key] = now
            return True
        return False
