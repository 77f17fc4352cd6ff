"""The sample buffer's encoding, IDs, metadata and input checks: no Redis needed.

The SampleBuffer tests here point at a socket nobody listens on: everything stays local,
which is also how the buffer behaves while Redis is down.
"""
from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest
from redis.connection import Connection

from smach_introspection.buffer import (
    BufferConfig,
    SampleBuffer,
    SampleCodec,
    SampleFormatError,
    StreamIds,
    StreamMeta,
    WindowUnavailable,
    normalize_url,
)
from smach_introspection.buffer.encoding import (
    SampleRejected,
    format_id,
    id_ms,
    make_id,
    parse_id,
    time_ms,
)
from smach_introspection.buffer.wire import pack_xadd


def bits(array: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64).view(np.uint64)


# ------------------------------------------------------------------ codec

def test_round_trip_is_bit_exact():
    rng = np.random.default_rng(0)
    codec = SampleCodec(6)
    special = [0.0, -0.0, 5e-324, -1.7976931348623157e308, 1e-300, math.pi]
    rows = [special] + [list(rng.normal(scale=10.0 ** rng.integers(-8, 8), size=6))
                        for _ in range(50)]
    times = np.cumsum(rng.uniform(1e-4, 0.02, size=len(rows))) + 1.7e9  # epoch-like times
    payloads = [codec.encode(float(t), row) for t, row in zip(times, rows)]
    assert all(len(p) == 8 * 7 for p in payloads)
    out_t, out_v = codec.decode(payloads)
    assert np.array_equal(bits(out_t), bits(times))
    assert np.array_equal(bits(out_v), bits(np.array(rows)))
    assert out_v.flags.writeable and out_v.dtype == np.float64
    assert codec.decode_time(payloads[3]) == times[3]


def test_payload_is_little_endian_float64_with_the_time_first():
    payload = SampleCodec(2).encode(1.5, [2.0, -3.0])
    assert payload == np.array([1.5, 2.0, -3.0], dtype="<f8").tobytes()
    assert SampleCodec(3).encode(0.0, np.ones((3, 1))) == np.array([0, 1, 1, 1], "<f8").tobytes()


def test_decode_checks_the_width():
    narrow, wide = SampleCodec(2), SampleCodec(3)
    payloads = [narrow.encode(1.0, [1, 2]), wide.encode(2.0, [1, 2, 3])]
    with pytest.raises(SampleFormatError, match=r"sample 1 has 32 bytes, expected 24 \(width 2\)"):
        narrow.decode(payloads, "s")
    with pytest.raises(SampleFormatError, match="expected 32"):
        wide.decode(payloads[:1])
    with pytest.raises(SampleFormatError):
        wide.decode_time(payloads[0])
    times, values = wide.decode([])
    assert times.shape == (0,) and values.shape == (0, 3)


@pytest.mark.parametrize("t, values, reason", [
    (1.0, [1.0, 2.0], "width"),
    (1.0, [1.0, 2.0, 3.0, 4.0], "width"),
    (1.0, ["a", "b", "c"], "width"),
    (1.0, [1.0, math.nan, 3.0], "nonfinite"),
    (1.0, [1.0, 2.0, -math.inf], "nonfinite"),
    (math.nan, [1.0, 2.0, 3.0], "time"),
    (math.inf, [1.0, 2.0, 3.0], "time"),
    (-0.5, [1.0, 2.0, 3.0], "time"),
])
def test_encode_rejects_bad_samples(t, values, reason):
    with pytest.raises(SampleRejected) as caught:
        SampleCodec(3).encode(t, values)
    assert caught.value.reason == reason


# -------------------------------------------------------------------- IDs

def test_ids_increase_for_equal_and_close_times():
    ids = StreamIds()
    got = [ids.next(t) for t in (1.0, 1.0, 1.0004, 1.0009, 1.0015, 1.0015, 2.5)]
    assert [format_id(i) for i in got] == [b"1000-0", b"1000-1", b"1000-2", b"1000-3",
                                           b"1001-0", b"1001-1", b"2500-0"]
    assert all(a < b for a, b in zip(got, got[1:]))


def test_ids_strictly_increase_for_adjacent_floats():
    ids, t, previous = StreamIds(), 1234.5678, -1
    for _ in range(2000):  # consecutive doubles: all in one ms, each a new sequence number
        t = math.nextafter(t, math.inf)
        new = ids.next(t)
        assert new > previous
        previous = new
    rng = np.random.default_rng(1)
    times = np.cumsum(rng.exponential(0.0007, size=5000))
    got = [ids.next(t) for t in times + t]
    assert all(a < b for a, b in zip(got, got[1:]))
    assert [id_ms(i) for i in got] == [time_ms(t) for t in times + t]


