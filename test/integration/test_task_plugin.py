"""A third task written from docs/tasks.md in one file: the file the guide shows is
taken from it as it stands, put on the Python path, and recorded, trained and run with
the recovery manager by the real commands, named as ``module:attr``."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from integration.rosutil import REPO

pytestmark = pytest.mark.integration

TASK = "inspect_task:InspectTask"


def guide_task_file() -> str:
    """The python block of docs/tasks.md's section "A task in one file"."""
    text = (REPO / "docs" / "tasks.md").read_text()
    section = text.split("## A task in one file", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```python\n(.*?)^```", section, re.S | re.M)
    assert len(blocks) == 1, "the section must hold exactly one python block: the task's file"
    return blocks[0]


def cli(folder: Path, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), str(REPO / "src"),
                                                        os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "smach_introspection", *args], capture_output=True,
                          text=True, timeout=600, cwd=folder, env=env)
    assert done.returncode == 0, f"{args}: {done.stderr[-3000:]}"
    return done.stdout


def trials(dataset: Path) -> dict[str, int]:
    """Trials per kind (nominal, anomalous) of a recorded dataset."""
    counts: dict[str, int] = {}
    for path in dataset.glob("skills/*/*/*.csv"):
        counts[path.parent.name] = counts.get(path.parent.name, 0) + 1
    return counts


@pytest.mark.timeout(900)
def test_the_guides_one_file_task_records_trains_and_recovers(tmp_path):
    (tmp_path / "inspect_task.py").write_text(guide_task_file())
    cli(tmp_path, "record", "--task", TASK, "--runs", "4", "--seed", "0", "--out", "nominal")
    cli(tmp_path, "record", "--task", TASK, "--runs", "8", "--seed", "100", "--anomalies", "random",
        "--anomaly-rate", "0.5", "--no-nominal", "--out", "anomalous")
    assert trials(tmp_path / "nominal") == {"nominal": 12}  # 3 skills x 4 runs
    injected = [a["label"] for run in json.loads((tmp_path / "anomalous" / "runs.json").read_text())
                for a in run["anomalies"]]
    assert {"human_collision", "tool_collision"} <= set(injected), injected
    assert trials(tmp_path / "anomalous").get("anomalous", 0) >= 4

    report = cli(tmp_path, "train", "--dataset", "nominal", "--dataset", "anomalous", "--channels",
                 "wrench+twist", "--set", "n_iter=100", "--seed", "0", "--out", "models")
    for skill in ("reach", "scan", "back"):
        assert re.search(rf"^{skill}\s+4\s", report, re.M), report
    assert "diagnoser: window-feature ensemble" in report, report

    cli(tmp_path, "evaluate", "recovery", "--task", TASK, "--models", "models", "--runs", "3",
        "--seed", "500", "--anomalies", "accidental", "--anomaly-rate", "0.3", "--store", "store",
        "--json", "recovery.json")
    summary = json.loads((tmp_path / "recovery.json").read_text())
    runs = summary["per_run"]
    assert len(runs) == 3 and all(run["completed"] for run in runs), runs
    assert any(run["injected"] for run in runs), "no anomaly happened in the recovery runs"
    attempted = sum(counts["attempted"] for counts in summary["recoveries"].values())
    assert attempted >= 1, summary["recoveries"]
