"""A kinematic arm for the tests of the introspection container and the recovery
manager: it goes where it is commanded, and its wrist sensor reads noise plus the
contact force the test defines as a function of time and position. The models are real
(a sticky HDP-VAR-HMM per skill, the gradient detector, a window-feature diagnoser),
fitted on this arm's executions."""
from __future__ import annotations

import queue

import numpy as np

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
from smach_introspection.skills.introspective import SampleTap

PERIOD = 0.01
Q = np.array([0.0, 0.0, 0.0, 1.0])
START, GOAL = np.array([0.4, 0.0, 0.3]), np.array([0.6, 0.1, 0.25])
BACK_END = np.array([0.4, 0.2, 0.3])


class KinematicArm(Robot):
    """Goes where it is commanded; the wrist reads noise plus ``contact(t, position)`` (N)."""

    control_period = PERIOD

    def __init__(self, seed: int, contact=None, start=START) -> None:
        self.rng = np.random.default_rng(seed)
        self.t, self.pose, self.velocity = 0.0, Pose(np.array(start, dtype=float), Q), np.zeros(3)
        self.contact = contact or (lambda t, p: np.zeros(3))
        self.skill = ""
        self.frame = self._frame()

    def _frame(self) -> SensorFrame:
        force = 0.3 * self.rng.standard_normal(3) + self.contact(self.t, self.pose.position)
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


def line_dmp(a=START, b=GOAL) -> CartesianDMP:
    t = np.linspace(0.0, 1.0, 101)
    s = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
    return CartesianDMP().fit(t, a + s[:, None] * (b - a), np.tile(Q, (101, 1)))


def make_skill(robot, dmp, name="reach", goal=GOAL) -> SkillState:
    return SkillState(name, robot, dmp, lambda ud: Pose(goal, Q), duration=1.0, settle_time=0.1,
                      converge_time=0.1)


def execution(seed, dmp, contact=None, name="reach", start=START, goal=GOAL) -> np.ndarray:
    """The raw frames of one execution of skill ``name``."""
    tap = SampleTap(KinematicArm(seed, contact, start), lockstep=False)
    subscription = tap.subscribe()
    assert make_skill(tap, dmp, name, goal).execute(smach.UserData()) == "succeeded"
    frames = []
    while True:
        try:
            frames.append(frame_vector(subscription.get(timeout=0.0)))
        except queue.Empty:
            return np.array(frames)


def bump(at: float, direction):
    """A contact of 40 N peak along ``direction`` around time ``at``."""
    direction = np.asarray(direction, dtype=float)
    return lambda t, p: 40.0 * direction * np.exp(-0.5 * ((t - at) / 0.03) ** 2)


def fit_bundle(skills=("reach",)) -> tuple[IntrospectionBundle, dict[str, CartesianDMP]]:
    """Models of ``skills`` ("reach": START to GOAL, "back": GOAL to BACK_END), each from 8
    nominal executions, and a diagnoser of two contacts (push_x, push_z) in reach."""
    ends = {"reach": (START, GOAL), "back": (GOAL, BACK_END)}
    dmps = {s: line_dmp(*ends[s]) for s in skills}
    nominal = {s: [execution(seed, dmps[s], None, s, *ends[s]) for seed in range(8)] for s in skills}
    pipeline = FeaturePipeline(extractor_for(RAW_CHANNELS), "wrench", Standardizer(), rate_hz=100.0)
    pipeline.fit([x for runs in nominal.values() for x in runs])
    intros = {}
    for s in skills:
        intros[s] = SkillIntrospector(StickyHDPVARHMM(n_states=3, n_iter=30, random_state=0),
                                      {"gradient": {}}, calibration_folds=2, random_state=0)
        intros[s].fit([pipeline.transform(x) for x in nominal[s]])
    windows, labels = [], []
    for seed in range(12):
        for label, direction in (("push_x", [1, 0, 0]), ("push_z", [0, 0, 1])):
            raw = execution(100 + seed, dmps["reach"], bump(0.5, direction))
            windows.append(pipeline.features(raw)[50 - 20:50 + 21])
            labels.append(label)
    diagnoser = FeatureDiagnoser("random_forest", k=30, channel_names=list(pipeline.feature_names),
                                 random_state=0).fit(windows, np.array(labels))
    return IntrospectionBundle(pipeline, intros, diagnoser, window=0.2), dmps


