"""Grasping in the simulated cell: lifts hold, the wrist weighs the object, the pads feel
it, releasing and slipping let go — real pybullet physics."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from smach_introspection.robot.sim import ObjectSpec, SimRobot, motion
from table_scene import table_robot

G = 9.81


@dataclass
class Pick:
    spec: ObjectSpec
    force: float
    hover: list  # frames hovering open at the grasp pose, before closing
    closed: list  # frames after closing, object still on the table
    lift: list  # frames of the 10 cm lift
    held: list  # frames holding still in the air
    released: list  # frames after opening in the air
    hand_z: list  # true TCP height per lift/hold frame
    object_z: list  # true object height per lift/hold frame
    final_object_z: float


def _pick(spec: ObjectSpec, force: float = 40.0, seed: int = 0, release: bool = True) -> Pick:
    with table_robot(seed=seed) as robot:
        cell = robot.cell
        body = cell.spawn_object(spec, cell.scene.pick_pose)
        grasp = cell.grasp_pose(cell.scene.pick_pose, spec)
        motion.move_linear(robot, motion.offset(grasp, 0.12), 1.5)
        motion.move_linear(robot, grasp, 1.0)
        hover = motion.wait(robot, 0.3)
        robot.close_gripper(force)
        closed = motion.wait(robot, 0.8)
        hand_z, object_z = [], []
        lift, held = [], []
        lifted = motion.offset(grasp, 0.10)
        start = robot.read().pose
        steps = 100
        for i in range(1, steps + 1):
            s, _ = motion.min_jerk(i / steps)
            robot.command_pose(motion.offset(start, 0.10 * s))
            lift.append(robot.step())
            hand_z.append(robot.tcp_pose.position[2])
            object_z.append(cell.object_pose(body).position[2])
        robot.command_pose(lifted)
        for _ in range(100):
            held.append(robot.step())
            hand_z.append(robot.tcp_pose.position[2])
            object_z.append(cell.object_pose(body).position[2])
        released = []
        if release:
            robot.open_gripper()
            released = motion.wait(robot, 1.0)
        return Pick(spec, force, hover, closed, lift, held, released, hand_z, object_z,
                    cell.object_pose(body).position[2])


@pytest.fixture(scope="module", params=[0.5, 1.0], ids=["0.5kg", "1.0kg"])
def pick(request) -> Pick:
    spec = ObjectSpec.box(f"box_{request.param}", (0.05, 0.055, 0.10), request.param, friction=0.6)
    return _pick(spec, seed=int(request.param * 10))


def _mean_force(frames: list) -> np.ndarray:
    return np.mean([f.wrench.force for f in frames], axis=0)


def test_object_stays_in_the_hand(pick: Pick):
    hand = np.array(pick.hand_z)
    obj = np.array(pick.object_z)
    assert hand[-1] - hand[0] == pytest.approx(0.10, abs=0.003)
    offset = hand - obj
    assert offset.max() - offset.min() < 0.002  # the object's height follows the hand's
    assert obj[-1] - (pick.spec.height / 2) == pytest.approx(0.10, abs=0.003)  # 10 cm up


def test_wrist_weighs_the_object(pick: Pick):
    before = _mean_force(pick.hover[-20:])  # open, hovering at the grasp pose
    after = _mean_force(pick.held[-50:])  # lifted, held still
    weight = pick.spec.mass * G
    assert np.linalg.norm(after - before) == pytest.approx(weight, rel=0.10)
    # the weight hangs along the tool axis (z of the sensor frame points down here)
    assert (after - before)[2] == pytest.approx(weight, rel=0.10)


def test_both_pads_feel_the_grasp(pick: Pick):
    for frame in pick.held[-10:]:
        for pad in (frame.tactile_left, frame.tactile_right):
            assert pad.sum() == pytest.approx(pick.force, rel=0.25)  # they carry the squeeze
            assert (pad > 0).sum() >= 10  # a flat face: a patch, not a point
    hovering = pick.hover[-1]
    assert hovering.tactile_left.sum() == 0 and hovering.tactile_right.sum() == 0


def test_gripper_width_is_the_object_width(pick: Pick):
    widths = [f.gripper_width for f in pick.held[-20:]]
    assert np.mean(widths) == pytest.approx(pick.spec.grasp_width, abs=0.003)


def test_releasing_lets_go(pick: Pick):
    later = pick.released[-20:]
    assert all(f.tactile_left.sum() == 0 and f.tactile_right.sum() == 0 for f in later)
    assert np.linalg.norm(_mean_force(later)) < 0.5  # back at the tare level
    assert pick.final_object_z < pick.object_z[-1] - 0.05  # it fell back to the table
    assert pick.released[-1].gripper_width > 0.075  # the hand opened fully


def test_bottle_grasp_is_a_line_on_the_pads():
    spec = ObjectSpec.cylinder("bottle", 0.06, 0.14, 0.4, friction=0.7)
    result = _pick(spec, force=30.0, release=False)
    frame = result.held[-1]
    for pad in (frame.tactile_left, frame.tactile_right):
        columns = (pad.sum(axis=0) > 0.05 * pad.sum()).sum()
        assert 1 <= columns <= 3  # a curved surface touches the flat pad along a line
        assert (pad.sum(axis=1) > 0).sum() >= 2  # ... that runs along the finger
        assert pad.sum() == pytest.approx(30.0, rel=0.25)
    assert np.mean([f.gripper_width for f in result.held[-20:]]) == pytest.approx(0.06, abs=0.003)
    held = np.linalg.norm(_mean_force(result.held[-50:]) - _mean_force(result.hover[-20:]))
    assert held == pytest.approx(0.4 * G, rel=0.10)


def test_too_weak_a_grasp_slips_out():
    # Coulomb: two pads with friction 1.0 x 0.5 hold 1 kg from 9.8 N of squeeze
    spec = ObjectSpec.box("slippery", (0.05, 0.05, 0.10), 1.0, friction=0.5)
    weak = _pick(spec, force=7.0, release=False)
    firm = _pick(spec, force=14.0, release=False)
    assert firm.object_z[-1] - firm.object_z[0] > 0.09
    assert weak.object_z[-1] - weak.object_z[0] < 0.02  # stayed on the table
    assert weak.closed[-1].tactile_left.sum() > 3.0  # it was grasped ...
    assert weak.held[-1].tactile_left.sum() == 0 and weak.held[-1].tactile_right.sum() == 0  # ... and lost
    assert weak.held[-1].gripper_width < 0.01  # the fingers closed on nothing


def test_closing_on_nothing():
    with table_robot(seed=2) as robot:
        robot.close_gripper(40.0)
        frames = motion.wait(robot, 1.2)
        assert frames[-1].gripper_width < 0.002
        assert all(f.tactile_left.sum() == 0 and f.tactile_right.sum() == 0 for f in frames)
        assert np.linalg.norm(_mean_force(frames[-20:])) < 0.5
        robot.open_gripper()
        assert motion.wait(robot, 1.0)[-1].gripper_width == pytest.approx(0.08, abs=0.001)
