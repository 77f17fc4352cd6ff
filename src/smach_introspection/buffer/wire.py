"""The flusher's link to Redis: one raw connection, pipelined round trips of commands
packed here, and which failures mean "retry later".

The flusher owns a raw ``redis.connection.Connection`` rather than a pool, so that a
broken link always surfaces as an error (redis-py's pool would silently reconnect, and
the first batch would reach a restarted server before the buffer compared its streams
with it).
"""
from __future__ import annotations

import time
from collections.abc import Sequence

from redis.connection import Connection, parse_url
from redis.exceptions import (
    ConnectionError as RedisConnectionError,
    OutOfMemoryError,
    ReadOnlyError,
    ResponseError,
    TimeoutError as RedisTimeoutError,
)

from .encoding import format_id, id_ms

# Server replies that mean "not now" rather than "never": the samples are kept and resent.
_TRANSIENT_PREFIXES = ("LOADING", "OOM", "READONLY", "MISCONF", "BUSY", "TRYAGAIN",
                       "MASTERDOWN", "NOREPLICAS", "CLUSTERDOWN")
LINK_ERRORS = (RedisConnectionError, RedisTimeoutError, OSError)
PING = b"*1\r\n$4\r\nPING\r\n"


class Transient(Exception):
    """The server is up but refused writes for now (loading, OOM, read-only)."""


def is_transient(error: ResponseError) -> bool:
    return isinstance(error, (OutOfMemoryError, ReadOnlyError)) or \
        str(error).startswith(_TRANSIENT_PREFIXES)


def _bulk(item: bytes) -> bytes:
    return b"$%d\r\n%s\r\n" % (len(item), item)


def pack_xadd(key: bytes, entry_id: int, payload: bytes, minid: int | None = None) -> bytes:
    """``XADD key [MINID ~ minid] id v payload`` in RESP, for pipelining: about twice as
    fast as redis-py's generic packer, and the flusher's hot path."""
    ident = format_id(entry_id)
    if minid is None:
        head = b"*5\r\n$4\r\nXADD\r\n"
        trim = b""
    else:
        head = b"*8\r\n$4\r\nXADD\r\n"
        trim = b"$5\r\nMINID\r\n$1\r\n~\r\n" + _bulk(b"%d" % id_ms(minid))
    return b"".join((head, _bulk(key), trim, _bulk(ident), b"$1\r\nv\r\n",
                     b"$%d\r\n" % len(payload), payload, b"\r\n"))


class WireLink:
    """One raw connection to Redis and pipelined round trips over it."""

    def __init__(self, url: str, **options: object) -> None:
        params = parse_url(url)
        connection_class = params.pop("connection_class", Connection)
        self._conn = connection_class(**params, **options)
        self.last_io = 0.0  # monotonic time of the last command sent

    def connect(self) -> None:
        self._conn.disconnect()
        self._conn.connect()

    def disconnect(self) -> None:
        self._conn.disconnect()

    def pack(self, commands: Sequence[tuple]) -> bytes:
        """Commands packed by redis-py (for the few that are not on the hot path)."""
        return b"".join(self._conn.pack_commands(commands))

    def roundtrip(self, packed: bytes, n: int) -> list:
        """Send ``n`` pipelined commands; their replies, errors as values."""
        self._conn.send_packed_command([packed], check_health=False)
        self.last_io = time.monotonic()
        replies = []
        for _ in range(n):
            try:
                replies.append(self._conn.read_response())
            except ResponseError as error:
                replies.append(error)
        return replies
