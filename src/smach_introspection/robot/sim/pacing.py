"""Wall-clock pacing of a control loop: one period per ``period`` s of a monotonic clock.

A period that starts more than ``late`` s (and more than one period) behind its slot is
a miss. With ``catch_up`` a short hiccup is caught up (periods back to back, so the mean
rate holds) and only a lag of more than ``max_lag`` s is given up (resynced); without it
every miss is given up at once: a loop that publishes simulated time promises no mean
rate, and catching up would send frames back to back, too fast for the clients to
answer each one. ROS-free; the sim node runs its loop on it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

LATE = 0.02  # s of wall time behind schedule that makes a period late (2 periods at 1x)
MAX_LAG = 0.1  # s of wall time behind schedule after which the loop stops catching up


@dataclass(frozen=True)
class Miss:
    """A late period: how far behind its slot it started (s), and whether the
    schedule was given up (the next slot counts from now)."""

    behind: float
    resynced: bool


class Pacer:
    """Call ``start()`` before the first period and ``tick()`` after each; ``waited()``
    after a wait that is no lateness (the schedule moves to now), ``restart()`` before
    a pause that is none either (the next slot counts from the end of that period).
    ``period`` 0: as fast as possible (``tick`` only yields)."""

    def __init__(self, period: float, catch_up: bool = True, late: float = LATE, max_lag: float = MAX_LAG,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if period < 0:
            raise ValueError(f"period must be >= 0 s, got {period}")
        self.period, self.catch_up, self.late, self.max_lag = period, catch_up, late, max_lag
        self._clock, self._sleep = clock, sleep
        self._deadline = clock()
        self._restart = False

    def start(self) -> None:
        self._deadline = self._clock()

    def waited(self) -> None:
        self._deadline = max(self._deadline, self._clock())

    def restart(self) -> None:
        self._restart = True

    def tick(self) -> Miss | None:
        """Sleep until the next period's slot; the miss, if this period ended late."""
        if self.period == 0.0:
            self._sleep(0)  # let other threads in
            return None
        self._deadline += self.period
        if self._restart:
            self._restart = False
            self._deadline = self._clock() + self.period
        ahead = self._deadline - self._clock()
        if ahead > 0:
            self._sleep(ahead)
            return None
        if -ahead <= max(self.late, self.period):
            return None
        resync = -ahead > self.max_lag or not self.catch_up
        if resync:
            self._deadline = self._clock()
        return Miss(-ahead, resync)
