"""The introspection nodes (ros/{redis,multimodal,introspection,diagnosis}_node.py).

The module fixture records, in the simulator (in process, seeded), executions of the two
scripted skills of test/rostest/introspection_nodes_test.py — nominal ones and ones with
a human or a tool collision — and trains them with the real ``smach-introspection
train`` command. Then:

- the rostest (test/rostest/introspection.test): sim + the four nodes on rostest's master;
  the driver runs the skills, SIGKILLs redis-server mid-run, injects collisions and checks
  events (< 0.5 s after onset), diagnoses and that no sample went missing in Redis;
- in this process, on the session's master, what the rostest cannot see: bad and stale
  input counted and skipped, never invented; events once per execution; unknown skills;
  the classify service's answers and errors.

Why record in-process instead of through the sim node: the models must describe exactly
what the driver makes the sim do; the in-process recorder commands the same set-points
(the driver's functions) on the same simulator, ~0.3 s per execution instead of the 2 s
of real time the sim node needs, on two processes.
"""
from __future__ import annotations

import importlib.util
import math
import multiprocessing
import os
import re
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from integration import redisutil
from integration.collision_plans import collision_plan
from integration.training import record_and_train, write_recordings
from integration.rosutil import REPO, wait_for

pytestmark = pytest.mark.integration

DRIVER_PATH = REPO / "test" / "rostest" / "introspection_nodes_test.py"
NOMINAL_RUNS = 8
RUNS_PER_CLASS = 20  # the HMM diagnoser needs ~20 windows per class (3-fold: 0.95 vs 0.65 with 6)
MIN_WINDOWS = 15  # per anomaly class, or the fixture fails
RECORD_JOBS = 2
# wrench+twist: these skills never grasp, the tactile features are constant (see the report);
# diagonal covariances: per-class HMMs on 20 windows of 16-D features (0.95 vs 0.73 full)
TRAIN_ARGS = ["--window", "0.5", "--channels", "wrench+twist", "--set", "n_iter=100",
              "--set", "covariance_type=diag", "--seed", "0"]


