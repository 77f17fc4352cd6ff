"""The Redis sample buffer against a real redis-server (issue #5, item 4).

The module's server is a private one on a unix socket (or the one given in
SMACH_INTROSPECTION_REDIS_URL, each test under its own key prefix); tests that kill and
restart redis-server start their own. Every check compares with the exact samples sent.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import redis

from integration import redisutil
from integration.rosutil import wait_for
from smach_introspection.buffer import (
    BufferConfig,
    RedisServer,
    SampleBuffer,
    StreamMeta,
    WindowUnavailable,
)

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

RATE = 100.0
PERIOD = 1.0 / RATE
WIDTH = 4


@pytest.fixture(scope="module")
def redis_url():
    given = redisutil.given_url()
    if given:
        yield given
        return
    redisutil.require_redis_server()
    with RedisServer() as server:
        yield server.url


@pytest.fixture
def private_server():
    """A server of this test alone: it may be killed and restarted."""
    redisutil.require_redis_server()
    with RedisServer() as server:
        yield server


@pytest.fixture
def config(request):
    return BufferConfig(prefix=redisutil.unique_prefix(request.node.name[:40]),
                        reconnect_min_s=0.01, reconnect_max_s=0.1)


@pytest.fixture
def buffers(redis_url, config):
    """Factory of SampleBuffers (default: the module's server, this test's prefix),
    all closed afterwards; the prefix's keys are deleted."""
    made = []

    def make(url=redis_url, cfg=config, **overrides):
        if overrides:
            cfg = BufferConfig(**{**cfg.__dict__, **overrides})
        made.append(SampleBuffer(url, cfg))
        return made[-1]
    yield make
    for buffer in made:
        buffer.close(timeout=1.0)
    try:
        redisutil.delete_prefix(redis.Redis.from_url(redis_url), config.prefix)
    except redis.ConnectionError:
        pass


def sample(stream_index, k):
    """The exact values of sample k of a stream (distinct everywhere, not round)."""
    return np.array([stream_index + k * 1e-3 + j / 7.0 for j in range(WIDTH)])


def xlen(url, cfg, stream):
    return redis.Redis.from_url(url).xlen(cfg.stream_key(stream))


def whole(n):
    """(t, before, after) of the window of all n samples sent: from the oldest to the
    newest exactly (a window completes once the newest reaches its end, and one that
    starts before the oldest sample held is expired)."""
    last = (n - 1) * PERIOD
    return last, last, 0.0


def check_window(window, stream_index, ks):
    """``window`` holds exactly samples ``ks`` (windows in these tests reach half a period
    beyond their first and last sample, or end at the newest: no float rounding at the
    edges)."""
    times, values = window
    assert times.tolist() == [k * PERIOD for k in ks], "samples missing, duplicated or extra"
    assert np.array_equal(values, np.array([sample(stream_index, k) for k in ks]))


def test_window_returns_exactly_the_samples_sent(buffers, redis_url, config):
    writer = buffers()
    writer.declare("arm/raw", WIDTH, [f"c{j}" for j in range(WIDTH)], rate=RATE)
    writer.declare("arm/feature", WIDTH)
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.005, 0.015, size=400)) + 1.7e9  # jittered epoch times
    values = rng.normal(scale=1e3, size=(400, WIDTH))
    for t, v in zip(times, values):
        assert writer.append("arm/raw", t, v)
        assert writer.append("arm/feature", t, -v)
    assert writer.flush(5.0)
    assert writer.stats().written == 800 and writer.stats().pending == 0
    assert xlen(redis_url, config, "arm/raw") == 400

    reader = buffers()  # another buffer: everything comes from Redis
    channels = tuple(f"c{j}" for j in range(WIDTH))
    assert reader.stream_info("arm/raw") == StreamMeta(WIDTH, channels, RATE)
    assert set(reader.streams()) >= {"arm/raw", "arm/feature"}
    i0, i1 = 100, 300
    t, before, after = times[200], times[200] - times[i0], times[i1] - times[200]
    for buffer in (reader, writer):
        got_t, got_v = buffer.window("arm/raw", t, before, after, timeout=1.0)
        assert np.array_equal(got_t, times[i0:i1 + 1])  # both ends included, bit-exact
        assert np.array_equal(got_v, values[i0:i1 + 1])
        assert np.array_equal(buffer.window("arm/feature", t, before, after).values,
                              -values[i0:i1 + 1])


