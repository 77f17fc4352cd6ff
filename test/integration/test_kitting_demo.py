"""``smach-introspection demo`` end to end, as ``make demo`` runs it: a small kitting
experiment from nothing, then ``launch/demo.launch`` (task kitting) on a master of its own (the
sim node with its simulated human and anomalies on a schedule, redis, the multimodal,
introspection and diagnosis nodes, the task runner with recovery, the viewer) for one
task run with the box's lid raised, and the summary. The lid must be flagged in
PRE_PLACE, the human asked, and the demonstration come from the simulated human over
/introspection/kinesthetic_demo and be kept as a taught behaviour."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from .rosutil import REPO, free_port, require_ros

# the experiment's smallest useful size: the models must know the kitting skills well
# enough that the live run is not all false alarms
CONFIG = """
jobs: 2
record:
  objects: 2
  nominal: {runs: 4, seed: 3000}
  anomalous: {runs: 6, seed: 4000, anomaly_rate: 0.4}
  diagnosis: {runs: 0}
train: {set: {n_iter: 40}}
"""


@pytest.mark.timeout(600)
def test_make_demo_runs_the_kitting_task_live(tmp_path, ros_env, record_property):
    require_ros()
    config = tmp_path / "demo.yaml"
    config.write_text(CONFIG)
    out = tmp_path / "demo"
    env = dict(ros_env, ROS_MASTER_URI=f"http://127.0.0.1:{free_port()}", OPENBLAS_NUM_THREADS="1")
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "smach_introspection", "demo", "--config", str(config), "--out", str(out),
         "--runs", "1", "--until", "models", "--timeout", "400", "viewer_port:=0", "anomaly_rate:=0.1"],
        env=env, cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=560)
    wall = time.monotonic() - started
    print(done.stdout[-3000:])
    assert done.returncode == 0, done.stdout[-5000:] + done.stderr[-5000:]
    # the experiment up to its models (tests/unit/test_experiment.py runs the rest)
    assert (out / "models" / "bundle").is_dir() and (out / "skills" / "home.json").is_file()
    assert not (out / "report.html").exists()
    # the live run
    live = out / "live" / "001"
    results = json.loads((live / "results.json").read_text())
    summary = json.loads((live / "summary.json").read_text())
    assert "/1 runs" in done.stdout
    (run,) = results["runs"]
    assert run["outcome"] in ("succeeded", "failed") and run["end"]["objects"] == 2
    assert run["end"]["placed"] >= 1, run
    lid = [a for a in run["injected"] if a["label"] == "wall_collision" and a["skill"] == "pre_place"]
    assert lid, run["injected"]
    actions = [(e["behaviour"], e["action"]) for e in run["events"]]
    assert ("PRE_PLACE", "demonstrated") in actions, actions
    assert any(t.startswith("PRE_PLACE_") for t in results["taught"]), results["taught"]
    assert list((live / "store" / "taught").glob("*.taught.json"))
    assert summary["demonstrations"] >= 1
    log = (live / "roslaunch.log").read_text()
    assert "sim: fresh episode (seed 100)" in log and "simulated human: demonstrating" in log
    assert "viewer: serving http://127.0.0.1:" in log
    record_property("demo_wall_s", round(wall, 1))
    print(f"demo {wall:.0f} s: {run['outcome']}, placed {run['end']['placed']}/{run['end']['objects']}, "
          f"{len(run['events'])} recoveries, sim {run['sim_time']:.0f} s in {run['wall_time']:.0f} s")


MACHINES = """<launch>
  <machine name="rig" address="192.0.2.7" user="robot" env-loader="/opt/si/env.sh" />
  <machine name="desk" address="localhost" />
</launch>
"""
# roslaunch's own loader, in a process with the package on ROS_PACKAGE_PATH: every node
# with the machine it would be started on
_NODE_MACHINES = """
import json, sys
import roslaunch.config, roslaunch.rlutil
files = roslaunch.rlutil.resolve_launch_arguments(["smach_introspection", "demo.launch"])
config = roslaunch.config.load_config_default([(files[0], sys.argv[1:])], 11311)
print(json.dumps({n.namespace + n.name: (n.machine.name, n.machine.address) for n in config.nodes}))
"""


def test_each_part_of_the_demo_runs_on_the_machine_named_for_it(tmp_path, ros_env):
    require_ros()
    machines = tmp_path / "machines.launch"
    machines.write_text(MACHINES)

    def placed(*args):
        done = subprocess.run([sys.executable, "-c", _NODE_MACHINES, "experiment:=/tmp/none", *args],
                              env=ros_env, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr[-3000:]
        return json.loads(done.stdout.strip().splitlines()[-1])

    here = placed()
    assert set(here) == {"/sim", "/introspection/redis", "/introspection/multimodal",
                         "/introspection/introspection", "/introspection/diagnosis",
                         "/task_runner", "/viewer"}, here
    assert all(address == "localhost" for _, address in here.values()), here
    spread = placed(f"machines:={machines}", "sim_machine:=rig", "introspection_machine:=desk",
                    "viewer_machine:=desk")
    assert spread["/sim"] == ["rig", "192.0.2.7"]
    assert all(spread[n] == ["desk", "localhost"] for n in spread if n.startswith("/introspection/"))
    assert spread["/viewer"] == ["desk", "localhost"]
    assert spread["/task_runner"][1] == "localhost"
    # a machine nobody declared is roslaunch's error, not a silent local start
    done = subprocess.run([sys.executable, "-c", _NODE_MACHINES, "experiment:=/tmp/none",
                           "task_machine:=nowhere"], env=ros_env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode != 0 and "nowhere" in done.stderr
