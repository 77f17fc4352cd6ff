"""Recording and training the ROS tests' models with the real ``smach-introspection train``."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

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
