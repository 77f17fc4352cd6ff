"""Simulated sensors: noise levels, taring, the tactile model, a push seen at the wrist,
determinism per seed and independent worlds in one process."""
from __future__ import annotations

import numpy as np
import pytest

from smach_introspection.robot.interface import Pose
from smach_introspection.robot.sim import NoiseConfig, SimConfig, SimRobot, SimWorld, motion, panda
from smach_introspection.robot.sim.sensors import TactilePad
from table_scene import TableScene, table_robot

PAD = panda.PadGeometry()


def _series(frames: list) -> np.ndarray:
    return np.array([np.concatenate([[f.time], f.pose.position, f.pose.orientation, f.twist.linear,
                                     f.twist.angular, f.wrench.force, f.wrench.torque,
                                     f.tactile_left.ravel(), f.tactile_right.ravel(), [f.gripper_width],
                                     f.joint_positions, f.joint_velocities, f.joint_efforts])
                     for f in frames])


def _short_task(robot: SimRobot) -> list:
    """Move, grasp the seed's first object, lift: every sensor gets to say something."""
    cell = robot.cell
    spec = cell.specs[0]
    cell.spawn_object(spec, cell.scene.pick_pose)
    grasp = cell.grasp_pose(cell.scene.pick_pose, spec)
    frames = motion.move_linear(robot, motion.offset(grasp, 0.08), 1.0)
    motion.move_linear(robot, grasp, 0.6, frames=frames)
    robot.close_gripper(30.0)
    motion.wait(robot, 0.6, frames)
    motion.move_linear(robot, motion.offset(grasp, 0.05), 0.5, frames=frames)
    return frames


# --- noise ---------------------------------------------------------------------------------
def test_wrist_noise_and_tare_match_the_model():
    with table_robot(seed=5) as robot:
        frames = motion.wait(robot, 2.0)
        forces = np.array([f.wrench.force for f in frames])
        torques = np.array([f.wrench.torque for f in frames])
        noise = robot.config.noise
        assert forces.std(axis=0) == pytest.approx([noise.force] * 3, rel=0.25)
        assert torques.std(axis=0) == pytest.approx([noise.torque] * 3, rel=0.25)
        assert np.abs(forces.mean(axis=0)).max() < 0.1  # the tare removed offset and hand weight
        # what was tared: the hand's weight (~1 kg along the tool axis) plus the offset
        assert abs(robot.ft.bias[2] - robot.ft._offset[2] - 1.01 * 9.81) < 0.3
        poses = np.array([f.pose.position for f in frames])
        assert poses.std(axis=0) == pytest.approx([noise.position] * 3, rel=0.3)
        assert np.all(np.array([f.tactile_left for f in frames]) == 0)  # dead band: no contact is 0


def test_noise_free_sensors_report_the_truth():
    with table_robot(seed=5, noise=NoiseConfig().scaled(0.0)) as robot:
        frames = motion.wait(robot, 0.5)
        forces = np.array([f.wrench.force for f in frames])
        assert np.abs(forces).max() < 0.02
        assert np.linalg.norm(frames[-1].pose.position - robot.tcp_pose.position) < 1e-9
        assert frames[-1].gripper_width == pytest.approx(robot.gripper_width, abs=1e-12)
        assert np.array_equal(frames[-1].wrench.force, robot.ft.true_wrench[:3] - robot.ft.bias[:3])


def test_ft_lowpass_smooths_the_noise():
    raw = SimConfig(seed=1)
    smooth = SimConfig(seed=1, noise=NoiseConfig(ft_lowpass_hz=5.0))
    stds = []
    for config in (raw, smooth):
        with SimRobot(config, scene=TableScene()) as robot:
            stds.append(np.array([f.wrench.force for f in motion.wait(robot, 1.0)]).std(axis=0).mean())
    assert stds[1] < 0.6 * stds[0]


# --- the tactile model -------------------------------------------------------------------------
def _pad() -> TactilePad:
    return TactilePad(NoiseConfig().scaled(0.0), np.random.default_rng(0), 0.01)


def test_flat_contact_spreads_evenly_and_keeps_its_force():
    corners = [(x, 0.0, z) for x in (-PAD.half_width, PAD.half_width) for z in (PAD.z_min, PAD.z_max)]
    taxels = _pad().pressure(corners, [10.0, 10.0, 10.0, 10.0])
    assert taxels.sum() == pytest.approx(40.0)
    assert taxels.max() - taxels.min() < 1e-9


def test_uneven_load_keeps_its_centre_of_pressure():
    corners = [(x, 0.0, z) for x in (-PAD.half_width, PAD.half_width) for z in (PAD.z_min, PAD.z_max)]
    forces = [8.0, 12.0, 8.0, 12.0]  # more on the fingertip side (z_max)
    taxels = _pad().pressure(corners, forces)
    rows = PAD.z_max - (np.arange(4) + 0.5) * (PAD.z_max - PAD.z_min) / 4  # row 0 at the tip
    cop = taxels.sum(axis=1) @ rows / taxels.sum()
    expected = sum(f * p[2] for f, p in zip(forces, corners)) / sum(forces)
    assert cop == pytest.approx(expected, abs=3e-4)  # rows are 4.5 mm: discretisation
    assert taxels[0].sum() > taxels[3].sum()


