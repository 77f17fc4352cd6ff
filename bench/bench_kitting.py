"""Nominal kitting on the simulated cell: success over seeds, and speed on one core.

    .venv/bin/python bench/bench_kitting.py                 # 3 seeds, speed on one core
    .venv/bin/python bench/bench_kitting.py --seeds 40 --jobs 2   # the success criterion

For each seed: learn the seven skills (one scripted demonstration each, not timed), run the
task with all sensors on, and check where the objects ended up (ground truth: each within
1 cm of its slot, standing in the box). Speed is sim-time / wall-time of the task run,
beside a peer measured in the same process right after it: the same world stepping the
same physics for the same simulated time with no control, sensors or task. Every figure
printed is measured in this run.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from smach_introspection.tasks.kitting.plugin import KittingTask  # noqa: E402
from smach_introspection.tasks.kitting import build_kitting_task  # noqa: E402
from smach_introspection.tasks.kitting.sim import KittingSimulation  # noqa: E402


def run_seed(seed: int) -> dict:
    import logging

    logging.getLogger("smach_introspection").setLevel(logging.ERROR)
    robot, human = KittingSimulation().make(seed)
    try:
        skills = KittingTask().learn_skills(robot, human)
        task = build_kitting_task(robot, human, skills)
        sim0, wall0 = robot.now(), time.perf_counter()
        outcome = task.execute()
        wall = time.perf_counter() - wall0
        sim = robot.now() - sim0
        slots = robot.cell.scene.slot_poses
        errors = []
        for index, body in enumerate(human.placed.values()):
            p = robot.cell.object_pose(body).position
            errors.append(float(np.linalg.norm(p[:2] - slots[index].position[:2])) if p[2] < 0.1 else np.inf)
        packed = sum(e < 0.01 for e in errors)
        # the peer: bare physics for the same simulated time, same world and solver
        steps = int(round(sim / robot.world.config.physics_dt))
        client = robot.world.client
        peer0 = time.perf_counter()
        for _ in range(steps):
            client.stepSimulation()
        peer = time.perf_counter() - peer0
    finally:
        robot.close()
    return {"seed": seed, "outcome": outcome, "packed": packed, "objects": len(human.specs),
            "max_error_mm": 1000 * max(errors) if errors else float("nan"),
            "sim": sim, "wall": wall, "peer_wall": peer}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds (0..N-1)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel runs (1: pinned to one core)")
    args = parser.parse_args()
    if args.jobs == 1 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    if args.jobs == 1:
        results = [run_seed(s) for s in range(args.seeds)]
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=args.jobs)(delayed(run_seed)(s) for s in range(args.seeds))
    print(f"{'seed':>4} {'outcome':>9} {'packed':>7} {'max err':>8} {'sim/wall':>9} {'peer':>7} {'ratio':>6}")
    for r in results:
        print(f"{r['seed']:>4} {r['outcome']:>9} {r['packed']:>4}/{r['objects']} {r['max_error_mm']:>6.1f}mm "
              f"{r['sim'] / r['wall']:>8.1f}x {r['sim'] / r['peer_wall']:>6.1f}x "
              f"{r['peer_wall'] / r['wall']:>6.2f}")
    complete = [r for r in results if r["outcome"] == "succeeded" and r["packed"] == r["objects"]]
    speed = np.array([r["sim"] / r["wall"] for r in results])
    print(f"complete kitting runs: {len(complete)}/{len(results)} = {100 * len(complete) / len(results):.1f} %")
    where = "one core" if args.jobs == 1 else f"{args.jobs} parallel jobs"
    print(f"sim-time/wall-time ({where}): median {np.median(speed):.1f}x, min {speed.min():.1f}x; "
          f"bare physics peer median {np.median([r['sim'] / r['peer_wall'] for r in results]):.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