def test_retention_trims_old_samples(buffers, redis_url, config):
    writer = buffers(retention_s=2.0, local_horizon_s=1.0)
    writer.declare("s", WIDTH)
    n = 1000  # 10 s at 100 Hz
    for k in range(n):
        writer.append("s", k * PERIOD, sample(0, k))
    assert writer.flush(5.0)
    held = xlen(redis_url, config, "s")
    assert 200 <= held <= 260, held  # 2 s, plus at most a partly trimmed node (MINID ~)
    reader = buffers()
    oldest = reader.window("s", 0.0, 0.0, 9.99, partial=True).times[0]
    assert 9.99 - 2.0 - 0.6 <= oldest <= 9.99 - 2.0
    for buffer in (reader, writer):
        with pytest.raises(WindowUnavailable) as caught:
            buffer.window("s", 3.0, 0.5, 0.5, timeout=1.0)
        assert caught.value.reason == "expired"
        assert "oldest sample held" in str(caught.value)
        check_window(buffer.window("s", 9.0, 0.505, 0.505), 0, range(850, 951))


@pytest.mark.parametrize("same_buffer", [True, False], ids=["writer", "reader"])
def test_window_waits_for_the_samples_after_the_anomaly(buffers, same_buffer):
    writer = buffers()
    writer.declare("s", WIDTH)
    for k in range(101):  # up to the anomaly at t = 1.0
        writer.append("s", k * PERIOD, sample(0, k))
    writer.flush(5.0)
    reader = writer if same_buffer else buffers()

    def produce():
        for k in redisutil.paced(100, 0.005):  # t = 1.01 .. 2.0, over 0.5 s
            writer.append("s", (101 + k) * PERIOD, sample(0, 101 + k))
    producer = threading.Thread(target=produce)
    t0 = time.monotonic()
    producer.start()
    window = reader.window("s", 1.0, 0.505, 0.505, timeout=5.0)
    waited = time.monotonic() - t0
    producer.join()
    check_window(window, 0, range(50, 151))
    assert 0.2 < waited < 4.0, waited  # it waited for t = 1.5, appended ~0.25 s later


def test_window_unavailable_when_the_data_never_arrives(buffers):
    writer = buffers()
    writer.declare("s", WIDTH)
    for k in range(100):
        writer.append("s", k * PERIOD, sample(0, k))
    writer.flush(5.0)
    for buffer in (writer, buffers()):
        t0 = time.monotonic()
        with pytest.raises(WindowUnavailable) as caught:
            buffer.window("s", 0.9, 0.1, 0.5, timeout=0.3)
        assert 0.3 <= time.monotonic() - t0 < 2.0
        assert caught.value.reason == "not_arrived"
        assert "newest sample is at 0.990" in str(caught.value)
    with pytest.raises(WindowUnavailable, match="no such stream") as caught:
        buffers().window("nobody", 1.0, 0.1, 0.1, timeout=0.2)
    assert caught.value.reason == "not_arrived"


def test_window_unavailable_when_redis_is_unreachable(buffers, tmp_path):
    reader = buffers(url=str(tmp_path / "nobody.sock"))
    with pytest.raises(WindowUnavailable, match="unreachable") as caught:
        reader.window("s", 1.0, 0.1, 0.1, timeout=0.3)
    assert caught.value.reason == "unreachable"


