"""bench/buffer.py --quick runs against its own redis-server and prints every figure as a
finite number. No assertion depends on the machine's speed beyond the bench's own
verdict line being present: only consistency between the printed figures."""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from integration import redisutil

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "buffer.py"
NUMBER = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def output() -> str:
    redisutil.require_redis_server()
    result = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True,
                            text=True, timeout=60, cwd=SCRIPT.parents[1])
    assert result.returncode == 0, f"stdout:\n{result.stdout}\nstderr:\n{result.stderr}"
    return result.stdout


def numbers(output: str, pattern: str) -> list[float]:
    match = re.search(pattern.replace("{N}", NUMBER), output)
    assert match, f"no line matching {pattern!r} in:\n{output}"
    values = [float(g) for g in match.groups()]
    assert all(math.isfinite(v) for v in values), (pattern, values)
    return values


def test_saturation_rates(output):
    a, streams_a, us_a = numbers(output, r"\(a\) SampleBuffer: {N} samples/s = {N} streams at "
                                         r"100 Hz \({N} us per sample\)")
    b, streams_b, us_b = numbers(output, r"\(b\) naive XADD per sample: {N} samples/s = {N} "
                                         r"streams at 100 Hz \({N} us per sample\)")
    assert a > 0 and b > 0
    assert streams_a == pytest.approx(a / 100, abs=1) and streams_b == pytest.approx(b / 100, abs=1)
    assert us_a == pytest.approx(1e6 / a, rel=0.01, abs=0.1)
    (ratio,) = numbers(output, r"saturation.*\n.*\n.*\n  ratio \(a\)/\(b\) = {N}")
    assert ratio == pytest.approx(a / b, rel=0.02)


def test_paced_runs_store_every_sample(output):
    (required,) = numbers(output, r"paced: 20 streams at 100 Hz for 1 s \(required {N} samples/s\)")
    assert required == 2000
    for label in (r"\(a\) SampleBuffer", r"\(b\) naive"):
        rate, lost, lag, cpu = numbers(
            output,
            label + r": {N} samples/s stored, {N} lost, max lag {N} ms .*CPU {N} % of a core")
        assert lost == 0  # every sample ends up in Redis, however slow the machine
        assert rate > 0 and lag >= 0 and cpu > 0
    assert numbers(output, r"CPU ratio \(b\)/\(a\) = {N}")[0] > 0


def test_verdict_line(output):
    streams, peer, ratio = numbers(
        output, r"Redis buffer's sustained rate: {N} streams at 100 Hz \(>= 10 required: "
                r"(?:met|NOT met)\); naive peer {N} streams at 100 Hz; ratio buffer/naive = {N}")
    assert streams > 0 and peer > 0 and ratio == pytest.approx(streams / peer, rel=0.1)
