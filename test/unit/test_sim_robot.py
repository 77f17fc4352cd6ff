"""SimRobot as a Robot: reaching, path following, reachability of the cell, bad input."""
from __future__ import annotations

import logging
import math
from types import SimpleNamespace

import numpy as np
import pytest

from smach_introspection.robot.interface import TACTILE_SHAPE, Pose, Robot, SensorFrame
from smach_introspection.robot.sim import SimConfig, SimRobot, motion
from smach_introspection.robot.sim.kinematics import rotation_angle
from smach_introspection.robot.sim.transforms import TOP_DOWN, matrix_to_quat, quat_to_matrix, rot_z, top_down_quat
from table_scene import table_robot


@pytest.fixture(scope="module")
def robot():
    with table_robot(seed=11) as r:
        yield r


def _errors(robot: SimRobot, target: Pose) -> tuple[float, float]:
    pose = robot.read().pose  # measured, with sensor noise
    position = float(np.linalg.norm(pose.position - target.position))
    angle = rotation_angle(quat_to_matrix(pose.orientation), quat_to_matrix(target.orientation))
    return position, math.degrees(angle)


def test_the_package_quick_start_runs():
    from smach_introspection.robot import sim

    block = sim.__doc__.split("Quick start::")[1].split("``motion.move_linear``")[0]
    namespace: dict = {}
    exec("\n".join(line[4:] for line in block.splitlines()), namespace)  # our own docstring
    robot = namespace["robot"]
    assert len(namespace["frames"]) == 200 and namespace["frame"].time == robot.now()
    robot.close()


def test_is_a_robot_with_a_clock_and_frames(robot: SimRobot):
    assert isinstance(robot, Robot)
    assert robot.control_period == pytest.approx(0.01)
    t0 = robot.now()
    frame = robot.step()
    assert isinstance(frame, SensorFrame)
    assert robot.now() == pytest.approx(t0 + 0.01) and frame.time == robot.now()
    assert robot.read() is frame
    assert frame.tactile_left.shape == frame.tactile_right.shape == TACTILE_SHAPE
    assert frame.joint_positions.shape == frame.joint_velocities.shape == frame.joint_efforts.shape == (7,)
    robot.set_active_skill("approach")
    assert robot.step().skill == "approach"
    robot.set_active_skill("")
    assert robot.step().skill == ""


def test_starts_at_home_tared(robot: SimRobot):
    home = robot.cell.home_pose
    frames = [robot.step() for _ in range(20)]
    assert np.linalg.norm(frames[-1].pose.position - home.position) < 1e-3
    forces = np.array([f.wrench.force for f in frames])
    assert np.all(np.abs(forces.mean(axis=0)) < 0.15)  # tared: only noise left


@pytest.mark.parametrize("offset, yaw, tilt", [
    ((0.15, -0.25, -0.25), 0.0, 0.0),
    ((0.25, 0.20, -0.30), math.pi / 4, 0.0),
    ((0.05, 0.0, 0.05), -math.pi / 3, 0.35),
])
def test_reaches_commanded_poses(robot: SimRobot, offset, yaw, tilt):
    home = robot.cell.home_pose
    tilt_matrix = np.array([[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]])
    target = Pose(home.position + np.array(offset), matrix_to_quat(rot_z(yaw) @ TOP_DOWN @ tilt_matrix))
    motion.move_linear(robot, target, 2.0)
    motion.wait(robot, 0.3)
    position, degrees = _errors(robot, target)
    assert position < 0.005 and degrees < 2.0
    motion.move_linear(robot, home, 2.0)
    motion.wait(robot, 0.2)
    assert _errors(robot, home)[0] < 0.005


def test_follows_a_streamed_straight_line(robot: SimRobot):
    start = robot.cell.home_pose
    motion.move_linear(robot, start, 0.5)
    end = Pose(start.position + np.array([0.2, -0.3, -0.2]), start.orientation)
    frames = motion.move_linear(robot, end, 2.0)  # up to ~0.35 m/s
    axis = (end.position - start.position) / np.linalg.norm(end.position - start.position)
    deviations, lags = [], []
    for frame in frames:
        rel = frame.pose.position - start.position
        deviations.append(np.linalg.norm(rel - axis * (rel @ axis)))
    assert max(deviations) < 0.003  # stays on the line
    # and keeps up with the stream: the measured pose is close to the commanded one
    for i in range(0, len(frames), 10):
        s, _ = motion.min_jerk((i + 1) / len(frames))
        lags.append(np.linalg.norm(frames[i].pose.position - (start.position + (end.position - start.position) * s)))
    assert max(lags) < 0.01
    motion.wait(robot, 0.2)
    assert _errors(robot, end)[0] < 0.005
    assert robot.stats.speed_limited == 0 and robot.stats.unreachable == 0
    motion.move_linear(robot, start, 1.5)