def test_point_contact_is_a_small_blob_where_it_touches():
    taxels = _pad().pressure([(PAD.half_width * 0.7, 0.0, PAD.z_max - 0.002)], [5.0])
    assert taxels.sum() == pytest.approx(5.0)
    row, col = np.unravel_index(taxels.argmax(), taxels.shape)
    assert row == 0 and col >= 5  # at the tip, on the +x side
    assert (taxels > 0).sum() <= 6


def test_contacts_off_the_pad_are_not_felt():
    pad = _pad()
    assert pad.pressure([(0.0, 0.010, 0.045)], [5.0]).sum() == 0  # behind the pad's face
    assert pad.pressure([(0.0, 0.0, 0.020)], [5.0]).sum() == 0  # on the finger's base
    assert pad.pressure([(0.0, 0.0, 0.045)], [-1.0]).sum() == 0
    assert pad.pressure([], []).sum() == 0


def test_tactile_noise_gain_threshold_and_saturation():
    noise = NoiseConfig(tactile=0.0, tactile_gain_spread=0.0, tactile_saturation=2.0)
    pad = TactilePad(noise, np.random.default_rng(0), 0.01)
    corners = [(x, 0.0, z) for x in (-PAD.half_width, PAD.half_width) for z in (PAD.z_min, PAD.z_max)]
    assert pad.measure(corners, [100.0] * 4).max() == 2.0  # saturates
    light = pad.measure(corners, [0.1] * 4)  # 0.4 N over 28 taxels: under the dead band
    assert light.sum() == 0


# --- a push at the wrist -------------------------------------------------------------------------
def test_a_push_hook_shows_as_a_wrist_transient():
    with table_robot(seed=8) as robot:
        hand = robot.link_index("panda_hand")
        assert hand == panda.HAND_LINK

        def push(world: SimWorld) -> None:
            if abs(world.time - (start + 0.3)) < 1e-9:
                world.apply_force(robot.body_id, hand, [0.0, 25.0, 0.0], 0.2)

        start = robot.now()
        robot.world.add_step_hook(push)
        frames = motion.wait(robot, 1.0)
        times = np.array([f.time for f in frames]) - start
        force = np.array([np.linalg.norm(f.wrench.force) for f in frames])
        torque = np.array([np.linalg.norm(f.wrench.torque) for f in frames])
        during = (times > 0.32) & (times < 0.5)
        quiet = (times < 0.3) | (times > 0.7)
        assert force[during].min() > 15.0  # the push goes through the sensor ...
        assert force[quiet].max() < 1.0  # ... and only then
        assert torque[during].min() > 10 * torque[quiet].max()
        # in the sensor frame (the hand's y axis is the world's -y with the tool down) the
        # tool presses on the sensor along the push, 4 cm below it (the hand's centre of
        # mass, where the force acts): F = -25 N along y, about x torque 0.04 m x 25 N
        pushed = [f for f, d in zip(frames, during) if d]
        assert np.mean([f.wrench.force[1] for f in pushed]) == pytest.approx(-25.0, rel=0.05)
        assert np.mean([f.wrench.torque[0] for f in pushed]) == pytest.approx(1.0, rel=0.1)


def test_a_push_on_the_arm_upstream_of_the_sensor_barely_shows():
    with table_robot(seed=8) as robot:
        robot.world.apply_force(robot.body_id, robot.link_index("panda_link4"), [0, 25.0, 0], 0.2)
        frames = motion.wait(robot, 0.5)
        assert max(np.linalg.norm(f.wrench.force) for f in frames) < 2.0  # only inertia


# --- determinism and independence ------------------------------------------------------------------
def test_same_seed_same_series_different_seed_different_noise():
    with table_robot(seed=21) as a, table_robot(seed=21) as b, \
            table_robot(seed=22) as c:
        assert a.cell.specs == b.cell.specs and a.cell.specs != c.cell.specs
        c.cell.specs[0] = a.cell.specs[0]  # same object, so only the noise differs
        series = [_series(_short_task(r)) for r in (a, b, c)]
    assert series[0].shape == series[2].shape
    assert np.array_equal(series[0], series[1])  # bit for bit
    assert not np.allclose(series[0], series[2])
    # different noise, same physics: the signals agree to within the noise
    wrench = slice(14, 20)
    assert np.abs(series[0][:, wrench] - series[2][:, wrench]).mean() < 0.5


def test_two_worlds_in_one_process_do_not_interfere():
    alone = table_robot(seed=31)
    reference = _series(_short_task(alone))
    alone.close()
    with table_robot(seed=31) as a, table_robot(seed=31) as b:
        assert a.world.client_id != b.world.client_id
        # while a runs the task, b is pushed and sent elsewhere, stepped in between a's steps
        b.world.apply_force(b.body_id, panda.HAND_LINK, [0.0, 0.0, 60.0], 0.5)
        b.command_pose(Pose(b.cell.home_pose.position + [0.1, 0.2, -0.2], b.cell.home_pose.orientation))
        step_a = a.step

        def interleaved():
            b.step()
            return step_a()

        a.step = interleaved  # type: ignore[method-assign]
        frames = _short_task(a)
        assert np.array_equal(_series(frames), reference)  # as if b were not there
        assert b.cell.objects == {}  # a's object is in a's world only
        assert np.linalg.norm(b.tcp_pose.position - a.tcp_pose.position) > 0.1
