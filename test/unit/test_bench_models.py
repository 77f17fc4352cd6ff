"""bench/models.py --quick runs, and prints its key results as finite, sane numbers.

No assertion depends on the machine's speed: only ratios with wide bands, agreement of
log-likelihoods between implementations, and the presence of every figure.
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "models.py"
NUMBER = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"


@pytest.fixture(scope="module")
def output() -> str:
    result = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True,
                            text=True, timeout=90, cwd=SCRIPT.parents[1])
    assert result.returncode == 0, f"stdout:\n{result.stdout}\nstderr:\n{result.stderr}"
    return result.stdout


def number(output: str, pattern: str, group: int = 1) -> float:
    match = re.search(pattern.replace("{N}", NUMBER), output)
    assert match, f"no line matching {pattern!r} in:\n{output}"
    value = float(match.group(group))
    assert math.isfinite(value), f"{pattern!r}: {value}"
    return value


def test_online_filter_costs(output):
    ours = number(output, r"our OnlineFilter: {N} us per sample")
    assert ours > 0
    for pattern in (r"at t ~ 100 \(\d+\.\.\d+\): {N} us per sample = {N}x our filter",
                    r"at t ~ \d+ \(\d+\.\.\d+\): {N} us per sample = {N}x our filter; growth"):
        assert number(output, pattern, 1) > 0
        assert number(output, pattern, 2) > 0
    assert number(output, r"growth t ~ \d+ / t ~ 100 = {N}") > 0
    numpy_ratio = number(output, r"logsumexp\), first \d+ samples: {N} us per sample = {N}x", 2)
    assert numpy_ratio > 0


def test_flatness(output):
    ratio = number(output, r"flatness: .* ratio late/early = {N}")
    assert 0.5 < ratio < 2.0


def test_likelihoods_agree_with_peers(output):
    assert number(output, r"max \|L_t\(ours\) - L_t\(numpy\)\| = {N} over") < 1e-6
    assert number(output, r"\|L_\d+\(ours\) - hmmlearn score\| = {N}") < 1e-6
    assert number(output, r"max \|L\(bank\) - L\(separate\)\| = {N}") < 1e-9


def test_filter_bank(output):
    ratio = number(output, r"ratio bank/separate = {N}")
    assert 0 < ratio < 10
    assert number(output, r"bank cost per sample per model: {N} us") > 0
    assert re.search(r"target <= 20 us per sample per model: (met|NOT met) by the bank", output)


def test_fitting(output):
    assert number(output, r"ratio sticky/hmmlearn = {N}") > 0
    pattern = (r"held-out log-likelihood per sample .*: sticky {N}, hmmlearn {N}, "
               r"difference sticky - hmmlearn {N}; true process {N}")
    sticky, peer, diff = (number(output, pattern, g) for g in (1, 2, 3))
    assert diff == pytest.approx(sticky - peer, abs=2e-3)
    truth = number(output, pattern, 4)
    assert sticky <= truth + 0.5  # no model explains held-out data much better than the truth
    active = number(output, r"active states of the sticky model: {N} of 10")
    assert 1 <= active <= 10
