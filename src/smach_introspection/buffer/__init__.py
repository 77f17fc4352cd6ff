"""The Redis sample buffer: streams of fixed-width samples appended as they arrive, kept
for a bounded time, and served back as windows around an anomaly.

    from smach_introspection.buffer import RedisServer, SampleBuffer

    with RedisServer() as server, SampleBuffer(server.url) as buffer:
        buffer.declare("kitting/raw", width=3, channels=("fx", "fy", "fz"), rate=100.0)
        buffer.append("kitting/raw", t, [fx, fy, fz])          # cheap; never raises on Redis
        times, values = buffer.window("kitting/raw", t_anomaly, before=2.0, after=1.0)

See ``sample_buffer`` for the design, ``encoding`` for the layout in Redis, ``wire``
for the commands sent, ``flusher`` for writing and resynchronising, ``reader`` for
windows, ``streams`` for the local state, and ``server`` for the private redis-server
used by tests and launch files.
"""
from .config import DEFAULT_URL, BufferConfig, normalize_url
from .encoding import SampleCodec, StreamIds, StreamMeta
from .errors import SampleBufferError, SampleFormatError, WindowUnavailable
from .reader import Window
from .sample_buffer import SampleBuffer
from .server import RedisServer
from .streams import BufferStats

__all__ = [
    "DEFAULT_URL",
    "BufferConfig",
    "BufferStats",
    "RedisServer",
    "SampleBuffer",
    "SampleBufferError",
    "SampleCodec",
    "SampleFormatError",
    "StreamIds",
    "StreamMeta",
    "Window",
    "WindowUnavailable",
    "normalize_url",
]
