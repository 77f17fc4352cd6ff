"""``smach-introspection demo --task assembly`` end to end, as ``make demo TASK=assembly``
runs it: a small assembly experiment up to its models, then ``launch/demo.launch
task:=assembly`` on a master of its own (the sim node with the assembly scene, its
simulated human and its anomalies, the introspection nodes, the task runner with the
assembly task reading the cell's pose world over ``/sim/world/poses``, the viewer) for one
task run with the cable across the transfer, and the summary. The cable must be met in
TRANSFER, the human asked, the demonstration come from the simulated human and be kept
as a taught behaviour, and the episode's end read over ROS say how the peg ended."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from .rosutil import REPO, free_port, require_ros

# the experiment's smallest useful size: models that know the assembly skills well
# enough that the live run is not all false alarms
CONFIG = """
task: assembly
jobs: 2
record:
  nominal: {runs: 4, seed: 3000}
  anomalous: {runs: 6, seed: 4000, anomaly_rate: 0.35}
  diagnosis: {runs: 0}
train: {set: {n_iter: 40}}
"""


@pytest.mark.timeout(600)
def test_make_demo_runs_the_assembly_task_live(tmp_path, ros_env, record_property):
    require_ros()
    config = tmp_path / "demo.yaml"
    config.write_text(CONFIG)
    out = tmp_path / "demo"
    env = dict(ros_env, ROS_MASTER_URI=f"http://127.0.0.1:{free_port()}", OPENBLAS_NUM_THREADS="1")
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "smach_introspection", "demo", "--task", "assembly", "--config", str(config),
         "--out", str(out), "--runs", "1", "--until", "models", "--timeout", "400", "viewer_port:=0",
         "anomaly_rate:=0"],
        env=env, cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=560)
    wall = time.monotonic() - started
    print(done.stdout[-3000:])
    assert done.returncode == 0, done.stdout[-5000:] + done.stderr[-5000:]
    assert (out / "models" / "bundle").is_dir() and (out / "skills" / "insert.json").is_file()
    live = out / "live" / "001"
    results = json.loads((live / "results.json").read_text())
    summary = json.loads((live / "summary.json").read_text())
    assert results["task"] == "assembly" and "/1 runs" in done.stdout
    (run,) = results["runs"]
    # the episode's end, read from the sim node's pose world: how the peg ended
    assert run["outcome"] in ("succeeded", "failed") and not run["error"], run
    assert {"inserted", "taken_away", "returned", "completed"} <= set(run["end"]), run
    end = run["end"]
    assert run["completed"] == end["completed"] == (
        run["outcome"] == "succeeded" and (end["inserted"] or end["taken_away"] > 0))
    assert run["outcome"] == "failed" or end["inserted"], run
    cable = [a for a in run["injected"] if a["label"] == "cable_across" and a["skill"] == "transfer"]
    assert cable, run["injected"]
    actions = [(e["behaviour"], e["action"]) for e in run["events"]]
    assert ("TRANSFER", "demonstrated") in actions, actions
    assert any(t.startswith("TRANSFER_") for t in results["taught"]), results["taught"]
    assert list((live / "store" / "taught").glob("*.taught.json"))
    assert summary["demonstrations"] >= 1 and summary["runs"][0]["end"]["inserted"] == end["inserted"]
    log = (live / "roslaunch.log").read_text()
    assert "sim: fresh episode (seed 100)" in log and "simulated human: demonstrating" in log
    assert "task_runner: assembly ready" in log
    record_property("demo_wall_s", round(wall, 1))
    print(f"demo {wall:.0f} s: {run['outcome']}, inserted {run['end']['inserted']}, {len(run['events'])} recoveries, "
          f"sim {run['sim_time']:.0f} s in {run['wall_time']:.0f} s")
