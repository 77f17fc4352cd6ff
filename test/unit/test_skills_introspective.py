"""The introspection concurrency container (``skills/introspective.py``): a skill with
its monitor, on a kinematic arm whose wrist sensor reads noise plus the contacts the test
injects, with real models (a sticky HDP-VAR-HMM per skill, the gradient detector and a
window-feature diagnoser) fitted on that arm's executions."""
from __future__ import annotations

import queue
import threading

import numpy as np
import pytest

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.features.extract import extractor_for
from smach_introspection.features.feature_pipeline import FeaturePipeline
from smach_introspection.features.raw import RAW_CHANNELS, frame_vector
from smach_introspection.features.scaling import Standardizer
from smach_introspection.introspection.classifiers import FeatureDiagnoser
from smach_introspection.introspection.introspector import SkillIntrospector
from smach_introspection.introspection.model_store import IntrospectionBundle
from smach_introspection.models import StickyHDPVARHMM
from smach_introspection.robot import Pose, Robot, Twist
from smach_introspection.robot.interface import SensorFrame, Wrench
from smach_introspection.skills import SkillState
from smach_introspection.skills.introspective import (
    ANOMALY,
    AnomalyReport,
    IntrospectionSettings,
    IntrospectiveSkill,
    LiveIntrospection,
    SampleTap,
    make_introspective,
)

PERIOD = 0.01
Q = np.array([0.0, 0.0, 0.0, 1.0])
START, GOAL = np.array([0.4, 0.0, 0.3]), np.array([0.6, 0.1, 0.25])


class KinematicArm(Robot):
    """Goes where it is commanded; the wrist reads noise plus ``contact(t)`` (N)."""

    control_period = PERIOD

    def __init__(self, seed: int, contact=None) -> None:
        self.rng = np.random.default_rng(seed)
        self.t, self.pose, self.velocity = 0.0, Pose(START.copy(), Q), np.zeros(3)
        self.contact = contact or (lambda t: np.zeros(3))
        self.skill, self.steps_while_tagged = "", 0
        self.frame = self._frame()

    def _frame(self) -> SensorFrame:
        force = 0.3 * self.rng.standard_normal(3) + self.contact(self.t)
        torque = 0.02 * self.rng.standard_normal(3) + np.cross([0.0, 0.0, 0.05], force)
        return SensorFrame(self.t, self.pose, Twist(self.velocity, np.zeros(3)), Wrench(force, torque),
                           np.zeros((4, 7)), np.zeros((4, 7)), 0.08, np.zeros(7), np.zeros(7),
                           np.zeros(7), self.skill, 0.05 * self.rng.standard_normal(7))

    def now(self): return self.t
    def read(self): return self.frame
    def hold(self): self.velocity = np.zeros(3)
    def open_gripper(self): pass
    def close_gripper(self, force=40.0): pass
    def set_active_skill(self, skill): self.skill = skill

    def command_pose(self, pose, twist=None):
        self.velocity = (pose.position - self.pose.position) / PERIOD
        self.pose = Pose(pose.position.copy(), pose.orientation)

    def step(self):
        self.t += PERIOD
        self.frame = self._frame()
        return self.frame


def _dmp() -> CartesianDMP:
    t = np.linspace(0.0, 1.0, 101)
    s = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
    return CartesianDMP().fit(t, START + s[:, None] * (GOAL - START), np.tile(Q, (101, 1)))


def _skill(robot, dmp, name="reach") -> SkillState:
    return SkillState(name, robot, dmp, lambda ud: Pose(GOAL, Q), duration=1.0, settle_time=0.1,
                      converge_time=0.1)


def _execution(seed, dmp, contact=None) -> np.ndarray:
    tap = SampleTap(KinematicArm(seed, contact), lockstep=False)
    subscription = tap.subscribe()
    assert _skill(tap, dmp).execute(smach.UserData()) == "succeeded"
    frames = []
    while True:
        try:
            frames.append(frame_vector(subscription.get(timeout=0.0)))
        except queue.Empty:
            return np.array(frames)


def _bump(at: float, direction) -> callable:
    direction = np.asarray(direction, dtype=float)
    return lambda t: 40.0 * direction * np.exp(-0.5 * ((t - at) / 0.03) ** 2)


@pytest.fixture(scope="module")
def bundle():
    dmp = _dmp()
    nominal = [_execution(seed, dmp) for seed in range(8)]
    pipeline = FeaturePipeline(extractor_for(RAW_CHANNELS), "wrench", Standardizer(), rate_hz=100.0)
    pipeline.fit(nominal)
    intro = SkillIntrospector(StickyHDPVARHMM(n_states=3, n_iter=30, random_state=0),
                              {"gradient": {}}, calibration_folds=2, random_state=0)
    intro.fit([pipeline.transform(x) for x in nominal])
    windows, labels = [], []
    for seed in range(12):
        for label, direction in (("push_x", [1, 0, 0]), ("push_z", [0, 0, 1])):
            raw = _execution(100 + seed, dmp, _bump(0.5, direction))
            f = pipeline.features(raw)
            windows.append(f[50 - 20:50 + 21])
            labels.append(label)
    diagnoser = FeatureDiagnoser("random_forest", k=30, channel_names=list(pipeline.feature_names),
                                 random_state=0).fit(windows, np.array(labels))
    return IntrospectionBundle(pipeline, {"reach": intro}, diagnoser, window=0.2), dmp


