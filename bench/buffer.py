"""The Redis sample buffer's sustained rate, against a naive client, in the same run.

    .venv/bin/python bench/buffer.py [--quick] [--streams N] [--samples M] [--seconds S]
                                     [--repeats R] [--width W] [--tcp | --url URL]

Both sides store the same thing: N streams (default 20) of W-value samples (default 76,
the raw channels of a sensor frame), times 10 ms apart per stream (100 Hz), each sample
an XADD with the same time-derived ID, the same binary payload (encoded by the same
codec) and MINID retention trimming, into a private redis-server on a unix socket
(``--tcp``: on a loopback port; ``--url``: a given server, under a fresh key prefix that
is deleted afterwards).

(a) ``SampleBuffer``: ``append`` queues; its flusher thread sends pipelined batches.
(b) the naive peer: one un-pipelined ``redis.Redis.xadd`` per sample, in the producer's
    thread (a round trip per sample).

1. Saturation: M samples per stream, appended round-robin as fast as possible, timed
   until Redis holds all of them (``flush`` for (a)). samples/s / 100 = the most streams
   at 100 Hz the client sustains. Median of R runs.
2. Paced: N streams at 100 Hz in real time for S seconds: whether each keeps up (worst
   lag of a tick behind its schedule, samples queued), what it loses, and the share of
   one core it uses (process CPU time / wall time, all threads).

Every figure is measured in this run; after each run the samples in Redis are counted.
The bench process is pinned to one core and redis-server to another (when there are two).
``--quick`` (for the test): small sizes, a few seconds.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import redis

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from smach_introspection.buffer import BufferConfig, RedisServer, SampleBuffer  # noqa: E402
from smach_introspection.buffer.encoding import (  # noqa: E402
    SampleCodec,
    StreamIds,
    format_id,
    make_id,
    time_ms,
)
from smach_introspection.features.raw import RAW_CHANNELS  # noqa: E402

RATE = 100.0
PERIOD = 1.0 / RATE
REQUIRED_STREAMS = 10  # the buffer must sustain >= 10 streams at 100 Hz (one robot's skills)
CLOCK = time.perf_counter


def make_values(n_streams: int, width: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n_streams, width))


class Naive:
    """The peer: what a first version would do, one blocking XADD per sample."""

    def __init__(self, url: str, config: BufferConfig, names: list[str], width: int) -> None:
        self.client = redis.Redis.from_url(url)
        self.codec = SampleCodec(width)
        self.keys = [config.stream_key(name) for name in names]
        self.ids = [StreamIds() for _ in names]
        self.retention = config.retention_s

    def append(self, i: int, t: float, values: np.ndarray) -> None:
        payload = self.codec.encode(t, values)
        minid = format_id(make_id(time_ms(max(0.0, t - self.retention)), 0))
        self.client.xadd(self.keys[i], {b"v": payload}, id=format_id(self.ids[i].next(t)),
                         minid=minid, approximate=True)

    def close(self) -> None:
        self.client.close()


def held(url: str, config: BufferConfig, names: list[str]) -> int:
    client = redis.Redis.from_url(url)
    try:
        return sum(client.xlen(config.stream_key(name)) for name in names)
    finally:
        client.close()


def clear(url: str, prefix: str) -> None:
    client = redis.Redis.from_url(url)
    keys = list(client.scan_iter(match=prefix + ":*", count=1000))
    if keys:
        client.delete(*keys)
    client.close()


def saturation(kind: str, url: str, n_streams: int, n_samples: int,
               width: int) -> tuple[float, int]:
    """(samples/s, samples held in Redis afterwards) for one run of client ``kind``."""
    config = BufferConfig(prefix=f"bench:{uuid.uuid4().hex[:8]}")
    names = [f"robot{i}/raw" for i in range(n_streams)]
    values = make_values(n_streams, width)
    if kind == "buffer":
        client = SampleBuffer(url, config)
        for name in names:
            client.declare(name, width, rate=RATE)
        client.append(names[0], 0.0, values[0])  # connect and compare with Redis untimed
        client.flush(10.0)
        append = client.append
        start = CLOCK()
        for k in range(1, n_samples + 1):
            t = k * PERIOD
            for i, name in enumerate(names):
                append(name, t, values[i])
        if not client.flush(60.0):
            raise RuntimeError("the buffer did not flush")
        wall = CLOCK() - start
        client.close()
        total = n_samples * n_streams
        stored = held(url, config, names) - 1
    else:
        naive = Naive(url, config, names, width)
        naive.append(0, 0.0, values[0])
        start = CLOCK()
        for k in range(1, n_samples + 1):
            t = k * PERIOD
            for i in range(n_streams):
                naive.append(i, t, values[i])
        wall = CLOCK() - start
        naive.close()
        total = n_samples * n_streams
        stored = held(url, config, names) - 1
    clear(url, config.prefix)
    if stored != total:
        raise RuntimeError(f"{kind}: Redis holds {stored} of {total} samples")
    return total / wall, stored


def paced(kind: str, url: str, n_streams: int, seconds: float, width: int) -> dict[str, float]:
    """N streams at 100 Hz in real time: achieved rate, loss, lag, backlog, CPU share."""
    config = BufferConfig(prefix=f"bench:{uuid.uuid4().hex[:8]}")
    names = [f"robot{i}/raw" for i in range(n_streams)]
    values = make_values(n_streams, width, seed=1)
    ticks = int(round(seconds * RATE))
    buffer = naive = None
    if kind == "buffer":
        buffer = SampleBuffer(url, config)
        for name in names:
            buffer.declare(name, width, rate=RATE)
    else:
        naive = Naive(url, config, names, width)
    max_lag = max_backlog = 0.0
    cpu0, wall0 = time.process_time(), time.monotonic()
    for k in range(ticks):
        scheduled = wall0 + k * PERIOD
        delay = scheduled - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        max_lag = max(max_lag, time.monotonic() - scheduled)
        t = k * PERIOD
        if buffer is not None:
            for i, name in enumerate(names):
                buffer.append(name, t, values[i])
            if k % 10 == 0:
                max_backlog = max(max_backlog, buffer.stats().pending)
        else:
            for i in range(n_streams):
                naive.append(i, t, values[i])
    if buffer is not None:
        drain0 = time.monotonic()
        buffer.flush(30.0)
        drain = time.monotonic() - drain0
        buffer.close()
    else:
        drain = 0.0
        naive.close()
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    total = ticks * n_streams
    stored = held(url, config, names)
    clear(url, config.prefix)
    return {"rate": stored / max(wall, ticks * PERIOD), "lost": total - stored,
            "lag_ms": max_lag * 1e3, "backlog": max_backlog, "cpu": cpu / wall, "drain_ms": drain * 1e3,
            "kept_up": float(max_lag < PERIOD)}


def server_version() -> str:
    out = subprocess.run(["redis-server", "--version"], capture_output=True, text=True).stdout
    return next((w.split("=", 1)[1] for w in out.split() if w.startswith("v=")), "?")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a few seconds")
    parser.add_argument("--streams", type=int, default=20)
    parser.add_argument("--samples", type=int, default=None, help="per stream, saturation")
    parser.add_argument("--seconds", type=float, default=None, help="paced run length")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--width", type=int, default=len(RAW_CHANNELS))
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--tcp", action="store_true", help="private server on 127.0.0.1")
    where.add_argument("--url", default=None, help="an existing Redis (keys under a fresh prefix)")
    args = parser.parse_args()
    samples = args.samples or (150 if args.quick else 1000)
    seconds = args.seconds or (1.0 if args.quick else 5.0)
    repeats = args.repeats or (2 if args.quick else 3)
    n, width = args.streams, args.width

    server = None
    if args.url:
        url, transport = args.url, f"given server {args.url}"
    else:
        server = RedisServer(tcp=args.tcp)
        url = server.url
        transport = f"private redis-server {server_version()} on " + (
            "loopback TCP" if args.tcp else "a unix socket")
    pinning = "not pinned"
    if hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[0]})
        pinning = f"bench on core {cores[0]}"
        if server is not None and len(cores) > 1:
            os.sched_setaffinity(server.proc.pid, {cores[1]})
            pinning += f", redis-server on core {cores[1]}"
    try:
        print(f"{transport}; {n} streams of {width} float64 values at {RATE:.0f} Hz; "
              f"{pinning} (pid {os.getpid()})")
        for kind in ("buffer", "naive"):  # warm up: imports, connections, server allocator
            saturation(kind, url, 2, 20, width)
        rates: dict[str, list[float]] = {"buffer": [], "naive": []}
        for _ in range(repeats):
            for kind in ("buffer", "naive"):  # interleaved: drift hits both alike
                rates[kind].append(saturation(kind, url, n, samples, width)[0])
        a, b = statistics.median(rates["buffer"]), statistics.median(rates["naive"])
        print(f"saturation, median of {repeats} runs of {samples} samples x {n} streams "
              f"(every sample found in Redis afterwards):")
        print(f"  (a) SampleBuffer: {a:.0f} samples/s = {a / RATE:.0f} streams at 100 Hz "
              f"({1e6 / a:.1f} us per sample)")
        print(f"  (b) naive XADD per sample: {b:.0f} samples/s = {b / RATE:.0f} streams at 100 Hz "
              f"({1e6 / b:.1f} us per sample)")
        print(f"  ratio (a)/(b) = {a / b:.2f}")

        required = n * RATE
        print(f"paced: {n} streams at 100 Hz for {seconds:g} s "
              f"(required {required:.0f} samples/s):")
        results = {kind: paced(kind, url, n, seconds, width) for kind in ("buffer", "naive")}
        for label, kind in (("(a) SampleBuffer", "buffer"), ("(b) naive", "naive")):
            r = results[kind]
            extra = (f", max backlog {r['backlog']:.0f} samples, final flush {r['drain_ms']:.1f} ms"
                     if kind == "buffer" else "")
            print(f"  {label}: {r['rate']:.0f} samples/s stored, {r['lost']:.0f} lost, "
                  f"max lag {r['lag_ms']:.1f} ms ({'kept up' if r['kept_up'] else 'FELL BEHIND'})"
                  f"{extra}, CPU {100 * r['cpu']:.1f} % of a core")
        ra, rb = results["buffer"]["cpu"], results["naive"]["cpu"]
        print(f"  CPU ratio (b)/(a) = {rb / ra:.2f}")
        verdict = "met" if a / RATE >= REQUIRED_STREAMS and results["buffer"]["kept_up"] \
            and results["buffer"]["lost"] == 0 else "NOT met"
        print(f"Redis buffer's sustained rate: {a / RATE:.0f} streams at 100 Hz "
              f"(>= {REQUIRED_STREAMS} required: {verdict}); naive peer {b / RATE:.0f} streams "
              f"at 100 Hz; ratio buffer/naive = {a / b:.2f}")
    finally:
        if server is not None:
            server.close()


if __name__ == "__main__":
    main()
