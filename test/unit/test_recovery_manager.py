"""The recovery manager (``recovery/manager.py``, book 6.5-6.6) on the kinematic arm of
``kinematic_arm.py``: reverse execution chosen by the teacher and then by the learned
policy, a persistent obstacle solved by one demonstration that becomes a watched state,
and what was learned surviving a restart."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import smach_introspection.core as smach
from smach_introspection.core.introspection import Observer
from kinematic_arm import BACK_END, GOAL, KinematicArm, bump, fit_bundle, make_skill
from smach_introspection.recovery.manager import RECOVER, RecoveryConfig, RecoveryManager
from smach_introspection.skills import IntrospectiveSkill, LiveIntrospection, SampleTap

WALL_X, WALL_Y, WALL_Z = (0.48, 0.52), 0.08, 0.265


def wall(t, p):
    """A fixed obstacle high in REACH's straight way (BACK passes beside it), which the
    hand slides under: it pushes up."""
    inside = WALL_X[0] <= p[0] <= WALL_X[1] and p[1] < WALL_Y and p[2] > WALL_Z
    return np.array([0.0, 0.0, 40.0]) if inside else np.zeros(3)


class Teacher:
    """Answers like a person: re-enter where it happened; demonstrate a way under the wall."""

    def __init__(self):
        self.asked, self.demonstrations = [], 0

    def choose_reentry(self, label, behaviour, candidates):
        self.asked.append((label, behaviour, tuple(candidates)))
        return behaviour

    def demonstrate(self, behaviour, label, start, goal):
        self.demonstrations += 1
        via = [start.position, np.array([start.position[0], 0.0, 0.2]),
               np.array([goal.position[0], goal.position[1], 0.2]), goal.position]
        s = np.linspace(0.0, 1.0, 151)
        legs = np.clip(s * 3 - np.arange(3)[:, None], 0.0, 1.0)          # three straight legs
        positions = via[0] + sum(legs[i][:, None] * (via[i + 1] - via[i]) for i in range(3))
        return 3.0 * s, positions, np.tile(goal.orientation, (len(s), 1))


@pytest.fixture(scope="module")
def models():
    return fit_bundle(("reach", "back"))


def task(models, contact, seed=7):
    """The two-skill task, with a bundle of its own (the managers add taught models to it)."""
    bundle, dmps = models
    bundle = dataclasses.replace(bundle, introspectors=dict(bundle.introspectors))
    tap = SampleTap(KinematicArm(seed, contact))
    machine = smach.StateMachine(outcomes=["done", "failed"])
    with machine:
        smach.StateMachine.add("REACH", make_skill(tap, dmps["reach"], "reach", GOAL),
                               transitions={"succeeded": "BACK"})
        smach.StateMachine.add("BACK", make_skill(tap, dmps["back"], "back", BACK_END),
                               transitions={"succeeded": "done"})
    return machine, LiveIntrospection(bundle, tap), tap


def test_an_accidental_contact_is_undone_by_re_entering_the_behaviour(models, tmp_path):
    machine, live, tap = task(models, bump(0.4, [0, 0, 1]))
    teacher = Teacher()
    manager = RecoveryManager(machine, live, teacher, RecoveryConfig(min_counts=1),
                              store=tmp_path).install()
    assert isinstance(machine.get_children()["REACH"], IntrospectiveSkill)
    assert machine.execute() == "done"
    assert [(e.behaviour, e.label, e.action, e.target) for e in manager.events] == [
        ("REACH", "push_z", "asked", "REACH")]
    assert teacher.asked == [("push_z", "REACH", ("REACH",))]
    assert manager.reverse.counts == {("push_z", "REACH"): {"REACH": 1}}
    assert manager.graph.behaviour("REACH").count == 1 and manager.graph.behaviour("BACK").count == 1
    assert manager.graph.reversals == {("N0->N1:REACH", "push_z", "N0->N1:REACH"): 1}
    saved = json.loads((tmp_path / "policies.json").read_text())
    assert saved["reverse"]["counts"] == [["push_z", "REACH", {"REACH": 1}]]
    # with enough counts the policy acts alone, and learns from it when it works
    machine, live, tap = task(models, bump(0.4, [0, 0, 1]), seed=8)
    again = RecoveryManager(machine, live, teacher, RecoveryConfig(min_counts=1),
                            store=tmp_path).install()
    assert machine.execute() == "done"
    assert [e.action for e in again.events] == ["reversed"] and len(teacher.asked) == 1
    assert again.reverse.counts == {("push_z", "REACH"): {"REACH": 2}}


def test_a_persistent_obstacle_is_taught_once_and_then_passed_alone(models, tmp_path):
    machine, live, tap = task(models, wall)
    teacher = Teacher()
    watch_first = RecoveryConfig(watch_after=1)       # the book's: watched from its first run
    manager = RecoveryManager(machine, live, teacher, watch_first, store=tmp_path).install()
    published = []          # what an introspection server would publish
    Observer(machine, on_status=lambda event: None, on_structure=published.append)
    assert machine.execute() == "done"
    actions = [e.action for e in manager.events]
    assert actions == ["asked", "asked", "demonstrated"], [(e.time, e.behaviour, e.label, e.action, e.target) for e in manager.events]
    assert teacher.demonstrations == 1
    taught = manager.events[-1].target
    # the demonstration ends at REACH's goal: it does REACH's job, and the task goes on
    assert taught in machine.get_children() and machine.get_transitions(taught)["succeeded"] == "BACK"
    node = manager.graph.nodes["N0.1"]
    assert node.kind == "exploring" and manager.graph.behaviour(taught).label == manager.events[-1].label
    assert manager.graph.behaviour(taught).count == 1      # its traversal is counted
    assert [(b.name, b.count) for b in manager.graph.leaving("N0.1")] == [("REACH", 1)]
    # its first run trained its model: it is watched from now on
    assert taught.lower() in live.bundle.introspectors
    assert isinstance(machine.get_children()[taught].inner, IntrospectiveSkill)
    assert (tmp_path / "taught" / f"{taught.lower()}.taught.json").is_file()
    assert (tmp_path / "taught" / f"{taught.lower()}.runs.npz").is_file()
    assert "N0.1" in manager.graph.to_dot()
    # the structure published after the change holds the new state and its edges
    top = next(info for info in published[-1] if info.path == "")
    assert taught in top.children
    assert (RECOVER, f"reenter:{taught}", taught) in top.edges and (taught, "succeeded", "BACK") in top.edges

    # a restart: a new task and manager on the same store know the recovery
    machine, live, tap = task(models, wall, seed=9)
    restarted = RecoveryManager(machine, live, teacher, watch_first, store=tmp_path).install()
    assert taught in machine.get_children()
    assert machine.execute() == "done"
    assert [e.action for e in restarted.events] == ["taught"], [(e.time, e.behaviour, e.label, e.action, e.target) for e in restarted.events]
    assert teacher.demonstrations == 1 and len(teacher.asked) == 2
    assert restarted.graph.behaviour(taught).count == 2
    # its second run that worked: the model is retrained on both
    again = restarted.taught[next(iter(restarted.taught))]
    assert len(again.runs) == 2 and again.trained_on == 2


def test_it_gives_up_after_too_many_recoveries(models):
    machine, live, tap = task(models, wall)
    teacher = Teacher()
    teacher.demonstrate = lambda *a: (_ for _ in ()).throw(AssertionError("no demonstration"))
    manager = RecoveryManager(machine, live, teacher,
                              RecoveryConfig(max_recoveries=2, max_reverse_attempts=5)).install()
    assert machine.execute() == "failed"
    assert [e.action for e in manager.events] == ["asked", "asked", "gave_up"]
    assert RECOVER in machine.get_children()


def test_reverse_execution_returns_to_the_start_of_the_behaviour(models):
    machine, live, tap = task(models, wall)
    teacher = Teacher()
    teacher.demonstrate = lambda *a: (_ for _ in ()).throw(AssertionError("no demonstration"))
    starts = []
    original = machine.get_children()["REACH"].execute

    def execute(ud):
        starts.append(tap.read().pose.position.copy())
        return original(ud)

    machine.get_children()["REACH"].execute = execute
    manager = RecoveryManager(machine, live, teacher, RecoveryConfig(
        max_reverse_attempts=10, max_recoveries=4, min_counts=1)).install()
    assert machine.execute() == "failed"
    assert [e.action for e in manager.events] == ["asked", "reversed", "reversed", "reversed", "gave_up"]
    # every re-entry of REACH starts where REACH first started, not where the wall stopped it
    assert len(starts) == 5
    np.testing.assert_allclose(starts, [starts[0]] * 5, atol=2e-3)


def test_by_default_a_taught_behaviour_is_watched_after_three_runs(models, tmp_path):
    teacher = Teacher()
    for run in range(3):
        machine, live, tap = task(models, wall, seed=20 + run)
        manager = RecoveryManager(machine, live, teacher, store=tmp_path).install()
        assert machine.execute() == "done"
        taught = next(iter(manager.taught.values()))
        assert len(taught.runs) == run + 1
        watched = taught.name in live.bundle.introspectors
        assert watched == (run == 2), run
        assert isinstance(machine.get_children()[taught.state].inner, IntrospectiveSkill) == watched
    assert teacher.demonstrations == 1


@pytest.mark.parametrize("bad", [{"watch_after": 0}, {"watch_after": 6}, {"taught_runs": 0},
                                 {"alpha": 0.0}, {"pause": -1.0}, {"max_recoveries": True}])
def test_bad_recovery_configs_are_refused(bad):
    with pytest.raises(ValueError):
        RecoveryConfig(**bad)


def test_an_episode_start_forgets_the_behaviours_before_it(models):
    machine, live, tap = task(models, None)
    manager = RecoveryManager(machine, live, Teacher(), RecoveryConfig(episode_start=("BACK",))).install()
    assert machine.execute() == "done"
    # REACH succeeded into BACK, which starts an episode: only BACK is left to re-enter
    assert manager.history == ["BACK"] and list(manager.starts) == ["BACK"]
    assert manager.graph.behaviour("REACH").count == 1
    # the recoveries of REACH's episode do not count towards BACK's limit
    machine, live, tap = task(models, bump(0.4, [0, 0, 1]))
    manager = RecoveryManager(machine, live, Teacher(), RecoveryConfig(
        episode_start=("BACK",), max_recoveries=1)).install()
    assert machine.execute() == "done"
    assert [e.action for e in manager.events] == ["asked"] and manager._recoveries == 0


def test_a_taught_goal_moves_and_turns_with_the_behaviours_goal():
    from types import SimpleNamespace

    from smach_introspection.dmp.quaternion import quat_angle, quat_from_axis_angle
    from smach_introspection.recovery.taught import TaughtBehaviour, taught_goal
    from smach_introspection.robot import Pose

    yaw = quat_from_axis_angle([0.0, 0.0, 1.0], np.pi / 2)
    goals = [Pose(np.array([0.5, 0.0, 0.2]), np.array([0.0, 0.0, 0.0, 1.0])),
             Pose(np.array([0.3, 0.4, 0.1]), yaw)]
    skill = SimpleNamespace(goal=lambda ud: goals[ud])
    # taught on goal 0: the demonstration ended 2 cm along the goal's x, turned by 90 deg
    taught = TaughtBehaviour("push_z", "REACH", "T", "t", None, np.array([0.02, 0.0, 0.0]), yaw, 1.0)
    first, second = taught_goal(skill, taught)(0), taught_goal(skill, taught)(1)
    np.testing.assert_allclose(first.position, [0.52, 0.0, 0.2], atol=1e-12)
    assert quat_angle(first.orientation, yaw) < 1e-9
    np.testing.assert_allclose(second.position, [0.3, 0.42, 0.1], atol=1e-12)   # x turned to y
    assert abs(quat_angle(second.orientation, goals[1].orientation) - np.pi / 2) < 1e-9


class MissingTeacher(Teacher):
    """Stops ``miss`` (m, along x) beside the goal, as a person does."""

    def __init__(self, miss):
        super().__init__()
        self.miss = miss

    def demonstrate(self, behaviour, label, start, goal):
        times, positions, quaternions = super().demonstrate(behaviour, label, start, goal)
        ramp = np.clip(times / times[-1] * 3 - 2, 0.0, 1.0)[:, None]   # on the last leg
        return times, positions + ramp * np.array([self.miss, 0.0, 0.0]), quaternions


@pytest.mark.parametrize("miss, kept", [(0.003, False), (0.03, True)])
def test_a_demonstration_that_stops_on_the_goal_is_taught_the_goal_itself(models, miss, kept):
    """Within the behaviour's tolerance (1 cm) the person meant the goal: their stopping
    error is not kept for every later goal; further off, the end is kept (eq. 6.5)."""
    machine, live, tap = task(models, wall)
    manager = RecoveryManager(machine, live, MissingTeacher(miss), RecoveryConfig()).install()
    assert machine.execute() == "done"
    (taught,) = manager.taught.values()
    expected = [miss, 0.0, 0.0] if kept else [0.0, 0.0, 0.0]
    np.testing.assert_allclose(taught.offset, expected, atol=1e-9)


def _taught_as_push_x(models, tmp_path, where=None):
    """A store whose wall recovery was taught as if the wall had been called push_x
    (``where``: the hand positions it keeps, default those of its teaching)."""
    machine, live, tap = task(models, wall)
    teacher = Teacher()
    manager = RecoveryManager(machine, live, teacher, store=tmp_path).install()
    assert machine.execute() == "done" and teacher.demonstrations == 1
    taught = manager.taught.pop(("push_z", "REACH"))
    assert len(taught.where) == 1 and abs(taught.where[0][0] - WALL_X[0]) < 0.04   # backed off 2 cm
    taught.label = "push_x"
    if where is not None:
        taught.where = [np.asarray(where, dtype=float)]
    manager.taught[("push_x", "REACH")] = taught
    manager._save(taught_too=True)
    (tmp_path / "taught" / f"{taught.name}.taught.json").write_text(
        (tmp_path / "taught" / f"{taught.name}.taught.json").read_text().replace('"push_z"', '"push_x"'))
    return teacher


def test_before_asking_again_it_tries_what_was_taught_there_for_another_label(models, tmp_path):
    teacher = _taught_as_push_x(models, tmp_path)
    machine, live, tap = task(models, wall, seed=11)
    again = RecoveryManager(machine, live, teacher, RecoveryConfig(taught_radius=0.0),
                            store=tmp_path).install()
    assert machine.execute() == "done"
    assert [(e.label, e.action) for e in again.events] == [
        ("push_z", "asked"), ("push_z", "reversed"), ("push_z", "taught")], again.events
    assert teacher.demonstrations == 1


@pytest.mark.parametrize("far", [False, True])
def test_where_a_recovery_was_taught_it_is_used_whatever_the_label(models, tmp_path, far):
    """A persistent cause stays where it is: an anomaly in the same behaviour within
    ``taught_radius`` of where the taught recovery was needed gets it at once (the store
    keeps where); one further away is reversed first, as any other label."""
    teacher = _taught_as_push_x(models, tmp_path, where=[0.9, 0.9, 0.9] if far else None)
    machine, live, tap = task(models, wall, seed=11)
    again = RecoveryManager(machine, live, teacher, store=tmp_path).install()
    assert machine.execute() == "done"
    actions = [(e.label, e.action) for e in again.events]
    if far:
        assert actions[0] == ("push_z", "asked"), actions
    else:
        assert actions == [("push_z", "taught")], actions
        (taught,) = again.taught.values()
        assert len(taught.where) == 2          # and now here too
        # kept at once, with the files the description names (a restart finds both)
        meta = json.loads((tmp_path / "taught" / f"{taught.name}.taught.json").read_text())
        np.testing.assert_allclose(meta["where"], [w.tolist() for w in taught.where])
        assert all((tmp_path / "taught" / meta[k]).exists() for k in ("runs", "introspector") if k in meta)
        assert "runs" in meta
    assert teacher.demonstrations == 1



class StartTeacher(Teacher):
    """Notes where the demonstration starts, and where the arm was held until then."""

    def __init__(self, held):
        super().__init__()
        self.held = held

    def demonstrate(self, behaviour, label, start, goal):
        self.start, self.held_before = start.position.copy(), list(self.held)
        return super().demonstrate(behaviour, label, start, goal)


def test_a_demonstration_starts_where_the_behaviour_started(models):
    """Book 6.6 (eq. 6.4): the taught behaviour shares the start node of the one it
    replaces; the arm goes back there before the person guides it, and before each
    later run of what was taught."""
    machine, live, tap = task(models, wall)
    arm, held = tap.inner, []
    teacher = StartTeacher(held)
    manager = RecoveryManager(machine, live, teacher).install()
    reach_start = arm.read().pose.position.copy()
    assert machine.execute() == "done" and teacher.demonstrations == 1
    assert np.linalg.norm(teacher.start - reach_start) < 0.005
    (taught,) = manager.taught.values()
    assert abs(taught.where[0][0] - WALL_X[0]) < 0.015      # where the flag stopped it
    with pytest.raises(ValueError, match="teach_from"):
        RecoveryConfig(teach_from="there")


@pytest.mark.parametrize("back_off", [0.0, 0.02])
def test_taught_from_here_the_arm_backs_off_what_it_hit(models, back_off):
    """``teach_from`` "here": ``back_off`` m back towards where the behaviour started,
    away from the wall the flag left it pressed against, the same way each time."""
    machine, live, tap = task(models, wall)
    arm, held = tap.inner, []
    hold = arm.hold
    arm.hold = lambda: (held.append(arm.pose.position.copy()), hold())
    teacher = StartTeacher(held)
    RecoveryManager(machine, live, teacher, RecoveryConfig(teach_from="here", back_off=back_off)).install()
    reach_start = arm.read().pose.position.copy()
    assert machine.execute() == "done" and teacher.demonstrations == 1
    np.testing.assert_allclose(teacher.start, teacher.held_before[-1])   # held there
    if back_off == 0.0:
        assert wall(0.0, teacher.start)[2] > 0       # where the flag stopped it: at the wall
    else:
        flagged = teacher.held_before[-2]
        assert wall(0.0, flagged)[2] > 0
        moved = teacher.start - flagged
        towards = (reach_start - flagged) / np.linalg.norm(reach_start - flagged)
        assert float(moved @ towards) == pytest.approx(back_off, rel=1e-6)
        assert np.linalg.norm(moved) == pytest.approx(back_off, rel=1e-6)


def test_a_taught_recovery_waits_for_the_task_to_want_its_behaviour(models, tmp_path):
    """A taught recovery does its behaviour's job: when the task's re-entry hook would
    not run that behaviour now (kitting: the object was lost, LIFT has nothing to lift),
    the robot reverses instead, where the hook says."""
    teacher = _taught_as_push_x(models, tmp_path)
    machine, live, tap = task(models, wall, seed=11)
    asked = []

    def reentry(ud, target):
        asked.append(target)
        return "BACK" if target == "REACH" else target

    again = RecoveryManager(machine, live, teacher, store=tmp_path, reentry=reentry).install()
    machine.execute()
    first = again.events[0]
    assert (first.behaviour, first.action, first.target) == ("REACH", "asked", "BACK"), again.events
    assert asked[:2] == ["REACH", "REACH"]     # asked for the taught one, then for the reversal
