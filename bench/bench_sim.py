"""Speed of the simulated cell: sim-time / wall-time of a pick-and-place on one core.

    .venv/bin/python bench/bench_sim.py [--repeats N] [--seed S] [--profile]

(a) the full ``SimRobot`` loop: IK, joint servos, all sensors and a ``SensorFrame`` per
    control period;
(b) a bare peer measured in the same run: a second world with the same cell and object,
    stepping the same physics (same substeps, same solver) and replaying (a)'s joint
    and finger servo targets, with no IK, no sensors and no frames.

Both are timed on the same motion (home, pick the seed's first object, place it in slot 0,
home: ~10 s of sim time); the figures printed are measured, never assumed. (a) includes
the scripted motion's own cost and the recorder's (a few us per servo call).
``--profile`` prints the top of a cProfile of (a) (and slows that run).
"""
from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import time
from pathlib import Path

import numpy as np
import pybullet

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from smach_introspection.robot.sim import SimCell, SimConfig, SimRobot, SimWorld  # noqa: E402
from smach_introspection.robot.sim import motion, panda  # noqa: E402
from smach_introspection.tasks.kitting.scene import KittingScene  # noqa: E402


class _Recorder:
    """Records, per physics step of (a), the servo commands sent before it, for (b)."""

    def __init__(self) -> None:
        self.steps: list[list[tuple[list[int], int, dict]]] = []
        self._pending: list[tuple[list[int], int, dict]] = []
        self.physics_wall = 0.0  # s of wall time inside stepSimulation during (a)

    def attach(self, robot: SimRobot) -> None:
        arm, fingers, step = robot._set_arm, robot._set_fingers, robot.world._step_simulation

        def set_arm(**kw: object) -> None:
            self._pending.append((list(panda.ARM_JOINTS), pybullet.POSITION_CONTROL, kw))
            arm(**kw)

        def set_fingers(**kw: object) -> None:
            self._pending.append((list(panda.FINGER_JOINTS), pybullet.VELOCITY_CONTROL, kw))
            fingers(**kw)

        def step_simulation() -> None:
            self.steps.append(self._pending)
            self._pending = []
            t0 = time.perf_counter()
            step()
            self.physics_wall += time.perf_counter() - t0

        robot._set_arm, robot._set_fingers = set_arm, set_fingers  # type: ignore[method-assign]
        robot.world._step_simulation = step_simulation  # type: ignore[method-assign]


def _run_full(config: SimConfig, record: _Recorder | None, profile: bool) -> tuple[float, float, int]:
    robot = SimRobot(config, scene=KittingScene())
    cell, scene = robot.cell, robot.cell.scene
    spec = scene.specs[0]
    body = cell.spawn_object(spec, scene.collection_pose)
    if record is not None:
        record.attach(robot)
    grasp = cell.grasp_pose(scene.collection_pose, spec)
    place = scene.place_pose(0, spec)
    profiler = cProfile.Profile() if profile else None
    sim0, wall0 = robot.now(), time.perf_counter()
    if profiler:
        profiler.enable()
    log = motion.pick_and_place(robot, grasp, place, home=cell.home_pose)
    if profiler:
        profiler.disable()
    wall = time.perf_counter() - wall0
    sim = robot.now() - sim0
    placed = cell.object_pose(body).position
    robot.close()
    if profiler:
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(18)
        print(out.getvalue())
    in_box = abs(placed[0] - place.position[0]) < 0.03 and abs(placed[1] - place.position[1]) < 0.03
    return sim, wall, len(log.frames) if in_box else -len(log.frames)


def _run_bare(config: SimConfig, record: _Recorder) -> tuple[float, float]:
    """The same physics with the recorded servo targets and nothing else."""
    world = SimWorld(config)
    cell = SimCell(world, KittingScene())
    cell.spawn_object(cell.specs[0], cell.scene.collection_pose)
    cid, robot = world.client_id, cell.robot_id
    set_motors = pybullet.setJointMotorControlArray
    step = world._step_simulation
    wall0 = time.perf_counter()
    for commands in record.steps:
        for joints, mode, kw in commands:
            set_motors(robot, joints, mode, physicsClientId=cid, **kw)
        step()
    wall = time.perf_counter() - wall0
    sim = len(record.steps) * config.physics_dt
    world.close()
    return sim, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--physics-hz", type=float, default=None,
                        help="override SimConfig.physics_dt (default: config/sim.yaml's)")
    parser.add_argument("--iterations", type=int, default=None, help="override solver_iterations")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    overrides: dict = {"seed": args.seed}
    if args.physics_hz:
        overrides["physics_dt"] = 1.0 / args.physics_hz
    if args.iterations:
        overrides["solver_iterations"] = args.iterations
    config = SimConfig.from_yaml(**overrides)
    print(f"physics {1 / config.physics_dt:.0f} Hz ({config.substeps} steps per control period), "
          f"control/sensors {1 / config.control_period:.0f} Hz, solver iterations "
          f"{config.solver_iterations}, one core (pid {os.getpid()})")
    full, bare, physics_share = [], [], []
    for repeat in range(args.repeats):
        record = _Recorder()
        sim_a, wall_a, frames = _run_full(config, record, args.profile and repeat == 0)
        sim_b, wall_b = _run_bare(config, record)
        if frames < 0:
            print(f"  run {repeat}: the object did not end up in its slot (the figures still count)")
        full.append(sim_a / wall_a)
        bare.append(sim_b / wall_b)
        physics_share.append(record.physics_wall / wall_a)
        print(f"  run {repeat}: (a) full loop {sim_a:.2f} s sim in {wall_a:.3f} s wall = "
              f"{sim_a / wall_a:.1f}x real time ({abs(frames)} frames, "
              f"{100 * record.physics_wall / wall_a:.0f} % of it in stepSimulation); "
              f"(b) bare physics {sim_b:.2f} s sim in {wall_b:.3f} s wall = {sim_b / wall_b:.1f}x")
    a, b = float(np.median(full)), float(np.median(bare))
    period = config.control_period
    print(f"median over {args.repeats}: (a) full loop {a:.1f}x real time, (b) bare physics {b:.1f}x; "
          f"overhead ratio (a)/(b) = {a / b:.2f}: per {period * 1e3:.0f} ms control period the "
          f"full loop takes {period / a * 1e6:.0f} us of wall time, the bare physics "
          f"{period / b * 1e6:.0f} us")


if __name__ == "__main__":
    main()
