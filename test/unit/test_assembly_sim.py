"""The assembly task in the simulated cell through the plug-in contract: the injector
of a run (the generic one with the task's profile) draws its anomalies where the task
says, the same for the same seed, and lays the cable at the first transfer; the world
puts a dropped peg back; the re-entry hook's decisions; a run's end; one short run
recorded through ``record_task``."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from smach_introspection.dataset import Dataset
from smach_introspection.pipeline.record import RecordConfig, record_task
from smach_introspection.robot import Pose
from smach_introspection.robot.sim.anomalies import AnomalyInjector, InjectedAnomaly
from smach_introspection.tasks.assembly.anomalies import AssemblyProfile, Cable
from smach_introspection.tasks.assembly.episode import (CARRY_TACTILE, EPISODE_START, REENTRY_KEYS,
                                                        REENTRY_TARGETS, AssemblyEpisode, assembly_reentry)
from smach_introspection.tasks.assembly.plugin import AssemblyTask
from smach_introspection.tasks.assembly.sim import ASSEMBLY_ANOMALIES, AssemblySimulation
from smach_introspection.tasks.assembly.world import assembly_poses
from smach_introspection.tasks.pose_world import WorldView


@pytest.fixture(scope="module")
def simulation():
    return AssemblySimulation(AssemblyTask())


def test_the_injector_is_the_generic_one_with_the_task_profile(simulation):
    robot, world = simulation.make(0)
    with robot:
        injector = simulation.injector(robot, world, 0, ("jam", "peg_slip"), 0.5)
        assert isinstance(injector, AnomalyInjector) and isinstance(injector.task, AssemblyProfile)
        assert injector.task.closing == ("grasp", "extract") and injector.task.persistent == ("cable_across",)
        with pytest.raises(ValueError, match="random anomalies must be of .*'jam'.*got \\['lid'\\]"):
            simulation.injector(robot, world, 0, ("lid",), 0.5)
        teacher = simulation.teacher(world, injector)
        assert teacher.choose_reentry("peg_slip", "TRANSFER", ["HOME", "PRE_GRASP", "TRANSFER"]) in (
            "HOME", "PRE_GRASP")


def test_a_random_schedule_is_the_same_for_the_same_seed_and_keeps_to_the_task_skills(simulation):
    profile = simulation.profile()
    draws = []
    for _ in range(2):
        schedule = profile.schedule(np.random.default_rng([5, 1]), 1.0, ASSEMBLY_ANOMALIES.accidental)
        draws.append([schedule.draw(skill, 0, carrying, False)
                      for skill, carrying in [("pre_grasp", False), ("transfer", True), ("align", True),
                                              ("grasp", False), ("insert", True)] * 4])
    assert draws[0] == draws[1]
    for drawn in draws[0]:
        if drawn is not None:
            assert drawn.skill in ASSEMBLY_ANOMALIES.skills[drawn.label]


def test_a_run_with_the_cable_lays_it_at_the_first_transfer_and_every_transfer_meets_it(simulation):
    task = simulation.task
    robot, world = simulation.make(1)
    with robot:
        skills = task.learn_skills(robot, world)
        injector = simulation.injector(robot, world, 1, persistent=True)
        assert injector.obstacle is None
        episode = simulation.episode(world, robot)
        machine = task.build(robot, world, skills)
        episode.begin(machine)
        outcome = machine.execute()
        end = episode.finish(machine, outcome)
        assert isinstance(injector.obstacle, Cable)
        [(event, _, params)] = injector.events
        assert event == "cable_raised" and 0.006 <= params["penetration"] <= 0.009
        assert [(a.label, a.skill) for a in injector.log] == [("cable_across", "transfer")]
        assert all(isinstance(a, InjectedAnomaly) for a in injector.log)
        # without recovery the drag does not stop the run: the peg is in
        assert outcome == "succeeded" and end.inserted and end.completed


def test_a_dropped_peg_is_put_back_into_the_holder_and_a_taken_one_is_gone(simulation):
    robot, world = simulation.make(0)
    with robot:
        scene = world.scene
        robot.world.client.resetBasePositionAndOrientation(scene.peg_id, [0.4, -0.3, 0.05], [0, 0, 0, 1])
        robot.run(0.3)
        assert not scene.peg_in_holder()
        assert world.view().facts == set() and world.view().counts == {"taken_away": 0, "returned": 0}
        seen = world.view(look=True)
        assert world.returned == 1 and seen.counts["returned"] == 1 and "peg_in_holder" in seen.facts
        assert assembly_poses(seen).grasp.position.tolist() == world.poses.grasp.position.tolist()
        robot.run(0.3)
        assert scene.peg_in_holder()
        world.human.take_away(scene.peg_id)
        assert world.view(look=True) is None and world.taken_away == 1
        # without looking the world still knows the parts and the count
        assert np.allclose(assembly_poses(world.view()).seat.position, world.poses.seat.position)
        assert world.view().counts["taken_away"] == 1


class Hand:
    """The robot as the re-entry hook reads it: its pads' tactile sums."""

    def __init__(self, carrying: bool) -> None:
        pad = np.full((4, 7), 2 * CARRY_TACTILE / 28 if carrying else 0.0)
        self.frame = SimpleNamespace(tactile_left=pad, tactile_right=pad)

    def read(self):
        return self.frame


