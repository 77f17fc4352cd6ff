"""bench/introspection.py runs and prints parseable, measured figures."""
import re
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench" / "introspection.py"


def test_bench_prints_the_online_path_cost_against_its_peer():
    run = subprocess.run([sys.executable, str(BENCH), "--length", "2000", "--peer-samples",
                          "200", "--repeats", "1", "--skills", "3", "--no-buffer"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    out = run.stdout
    per_sample = float(re.search(r"whole path: ([\d.]+) us per sample", out).group(1))
    ratio = float(re.search(r"= ([\d.]+)x ours", out).group(1))
    flat = float(re.search(r"ratio late/early = ([\d.]+)", out).group(1))
    assert per_sample > 0 and ratio > 0
    assert 0.5 < flat < 2.0
    assert re.search(r"target <= 100 us per sample: (met|NOT met)", out)