def _live(bundle, contact=None, seed=50):
    bundle, dmp = bundle
    tap = SampleTap(KinematicArm(seed, contact))
    return LiveIntrospection(bundle, tap), tap, dmp


def test_a_nominal_execution_ends_with_the_motion_outcome(bundle):
    live, tap, dmp = _live(bundle)
    skill = IntrospectiveSkill(_skill(tap, dmp), live)
    ud = smach.UserData()
    assert skill.execute(ud) == "succeeded"
    assert "anomaly" not in ud and live.skipped_samples == 0
    assert np.linalg.norm(tap.read().pose.position - GOAL) < 0.01


def test_a_contact_preempts_the_motion_and_is_diagnosed(bundle):
    live, tap, dmp = _live(bundle, _bump(0.4, [0, 0, 1]))
    skill = IntrospectiveSkill(_skill(tap, dmp), live)
    steps = []
    original = tap.inner.step
    tap.inner.step = lambda: (steps.append(tap.inner.skill), original())[1]
    ud = smach.UserData()
    assert skill.execute(ud) == ANOMALY
    report = ud.anomaly
    assert isinstance(report, AnomalyReport) and report.skill == "reach" and not report.at_end
    assert 0.3 < report.time < 0.5 and report.detectors == ("gradient",)
    assert report.label == "push_z" and report.probability > 0.5
    assert set(report.probabilities) == {"push_x", "push_z"}
    # stopped short of the goal, then held for the window after the flag
    assert np.linalg.norm(tap.read().pose.position - GOAL) > 0.05
    assert tap.now() == pytest.approx(report.time + live.after, abs=2 * PERIOD)


def test_the_motion_stops_within_one_control_period_of_the_flag(bundle):
    live, tap, dmp = _live(bundle, _bump(0.4, [1, 0, 0]))
    skill = IntrospectiveSkill(_skill(tap, dmp), live)
    stepped_by = []
    original = tap.step

    def step():
        stepped_by.append((threading.current_thread().name, tap.inner.t))
        return original()

    tap.step = step
    ud = smach.UserData()
    assert skill.execute(ud) == ANOMALY
    motion = [t for name, t in stepped_by if name.endswith("MOTION")]
    # the motion's last step is at most one period after the flagged sample ...
    assert motion[-1] <= ud.anomaly.time + PERIOD + 1e-9
    # ... and every later step is the monitor's, holding for the window
    assert all(not name.endswith("MOTION") for name, t in stepped_by if t > motion[-1])


def test_make_introspective_wraps_skills_in_place(bundle):
    live, tap, dmp = _live(bundle, _bump(0.4, [0, 0, 1]))
    task = smach.StateMachine(outcomes=["done", "recover"])
    with task:
        smach.StateMachine.add("REACH", _skill(tap, dmp), transitions={"succeeded": "OTHER",
                                                                        "failed": "done"})
        smach.StateMachine.add("OTHER", _skill(tap, dmp, "unmodelled"), transitions={
            "succeeded": "done", "failed": "done"})
    assert make_introspective(task, live, anomaly="recover") == ["REACH"]
    assert isinstance(task.get_children()["REACH"], IntrospectiveSkill)
    assert isinstance(task.get_children()["OTHER"], SkillState)          # no model: unwatched
    assert task.get_transitions("REACH")[ANOMALY] == "recover"
    assert task.execute() == "recover"
    assert task.userdata.anomaly.label == "push_z"


def test_bad_set_ups_are_refused(bundle):
    model, dmp = bundle
    slow = SampleTap(KinematicArm(0))
    slow.control_period = 0.02
    with pytest.raises(ValueError, match="trained at 100 Hz"):
        LiveIntrospection(model, slow)
    with pytest.raises(TypeError, match="SampleTap"):
        LiveIntrospection(model, KinematicArm(0))
    live, tap, _ = _live(bundle)
    with pytest.raises(ValueError, match="no model of skill 'unmodelled'"):
        IntrospectiveSkill(_skill(tap, dmp, "unmodelled"), live)
    with pytest.raises(ValueError, match="after"):
        IntrospectionSettings(after=-1.0)


def test_non_finite_samples_are_counted_and_skipped(bundle, monkeypatch):
    live, tap, dmp = _live(bundle)
    frame_of = KinematicArm._frame

    def dropout(arm):       # the force/torque driver returns NaN for 50 ms
        frame = frame_of(arm)
        if 0.2 < arm.t < 0.25:
            object.__setattr__(frame.wrench, "torque", np.full(3, np.nan))
        return frame

    monkeypatch.setattr(KinematicArm, "_frame", dropout)
    ud = smach.UserData()
    assert IntrospectiveSkill(_skill(tap, dmp), live).execute(ud) == "succeeded"
    assert 4 <= live.skipped_samples <= 6