def test_many_streams_at_100hz_lose_nothing(buffers, redis_url, config):
    n_streams, n = 12, 200  # 2 s of 12 streams at 100 Hz, paced in real time
    writer = buffers()
    names = [f"robot{i}/raw" for i in range(n_streams)]
    for name in names:
        writer.declare(name, WIDTH, rate=RATE)
    backlog = 0
    for k in redisutil.paced(n, PERIOD):
        for i, name in enumerate(names):
            assert writer.append(name, k * PERIOD, sample(i, k))
        if k % 10 == 0:
            backlog = max(backlog, writer.stats().pending)
    t0 = time.monotonic()
    assert writer.flush(5.0)
    drain = time.monotonic() - t0
    stats = writer.stats()
    assert (stats.appended, stats.written, stats.pending, stats.dropped) \
        == (n * n_streams, n * n_streams, 0, 0)
    # the flusher keeps up: < 0.25 s queued at any time (one that fell behind would have
    # most of the 2 s queued; 0.1 s was exceeded once on a busy 2-core CI machine: 0.13 s)
    assert backlog < 25 * n_streams, backlog
    assert drain < 1.0, drain
    reader = buffers()
    for i, name in enumerate(names):
        assert xlen(redis_url, config, name) == n
        check_window(reader.window(name, *whole(n)), i, range(n))


@pytest.mark.parametrize("persistent", [False, True], ids=["restarts-empty", "keeps-its-data"])
def test_kill_and_restart_redis_loses_no_sample(buffers, private_server, config, persistent):
    """SIGKILL redis-server mid-run, keep appending, restart it on the same socket:
    every sample of a window spanning the outage is served, none lost or duplicated."""
    server = private_server
    if persistent:  # the same server, now with an append-only file
        server.stop()
        server.persistent = True
        server.start()
    n_streams, n, kill_at, restart_at = 10, 300, 100, 200  # outage from t = 1.0 to 2.0
    writer = buffers(url=server.url)
    names = [f"robot{i}" for i in range(n_streams)]
    for name in names:
        writer.declare(name, WIDTH, rate=RATE)
    during = None
    for k in redisutil.paced(n, PERIOD):
        if k == kill_at:
            assert writer.flush(5.0)
            server.kill()
        if k == restart_at - 10:  # Redis is down: the window is served from local memory
            during = writer.window(names[0], 1.4, 0.505, 0.405, timeout=0.5)
            assert not writer.connected
        if k == restart_at:
            server.start()
        for i, name in enumerate(names):
            assert writer.append(name, k * PERIOD, sample(i, k))
    check_window(during, 0, range(90, 181))
    assert writer.flush(10.0)
    stats = writer.stats()
    assert stats.reconnects >= 1 and stats.connected
    assert (stats.appended, stats.written, stats.dropped, stats.pending, stats.rejected) \
        == (n * n_streams, n * n_streams, 0, 0, 0)
    if persistent:  # Redis had everything before the kill: nothing was sent twice
        assert stats.replayed == 0 and stats.duplicates == 0
    else:  # Redis restarted empty: the buffer sent it back what it had lost
        assert stats.replayed == kill_at * n_streams
    reader = buffers(url=server.url)
    client = redis.Redis.from_url(server.url)
    for i, name in enumerate(names):
        assert client.xlen(config.stream_key(name)) == n  # none lost, none twice
        check_window(reader.window(name, 1.5, 1.005, 1.005), i, range(50, 251))
        check_window(reader.window(name, *whole(n)), i, range(n))


def test_buffer_created_before_the_server_starts(buffers, config, tmp_path):
    redisutil.require_redis_server()
    with RedisServer(tmp_path / "r", start=False) as server:  # not running yet
        writer = buffers(url=server.url)
        writer.declare("s", WIDTH)
        for k in range(100):
            assert writer.append("s", k * PERIOD, sample(0, k))
        assert not writer.flush(0.2) and not writer.connected
        check_window(writer.window("s", *whole(100), timeout=0.2), 0, range(100))
        server.start()
        assert writer.flush(5.0) and writer.connected
        check_window(buffers(url=server.url).window("s", *whole(100)), 0, range(100))
        assert writer.stats().written == 100