def test_the_scene_spots_are_reachable_from_home(robot: SimRobot):
    cell, scene = robot.cell, robot.cell.scene
    spec = cell.specs[0]
    misses = []
    for place in (cell.grasp_pose(scene.pick_pose, spec), scene.drop_pose(spec)):
        motion.move_linear(robot, cell.home_pose, 1.0)
        above = motion.offset(place, 0.25)
        for target in (above, place):
            motion.move_linear(robot, target, 1.2)
            motion.wait(robot, 0.2)
            position, degrees = _errors(robot, target)
            if position > 0.005 or degrees > 2.0:
                misses.append((target, position, degrees))
        motion.move_linear(robot, above, 0.8)
    assert misses == []
    assert robot.stats.unreachable == 0
    motion.move_linear(robot, cell.home_pose, 1.5)


def test_hold_keeps_the_pose(robot: SimRobot):
    target = motion.offset(robot.cell.home_pose, -0.1)
    motion.move_linear(robot, target, 1.0)
    robot.hold()
    held = robot.tcp_pose.position
    motion.wait(robot, 0.5)
    assert np.linalg.norm(robot.tcp_pose.position - held) < 5e-4
    motion.move_linear(robot, robot.cell.home_pose, 1.0)


# --- bad input -------------------------------------------------------------------------------
@pytest.fixture
def fresh():
    with SimRobot(SimConfig(seed=3)) as r:
        yield r


def test_non_finite_or_malformed_poses_are_refused(fresh: SimRobot, caplog):
    home = fresh.cell.home_pose
    with pytest.raises(ValueError):
        Pose([np.nan, 0.0, 0.3])  # the value type refuses it already
    duck = SimpleNamespace(position=np.array([0.4, np.nan, 0.3]), orientation=home.orientation)
    mutated = Pose(home.position, home.orientation)
    mutated.position[2] = np.inf  # numpy arrays inside a frozen dataclass are still mutable
    wrong = SimpleNamespace(position=[0.4, 0.0], orientation=[0, 0, 0, 1])
    zero_quat = SimpleNamespace(position=[0.4, 0.0, 0.3], orientation=[0, 0, 0, 0])
    with caplog.at_level(logging.WARNING):
        for bad in (duck, mutated, wrong, zero_quat, "home"):
            with pytest.raises(ValueError, match="command_pose"):
                fresh.command_pose(bad)  # type: ignore[arg-type]
    assert fresh.stats.rejected == 5
    assert "refused set-point" in caplog.text
    before = fresh.tcp_pose.position
    frames = motion.wait(fresh, 0.3)  # the last good command (none: hold) still runs
    assert np.linalg.norm(fresh.tcp_pose.position - before) < 1e-3
    assert all(np.isfinite(f.wrench.force).all() for f in frames)


def test_out_of_reach_target_is_approached_counted_and_logged(fresh: SimRobot, caplog):
    home = fresh.cell.home_pose
    far = Pose([1.6, 0.0, 0.4], home.orientation)
    with caplog.at_level(logging.WARNING):
        fresh.command_pose(far)
        frames = motion.wait(fresh, 2.0)
    assert fresh.stats.unreachable > 0
    assert fresh.stats.speed_limited > 0  # the 1.3 m jump was taken at the speed limit
    assert "out of reach" in caplog.text and "approaching it" in caplog.text
    assert caplog.text.count("out of reach") == 1  # logged once, counted every period
    reached = frames[-1].pose.position
    assert np.all(np.isfinite(reached)) and 0.7 < reached[0] < 1.0  # stretched towards it
    assert np.abs(frames[-1].joint_velocities).max() < 0.05  # came to rest, no explosion
    # and comes back when given a reachable target again
    motion.move_linear(fresh, home, 2.0)
    motion.wait(fresh, 0.3)
    assert _errors(fresh, home)[0] < 0.005


def test_far_jump_is_taken_at_the_speed_limit(fresh: SimRobot):
    home = fresh.cell.home_pose
    target = Pose(home.position + np.array([0.0, 0.3, -0.2]), top_down_quat(math.pi / 2))
    fresh.command_pose(target)
    frames = motion.wait(fresh, 1.5)
    speeds = [np.linalg.norm(f.twist.linear) for f in frames]
    assert max(speeds) < fresh.config.max_linear_speed * 1.3
    assert fresh.stats.speed_limited > 0 and fresh.stats.unreachable == 0
    assert _errors(fresh, target)[0] < 0.005 and _errors(fresh, target)[1] < 2.0


def test_bad_gripper_force_is_refused(fresh: SimRobot):
    for bad in (-1.0, 0.0, float("nan"), "strong"):
        with pytest.raises(ValueError):
            fresh.close_gripper(bad)  # type: ignore[arg-type]
    fresh.close_gripper(500.0)  # above the hand's limit: clamped, not refused
    assert fresh._gripper_force == fresh.config.gripper_max_force


def test_a_set_point_a_few_periods_away_is_limited_without_a_warning(fresh: SimRobot, caplog):
    here = fresh.tcp_pose
    near = Pose(here.position + np.array([0.0, 0.0, 0.02]), here.orientation)   # 2 periods' travel
    with caplog.at_level(logging.DEBUG, logger="smach_introspection.robot.sim.robot"):
        fresh.command_pose(near)
        motion.wait(fresh, 0.2)
    assert fresh.stats.speed_limited > 0
    jumps = [r for r in caplog.records if "approaching it" in r.getMessage()]
    assert jumps and all(r.levelno == logging.DEBUG for r in jumps)
