"""The introspection concurrency container (``skills/introspective.py``): a skill with
its monitor, on the kinematic arm of ``kinematic_arm.py`` with real models fitted on
its executions."""
from __future__ import annotations

import threading

import numpy as np
import pytest

import smach_introspection.core as smach
from kinematic_arm import GOAL, PERIOD, KinematicArm, bump, fit_bundle, make_skill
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


@pytest.fixture(scope="module")
def bundle():
    model, dmps = fit_bundle()
    return model, dmps["reach"]


def _live(bundle, contact=None, seed=50):
    bundle, dmp = bundle
    tap = SampleTap(KinematicArm(seed, contact))
    return LiveIntrospection(bundle, tap), tap, dmp


def test_a_nominal_execution_ends_with_the_motion_outcome(bundle):
    live, tap, dmp = _live(bundle)
    skill = IntrospectiveSkill(make_skill(tap, dmp), live)
    ud = smach.UserData()
    assert skill.execute(ud) == "succeeded"
    assert "anomaly" not in ud and live.skipped_samples == 0
    assert np.linalg.norm(tap.read().pose.position - GOAL) < 0.01


def test_a_contact_preempts_the_motion_and_is_diagnosed(bundle):
    live, tap, dmp = _live(bundle, bump(0.4, [0, 0, 1]))
    skill = IntrospectiveSkill(make_skill(tap, dmp), live)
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
    live, tap, dmp = _live(bundle, bump(0.4, [1, 0, 0]))
    skill = IntrospectiveSkill(make_skill(tap, dmp), live)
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


def _record_tags(tap):
    """The robot's tag changes, with the arm's time of each."""
    tags = []
    original = tap.set_active_skill

    def set_active_skill(skill):
        tags.append((skill, tap.inner.t))
        original(skill)

    tap.set_active_skill = set_active_skill
    return tags


def test_the_hold_after_a_flag_is_part_of_the_same_tagged_execution(bundle):
    # the monitor takes the tag over from the motion before stopping it: one execution
    # (tag on, tag off), whoever counts executions by the tag, however threads interleave
    live, tap, dmp = _live(bundle, bump(0.4, [0, 0, 1]))
    skill = IntrospectiveSkill(make_skill(tap, dmp), live)
    tags = _record_tags(tap)
    ud = smach.UserData()
    assert skill.execute(ud) == ANOMALY
    assert [t for t, _ in tags] == ["reach", ""], tags
    assert tags[-1][1] == pytest.approx(tap.now())          # cleared after the hold
    assert tags[-1][1] >= ud.anomaly.time + live.after - PERIOD
    # a nominal execution: the motion clears its own tag when it ends
    live, tap, dmp = _live(bundle)
    skill = IntrospectiveSkill(make_skill(tap, dmp), live)
    tags = _record_tags(tap)
    assert skill.execute(smach.UserData()) == "succeeded"
    assert [t for t, _ in tags] == ["reach", ""], tags


def test_make_introspective_wraps_skills_in_place(bundle):
    live, tap, dmp = _live(bundle, bump(0.4, [0, 0, 1]))
    task = smach.StateMachine(outcomes=["done", "recover"])
    with task:
        smach.StateMachine.add("REACH", make_skill(tap, dmp), transitions={"succeeded": "OTHER",
                                                                        "failed": "done"})
        smach.StateMachine.add("OTHER", make_skill(tap, dmp, "unmodelled"), transitions={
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
        IntrospectiveSkill(make_skill(tap, dmp, "unmodelled"), live)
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
    assert IntrospectiveSkill(make_skill(tap, dmp), live).execute(ud) == "succeeded"
    assert 4 <= live.skipped_samples <= 6


def test_a_motion_that_fails_is_reported_as_an_anomaly(bundle, monkeypatch):
    live, tap, dmp = _live(bundle)
    motion = make_skill(tap, dmp)
    monkeypatch.setattr(motion, "_at", lambda goal: False)     # never gets there: blocked
    ud = smach.UserData()
    assert IntrospectiveSkill(motion, live).execute(ud) == ANOMALY
    report = ud.anomaly
    assert report.detectors == ("goal_not_reached",) and report.at_end
    assert report.label in ("push_x", "push_z")       # diagnosed on the window at its end
    # unless asked not to: then the failure is the container's outcome
    plain = LiveIntrospection(live.bundle, tap, IntrospectionSettings(failure_is_anomaly=False))
    assert IntrospectiveSkill(motion, plain).execute(smach.UserData()) == "failed"