def test_ids_refuse_time_going_back_and_start_above_zero():
    ids = StreamIds()
    assert format_id(ids.next(0.0)) == b"0-1"  # Redis refuses 0-0
    assert format_id(ids.next(0.0)) == b"0-2"
    ids.next(5.0)
    with pytest.raises(ValueError, match="before the previous ID"):
        ids.next(4.999)
    with pytest.raises(ValueError, match="negative"):
        StreamIds().next(-1.0)


def test_ids_order_like_redis_and_round_trip():
    pairs = [(0, 1), (5, 0), (5, 1), (5, 2 ** 64 - 1), (6, 0), (1_700_000_000_000, 3)]
    ids = [make_id(ms, seq) for ms, seq in pairs]
    assert ids == sorted(ids)
    for (ms, seq), entry_id in zip(pairs, ids):
        assert format_id(entry_id) == b"%d-%d" % (ms, seq)
        assert parse_id(format_id(entry_id)) == entry_id
        assert parse_id(format_id(entry_id).decode()) == entry_id
    assert parse_id(b"42") == make_id(42, 0)
    with pytest.raises(SampleFormatError):
        parse_id(b"x-1")


def test_time_ms_is_monotonic():
    rng = np.random.default_rng(2)
    times = np.sort(rng.uniform(0, 2e9, size=10000))
    ms = [time_ms(t) for t in times]
    assert ms == sorted(ms)
    assert time_ms(0.0015) == 1 and time_ms(1.0) == 1000 and time_ms(0.9999999) == 999


def test_xadd_packing_matches_redis_py():
    packer = Connection()  # not connected: only its command packer is used
    key, payload = b"pre:stream:kitting/raw", SampleCodec(3).encode(1.25, [1, 2, 3])
    ident = make_id(1250, 7)
    assert pack_xadd(key, ident, payload) == b"".join(
        packer.pack_command("XADD", key, b"1250-7", b"v", payload))
    assert pack_xadd(key, ident, payload, make_id(1000, 0)) == b"".join(
        packer.pack_command("XADD", key, "MINID", "~", b"1000", b"1250-7", b"v", payload))


# --------------------------------------------------------------- metadata

def test_meta_round_trip_and_rejects_malformed():
    meta = StreamMeta(3, ("fx", "fy", "fz"), 100)
    assert StreamMeta.from_json(meta.to_json()) == meta
    assert StreamMeta.from_json(StreamMeta(2).to_json().encode()) == StreamMeta(2)
    good = json.loads(meta.to_json())
    for bad in (b"\x80\x04not json", "[1, 2]", json.dumps({**good, "format": "pickle"}),
                json.dumps({**good, "width": 0}), json.dumps({**good, "width": "3"}),
                json.dumps({**good, "channels": ["a"]}), json.dumps({k: v for k, v in good.items()
                                                                    if k != "width"})):
        with pytest.raises(SampleFormatError, match="stream 's'"):
            StreamMeta.from_json(bad, "s")
    for args in ((0,), (True,), (2, ("a",)), (2, (), -1.0), (2, (), math.nan)):
        with pytest.raises(ValueError):
            StreamMeta(*args)


def test_config_and_url_checks():
    with pytest.raises(ValueError, match="retention_s"):
        BufferConfig(retention_s=0)
    with pytest.raises(ValueError, match="max_batch"):
        BufferConfig(max_batch=2.5)
    with pytest.raises(ValueError, match="prefix"):
        BufferConfig(prefix="")
    with pytest.raises(ValueError, match="reconnect_min_s"):
        BufferConfig(reconnect_min_s=2.0, reconnect_max_s=1.0)
    assert BufferConfig(prefix="p").stream_key("a/b") == b"p:stream:a/b"
    assert normalize_url(None) == "redis://127.0.0.1:6379/0"
    assert normalize_url("redis://10.0.0.1:7000/2") == "redis://10.0.0.1:7000/2"
    assert normalize_url("unix:///run/r.sock") == "unix:///run/r.sock"
    assert normalize_url("/run/r.sock") == "unix:///run/r.sock"
    with pytest.raises(ValueError, match="not a Redis URL"):
        normalize_url("http://localhost")


# ------------------------------------------- the buffer without a server

@pytest.fixture
def offline(tmp_path):
    """A SampleBuffer whose Redis never answers: everything stays local."""
    config = BufferConfig(reconnect_min_s=0.01, reconnect_max_s=0.05, window_grace_s=0.2)
    buffer = SampleBuffer(tmp_path / "nobody.sock", config)
    yield buffer
    buffer.close(timeout=0.05)


