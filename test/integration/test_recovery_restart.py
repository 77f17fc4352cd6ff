"""Kill the task process mid-run and start it again (issue #6): what the recovery
manager learned — the graph, the policies, the taught behaviour with its DMP and its
model — is on disk, intact, and used by the next process without asking the human.

The task is the kinematic arm's two-skill task with a fixed obstacle in REACH's way
(recovery_child.py); its models are fitted here and saved as a bundle, as `train` would.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))

from kinematic_arm import fit_bundle  # noqa: E402
from smach_introspection.introspection.model_store import save_bundle  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]
CHILD = Path(__file__).with_name("recovery_child.py")


def start(models: Path, store: Path, runs: int) -> subprocess.Popen:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, str(CHILD), str(models), str(store), str(runs)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def events(process: subprocess.Popen):
    for line in process.stdout:
        if line.startswith("{"):
            yield json.loads(line)


def test_what_was_learned_survives_a_kill_mid_run(tmp_path):
    models, store = tmp_path / "models", tmp_path / "store"
    bundle, _ = fit_bundle(("reach", "back"))
    save_bundle(bundle, models)

    first = start(models, store, runs=20)
    seen = []
    try:
        for event in events(first):
            seen.append(event)
            # the second run is under way (its REACH passed with the taught recovery): kill
            if event["event"] == "entered" and event["run"] == 1 and "BACK" in event["states"]:
                time.sleep(0.05)
                first.send_signal(signal.SIGKILL)
                break
    finally:
        first.kill()
        first.wait(timeout=30)
    assert first.returncode == -signal.SIGKILL, first.stderr.read()[-3000:]
    demonstrations = [e for e in seen if e["event"] == "demonstration"]
    assert len(demonstrations) == 1, seen
    assert [e for e in seen if e["event"] == "finished"][0]["outcome"] == "done"
    assert not any(e["event"] == "finished" and e["run"] == 1 for e in seen)

    # what is on disk is whole: every file parses
    for path in store.rglob("*.json"):
        json.loads(path.read_text())

    again = start(models, store, runs=1)
    out, err = again.communicate(timeout=180)
    assert again.returncode == 0, err[-3000:]
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    installed = next(e for e in lines if e["event"] == "installed")
    assert installed["taught"], "the taught behaviour was not loaded"
    finished = next(e for e in lines if e["event"] == "finished")
    assert finished["outcome"] == "done"
    assert finished["actions"] == ["taught"], lines
    assert not any(e["event"] in ("demonstration", "asked") for e in lines), lines