class World:
    def __init__(self, inserted=False, in_holder=False, peg=True):
        self.inserted, self.in_holder = inserted, in_holder
        self.poses = SimpleNamespace(grasp=Pose([0.5, 0.0, 0.1], [0, 0, 0, 1])) if peg else None

    def peg_inserted(self):
        return self.inserted

    def peg_in_holder(self):
        return self.in_holder

    def locate(self):
        return self.poses


@pytest.mark.parametrize("carrying, world, target, expected", [
    # carrying: what lies before the transfer would lose the peg
    (True, World(in_holder=True), "PRE_GRASP", "EXTRACT"),
    (True, World(), "GRASP", "TRANSFER"),
    (True, World(), "HOME", "TRANSFER"),
    (True, World(), "ALIGN", "ALIGN"),
    # not carrying: with the peg seated, finish; else fetch it again
    (False, World(inserted=True), "INSERT", "RETRACT"),
    (False, World(), "TRANSFER", "LOCATE"),
    (False, World(), "EXTRACT", "LOCATE"),
    (False, World(), "PRE_GRASP", "PRE_GRASP"),
    (False, World(peg=False), "GRASP", "LOCATE"),
    (False, World(), "HOME", "HOME"),
])
def test_the_reentry_hook_keeps_a_carried_peg_and_fetches_a_lost_one(carrying, world, target, expected):
    ud = SimpleNamespace(peg=None)
    assert assembly_reentry(world, Hand(carrying))(ud, target) == expected
    if target in ("PRE_GRASP", "GRASP") and not carrying:
        assert ud.peg is world.poses


@pytest.mark.parametrize("outcome, inserted, taken, completed", [
    ("succeeded", True, 0, True), ("succeeded", False, 0, False), ("succeeded", False, 1, True),
    ("failed", True, 0, False),
])
def test_a_run_is_completed_with_the_peg_seated_or_none_to_insert(outcome, inserted, taken, completed):
    world = SimpleNamespace(home_pose=Pose([0.3, 0, 0.4], [1, 0, 0, 0]), view=lambda look=False: WorldView(
        world.home_pose, facts=frozenset({"peg_inserted"} if inserted else ()), counts={"taken_away": taken}))
    episode = AssemblyTask().episode(world)
    assert isinstance(episode, AssemblyEpisode) and episode.starts == EPISODE_START and episode.reentry.keys == REENTRY_KEYS
    assert dict(episode.reentry.targets) == REENTRY_TARGETS
    machine = SimpleNamespace(userdata=SimpleNamespace(peg="old"))
    episode.begin(machine)
    assert machine.userdata.peg is None
    assert episode.finish(machine, outcome).completed is completed


def test_one_short_run_is_recorded_with_its_anomaly_labelled(tmp_path):
    out = tmp_path / "rec"
    [summary] = record_task(AssemblyTask(), RecordConfig(out=out, runs=1, seed=0, anomalies=("jam",),
                                                         anomaly_rate=1.0, objects=1))
    assert [a["label"] for a in summary.anomalies] == ["jam"]
    assert summary.trials.get("anomalous") == 1 and summary.trials.get("nominal", 0) >= 4
    runs = json.loads((out / "runs.json").read_text())
    assert runs[0]["anomalies"][0]["label"] == "jam"
    data = Dataset.open(out)
    assert data.info.name == "smach-introspection-sim-assembly"
    anomalous = [t for skill in data.skills() for t in data.trials(skill, "anomalous")]
    assert [t.skill for t in anomalous] in (["align"], ["insert"])
    assert anomalous[0].anomalies[0].label == "jam"
