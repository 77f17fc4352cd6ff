"""The peg-in-hole task in the generic simulated cell: the scene is built by the cell,
the nominal run puts the seed's peg into the fixture's hole, its contact skills carry
contact forces that free motion does not, and the scene varies per seed."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot.sim import SimConfig, SimRobot
from smach_introspection.tasks.assembly import CONTACT_SKILLS, SKILLS, AssemblyConfig, build_assembly_task
from smach_introspection.tasks.assembly.measure import run_assembly
from smach_introspection.tasks.assembly.plugin import AssemblyTask
from smach_introspection.tasks.assembly.scene import (FIXTURE, FLOOR, HOLDER, PEG, AssemblyLayout,
                                                      AssemblyScene, SimAssemblyWorld)
from smach_introspection.tasks.assembly.sim import AssemblySimulation
from smach_introspection.tasks.assembly.world import assembly_world
from smach_introspection.tasks.registry import load_task

ORDER = ["home", "pre_grasp", "grasp", "extract", "transfer", "align", "insert", "retract", "home"]


@pytest.fixture(scope="module", params=[0, 1])
def nominal(request):
    return run_assembly(request.param)


def test_a_nominal_run_presses_the_peg_into_the_hole(nominal):
    assert nominal.outcome == "succeeded"
    assert nominal.inserted
    assert [e.skill for e in nominal.executions] == ORDER
    assert nominal.anomalies == []


def test_extract_and_insert_are_in_contact_and_free_motion_is_not(nominal):
    free = np.concatenate([nominal.skill(s).force for s in ("home", "pre_grasp", "transfer", "align", "retract")])
    for skill in CONTACT_SKILLS:
        contact = nominal.skill(skill)
        # the holder's walls and the hole's taper and floor: some N to a few tens of N,
        # far above free motion (its weight, accelerations and the sensor's noise) ...
        assert contact.peak_force > 15.0 + free.max(), skill
        assert contact.mean_force > 2.5 * free.mean(), skill
        # ... and gentle: not the stiff arm jammed into a rigid part
        assert contact.peak_force < 80.0, skill
    # the peg is held from the grasp's end to the insertion's release (both pads pressed,
    # but for a frame or two of the extraction's drag)
    for skill in ("extract", "transfer", "align"):
        assert np.percentile(nominal.skill(skill).tactile, 5) > 40.0, skill
    assert nominal.skill("retract").tactile.max() < 1.0  # a pad may brush the peg as it leaves


def test_the_scene_is_built_by_the_cell_with_the_peg_waiting_in_its_holder():
    with SimRobot(SimConfig(seed=0), scene=AssemblyScene()) as robot:
        cell, scene = robot.cell, robot.cell.scene
        assert set(cell.fixtures) == {HOLDER, FIXTURE, FLOOR}
        layout = scene.layout
        info = robot.world.client.getDynamicsInfo(cell.fixtures[FIXTURE], -1)
        assert info[9] == pytest.approx(layout.stiffness) and info[8] > 0   # soft: a rubber-lined part
        assert info[1] == pytest.approx(layout.wall_friction)
        with pytest.raises(ValueError, match="1 orientations for 2 parts"):
            cell.add_fixture("post", [("a", np.zeros(3), np.ones(3) * 0.01)] * 2, orientations=[[0, 0, 0, 1]])
        [(peg, spec)] = cell.objects.items()
        assert spec.name == PEG and cell.specs == (spec,) and scene.peg_id == peg
        assert scene.waiting_object() == peg and scene.peg_in_holder() and not scene.peg_inserted()
        world = SimAssemblyWorld(cell)
        located = assembly_world(world).locate()
        assert world.poses is scene.poses and located is not None
        assert all(np.allclose(getattr(located, n).position, getattr(scene.poses, n).position)
                   for n in ("grasp", "extracted", "mouth", "seat"))
    with SimRobot(SimConfig(seed=0)) as robot, pytest.raises(TypeError, match="assembly scene"):
        SimAssemblyWorld(robot.cell)


def test_the_scene_varies_per_seed_and_is_the_same_for_the_same_seed():
    scenes = []
    for seed in (3, 3, 4):
        with SimRobot(SimConfig(seed=seed), scene=AssemblyScene()) as robot:
            scene = robot.cell.scene
            scenes.append((scene.peg_spec, scene.hole_center))
    assert scenes[0] == scenes[1]
    assert scenes[0][0] != scenes[2][0] and scenes[0][1] != scenes[2][1]
    layout = AssemblyLayout()
    for spec, (x, y) in scenes:
        assert layout.peg_width[0] <= spec.grasp_width <= layout.peg_width[1]
        assert spec.size[0] == spec.size[1]
        assert layout.peg_mass[0] <= spec.mass <= layout.peg_mass[1]
        assert abs(x - layout.fixture_center[0]) <= layout.fixture_jitter
        assert abs(y - layout.fixture_center[1]) <= layout.fixture_jitter


def test_bad_settings_and_missing_skills_are_refused_with_their_names():
    with pytest.raises(ValueError, match="durations missing for skills \\['insert'\\]"):
        AssemblyConfig(durations={s: 1.0 for s in SKILLS if s != "insert"})
    with pytest.raises(ValueError, match="peg_mass"):
        AssemblyLayout(peg_mass=(0.3, 0.1))
    with pytest.raises(ValueError, match="no DMP for skills \\['align'\\].*'transfer', 'align'"):
        build_assembly_task(None, None, {s: None for s in SKILLS if s != "align"})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no duration for skills \\['retract'\\]"):
        AssemblyTask().timed({s: 1.0 for s in SKILLS if s != "retract"})


def test_the_task_is_registered_and_its_plugin_demonstrates_every_skill_from_its_start_to_its_goal():
    task = load_task("assembly")
    assert isinstance(task, AssemblyTask) and task.skills == SKILLS
    robot, world = AssemblySimulation(task, settle=0.0).make(0)
    with robot:
        demos = task.demonstrations(world)
    assert list(demos) == list(SKILLS)
    poses = world.poses
    assert np.allclose(demos["extract"].positions[0], poses.grasp.position)
    assert np.allclose(demos["extract"].positions[-1], poses.extracted.position)
    assert np.allclose(demos["insert"].positions[-1], poses.seat.position)
    # the transfer rises above both of its ends
    transfer = demos["transfer"].positions
    assert transfer[:, 2].max() > max(transfer[0, 2], transfer[-1, 2]) + 0.03


def test_skills_learned_in_one_seeds_scene_assemble_another_seeds_peg():
    task = AssemblyTask()
    simulation = AssemblySimulation(task)
    robot, world = simulation.make(0)
    with robot:
        dmps = task.learn_skills(robot, world)
    robot, world = simulation.make(6)
    with robot:
        assert task.build(robot, world, dmps).execute() == "succeeded"
        assert world.scene.peg_inserted()


def test_the_nominal_run_chains_the_scripted_paths_from_the_start_with_the_gripper_actions():
    task = AssemblyTask()
    robot, world = AssemblySimulation(task, settle=0.0).make(0)
    with robot:
        start = world.home_pose
        start = type(start)(start.position + np.array([0.05, 0.0, -0.1]), start.orientation)
        asked = []
        steps = list(task.nominal_run(robot, world, start, lambda s: asked.append(s) or 1.5, objects=4))
    assert [s.skill for s in steps] == ORDER and asked == ORDER
    assert np.allclose(steps[0].path.positions[0], start.position)
    for before, after in zip(steps, steps[1:]):
        assert np.allclose(before.path.positions[-1], after.path.positions[0], atol=1e-9)
    assert all(abs(s.path.times[-1] - 1.5) < 0.02 for s in steps)
    assert {s.skill: s.gripper for s in steps if s.gripper} == {"grasp": "close", "insert": "open"}
    assert np.allclose(steps[6].path.positions[-1], world.poses.seat.position)
