"""Recording and training the ROS tests' models with the real ``smach-introspection train``."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable

from integration.rosutil import REPO


def train_models(dataset: Path, out: Path, args: list[str]) -> str:
    """Train ``dataset`` into ``out`` with the CLI; returns its report (stdout)."""
    done = subprocess.run(
        [sys.executable, "-m", "smach_introspection", "train", "--dataset", str(dataset),
         "--out", str(out), *args],
        capture_output=True, text=True, timeout=300, cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def record_and_train(root: Path, record: Callable[[Path], dict], args: list[str],
                     min_windows: int) -> str:
    """``record(root / "dataset")`` (returns the anomalies recorded per label, each at
    least ``min_windows``), then train it into ``root / "models"``; prints the timing
    and returns the training report."""
    started = time.monotonic()
    counts = record(root / "dataset")
    recorded = time.monotonic() - started
    assert all(n >= min_windows for n in counts.values()), f"too few anomalies happened: {counts}"
    report = train_models(root / "dataset", root / "models", args)
    print(f"recorded {counts} in {recorded:.1f} s, trained in "
          f"{time.monotonic() - started - recorded:.1f} s:\n{report}")
    return report


def write_recordings(writer: Any, nominal: Iterable[dict], anomalous: Iterable[tuple]) -> dict[str, int]:
    """Write recorded runs into a dataset (``writer``: a ``DatasetWriter``): ``nominal``,
    the segments of nominal runs (skill -> (times, raw)); ``anomalous``, (label, index,
    segments, truth) of runs with a planned anomaly in ``reach``, written when it
    happened. Returns the anomalies written per label (0 for a label that never happened)."""
    from smach_introspection.dataset import Anomaly

    for i, segments in enumerate(nominal):
        for skill, (times, raw) in segments.items():
            writer.write(skill, "nominal", f"run{i}_{skill}", times, raw)
    counts: dict[str, int] = {}
    for label, i, segments, truth in anomalous:
        counts.setdefault(label, 0)
        if truth:
            times, raw = segments["reach"]
            writer.write("reach", "anomalous", f"{label}{i}", times, raw,
                         [Anomaly(truth[0][0], truth[0][1])])
            counts[label] += 1
    return counts
