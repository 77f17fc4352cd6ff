"""A taught behaviour (book 6.6): the recovery a person demonstrated for one anomaly at
one behaviour, as a DMP whose goal moves with that behaviour's goal, the state that runs
it and keeps its runs, and the training of its introspection model on copies of them.
"""
from __future__ import annotations

import queue
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sklearn.base import clone

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.dmp.quaternion import quat_angle, quat_conjugate, quat_identity, quat_multiply
from smach_introspection.introspection.introspector import SkillIntrospector
from smach_introspection.robot import Pose
from smach_introspection.skills import SkillState
from smach_introspection.skills.introspective import LiveIntrospection

#: the newest positions of the hand kept per taught behaviour (``TaughtBehaviour.where``)
MAX_WHERE = 20


@dataclass
class TaughtBehaviour:
    label: str            # the anomaly it was taught for
    behaviour: str        # the state it recovers (and continues with)
    state: str            # its own state label
    name: str             # its skill name (model key)
    dmp: CartesianDMP
    #: the demonstration's end in the frame of the behaviour's goal at teaching time:
    #: position and rotation
    offset: np.ndarray
    orientation: np.ndarray
    duration: float
    #: the model input of its real runs that worked (the first ``taught_runs``)
    runs: list[np.ndarray] = field(default_factory=list)
    trained_on: int = 0   # how many of them its model was trained on
    #: where the hand was at the anomalies it was taught for and chosen for (the newest
    #: ``MAX_WHERE``): a persistent cause is found there again
    where: list[np.ndarray] = field(default_factory=list)

    def seen_near(self, position: np.ndarray) -> float:
        """m from ``position`` to the nearest of ``where`` (inf without any)."""
        return min((float(np.linalg.norm(position - w)) for w in self.where), default=np.inf)

    def add_where(self, position: np.ndarray) -> None:
        self.where = [*self.where, np.asarray(position, dtype=float)][-MAX_WHERE:]


def from_demonstration(skill: SkillState, goal: Pose, label: str, behaviour: str,
                       demonstration: tuple[np.ndarray, np.ndarray, np.ndarray],
                       where: np.ndarray, taken: set[str]) -> TaughtBehaviour:
    """The taught behaviour of a demonstration ``(times, positions, quaternions)`` of
    ``behaviour`` (``skill``, whose goal was ``goal``) after ``label``; ``where``: the
    hand at the anomaly; ``taken``: the skill names already in use."""
    times, positions, quaternions = demonstration
    dmp = CartesianDMP().fit(times, positions, quaternions)
    name = unique_name(f"{skill.name}_{label}", taken)
    inverse = quat_conjugate(goal.orientation)
    offset = rotate(inverse, np.asarray(positions[-1], dtype=float) - goal.position)
    rotation = quat_multiply(inverse, np.asarray(quaternions[-1], dtype=float))
    if (float(np.linalg.norm(offset)) < skill.tolerance[0]
            and quat_angle(rotation, quat_identity()) < skill.tolerance[1]):
        # the person stopped on the goal (within the behaviour's tolerance): the
        # taught goal is the goal itself. Kept, their few millimetres of stopping
        # error would be added to every later goal (eq. 6.5), and the next
        # behaviour would start off its own start, where its model flags it.
        offset, rotation = np.zeros(3), quat_identity()
    return TaughtBehaviour(label, behaviour, name.upper(), name, dmp, offset, rotation,
                           float(times[-1]), where=[np.asarray(where, dtype=float)])


def taught_goal(skill: SkillState, taught: TaughtBehaviour) -> Callable[[Any], Pose]:
    """Eq. 6.5, N_g^h = P T: the demonstration's end P, kept in the frame T of the goal
    of the behaviour it recovers, so that it moves and turns with that goal (a grasp
    taught on one object's yaw fits the next object's)."""
    def goal(ud: Any) -> Pose:
        frame = skill.goal(ud)
        return Pose(frame.position + rotate(frame.orientation, taught.offset),
                    quat_multiply(frame.orientation, taught.orientation))
    return goal


