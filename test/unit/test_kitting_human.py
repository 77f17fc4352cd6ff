"""The simulated human in the kitting cell: hands over objects (kitting's world), takes
them back, demonstrates motions over the raised lid the way a person guides an arm (and
the robot, executing them, does not touch it), and prefers kitting's re-entries — real
pybullet physics where it matters. (Its generic part, in a scene of the tests' own:
``test_sim_human.py``.)"""
from __future__ import annotations

import collections

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Pose
from smach_introspection.robot.sim import SimConfig, SimRobot, motion
from smach_introspection.robot.sim.anomalies import AnomalyInjector
from smach_introspection.robot.sim.demonstration import DemoPhase, demo_arrays
from smach_introspection.tasks.kitting.plugin import KittingTask
from smach_introspection.tasks.kitting import KittingConfig, above, build_kitting_task
from smach_introspection.tasks.kitting.scene import HandOverConfig, KittingScene, SimKittingWorld
from smach_introspection.tasks.kitting.sim import kitting_profile

H = KittingConfig().approach_height


def _transfer(human: SimKittingWorld) -> tuple[Pose, Pose]:
    """pre_place's start and goal, as the kitting skills are demonstrated."""
    grasp, release = human.demonstration_poses()
    return above(grasp, H), above(release, H)


# --- handing over (unchanged) and taking back -------------------------------------------------------

def test_hands_over_the_first_objects_and_takes_one_back():
    with SimRobot(SimConfig(seed=4), scene=KittingScene()) as robot:
        assert SimKittingWorld(robot.cell).objects_left() == len(robot.cell.specs)
        with pytest.raises(ValueError):
            SimKittingWorld(robot.cell, n_objects=-1)
        human = SimKittingWorld(robot.cell, n_objects=2)
        assert human.objects_left() == 2
        seen = human.next_object(robot, timeout=5.0)
        assert seen is not None and seen.name == robot.cell.specs[0].name
        body = human.placed[seen.name]
        assert human.object_in_area() == seen.name
        truth = robot.cell.grasp_pose(human.seen_bottom(seen.name), robot.cell.specs[0])
        assert np.linalg.norm(truth.position - seen.grasp_pose.position) < 0.02
        assert human.take_back() == seen.name
        assert body not in robot.cell.objects and seen.name not in human.placed
        assert human.taken_back == [seen.name] and human.object_in_area() is None
        assert human.take_back() is None
        # the area is clear again: the next one comes
        assert human.next_object(robot, timeout=5.0).name == robot.cell.specs[1].name
        assert human.objects_left() == 0 and human.next_object(robot, timeout=1.0) is None


def _drop(robot, body, xy):
    """Put the object down on the table at ``xy`` (as if it fell there) and let it rest."""
    c = robot.cell.world.client
    z = robot.cell.object_pose(body).position[2]
    c.resetBasePositionAndOrientation(body, [xy[0], xy[1], z], [0.0, 0.0, 0.0, 1.0])
    for _ in range(30):
        robot.step()


def test_an_object_dropped_on_the_table_is_handed_again_one_in_the_box_is_left():
    with SimRobot(SimConfig(seed=4), scene=KittingScene()) as robot:
        human = SimKittingWorld(robot.cell, n_objects=2)
        first = human.next_object(robot, timeout=5.0)
        assert human.locate(first) is not None            # still where it was put
        _drop(robot, human.placed[first.name], (0.15, 0.0))  # on the table, out of the area
        assert human.locate(first) is None
        assert human.returned == [first.name] and first.name not in human.placed
        assert human.objects_left() == 2                   # handed again, after the other
        second = human.next_object(robot, timeout=5.0)
        assert second.name == robot.cell.specs[1].name
        box = robot.cell.scene.layout.box.center
        _drop(robot, human.placed[second.name], box)       # fell into the box: left there
        assert human.locate(second) is None and human.returned == [first.name]
        assert human.object_in_box(second) and not human.object_in_box(first)
        # handed again: one that falls back into the collection area lying on its side is
        # handed again too
        third = human.next_object(robot, timeout=5.0)
        assert third.name == first.name and human.locate(third) is not None
        body = human.placed[third.name]
        c = robot.cell.world.client
        where = robot.cell.object_pose(body).position
        c.resetBasePositionAndOrientation(body, [where[0], where[1], 0.06],
                                          [0.7071068, 0.0, 0.0, 0.7071068])
        for _ in range(30):
            robot.step()
        assert human.locate(third) is None and human.returned == [first.name, first.name]
        # a human told not to help leaves a dropped object where it is
        assert human.next_object(robot, timeout=5.0).name == first.name
        lazy = SimKittingWorld(robot.cell, config=HandOverConfig(return_dropped=False))
        lazy.placed[first.name] = human.placed[first.name]
        _drop(robot, lazy.placed[first.name], (0.15, 0.0))
        assert lazy.locate(first) is None and lazy.returned == [] and first.name in lazy.placed


