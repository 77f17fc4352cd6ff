"""Errors of the sample buffer. Appending never raises (a monitor must not crash because
Redis restarted); reading raises these, each saying what is missing and why."""
from __future__ import annotations


class SampleBufferError(Exception):
    """Base of the buffer's errors. (Not named ``BufferError``: that name is a Python
    builtin, and shadowing it would make ``except BufferError`` mean different things in
    different modules.)"""


class SampleFormatError(SampleBufferError):
    """Stored data that does not match its stream's declared format (a wrong payload
    width, malformed metadata): never silently reinterpreted."""


class WindowUnavailable(SampleBufferError):
    """A window that cannot be served. ``reason`` is one of

    - ``"expired"``: the window starts before the oldest sample held (trimmed by the
      retention, or the stream began later);
    - ``"not_arrived"``: the samples up to the window's end did not arrive in time;
    - ``"unreachable"``: Redis could not be reached and the local copy does not cover it;
    - ``"lost"``: samples inside the window were dropped locally during a long outage.
    """

    REASONS = ("expired", "not_arrived", "unreachable", "lost")

    def __init__(self, stream: str, start: float, end: float, reason: str, detail: str) -> None:
        if reason not in self.REASONS:
            raise ValueError(f"unknown reason {reason!r}")
        self.stream, self.start, self.end, self.reason, self.detail = stream, start, end, reason, detail
        super().__init__(f"window [{start:.3f}, {end:.3f}] of stream {stream!r} unavailable "
                         f"({reason}): {detail}")
