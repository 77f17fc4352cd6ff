"""The peg-in-hole anomalies happen physically and show in the wrist: a jam presses the
peg against the hole's rim (far above a nominal insertion's force),
the cable across the way drags on every learned transfer until a taught transfer goes
over it, and a slip or a missing peg empties the fingers."""
from __future__ import annotations

import pytest

from smach_introspection.dmp import CartesianDMP
from smach_introspection.tasks.assembly import AssemblyConfig, skill_demonstrations
from smach_introspection.tasks.assembly import anomalies as A
from smach_introspection.tasks.assembly.measure import run_assembly
from smach_introspection.tasks.demonstrations import record_demonstration

SEEDS = (0, 1)


@pytest.fixture(scope="module")
def nominal():
    return {seed: run_assembly(seed) for seed in SEEDS}


@pytest.mark.parametrize("seed", SEEDS)
def test_a_jam_presses_the_peg_on_the_rim_instead_of_into_the_hole(nominal, seed):
    jammed = run_assembly(seed, lambda: [A.Planned(A.Jam(), "transfer", at=0.5)])
    [jam] = [h for h in jammed.anomalies if h.label == "jam"]
    assert jam.skill in ("align", "insert") and 0.008 <= jam.params["distance"] <= 0.012
    # (whether the peg ends in the hole varies: released on the rim, it may drop into
    # the shifted hole; the wrist force is what tells a jam)
    normal, stuck = nominal[seed].skill("insert"), jammed.skill("insert")
    assert stuck.peak_force > 2.0 * normal.peak_force
    assert stuck.mean_force > 1.5 * normal.mean_force
    # before the peg meets the rim, the run is the nominal one
    assert jammed.skill("align").peak_force == pytest.approx(nominal[seed].skill("align").peak_force, abs=1.0)


def higher_transfer(robot, scene, dmps):
    """A transfer taught to go 6 cm higher than the scripted one (over the cable)."""
    demo = skill_demonstrations(scene, AssemblyConfig(transfer_clearance=0.10))["transfer"]
    shown = record_demonstration(robot, demo)
    dmps["transfer"] = CartesianDMP().fit(shown.times, shown.positions, shown.quaternions)


@pytest.mark.parametrize("seed", SEEDS)
def test_the_cable_drags_on_the_learned_transfer_and_a_higher_one_gets_past(nominal, seed):
    def cable():
        return [A.Planned(A.CableAcross(), "home", at=0.0)]

    blocked = run_assembly(seed, cable)
    hits = [h for h in blocked.anomalies if h.label == "cable_across"]
    assert [h.skill for h in hits] == ["transfer"]  # only the transfer reaches it
    free = nominal[seed].skill("transfer")
    dragged = blocked.skill("transfer")
    assert dragged.peak_force > free.peak_force + 10.0
    taught = run_assembly(seed, cable, teach=higher_transfer)
    assert not [h for h in taught.anomalies if h.label == "cable_across"]
    assert taught.inserted and taught.outcome == "succeeded"
    assert taught.skill("transfer").peak_force < free.peak_force + 3.0


def test_a_slip_and_a_missing_peg_leave_the_fingers_empty(nominal):
    slipped = run_assembly(0, lambda: [A.Planned(A.PegSlip(), "transfer", at=1.2)])
    assert [h.label for h in slipped.anomalies] == ["peg_slip"]
    assert nominal[0].skill("align").tactile.min() > 20.0
    assert slipped.skill("align").tactile.max() == 0.0 and not slipped.inserted
    missing = run_assembly(0, lambda: [A.Planned(A.MissingPeg(), "pre_grasp", at=0.5)])
    [gone] = missing.anomalies
    assert gone.label == "no_object" and gone.skill == "grasp" and gone.params["removed_in"] == "pre_grasp"
    assert missing.skill("extract").tactile.max() == 0.0
    assert nominal[0].skill("extract").peak_force > 15.0 + missing.skill("extract").peak_force