def _driver():
    """The rostest driver module: the scripted skills' definitions live there."""
    spec = importlib.util.spec_from_file_location("introspection_nodes_driver", DRIVER_PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def record_run(driver, seed: int, plan=(), skills=("reach", "back")):
    """One execution of ``skills`` in a fresh cell: the robot holds, starts from its mean
    held pose (as the driver does) and follows the driver's set-points. Returns
    ({skill: (times, raw)}, [(label, onset)])."""
    from smach_introspection.features.raw import frame_vector
    from smach_introspection.robot.interface import Pose
    from smach_introspection.robot.sim import SimConfig, SimRobot
    from smach_introspection.robot.sim.anomalies import AnomalyInjector
    from smach_introspection.robot.sim.human import SimulatedHuman
    from smach_introspection.tasks.kitting.scene import KittingScene

    robot = SimRobot(SimConfig.from_yaml(None, seed=seed), scene=KittingScene())  # the sim node's cell
    try:
        injector = AnomalyInjector(robot, SimulatedHuman(robot.cell), plan=list(plan))
        held = [robot.step() for _ in range(driver.HOME_SAMPLES)]
        home, q = driver.mean_pose([f.pose.position for f in held], [f.pose.orientation for f in held])
        period = robot.control_period
        segments = {}
        for skill in skills:
            robot.set_active_skill(skill)
            times, rows = [], []
            for k in range(1, int(round(driver.DURATION / period)) + 1):
                robot.command_pose(Pose(driver.setpoint(skill, home, k * period), q))
                frame = robot.step()
                times.append(frame.time)
                rows.append(frame_vector(frame))
            segments[skill] = (np.array(times), np.array(rows))
        robot.set_active_skill("")
        return segments, [(a.label, a.time) for a in injector.log]
    finally:
        robot.close()


def _recorded(job: tuple) -> tuple:
    """One recording in a worker process (the driver module is loaded there again)."""
    seed, plan, skills = job
    return record_run(_driver(), seed, plan, skills)


def record_dataset(root: Path) -> dict:
    """Nominal executions of reach + back, and reach with human / tool collisions, on
    ``RECORD_JOBS`` processes (spawned: this process may hold rospy's threads)."""
    from smach_introspection.features.raw import RAW_CHANNELS
    from smach_introspection.dataset import DatasetInfo, DatasetWriter

    writer = DatasetWriter(root, DatasetInfo("introspection-nodes-test", 100.0, RAW_CHANNELS,
                                             source="test_introspection_nodes.py"))
    rng = np.random.default_rng(0)  # the plans drawn here, in order: the same whatever the jobs
    jobs = [(100 + i, (), ("reach", "back")) for i in range(NOMINAL_RUNS)]
    labels = []
    for label, base in (("human_collision", 200), ("tool_collision", 300)):
        for i in range(RUNS_PER_CLASS):
            jobs.append((base + i, (collision_plan(label, rng),), ("reach",)))
            labels.append((label, i))
    with ProcessPoolExecutor(RECORD_JOBS, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(_recorded, jobs))
    anomalous = [(label, i, *result) for (label, i), result in zip(labels, results[NOMINAL_RUNS:])]
    return write_recordings(writer, [segments for segments, _ in results[:NOMINAL_RUNS]], anomalous)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(models dir, dataset dir): recorded and trained with the CLI."""
    root = tmp_path_factory.mktemp("introspection_nodes")
    report = record_and_train(root, record_dataset, TRAIN_ARGS,
                              MIN_WINDOWS)
    assert "diagnoser: window-feature ensemble" in report, report
    return root / "models", root / "dataset"


@pytest.fixture(scope="module")
def bundle(trained):
    from smach_introspection.introspection.model_store import load_bundle
    return load_bundle(trained[0])


# --- the rostest ---------------------------------------------------------------------------
@pytest.mark.timeout(240)
def test_introspection_rostest(trained, rostest, ros_env, record_property):
    started = time.monotonic()
    out = rostest("smach_introspection", "introspection.test", f"models:={trained[0]}", timeout=200)
    assert out.returncode == 0, out.stdout[-6000:]
    assert "SUMMARY" in out.stdout and "* RESULT: SUCCESS" in out.stdout
    assert "* TESTS: 3" in out.stdout, out.stdout[-3000:]
    logs = sorted(Path(ros_env["ROS_HOME"], "log").glob("*/introspection_nodes-*-stdout.log"),
                  key=lambda p: p.stat().st_mtime)
    lines = re.findall(r"introspection test: (.*)", logs[-1].read_text()) if logs else []
    assert any("none missing" in line for line in lines), lines
    for line in lines:
        print(line)
    record_property("rostest_log", " | ".join(lines))
    print(f"rostest {time.monotonic() - started:.1f} s")


# --- in process: the multimodal node ---------------------------------------------------------
_namespaces = iter(range(1000))


def _ns(name: str) -> str:
    return f"/{name}_{os.getpid()}_{next(_namespaces)}"


def _stamped(cls, stamp, fill):
    import genpy
    msg = cls()
    msg.header.stamp = genpy.Time.from_sec(stamp)
    fill(msg)
    return msg


class _Feed:
    """Calls a MultimodalNode's callbacks with messages stamped as asked."""

    def __init__(self, node, rospy):
        from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
        from std_msgs.msg import Float32, String

        from smach_introspection.ros import conversions as conv

        self.node, self.rospy, self.conv = node, rospy, conv
        self.now = rospy.get_time()
        node.clock = lambda: self.now
        self.W, self.P, self.T, self.F, self.S = WrenchStamped, PoseStamped, TwistStamped, Float32, String

    def held(self):
        pad = np.zeros((4, 7))
        self.node._on_tactile("tactile_left", self.conv.tactile_to_msg(pad))
        self.node._on_tactile("tactile_right", self.conv.tactile_to_msg(pad))
        self.node._on_gripper(self.F(0.08))

    def wrench(self, t, fx=0.1):
        def fill(m):
            m.wrench.force.x, m.wrench.force.z = fx, 0.2
        self.node._on_wrench(_stamped(self.W, t, fill))

    def pose(self, t, w=1.0):
        def fill(m):
            m.pose.position.x, m.pose.position.z = 0.3, 0.48
            m.pose.orientation.x, m.pose.orientation.w = 0.0, w
        self.node._on_pose(_stamped(self.P, t, fill))

    def twist(self, t):
        def fill(m):
            m.twist.linear.x = 0.01
        self.node._on_twist(_stamped(self.T, t, fill))

    def torques(self, t):
        from sensor_msgs.msg import JointState

        def fill(m):
            m.effort = [0.1, -0.2, 0.0, 0.3, 0.0, 0.0, 0.05]
        self.node._on_external_torques(_stamped(JointState, t, fill))

    def frame(self, t, skip=()):
        self.now = t  # the receipt time of unstamped messages (node.clock)
        names = ("wrench", "pose", "twist") + (("torques",) if self.node.uses_external_torques
                                               else ())
        for name in names:
            if name not in skip:
                getattr(self, name)(t)


def _topics(name: str) -> dict[str, str]:
    """Every topic parameter of a multimodal node, in a namespace of its own."""
    ns = _ns(name)
    return {f"{n}_topic": f"{ns}/{n}" for n in ("wrench", "pose", "twist", "tactile_left",
                                                "tactile_right", "gripper", "skill", "skill_tag",
                                                "sample", "external_torque")}


@pytest.fixture
def multimodal(ros_node, bundle):
    from smach_introspection.ros.multimodal_node import MultimodalNode, MultimodalSettings

    redisutil.require_redis_server()
    from smach_introspection.buffer import RedisServer, SampleBuffer
    with RedisServer() as server, SampleBuffer(server.url) as buffer:
        node = MultimodalNode(MultimodalSettings(models="unused", robot="mmbot", stale_after=0.2,
                                                 buffer=False, **_topics("mm")),
                              pipeline=bundle.pipeline, buffer=buffer)
        published = []
        original = node._publish

        def publish(t, skill, raw, features):
            published.append((t, skill, features.copy()))
            original(t, skill, raw, features)
        node._publish = publish
        yield node, _Feed(node, ros_node), published, buffer
        node.close()


def test_multimodal_node_tags_from_a_skill_tags_stamp(ros_node, multimodal):
    """A stamped tag counts from the samples after its period, whenever it arrives
    (even after a later receipt-time tag); an unstamped one from its receipt."""
    from std_msgs.msg import String
    from smach_introspection.msg import SkillTag

    node, _, _, _ = multimodal

    def tag(skill, stamp):
        msg = SkillTag(skill=skill)
        msg.header.stamp = ros_node.Time.from_sec(stamp)
        node._on_skill_tag(msg)

    tag("reach", 100.0)           # the period 100.00-100.01: samples from 100.01 on
    tag("back", 102.0)
    tag("", 101.5)                # arrived late, for an earlier period
    assert [node._skill_at(t) for t in (100.0, 100.01, 101.5, 101.51, 102.01)] == [
        "", "reach", "reach", "", "back"]
    node.clock = lambda: 103.0
    node._on_skill(String("lift"))
    assert node._skill_at(103.0) == "lift" and node._skill_at(102.5) == "back"


def test_multimodal_node_grid_bad_and_stale_messages(ros_node, multimodal):
    node, feed, published, buffer = multimodal
    t0 = 1000.0005  # stamps between grid times
    feed.now = t0 - 0.001
    feed.held()
    node._on_skill(feed.S("reach"))  # tags every grid sample after t0 - 0.001
    for k in range(31):
        feed.frame(t0 + 0.01 * k)
        if k % 10 == 0:
            feed.held()
    # grid samples at k / 100 from the first frame (each waits for a later message of
    # every stream) to the last one: 1000.01 ... 1000.30
    assert len(published) == 30 and node.stats.samples == 30
    times = np.array([p[0] for p in published])
    assert np.allclose(np.diff(times), 0.01) and np.allclose(times * 100, np.round(times * 100))
    assert {p[1] for p in published} == {"reach"}
    assert published[0][2].shape == (node.pipeline.n_features,)
    # bad input: counted and skipped, nothing published for it
    feed.wrench(t0 + 0.31, fx=math.nan)
    feed.pose(t0 + 0.31, w=0.0)  # the all-zero quaternion
    from std_msgs.msg import Float32MultiArray
    node._on_tactile("tactile_left", Float32MultiArray(data=[0.0] * 5))
    node._on_gripper(feed.F(-1.0))
    feed.wrench(t0 + 0.29)  # a stamp that goes back
    assert node.stats.bad == {"wrench": 2, "pose": 1, "tactile_left": 1, "gripper": 1}
    assert len(published) == 30
    # a stale twist: wrench and pose go on for 0.5 s without it
    for k in range(31, 81):
        feed.frame(t0 + 0.01 * k, skip=("twist",))
        feed.held()
    stale_from = len(published)
    assert node.stats.stale_events == 1 and node.stats.stale_samples > 0
    for k in range(81, 101):
        feed.frame(t0 + 0.01 * k)
    after = np.array([p[0] for p in published[stale_from:]])
    gap = np.diff(np.concatenate([[times[-1]], after])).max()
    assert gap > 0.4, "samples were invented across the stale twist"
    assert node.stats.stale_samples + len(published) == pytest.approx(
        round((after[-1] - times[0]) * 100) + 1, abs=1)
    # the feature stream of the skill holds what was published, the raw stream too
    assert buffer.flush(5.0)
    window = buffer.window("mmbot/features/reach", float(times[10]), 0.055, 0.055, timeout=2.0)
    assert len(window.times) == 11
    assert np.allclose(window.values[5], published[10][2])
    raw = buffer.window("mmbot/raw", float(times[10]), 0.0, 0.0, timeout=2.0)
    # the models read wrench + twist only: the external torques are neither subscribed
    # nor buffered (76 raw channels, no NaN columns)
    assert not node.uses_external_torques and raw.values.shape == (1, 76)


def test_multimodal_node_synchronises_and_buffers_external_torques_when_the_models_use_them(
        ros_node):
    from smach_introspection.buffer import RedisServer, SampleBuffer
    from smach_introspection.features import FeatureExtractor, FeaturePipeline, Standardizer
    from smach_introspection.features.raw import RAW_CHANNELS
    from smach_introspection.ros.multimodal_node import MultimodalNode, MultimodalSettings

    rng = np.random.default_rng(0)
    pipeline = FeaturePipeline(FeatureExtractor(), "wrench+joints", Standardizer(),
                               rate_hz=100).fit([rng.normal(size=(50, len(RAW_CHANNELS)))])
    redisutil.require_redis_server()
    with RedisServer() as server, SampleBuffer(server.url) as buffer:
        node = MultimodalNode(MultimodalSettings(models="unused", robot="taubot", buffer=False,
                                                 **_topics("mmtau")), pipeline=pipeline,
                              buffer=buffer)
        try:
            assert node.uses_external_torques
            feed = _Feed(node, ros_node)
            t0 = 3000.0005
            feed.now = t0 - 0.001
            feed.held()
            for k in range(20):
                feed.frame(t0 + 0.01 * k, skip=("torques",) if 8 <= k < 10 else ())
                feed.held()
            assert node.stats.samples > 10
            # a torque message of the wrong size is a counted skip, not a crash
            from sensor_msgs.msg import JointState
            node._on_external_torques(_stamped(JointState, t0 + 0.3,
                                               lambda m: setattr(m, "effort", [0.0] * 6)))
            assert node.stats.bad.get("external_torque") == 1
            assert buffer.flush(5.0)
            raw = buffer.window("taubot/raw", t0 + 0.0595, 0.0, 0.0, timeout=2.0)
            assert raw.values.shape == (1, 83)
            assert np.allclose(raw.values[0, 76:], [0.1, -0.2, 0.0, 0.3, 0.0, 0.0, 0.05])
        finally:
            node.close()


def test_multimodal_node_drops_samples_when_tactile_is_stale(ros_node, multimodal):
    node, feed, published, _ = multimodal
    t0 = 2000.0005
    for k in range(10):  # no tactile/gripper message yet: no sample is made up
        feed.frame(t0 + 0.01 * k)
    assert published == [] and node.stats.held_stale == 9
    feed.held()
    for k in range(10, 40):
        feed.frame(t0 + 0.01 * k)
    # the held values are used until they are 0.2 s older than the grid time
    times = np.array([p[0] for p in published])
    assert len(times) == 20 and times[-1] == pytest.approx(t0 - 0.0005 + 0.29)
    assert node.stats.held_stale == 9 + 10


def test_multimodal_node_restarts_after_the_clock_jumps_back(ros_node, multimodal):
    node, feed, published, _ = multimodal
    for start in (3000.0005, 100.0005):  # a restarted simulation or bag: time starts over
        feed.now = start
        feed.held()
        for k in range(11):
            feed.frame(start + 0.01 * k)
    assert node.stats.clock_jumps == 1 and node.stats.bad == {}
    times = np.array([p[0] for p in published])
    assert len(times) == 20 and (times[:10] > 3000).all() and (times[10:] < 101).all()


# --- in process: the introspection node ------------------------------------------------------
def _samples(bundle, dataset: Path, skill: str, kind: str, index: int = 0):
    """The MultimodalSample messages of one recorded execution (features as the
    multimodal node computes them), with its anomaly times."""
    import genpy

    from smach_introspection.features.resample import resample
    from smach_introspection.msg import MultimodalSample
    from smach_introspection.dataset import Dataset

    data = Dataset.open(dataset)
    trial = list(data.trials(skill, kind))[index]
    grid = resample(trial.times, trial.values, 100.0)
    features = bundle.pipeline.transform(grid.values)
    names = list(bundle.feature_names)
    out = []
    for t, x in zip(grid.times, features):
        msg = MultimodalSample(skill=skill, feature_names=names, features=x.tolist())
        msg.header.stamp = genpy.Time.from_sec(1000.0 + t)
        out.append(msg)
    return out, [1000.0 + a.time for a in trial.anomalies]


@pytest.fixture
def introspection(ros_node, bundle):
    from smach_introspection.ros.introspection_node import IntrospectionNode, IntrospectionNodeSettings

    ns = _ns("intro")
    settings = IntrospectionNodeSettings(models="unused", **{
        f"{n}_topic": f"{ns}/{n}" for n in ("sample", "anomaly", "loglik", "threshold", "identified")})
    node = IntrospectionNode(settings, bundle=bundle)
    yield node
    node.close()


def test_introspection_node_events_once_per_execution(ros_node, bundle, trained, introspection):
    from smach_introspection.msg import AnomalyEvent

    node = introspection
    got = []
    sub = ros_node.Subscriber(node.anomaly_topic, AnomalyEvent, got.append, queue_size=100)
    wait_for(lambda: sub.get_num_connections() > 0, 10.0, "a connection to the anomaly topic")
    samples, onsets = _samples(bundle, trained[1], "reach", "anomalous")
    events = [e for msg in samples for e in node.step(msg)]
    assert events, "the collision raised no event"
    detectors = [e.detector for e in events]
    assert len(detectors) == len(set(detectors)), detectors  # once per execution and detector
    assert node.stats.repeat_flags > 0  # the anomaly flagged many samples
    # (hidden_state may flag earlier: with 8 nominal executions its per-state thresholds
    # give false alarms in many nominal executions; gradient gives none here)
    first = [e.header.stamp.to_sec() for e in events if e.detector == "gradient"]
    assert first and onsets[0] - 0.011 <= first[0] <= onsets[0] + 0.5, (onsets, events)
    for e in events:
        assert e.skill == "reach" and e.score < e.threshold and e.label == ""
    wait_for(lambda: len(got) == len(events), 10.0, "the events on the topic")
    # a new execution (another tag in between) may raise them again
    node.step(type(samples[0])(skill=""))
    again = [e for msg in samples for e in node.step(msg)]
    assert sorted(e.detector for e in again) == sorted(detectors)
    assert node.stats.executions == 2 and node.stats.idle == 1
    sub.unregister()


def test_introspection_node_reports_each_sample_done_for_a_sim_in_lockstep(ros_node, bundle, trained):
    """With ``~step_done_topic``: one StepDone per sample received (published after the
    sample's events), stamped with the sample, and with the stream's interval (the sim's lockstep may let
    a monitor of a resampled stream be one sample behind)."""
    from smach_introspection.msg import MultimodalSample, StepDone
    from smach_introspection.ros.introspection_node import IntrospectionNode, IntrospectionNodeSettings

    ns = _ns("intro_lockstep")
    settings = IntrospectionNodeSettings(models="unused", step_done_topic=f"{ns}/step_done", **{
        f"{n}_topic": f"{ns}/{n}" for n in ("sample", "anomaly", "loglik", "threshold", "identified")})
    node = IntrospectionNode(settings, bundle=bundle)
    done: list = []
    subs = [ros_node.Subscriber(f"{ns}/step_done", StepDone, done.append, queue_size=1000)]
    pub = ros_node.Publisher(f"{ns}/sample", MultimodalSample, queue_size=1000)
    try:
        wait_for(lambda: all(s.get_num_connections() for s in subs) and pub.get_num_connections(),
                 10.0, "the node's topics connected")
        samples, _ = _samples(bundle, trained[1], "reach", "anomalous")
        samples = samples[:150]
        for msg in samples:
            pub.publish(msg)
            time.sleep(0.001)
        wait_for(lambda: len(done) == len(samples), 20.0, "a StepDone per sample")
        stamps = [m.header.stamp.to_sec() for m in done]
        assert stamps == pytest.approx([m.header.stamp.to_sec() for m in samples])
        assert done[0].interval == 0.0 and all(m.pose_commands == 0 for m in done)
        assert [m.interval for m in done[1:]] == pytest.approx([0.01] * (len(done) - 1), abs=1e-6)
    finally:
        for handle in (*subs, pub):
            handle.unregister()
        node.close()


def test_introspection_node_judges_the_end_of_an_execution_when_the_skill_changes(
        ros_node, bundle, trained):
    import copy

    from smach_introspection.introspection.detectors import EndStateThreshold
    from smach_introspection.introspection.model_store import IntrospectionBundle
    from smach_introspection.ros.introspection_node import IntrospectionNode, IntrospectionNodeSettings

    intro = copy.copy(bundle.introspectors["reach"])
    never = EndStateThreshold()
    never.shares_ = np.zeros(1)                  # no nominal execution ended anywhere
    intro.detectors_ = {"end_state": never}
    ns = _ns("intro_end")
    node = IntrospectionNode(IntrospectionNodeSettings(models="unused", identify=False, **{
        f"{n}_topic": f"{ns}/{n}" for n in ("sample", "anomaly", "loglik", "threshold",
                                             "identified")}),
        bundle=IntrospectionBundle(bundle.pipeline, {"reach": intro}))
    try:
        samples, _ = _samples(bundle, trained[1], "reach", "nominal")
        assert not [e for msg in samples for e in node.step(msg)]       # never per sample
        events = node.step(type(samples[0])(skill=""))
        assert [e.detector for e in events] == ["end_state"]
        assert events[0].skill == "reach" and events[0].header.stamp == samples[-1].header.stamp
        assert (events[0].score, events[0].threshold) == (0.0, 0.01)
        assert node.step(type(samples[0])(skill="")) == []              # judged once
    finally:
        node.close()


def test_introspection_node_skips_unknown_skills_and_bad_samples(ros_node, bundle, trained,
                                                                 introspection):
    node = introspection
    samples, _ = _samples(bundle, trained[1], "back", "nominal")
    for msg in samples[:20]:
        msg.skill = "juggle"
        assert node.step(msg) == []
    assert node.stats.unknown_skill == 20 and node.stats.unknown_skills == {"juggle"}
    assert node.stats.samples == 0 and node.stats.executions == 0
    good = samples[20]
    good.skill = "back"
    node.step(good)
    assert node.stats.samples == 1 and node.stats.executions == 1
    wrong_names = type(good)(skill="back", feature_names=["a"] * len(good.features),
                             features=list(good.features))
    nan = type(good)(skill="back", feature_names=list(good.feature_names),
                     features=[math.nan] * len(good.features))
    short = type(good)(skill="back", feature_names=list(good.feature_names), features=[0.0])
    for msg in (wrong_names, nan):
        assert node.step(msg) == []
    short.feature_names = list(good.feature_names)[:1]
    node.step(short)
    assert node.stats.bad_samples == 3 and node.stats.samples == 1


# --- in process: the diagnosis node ------------------------------------------------------------
@pytest.fixture
def diagnosis(ros_node, bundle):
    """A DiagnosisNode on a private redis-server, and a writer into its feature stream."""
    from smach_introspection.buffer import RedisServer, SampleBuffer
    from smach_introspection.ros.diagnosis_node import DiagnosisNode, DiagnosisSettings

    redisutil.require_redis_server()
    with RedisServer() as server, SampleBuffer(server.url) as writer:
        settings = DiagnosisSettings(models="unused", robot="diagbot", timeout=0.3,
                                     service=_ns("classify"))
        node = DiagnosisNode(settings, bundle=bundle, buffer=SampleBuffer(server.url))
        yield node, writer
        node.close()
        node.buffer.close(timeout=1.0)


def _write_execution(writer, samples, stream="diagbot/features/reach", skip=()):
    writer.declare(stream, len(samples[0].features), tuple(samples[0].feature_names), 100.0)
    for i, msg in enumerate(samples):
        if i not in skip:
            writer.append(stream, msg.header.stamp.to_sec(), msg.features)
    assert writer.flush(5.0)


def test_diagnosis_node_classifies_a_buffered_window(ros_node, bundle, trained, diagnosis):
    from smach_introspection.srv import Classify

    node, writer = diagnosis
    samples, onsets = _samples(bundle, trained[1], "reach", "anomalous", index=0)
    _write_execution(writer, samples)
    result = node.classify("reach", onsets[0], 0.5, 0.5)
    assert result.labels == bundle.classes and result.label == "human_collision"  # (a training window)
    assert 100 <= result.samples <= 101 and 0 < result.probability <= 1
    assert sum(result.probabilities) == pytest.approx(1.0)
    ros_node.wait_for_service(node.service_name, timeout=10.0)
    answer = ros_node.ServiceProxy(node.service_name, Classify)(
        skill="reach", anomaly_time=onsets[0], before=0.0, after=0.0)  # 0, 0: the trained window
    assert answer.label == result.label
    assert list(answer.probabilities) == pytest.approx(result.probabilities)


def test_diagnosis_node_cuts_the_window_at_the_skill_start(ros_node, bundle, trained, diagnosis):
    """A flag 0.2 s into an execution: the 0.3 s before the execution are no hole when
    the request says when it began, and an earlier execution's samples are left out."""
    from smach_introspection.ros.diagnosis_node import DiagnosisError

    node, writer = diagnosis
    samples, _ = _samples(bundle, trained[1], "reach", "anomalous", index=2)
    times = [m.header.stamp.to_sec() for m in samples]
    first = 60  # the previous "execution" ends at 40, this one begins at 60
    _write_execution(writer, samples, skip=set(range(40, first)))
    began, flag = times[first] - 0.15, times[first] + 0.2  # it waited 0.15 s before moving
    with pytest.raises(DiagnosisError, match="hole of 0.2"):
        node.classify("reach", flag, 0.5, 0.5)
    result = node.classify("reach", flag, 0.5, 0.5, skill_start=began)
    assert result.samples == 71  # 0.2 s before the flag (and the flag's own) + 0.5 s after
    assert result.label in bundle.classes and sum(result.probabilities) == pytest.approx(1.0)
    with pytest.raises(DiagnosisError, match="skill_start"):
        node.classify("reach", flag, 0.5, 0.5, skill_start=flag + 1.0)
    # the skill's first execution: the stream holds nothing before it
    _write_execution(writer, samples[first:], stream="diagbot/features/first")
    result = node.classify("first", flag, 0.5, 0.5, skill_start=began)
    assert result.samples == 71
    with pytest.raises(DiagnosisError, match="unavailable"):
        node.classify("first", flag, 0.5, 0.5)  # without it: the start is not held


def test_diagnosis_node_errors(ros_node, bundle, trained, diagnosis):
    from smach_introspection.introspection.model_store import IntrospectionBundle
    from smach_introspection.ros.diagnosis_node import DiagnosisError
    from smach_introspection.srv import Classify

    node, writer = diagnosis
    samples, onsets = _samples(bundle, trained[1], "reach", "anomalous", index=1)
    hole = {i for i, m in enumerate(samples)
            if 0.1 < m.header.stamp.to_sec() - onsets[0] < 0.2}
    _write_execution(writer, samples, skip=hole)
    end = samples[-1].header.stamp.to_sec()
    with pytest.raises(DiagnosisError, match="hole of 0.1"):
        node.classify("reach", onsets[0], 0.5, 0.5)
    with pytest.raises(DiagnosisError, match="unavailable \\(not_arrived\\)"):
        node.classify("reach", end - 0.1, 0.5, 0.5)  # the part after it never comes
    with pytest.raises(DiagnosisError, match="unavailable"):
        node.classify("pick", onsets[0], 0.5, 0.5)  # no such stream
    with pytest.raises(DiagnosisError, match="before, after >= 0"):
        node.classify("reach", onsets[0], -1.0, 0.5)
    ros_node.wait_for_service(node.service_name, timeout=10.0)
    proxy = ros_node.ServiceProxy(node.service_name, Classify)
    with pytest.raises(ros_node.ServiceException, match="hole"):
        proxy(skill="reach", anomaly_time=onsets[0], before=0.5, after=0.5)
    assert node.failures >= 1
    node.bundle = IntrospectionBundle(bundle.pipeline, bundle.introspectors, None)
    with pytest.raises(DiagnosisError, match="no diagnoser was trained"):
        node.classify("reach", onsets[0], 0.5, 0.5)


# --- in process: the redis node ------------------------------------------------------------------
def test_redis_node_restarts_a_killed_server(ros_node):
    import json
    import signal

    from std_msgs.msg import String

    from smach_introspection.ros.redis_node import RedisNode, RedisNodeSettings, redis_url

    redisutil.require_redis_server()
    ns = _ns("redis")
    node = RedisNode(RedisNodeSettings(url_param=ns + "/url_param", check_period=0.05), namespace=ns)
    try:
        assert redis_url("", node.url_topic, timeout=10.0) == node.url
        assert ros_node.get_param(ns + "/url_param") == node.url
        statuses = []
        sub = ros_node.Subscriber(node.status_topic, String, lambda m: statuses.append(json.loads(m.data)))
        wait_for(lambda: statuses, 10.0, "the latched status")
        pid = statuses[-1]["pid"]
        assert statuses[-1]["managed"] and statuses[-1]["running"] and node.server.ping()
        os.kill(pid, signal.SIGKILL)
        wait_for(lambda: not node.server.running, 5.0, "redis-server to die")
        assert node.check() and node.server.ping()
        wait_for(lambda: statuses[-1]["restarts"] == 1, 5.0, "the status after the restart")
        assert statuses[-1]["pid"] not in (None, pid)
        sub.unregister()
    finally:
        node.close()
    assert not node.server.running
    with pytest.raises(RuntimeError, match="no Redis URL"):
        redis_url("", ns + "/nobody", timeout=0.2)
    external = RedisNode(RedisNodeSettings(redis_url="/tmp/x.sock", url_param=""), namespace=ns + "/ext")
    assert external.url == "unix:///tmp/x.sock" and external.server is None and external.check()
    external.close()


def test_node_settings_are_checked(ros_node):
    from smach_introspection.ros.diagnosis_node import DiagnosisSettings
    from smach_introspection.ros.introspection_node import IntrospectionNodeSettings
    from smach_introspection.ros.multimodal_node import MultimodalSettings
    from smach_introspection.ros.redis_node import RedisNodeSettings

    for make, message in (
            (lambda: MultimodalSettings(), "~models must name a models directory"),
            (lambda: MultimodalSettings(models="m", rate=-1), "~rate must be a number >= 0"),
            (lambda: MultimodalSettings(models="m", stale_after=0), "~stale_after"),
            (lambda: MultimodalSettings(models="m", robot="a/b"), "~robot must be a plain name"),
            (lambda: MultimodalSettings(models="m", wrench_topic=""), "~wrench_topic"),
            (lambda: IntrospectionNodeSettings(models="m", identify_method="vote"), "~identify_method"),
            (lambda: IntrospectionNodeSettings(models="m", identify_smoothing=1.0), "~identify_smoothing"),
            (lambda: DiagnosisSettings(models="m", timeout=-1.0), "~timeout"),
            (lambda: DiagnosisSettings(models=""), "~models"),
            (lambda: RedisNodeSettings(redis_url="http://x"), "not a Redis URL"),
            (lambda: RedisNodeSettings(check_period=0), "~check_period")):
        with pytest.raises(ValueError, match=re.escape(message)):
            make()
    params = {"~models": "/m", "~rate": 50.0, "~robot": "arm"}
    settings = MultimodalSettings.from_params(lambda name, default: params.get(name, default))
    assert (settings.models, settings.rate, settings.robot, settings.wrench_topic) == \
        ("/m", 50.0, "arm", "/sim/wrench")
    from smach_introspection.ros.introspection_node import IntrospectionNode
    with pytest.raises(ValueError, match="no such models directory"):
        IntrospectionNode(IntrospectionNodeSettings(models="/nonexistent/models"))