def test_bad_samples_are_counted_and_skipped(offline, caplog):
    offline.declare("s", 3)
    accepted = [offline.append("s", t, v) for t, v in [
        (1.0, [1, 2, 3]),
        (1.01, [1, 2]),             # width
        (1.02, [1, math.nan, 3]),   # NaN
        (1.03, [math.inf, 0, 0]),   # inf
        (1.01, [1, 2, 3]),          # after 1.0 but accepted: next is checked against it
        (1.01, [1, 2, 3]),          # equal time
        (0.5, [1, 2, 3]),           # back in time
        (-1.0, [1, 2, 3]),          # negative
        ("soon", [1, 2, 3]),        # not a number
        (1.02, np.array([4.0, 5.0, 6.0])),
    ]]
    assert accepted == [True, False, False, False, True, False, False, False, False, True]
    stats = offline.stats("s")
    assert (stats.appended, stats.skipped_width, stats.skipped_nonfinite, stats.skipped_time) \
        == (3, 1, 2, 4)
    assert stats.pending == 3 and stats.written == 0 and not stats.connected
    assert offline.stats() == stats
    assert "sample skipped" in caplog.text
    times, values = offline.window("s", 1.01, 0.01, 0.01)  # served locally, Redis down
    assert times.tolist() == [1.0, 1.01, 1.02]
    assert values[-1].tolist() == [4.0, 5.0, 6.0]


def test_first_sample_declares_the_width(offline):
    assert offline.append("auto", 0.1, [1.0, 2.0])
    assert offline.stream_info("auto") == StreamMeta(2)
    assert not offline.append("auto", 0.2, [1.0, 2.0, 3.0])
    assert offline.stats("auto").skipped_width == 1
    with pytest.raises(ValueError, match="width 2, not 3"):
        offline.declare("auto", 3)
    offline.declare("auto", 2, ("a", "b"), rate=50.0)  # same width: metadata completed
    assert offline.stream_info("auto").channels == ("a", "b")


def test_local_memory_is_bounded_dropping_the_oldest(tmp_path, caplog):
    config = BufferConfig(max_local_samples=100, reconnect_min_s=0.01, reconnect_max_s=0.05)
    with SampleBuffer(tmp_path / "nobody.sock", config) as buffer:
        buffer.declare("s", 1, rate=100.0)
        for k in range(300):
            assert buffer.append("s", k * 0.01, [k])
        stats = buffer.stats("s")
        assert (stats.appended, stats.dropped, stats.pending) == (300, 200, 100)
        assert "dropping the oldest" in caplog.text
        times, values = buffer.window("s", 2.5, 0.3, 0.49, timeout=0)  # the newest 100 remain
        assert values[:, 0].tolist() == list(range(220, 300))
        t0 = time.monotonic()
        with pytest.raises(WindowUnavailable) as caught:  # needs Redis for the older part
            buffer.window("s", 1.0, 0.1, 0.1, timeout=0.2)
        assert caught.value.reason == "unreachable" and time.monotonic() - t0 >= 0.2
        assert "covers [2.000, 2.990]" in str(caught.value)
        buffer.close(timeout=0.05)


def test_window_waits_for_local_samples_while_redis_is_down(offline):
    offline.declare("s", 1)
    for k in range(50):
        offline.append("s", k * 0.01, [k])
    with pytest.raises(WindowUnavailable) as caught:  # Redis is irrelevant: not there yet
        offline.window("s", 0.45, 0.1, 0.1, timeout=0.1)
    assert caught.value.reason == "not_arrived" and "newest sample is at 0.490" in str(caught.value)

    def later():
        time.sleep(0.1)
        for k in range(50, 60):
            offline.append("s", k * 0.01, [k])
    thread = threading.Thread(target=later)
    thread.start()
    window = offline.window("s", 0.45, 0.105, 0.105, timeout=2.0)
    thread.join()
    assert window.values[:, 0].tolist() == list(range(35, 56))


def test_window_arguments_are_checked(offline):
    offline.declare("s", 1)
    for args in ((1.0, -0.1, 0.1), (1.0, 0.1, math.nan), (math.inf, 0.1, 0.1)):
        with pytest.raises(ValueError):
            offline.window("s", *args)


def test_closed_buffer_accepts_nothing(tmp_path):
    buffer = SampleBuffer(tmp_path / "nobody.sock")
    assert buffer.close(timeout=0.05)
    assert not buffer.append("s", 1.0, [1.0])
    assert buffer.stats().appended == 0
