"""The peg-in-hole anomalies, every label injected through the generic injector with the
task's profile and logged as an ``InjectedAnomaly``, happen physically and show in the
wrist and the pads: a jam presses the peg against the hole's rim (far above a nominal
insertion's force), the cable across the way drags on the learned transfer until a
taught transfer goes over it, a slip or a missing peg empties the fingers, the pushes
and the tool show in the wrist."""
from __future__ import annotations

import pytest

from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot.sim.anomalies import InjectedAnomaly, Planned
from smach_introspection.tasks.assembly import AssemblyConfig, skill_demonstrations
from smach_introspection.tasks.assembly.measure import run_assembly
from smach_introspection.tasks.assembly.sim import ASSEMBLY_ANOMALIES
from smach_introspection.tasks.assembly.world import assembly_world
from smach_introspection.tasks.demonstrations import record_demonstration

SEED = 0
#: label -> (skill it is planned in, s into it, the skill it shows in)
PLANS = {
    "human_collision": ("pre_grasp", 0.5, "pre_grasp"),
    "human_collision_with_object": ("transfer", 1.2, "transfer"),
    "tool_collision": ("pre_grasp", 0.6, "pre_grasp"),
    "peg_slip": ("transfer", 1.2, "transfer"),
    "no_object": ("pre_grasp", 0.5, "grasp"),
    "jam": ("transfer", 0.5, "insert"),
}


@pytest.fixture(scope="module")
def nominal():
    return run_assembly(SEED)


@pytest.fixture(scope="module")
def injected():
    return {label: run_assembly(SEED, lambda: [Planned(label, skill, at=at)])
            for label, (skill, at, _) in PLANS.items()}


def test_every_accidental_label_is_planned_here():
    assert set(PLANS) == set(ASSEMBLY_ANOMALIES.accidental)
    assert len(ASSEMBLY_ANOMALIES.labels) >= 5


@pytest.mark.parametrize("label", sorted(PLANS))
def test_each_label_happens_through_the_generic_injector_and_is_logged(injected, nominal, label):
    run = injected[label]
    [entry] = run.anomalies
    assert isinstance(entry, InjectedAnomaly) and entry.label == label
    assert entry.skill == PLANS[label][2]
    # before it starts, the run is the nominal one
    before = [e for e in run.executions if e.times[-1] < entry.time]
    assert [e.skill for e in before] == [e.skill for e in nominal.executions[:len(before)]]


def test_pushes_and_the_tool_show_in_the_wrist(injected, nominal):
    for label in ("human_collision", "human_collision_with_object", "tool_collision"):
        skill = PLANS[label][2]
        assert injected[label].skill(skill).peak_force > nominal.skill(skill).peak_force + 5.0, label


def test_a_jam_presses_the_peg_on_the_rim_instead_of_into_the_hole(injected, nominal):
    jammed = injected["jam"]
    [jam] = jammed.anomalies
    assert 0.008 <= jam.params["distance"] <= 0.012 and jam.params["shifted_in"] == "transfer"
    normal, stuck = nominal.skill("insert"), jammed.skill("insert")
    assert stuck.peak_force > 2.0 * normal.peak_force
    assert stuck.mean_force > 1.5 * normal.mean_force
    # the human set the fixture right after the insertion met it
    assert jam.params["restored_at"] > jam.time
    # before the peg meets the rim, the run is the nominal one
    assert jammed.skill("align").peak_force == pytest.approx(nominal.skill("align").peak_force, abs=1.0)


def test_a_slip_and_a_missing_peg_leave_the_fingers_empty(injected, nominal):
    slipped = injected["peg_slip"]
    assert nominal.skill("align").tactile.min() > 20.0
    assert slipped.skill("align").tactile.max() == 0.0 and not slipped.inserted
    missing = injected["no_object"]
    [gone] = missing.anomalies
    assert gone.params["removed_in"] == "pre_grasp" and gone.params["object"] == "peg"
    assert missing.skill("extract").tactile.max() == 0.0
    assert nominal.skill("extract").peak_force > 15.0 + missing.skill("extract").peak_force


def higher_transfer(robot, world, dmps):
    """A transfer taught to go 6 cm higher than the scripted one (over the cable)."""
    demo = skill_demonstrations(assembly_world(world), AssemblyConfig(transfer_clearance=0.10))["transfer"]
    shown = record_demonstration(robot, demo)
    dmps["transfer"] = CartesianDMP().fit(shown.times, shown.positions, shown.quaternions)


def test_the_cable_drags_on_the_learned_transfer_and_a_higher_one_gets_past(nominal):
    def lay(injector):
        injector.raise_obstacle()

    blocked = run_assembly(SEED, setup=lay)
    hits = blocked.anomalies
    assert [h.label for h in hits] == ["cable_across"] and [h.skill for h in hits] == ["transfer"]
    assert all(isinstance(h, InjectedAnomaly) for h in hits)
    free, dragged = nominal.skill("transfer"), blocked.skill("transfer")
    assert dragged.peak_force > free.peak_force + 5.0
    assert blocked.inserted  # it drags, it does not knock the peg out
    taught = run_assembly(SEED, setup=lay, teach=higher_transfer)
    assert taught.anomalies == []
    assert taught.inserted and taught.outcome == "succeeded"
    assert taught.skill("transfer").peak_force < free.peak_force + 3.0