# --- demonstrations ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cell_with_lid():
    """A cell whose box lid stands up in the way of the learned transfer."""
    robot = SimRobot(SimConfig(seed=0), scene=KittingScene())
    human = SimKittingWorld(robot.cell, n_objects=2)
    injector = AnomalyInjector(robot, human.human, task=kitting_profile())
    lid = injector.raise_obstacle(penetration=0.006, stiffness=1000.0)
    yield robot, human, injector, lid
    robot.close()


def test_a_demonstration_streams_like_a_guided_arm(cell_with_lid):
    robot, human, _, lid = cell_with_lid
    start, goal = _transfer(human)
    samples = list(human.human.demonstrate(start, goal, avoid=lid, rate_hz=100.0, t0=5.0))
    phases = [s.phase for s in samples]
    assert phases[0] == DemoPhase.START and phases[-1] == DemoPhase.STOP
    assert set(phases[1:-1]) == {DemoPhase.SAMPLE}
    times, positions, quats = demo_arrays(samples)
    assert samples[0].time == 5.0 and np.allclose(np.diff(times), 0.01)
    assert np.linalg.norm(positions[0] - start.position) < 0.002
    assert np.linalg.norm(positions[-1] - goal.position) < 0.006
    assert np.allclose(np.linalg.norm(quats, axis=1), 1.0)
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=1) / 0.01
    smooth_speed = gaussian_filter1d(speed, 5)
    assert 0.1 < np.mean(speed) < 0.35 and 0.2 < smooth_speed.max() < 0.8  # a person's pace
    # held still (but for the tremor) for a moment after START and before STOP
    assert np.linalg.norm(positions[:10] - positions[0], axis=1).max() < 0.0015
    assert np.linalg.norm(positions[-10:] - positions[-1], axis=1).max() < 0.0015
    tremor = positions - gaussian_filter1d(positions, 3, axis=0)
    assert 5e-5 < np.sqrt(np.mean(tremor[10:-10] ** 2)) < 1e-3  # sub-millimetre hand tremor
    # over the lid: with the tallest object hanging under the TCP, and a few cm to spare
    low, high = lid.aabb
    hang = max(s.height - 0.02 for s in robot.cell.specs)
    over = (positions[:, 1] > low[1] - 0.05) & (positions[:, 1] < high[1] + 0.05)
    assert over.any() and positions[over, 2].min() > high[2] + hang + 0.02
    # a person never demonstrates the same way twice; the same seed repeats it
    again = demo_arrays(human.human.demonstrate(start, goal, avoid=lid))[1]
    assert len(again) != len(positions) or not np.allclose(again, positions)


def test_without_an_obstacle_the_demonstration_goes_straight(cell_with_lid):
    _, human, _, _ = cell_with_lid
    start, goal = _transfer(human)
    positions = demo_arrays(human.human.demonstrate(start, goal))[1]
    line = goal.position - start.position
    off = positions - start.position
    across = np.linalg.norm(off - np.outer(off @ line / (line @ line), line), axis=1)
    assert across.max() < 0.01


def test_streaming_the_demonstration_clears_the_lid(cell_with_lid):
    robot, human, injector, lid = cell_with_lid
    cell = robot.cell
    spec = cell.specs[0]
    body = cell.spawn_object(spec, cell.scene.collection_pose)
    grasp = cell.grasp_pose(cell.scene.collection_pose, spec)
    start, goal = _transfer(human)
    motion.move_linear(robot, above(grasp, H), 1.5)
    motion.move_linear(robot, grasp, 1.0)
    robot.close_gripper()
    motion.wait(robot, 0.8)
    motion.move_linear(robot, start, 1.0)
    touched = []
    for sample in human.human.demonstrate(start, goal, avoid=lid):
        robot.command_pose(sample.pose)
        frame = robot.step()
        touched.append(injector.touching(lid.body))
    assert not any(touched) and injector.log == []
    assert np.linalg.norm(frame.pose.position - goal.position) < 0.01
    assert frame.tactile_left.sum() > 1.0 and cell.object_pose(body).position[2] > 0.15  # still held
    # the straight way would have dragged it over the lid
    for sample in human.human.demonstrate(goal, start):
        robot.command_pose(sample.pose)
        robot.step()
        touched.append(injector.touching(lid.body))
    assert any(touched)
    cell.remove_object(body)


