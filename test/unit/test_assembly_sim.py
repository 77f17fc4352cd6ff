"""The assembly task's simulated part (``AssemblyTask().simulation()``): its cell and
scene per seed, runs one after another through its episode (the scene reset between
them), its injector's random anomalies in their skills and its persistent cable."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.tasks.assembly import anomalies as A
from smach_introspection.tasks.assembly.plugin import AssemblyTask
from smach_introspection.tasks.plugin import TaskError


@pytest.fixture(scope="module")
def cell():
    task = AssemblyTask()
    sim = task.simulation()
    robot, scene = sim.make(5)
    dmps = task.learn_skills(robot, scene)
    yield task, sim, robot, scene, dmps
    robot.close()


def test_runs_follow_each_other_with_the_scene_reset_between_them(cell):
    task, sim, robot, scene, dmps = cell
    episode = sim.episode(scene, robot)
    machine = task.build(robot, scene, dmps)
    ends = []
    for _ in range(2):
        episode.begin(machine)
        assert scene.peg_in_holder()
        ends.append(episode.finish(machine, machine.execute()))
    assert [e.completed for e in ends] == [True, True]
    assert np.allclose(scene.fixture_offset, 0.0)


def test_the_injector_draws_anomalies_in_their_skills_and_lays_the_cable(cell):
    task, sim, robot, scene, dmps = cell
    kinds = sim.anomalies
    assert kinds.persistent == "cable_across" and "jam" in kinds.accidental
    scene.reset()
    injector = sim.injector(robot, scene, seed=5, labels=kinds.accidental, anomaly_rate=1.0, persistent=True)
    try:
        task.build(robot, scene, dmps).execute()
    finally:
        injector.remove()
    assert [e[0] for e in injector.events] == ["cable_laid"], (injector.skipped, injector.log)
    happened = [h for h in injector.log if h.label != "cable_across"]
    assert happened, injector.skipped
    for h in happened:
        assert h.skill in kinds.skills[h.label] or h.label in ("jam", "no_object"), h  # onset may be later
    with pytest.raises(ValueError, match="cable is the persistent one"):
        sim.injector(robot, scene, seed=5, labels=("cable_across",), anomaly_rate=0.5)
    with pytest.raises(TaskError, match="one peg"):
        sim.make(5, objects=3)


def test_a_random_schedule_is_the_same_for_the_same_seed():
    kinds = AssemblyTask().simulation().anomalies

    def drawn(seed):
        schedule = A.RandomAnomalies(np.random.default_rng([seed, 1]), 0.5, kinds.accidental, kinds.skills,
                                     kinds.windows, AssemblyTask.durations)
        return [(p.effect.label, round(p.at, 6)) if p else None
                for p in (schedule.draw(s) for s in AssemblyTask.skills * 3)]

    assert drawn(1) == drawn(1) and drawn(1) != drawn(2)
    assert {label for label, _ in filter(None, drawn(1) + drawn(2))} <= set(kinds.accidental)
    with pytest.raises(ValueError, match="unknown anomaly labels \\['lid'\\]"):
        A.RandomAnomalies(np.random.default_rng(0), 0.5, ("lid",), kinds.skills, kinds.windows, {})
