"""How samples are laid out in Redis: binary and fixed width, never pickled or evaluated.

A sample is one entry of a Redis stream. Its ID comes from the sample time,
``<ms>-<seq>`` with ``ms = floor(t * 1000)`` and ``seq`` counting samples within one
millisecond, so IDs strictly increase with time and an XRANGE by ID is a range by time.
Redis refuses an ID that is not above the stream's newest, which is what makes re-sending
after a lost connection safe: a sample already stored is refused, never stored twice.

The ID holds only milliseconds, so the entry carries the exact time: its one field ``v``
is ``[t, v_0, ..., v_{w-1}]`` as little-endian float64, ``8 (w + 1)`` bytes. A reader
checks that length against the stream's declared width (``StreamMeta``, stored once per
stream as JSON) before reinterpreting a single byte.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .errors import SampleFormatError

FORMAT = "f64le:t+values/1"  # stored with the metadata; a reader refuses any other
FIELD = b"v"
_SEQ_BITS = 64  # Redis stream IDs are two unsigned 64-bit numbers
_SEQ_MASK = (1 << _SEQ_BITS) - 1
_F64 = np.dtype("<f8")


class SampleRejected(ValueError):
    """A sample that cannot be stored; ``reason`` names the counter it goes to."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


# ---------------------------------------------------------------------------- IDs

def time_ms(t: float) -> int:
    """The millisecond part of the ID of a sample at ``t`` s (monotonic in ``t``:
    rounding of ``t * 1000`` never reverses the order of two times)."""
    return math.floor(t * 1000.0)


def make_id(ms: int, seq: int) -> int:
    """An ID as one integer that orders like Redis orders ``ms-seq``."""
    return (ms << _SEQ_BITS) | seq


def format_id(entry_id: int) -> bytes:
    return b"%d-%d" % (entry_id >> _SEQ_BITS, entry_id & _SEQ_MASK)


def parse_id(raw: bytes | str) -> int:
    text = raw.decode() if isinstance(raw, bytes) else raw
    ms, sep, seq = text.partition("-")
    try:
        return make_id(int(ms), int(seq) if sep else 0)
    except ValueError:
        raise SampleFormatError(f"not a stream ID: {raw!r}") from None


def id_ms(entry_id: int) -> int:
    return entry_id >> _SEQ_BITS


class StreamIds:
    """Generates strictly increasing IDs for one stream's sample times: equal or close
    times (the same millisecond) get the same ms and the next sequence number."""

    __slots__ = ("last",)

    def __init__(self, last: int | None = None) -> None:
        self.last = last

    def next(self, t: float) -> int:
        ms = time_ms(t)
        if ms < 0:
            raise ValueError(f"sample time {t} is negative")
        last = self.last
        if last is None or ms > last >> _SEQ_BITS:
            new = make_id(ms, 0) or 1  # Redis refuses ID 0-0: a sample at t = 0 gets 0-1
        elif ms == last >> _SEQ_BITS:
            new = last + 1
        else:
            raise ValueError(f"sample time {t} is before the previous ID {format_id(last)!r}")
        self.last = new
        return new


# ----------------------------------------------------------------------- metadata

@dataclass(frozen=True)
class StreamMeta:
    """What a reader needs to decode a stream: its width, optional channel names and
    nominal rate (Hz; informational)."""

    width: int
    channels: tuple[str, ...] = ()
    rate: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.width, bool) or not isinstance(self.width, int) or self.width < 1:
            raise ValueError(f"width must be an int >= 1, got {self.width!r}")
        channels = tuple(self.channels)
        if channels and len(channels) != self.width:
            raise ValueError(f"{len(channels)} channel names for width {self.width}")
        if not all(isinstance(c, str) for c in channels):
            raise ValueError("channel names must be strings")
        object.__setattr__(self, "channels", channels)
        if self.rate is not None:
            rate = float(self.rate)
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"rate must be > 0 Hz or None, got {self.rate!r}")
            object.__setattr__(self, "rate", rate)

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, "width": self.width,
                           "channels": list(self.channels), "rate": self.rate})

    @classmethod
    def from_json(cls, raw: bytes | str, stream: str = "?") -> StreamMeta:
        try:
            data = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as error:
            raise SampleFormatError(f"stream {stream!r}: metadata is not JSON ({error})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise SampleFormatError(f"stream {stream!r}: metadata of an unknown format: {raw!r}")
        try:
            return cls(width=data["width"], channels=tuple(data.get("channels") or ()),
                       rate=data.get("rate"))
        except (KeyError, TypeError, ValueError) as error:
            raise SampleFormatError(f"stream {stream!r}: invalid metadata ({error})") from None


# ------------------------------------------------------------------------ samples

class SampleCodec:
    """Encodes one stream's samples to payload bytes and decodes them back, checking
    widths, finiteness and times on the way in and payload lengths on the way out."""

    __slots__ = ("width", "nbytes")

    def __init__(self, width: int) -> None:
        if width < 1:
            raise ValueError(f"width must be >= 1, got {width}")
        self.width = width
        self.nbytes = 8 * (width + 1)

    def encode(self, t: float, values: ArrayLike) -> bytes:
        """``[t, *values]`` as little-endian float64, or SampleRejected (reason
        ``"time"``, ``"width"`` or ``"nonfinite"``)."""
        if not (math.isfinite(t) and t >= 0.0):
            raise SampleRejected("time", f"sample time must be finite and >= 0, got {t!r}")
        try:
            array = np.asarray(values, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as error:
            raise SampleRejected("width", f"values are not numbers ({error})") from None
        if array.shape[0] != self.width:
            raise SampleRejected("width", f"expected {self.width} values, got {array.shape[0]}")
        row = np.empty(self.width + 1, dtype=_F64)
        row[0] = t
        row[1:] = array
        if not np.isfinite(row).all():
            raise SampleRejected("nonfinite", "values contain NaN or infinity")
        return row.tobytes()

    def decode(self, payloads: Sequence[bytes], stream: str = "?") -> tuple[np.ndarray, np.ndarray]:
        """``(times (n,), values (n, width))`` of payloads; SampleFormatError naming the
        first payload of another length."""
        for i, payload in enumerate(payloads):
            if len(payload) != self.nbytes:
                raise SampleFormatError(
                    f"stream {stream!r}: sample {i} has {len(payload)} bytes, expected "
                    f"{self.nbytes} (width {self.width}); written with another width?")
        if not payloads:
            return np.empty(0), np.empty((0, self.width))
        table = np.frombuffer(b"".join(payloads), dtype=_F64).reshape(len(payloads), self.width + 1)
        return table[:, 0].astype(np.float64), table[:, 1:].astype(np.float64)

    def decode_time(self, payload: bytes, stream: str = "?") -> float:
        if len(payload) != self.nbytes:
            raise SampleFormatError(f"stream {stream!r}: a sample has {len(payload)} bytes, "
                                    f"expected {self.nbytes} (width {self.width})")
        return float(np.frombuffer(payload, dtype=_F64, count=1)[0])