def test_a_taught_transfer_no_longer_hits_the_lid():
    def kitting(teach: bool) -> list:
        with SimRobot(SimConfig(seed=0), scene=KittingScene()) as robot:
            human = SimKittingWorld(robot.cell, n_objects=2)
            injector = AnomalyInjector(robot, human.human, task=kitting_profile())
            skills = KittingTask().learn_skills(robot, human)
            lid = injector.raise_obstacle(penetration=0.006, stiffness=1000.0)
            if teach:
                start, goal = _transfer(human)
                times, positions, quats = demo_arrays(human.human.demonstrate(start, goal, avoid=lid))
                skills["pre_place"] = CartesianDMP().fit(times, positions, quats)
            task = build_kitting_task(robot, human, skills)
            assert task.execute() == "succeeded"
            assert all(np.linalg.norm(robot.cell.object_pose(b).position[:2] - robot.cell.scene.slot_poses[i].position[:2])
                       < 0.02 for i, b in enumerate(human.placed.values()))
            return [e for e in injector.log if e.skill == "pre_place"]

    assert [e.skill_index for e in kitting(teach=False)] == [0, 1]
    assert kitting(teach=True) == []


# --- re-entry ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def human():
    with SimRobot(SimConfig(seed=5), scene=KittingScene()) as robot:
        yield SimKittingWorld(robot.cell)


CHAIN = ["HOME", "PRE_PICK", "PICK", "LIFT", "PRE_PLACE", "PLACE", "RETRACT"]


def _frequencies(human, label, behaviour, candidates, n=2000):
    counts = collections.Counter(human.human.choose_reentry(label, behaviour, candidates) for _ in range(n))
    return {c: counts[c] / n for c in candidates}


def test_default_reentry_preferences(human):
    after_push = _frequencies(human, "human_collision", "PRE_PLACE", CHAIN)
    assert after_push["PRE_PLACE"] == pytest.approx(0.8, abs=0.03)
    assert after_push["HOME"] == pytest.approx(0.2, abs=0.03)
    after_slip = _frequencies(human, "object_slip", "pre_place", CHAIN)
    assert after_slip["PRE_PICK"] == pytest.approx(0.85, abs=0.03)
    assert sum(after_slip.values()) == pytest.approx(1.0) and after_slip["PLACE"] == 0.0
    unknown = _frequencies(human, "false_positive", "LIFT", CHAIN, n=200)
    assert unknown["LIFT"] == 1.0


def test_hand_over_is_next_object_without_blocking():
    """Asked every period, the hand-over puts the same object down at the same place
    after the same number of periods as next_object, and says "waiting" meanwhile."""
    seen, periods = [], []
    for blocking in (True, False):
        with SimRobot(SimConfig(seed=5), scene=KittingScene()) as robot:
            human = SimKittingWorld(robot.cell, n_objects=1)
            start = robot.now()
            if blocking:
                seen.append(human.next_object(robot, timeout=5.0))
            else:
                answers = []
                while True:
                    status, obj = human.hand_over(robot.now())
                    answers.append(status)
                    if status != "waiting":
                        break
                    robot.step()
                assert status == "ready" and set(answers[:-1]) == {"waiting"}
                seen.append(obj)
                assert human.hand_over(robot.now()) == ("none", None)
            periods.append(round((robot.now() - start) / robot.control_period))
    assert seen[0].name == seen[1].name
    assert abs(periods[0] - periods[1]) <= 1
    assert np.linalg.norm(seen[0].grasp_pose.position - seen[1].grasp_pose.position) < 1e-3


def test_hand_over_waits_while_the_collection_area_is_occupied():
    with SimRobot(SimConfig(seed=5), scene=KittingScene()) as robot:
        human = SimKittingWorld(robot.cell, n_objects=2)
        first = human.next_object(robot, timeout=5.0)
        for _ in range(300):   # 3 s: far longer than a placement takes
            assert human.hand_over(robot.now()) == ("waiting", None)
            robot.step()
        human.take_back(first.name)
        for _ in range(500):
            status, obj = human.hand_over(robot.now())
            if status == "ready":
                break
            robot.step()
        assert status == "ready" and obj.name == robot.cell.specs[1].name
