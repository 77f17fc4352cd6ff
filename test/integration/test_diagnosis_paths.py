"""One diagnosis, two paths: the in-process monitor's diagnoser (``skills.monitor.
BundleDiagnoser`` on the samples it buffered) and the diagnosis node (``scripts/
diagnosis_node.py``, its own process, models loaded from disk, samples read from a real
redis-server), asked through the task's client (``ros.live.ServiceDiagnoser``), give the
same verdict on the same recorded windows.

The models: executions of the scripted ``reach`` of test/rostest/introspection_nodes_test.py
in the simulator (in process, seeded; nominal ones and ones with a human or a tool
collision), trained with the real ``smach-introspection train`` with the options of
test_introspection_nodes.py, on fewer executions (the verdicts are compared, not scored).
"""
from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from integration import redisutil
from integration.collision_plans import collision_plan
from integration.rosutil import REPO
from integration.test_introspection_nodes import TRAIN_ARGS, _driver, record_run
from integration.training import record_and_train, write_recordings

pytestmark = pytest.mark.integration

NOMINAL_RUNS = 4
RUNS_PER_CLASS = 6
ROBOT = "pathbot"
#: the windows compared: the first executions of each anomaly, each in its own stretch of time
PER_LABEL = 2
OFFSET = 10.0  # s: the executions are 2 s long, and Redis keeps 120 s of a stream


def record_dataset(root: Path) -> dict:
    """Nominal executions of reach + back, and reach with human / tool collisions."""
    from smach_introspection.dataset import DatasetInfo, DatasetWriter
    from smach_introspection.features.raw import RAW_CHANNELS

    driver = _driver()
    writer = DatasetWriter(root, DatasetInfo("diagnosis-paths-test", 100.0, RAW_CHANNELS,
                                             source="test_diagnosis_paths.py"))
    nominal = [record_run(driver, 100 + i)[0] for i in range(NOMINAL_RUNS)]
    rng = np.random.default_rng(0)
    anomalous = [(label, i, *record_run(driver, base + i, (collision_plan(label, rng),), ("reach",)))
                 for label, base in (("human_collision", 200), ("tool_collision", 300))
                 for i in range(RUNS_PER_CLASS)]
    return write_recordings(writer, nominal, anomalous)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(models dir, dataset dir)."""
    root = tmp_path_factory.mktemp("diagnosis_paths")
    report = record_and_train(root, record_dataset, TRAIN_ARGS, 3)
    assert "diagnoser: window-feature ensemble" in report, report
    return root / "models", root / "dataset"


def _windows(bundle, dataset: Path):
    """(times, model input, flag time) of the first ``PER_LABEL`` anomalous executions of
    reach of each label, as the multimodal node streams them (its 100 Hz grid, the
    bundle's features), the i-th shifted to start at ``1000 + i * OFFSET`` s."""
    from smach_introspection.dataset import Dataset
    from smach_introspection.features.resample import resample

    trials, per_label = [], {}
    for trial in Dataset.open(dataset).trials("reach", "anomalous"):
        label = trial.anomalies[0].label
        if per_label.get(label, 0) < PER_LABEL:
            per_label[label] = per_label.get(label, 0) + 1
            trials.append(trial)
    out = []
    for i, trial in enumerate(trials):
        grid = resample(trial.times, trial.values, 100.0)
        shift = 1000.0 + i * OFFSET
        out.append((grid.times + shift, bundle.pipeline.transform(grid.values),
                    trial.anomalies[0].time + shift))
    return out


@pytest.fixture
def diagnosis_node(ros_master, trained):
    """The diagnosis node in its own process, over a private redis-server; yields
    (service name, a SampleBuffer writing into that server)."""
    redisutil.require_redis_server()
    from smach_introspection.buffer import RedisServer, SampleBuffer

    service = "/diagnosis_paths/classify"
    with RedisServer() as server, SampleBuffer(server.url) as writer:
        log = open(Path(ros_master.env["ROS_HOME"]) / "diagnosis_paths_node.log", "wb")
        node = subprocess.Popen(
            [sys.executable, str(REPO / "scripts" / "diagnosis_node.py"), "__name:=diagnosis_paths",
             f"_models:={trained[0]}", f"_robot:={ROBOT}", f"_service:={service}",
             f"_redis_url:={server.url}", "_timeout:=1.0"],
            env=ros_master.env, cwd=REPO, stdin=subprocess.DEVNULL, stdout=log,
            stderr=subprocess.STDOUT)
        try:
            yield service, writer
        finally:
            node.terminate()
            try:
                node.wait(10)
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait()
            log.close()


def test_the_in_process_monitor_and_the_diagnosis_node_give_the_same_diagnosis(
        ros_node, trained, diagnosis_node):
    from smach_introspection.introspection.model_store import load_bundle
    from smach_introspection.robot.sim import SimConfig, SimRobot
    from smach_introspection.ros.live import RosIntrospection, ServiceDiagnoser
    from smach_introspection.skills.introspective import LiveIntrospection, SampleTap
    from smach_introspection.skills.monitor import BundleDiagnoser

    service, writer = diagnosis_node
    bundle = load_bundle(trained[0])
    windows = _windows(bundle, trained[1])
    assert len(windows) == 2 * PER_LABEL
    stream = f"{ROBOT}/features/reach"
    writer.declare(stream, bundle.pipeline.n_features, tuple(bundle.feature_names), 100.0)
    for times, values, _ in windows:
        for t, x in zip(times, values):
            writer.append(stream, float(t), x)
    assert writer.flush(5.0)

    robot = SimRobot(SimConfig.from_yaml(None, seed=0))
    tap = SampleTap(robot)
    remote_live = RosIntrospection(bundle, tap, anomaly_topic="/diagnosis_paths/anomaly",
                                   classify_service=service, classify_timeout=30.0,
                                   diagnosis_topic="")
    try:
        ros_node.wait_for_service(service, timeout=60.0)
        # the diagnosers the two monitors of reach are built with
        remote = remote_live.monitor("reach", threading.Event()).diagnoser
        assert isinstance(remote, ServiceDiagnoser)
        for times, values, flag in windows:
            local = LiveIntrospection(bundle, tap).monitor("reach", threading.Event()).diagnoser
            assert isinstance(local, BundleDiagnoser)
            # what the in-process monitor has buffered when its hold ends: the
            # execution's samples up to the window's end
            for t, x in zip(times, values):
                if t <= flag + bundle.window + 0.005:
                    local.samples.append(float(t), x)
            here = local.diagnose("reach", flag, float(times[0]))
            there = remote.diagnose("reach", flag, float(times[0]))
            assert here.label in bundle.classes, here
            assert there.label == here.label, (here, there)
            assert list(there.probabilities) == list(here.probabilities) == bundle.classes
            # relative: the probabilities of the less likely class are ~1e-130
            assert list(there.probabilities.values()) == pytest.approx(
                list(here.probabilities.values()), rel=1e-9, abs=0.0)
            assert sum(here.probabilities.values()) == pytest.approx(1.0)
    finally:
        remote_live.close()
        robot.close()