def test_samples_dropped_in_a_long_outage_make_a_window_lost(buffers, private_server):
    server = private_server
    server.stop()
    server.persistent = True
    server.start()
    writer = buffers(url=server.url, max_local_samples=200)
    writer.declare("s", WIDTH, rate=RATE)
    for k in range(100):
        writer.append("s", k * PERIOD, sample(0, k))
    assert writer.flush(5.0)
    server.kill()
    writer.append("s", 100 * PERIOD, sample(0, 100))
    # the writer has noticed (its batch in flight is back in the local queue): no race
    # between that batch and the bound below
    wait_for(lambda: not writer.stats().connected, 10.0, "the writer to notice the outage")
    for k in range(101, 500):  # 400 more while down: 200 over the bound
        writer.append("s", k * PERIOD, sample(0, k))
    stats = writer.stats()
    assert stats.dropped == 200 and stats.pending == 200  # the oldest unwritten went first
    server.start()
    assert writer.flush(5.0)
    with pytest.raises(WindowUnavailable, match="dropped while Redis was unreachable") as caught:
        writer.window("s", 2.0, 1.505, 1.505)
    assert caught.value.reason == "lost"
    check_window(writer.window("s", 2.0, 1.505, 1.505, partial=True), 0,
                 [*range(50, 100), *range(300, 351)])
    check_window(writer.window("s", 4.0, 0.905, 0.505), 0, range(310, 451))


def test_a_previous_runs_stream_is_replaced_and_a_continuation_kept(buffers, redis_url, config):
    first = buffers()
    first.declare("s", WIDTH)
    for k in range(1000, 1100):  # a previous run, at later times
        first.append("s", k * PERIOD, sample(9, k))
    assert first.close(5.0)
    second = buffers()  # a new run whose clock started again at 0
    second.declare("s", WIDTH)
    for k in range(100):
        second.append("s", k * PERIOD, sample(0, k))
    assert second.flush(5.0) and second.stats().written == 100
    assert xlen(redis_url, config, "s") == 100
    assert second.close(5.0)
    third = buffers()  # the same run continued by a restarted node
    third.declare("s", WIDTH)
    for k in range(100, 200):
        third.append("s", k * PERIOD, sample(0, k))
    assert third.flush(5.0)
    check_window(buffers().window("s", *whole(200)), 0, range(200))
    fourth = buffers()  # another width: the old samples cannot be read any more
    fourth.declare("s", WIDTH + 1)
    fourth.append("s", 5.0, np.zeros(WIDTH + 1))
    assert fourth.flush(5.0)
    assert xlen(redis_url, config, "s") == 1
    assert buffers().stream_info("s").width == WIDTH + 1


def test_an_idle_stream_is_restored_after_redis_restarts_empty(buffers, private_server):
    server = private_server
    writer = buffers(url=server.url)
    writer.declare("s", WIDTH)
    for k in range(100):
        writer.append("s", k * PERIOD, sample(0, k))
    assert writer.flush(5.0)
    server.kill()
    server.start()  # empty, and the writer appends nothing more
    check_window(buffers(url=server.url).window("s", *whole(100), timeout=5.0), 0, range(100))
    # readable once the replay's batch is written; counted just after (a race CI saw)
    wait_for(lambda: writer.stats().replayed == 100 and writer.stats().pending == 0, 5.0,
             "the replay counted")


def test_private_server_listens_only_locally(tmp_path):
    redisutil.require_redis_server()
    with RedisServer() as server:
        client = redis.Redis.from_url(server.url)
        assert client.config_get("port") == {"port": "0"}  # no TCP at all
        assert client.config_get("unixsocketperm") == {"unixsocketperm": "700"}
        assert client.config_get("save") == {"save": ""}
        client.close()
    assert not server.directory.exists()  # its temp dir is removed
    with RedisServer(tcp=True) as server:
        assert server.url == f"redis://127.0.0.1:{server.port}/0"
        client = redis.Redis.from_url(server.url)
        assert client.config_get("bind") == {"bind": "127.0.0.1"}
        client.close()
    with pytest.raises(RuntimeError, match="did not answer"):
        RedisServer(tmp_path / "bad", args=["--no-such-option", "1"], timeout=2.0)