def train_model(base: SkillIntrospector, runs: list[np.ndarray], variants: int, noise: float,
                settle: int, rng: np.random.Generator) -> tuple[SkillIntrospector, int]:
    """A taught behaviour's introspection model: ``base``'s model family and detectors
    (no level watch: a few runs say little about the levels a behaviour may reach; its
    detectors skip the first ``settle`` samples), fitted on about ``variants`` Gaussian
    copies of its real ``runs`` (:func:`synthetic_variants`); with two runs or more the
    thresholds are set on copies of a run the fold's model never saw. Returns the model
    and how many copies it was fitted on."""
    per_run = max(2, int(np.ceil(variants / len(runs))))
    copies, groups = [], []
    for k, run in enumerate(runs):
        copies += synthetic_variants(run, per_run, noise, rng)
        groups += [k] * per_run
    model = SkillIntrospector(clone(base.model_),
                              {name: {"settle": settle} for name in base.detectors_},
                              calibration_folds=max(2, min(base.calibration_folds, 5)),
                              random_state=0).fit(copies, groups if len(runs) > 1 else None)
    return model, len(copies)


def synthetic_variants(run: np.ndarray, n: int, scale: float, rng: np.random.Generator,
                       smoothing: int = 9) -> list[np.ndarray]:
    """``n`` executions like ``run`` (T, d) for training a model from one execution
    (book 6.6): its smooth course (a moving average over ``smoothing`` samples) plus
    fresh Gaussian noise with ``scale`` times the run's own noise per channel. Adding
    noise on top of the run itself would keep its one noise realisation in every copy,
    and the model would take the next real execution's for an anomaly."""
    from scipy.ndimage import uniform_filter1d

    smooth = uniform_filter1d(run, size=min(smoothing, len(run)), axis=0, mode="nearest")
    spread = (run - smooth).std(axis=0)
    return [smooth + scale * spread * rng.standard_normal(run.shape) for _ in range(n)]


class TaughtRun(smach.State):
    """A taught behaviour: ``inner`` (its SkillState, unwatched until it has a model,
    then its IntrospectiveSkill), keeping the model input of each execution that works
    (a subscription the tap does not wait for) to train its model on."""

    def __init__(self, inner: smach.State, taught: TaughtBehaviour, live: LiveIntrospection) -> None:
        super().__init__(outcomes=inner.get_registered_outcomes(),
                         input_keys=inner.get_registered_input_keys(),
                         output_keys=inner.get_registered_output_keys())
        self.inner, self.taught, self.live = inner, taught, live
        self.name = taught.name

    def execute(self, ud: Any) -> str:
        frames = self.live.robot.subscribe(lockstep=False)
        try:
            outcome = self.inner.execute(ud)
        finally:
            self.live.robot.unsubscribe(frames)
        samples = []
        while True:
            try:
                frame = frames.get(timeout=0.0)
            except queue.Empty:
                break
            x = self.live.features(frame) if frame.skill == self.name else None
            if x is not None:
                samples.append(x)
        if outcome == "succeeded" and len(samples) >= 10:
            self.taught.runs.append(np.array(samples))
        return outcome

    def request_preempt(self) -> None:
        super().request_preempt()
        self.inner.request_preempt()


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` rotated by the unit quaternion ``q`` (x, y, z, w)."""
    return quat_multiply(quat_multiply(q, np.append(v, 0.0)), quat_conjugate(q))[:3]


def unique_name(name: str, taken: set[str]) -> str:
    """``name`` as a skill name (lower case, ``_`` for anything else), numbered past ``taken``."""
    base = re.sub(r"[^a-z0-9_]+", "_", name.lower())
    out, n = base, 1
    while out in taken:
        n += 1
        out = f"{base}_{n}"
    return out


__all__ = ["MAX_WHERE", "TaughtBehaviour", "TaughtRun", "from_demonstration", "synthetic_variants",
           "taught_goal", "train_model", "unique_name"]
