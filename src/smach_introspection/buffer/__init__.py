"""The Redis sample buffer: streams of fixed-width samples appended as they arrive, kept
for a bounded time, and served back as windows around an anomaly (issue #5, item 4).

    from smach_introspection.buffer import RedisServer, SampleBuffer

    with RedisServer() as server, SampleBuffer(server.url) as buffer:
        buffer.declare("kitting/raw", width=3, channels=("fx", "fy", "fz"), rate=100.0)
        buffer.append("kitting/raw", t, [fx, fy, fz])          # cheap; never raises on Redis
        times, values = buffer.window("kitting/raw", t_anomaly, before=2.0, after=1.0)

See ``sample_buffer`` for the design, ``encoding`` for the layout in Redis and
``server`` for the private redis-server used by tests and launch files.
"""
from .config import DEFAULT_URL, BufferConfig, normalize_url
from .encoding import SampleCodec, StreamIds, StreamMeta
from .errors import SampleBufferError, SampleFormatError, WindowUnavailable
from .sample_buffer import BufferStats, SampleBuffer, Window
from .server import RedisServer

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
