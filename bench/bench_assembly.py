"""The peg-in-hole task's physics, measured over seeds: does the nominal run put the peg
in the hole every time, how long it takes, the wrist force and tactile sums in the
contact skills (extract, insert) against free motion, and for each anomaly whether it
happens and how its peak signals differ from the nominal run of the same seed.

    .venv/bin/python bench/bench_assembly.py [--seeds 10] [--first 0]

Each run learns its skills from the seed's scene (not timed in "wall"), then runs the
task once; anomalies are planned through the task's injector (the generic
``AnomalyInjector`` with the task's profile) in a fixed skill at a fixed time
(``PLANS``), their parameters drawn per seed; the cable is laid before the run. Every
number printed is measured.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from smach_introspection.robot.sim.anomalies import AnomalyInjector, Planned  # noqa: E402
from smach_introspection.tasks.assembly import CONTACT_SKILLS  # noqa: E402
from smach_introspection.tasks.assembly.measure import RunResult, run_assembly  # noqa: E402


def planned(label: str, skill: str, at: float) -> Callable[[], Sequence[Planned]]:
    return lambda: [Planned(label, skill, at=at)]


def lay_cable(injector: AnomalyInjector) -> None:
    injector.raise_obstacle()


#: label -> (the skill whose signals show it, a plan maker, what is done before the run)
PLANS: dict[str, tuple[str, Callable[[], Sequence[Planned]] | None, Callable[[AnomalyInjector], None] | None]] = {
    "human_collision": ("pre_grasp", planned("human_collision", "pre_grasp", 0.5), None),
    "human_collision_with_object": ("transfer", planned("human_collision_with_object", "transfer", 1.2), None),
    "tool_collision": ("pre_grasp", planned("tool_collision", "pre_grasp", 0.6), None),
    "peg_slip": ("transfer", planned("peg_slip", "transfer", 1.2), None),
    "no_object": ("grasp", planned("no_object", "pre_grasp", 0.5), None),
    "jam": ("insert", planned("jam", "transfer", 0.5), None),
    "cable_across": ("transfer", None, lay_cable),
}
FREE = ("home", "pre_grasp", "transfer", "align", "retract")


def stats(values: list[float]) -> str:
    a = np.asarray(values)
    return f"{a.mean():7.2f} ± {a.std():5.2f} (min {a.min():6.2f}, max {a.max():6.2f})"


def signal_peaks(run: RunResult, skill: str) -> tuple[float, float, float]:
    """Peak |F| (N), the lowest tactile sum (N) and the peak external torque (N m) of
    ``skill``'s first execution (its execution with the anomaly)."""
    e = run.skill(skill)
    return e.peak_force, float(e.tactile.min()), float(e.external_torque.max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first", type=int, default=0)
    args = parser.parse_args()
    seeds = list(range(args.first, args.first + args.seeds))

    nominal = {seed: run_assembly(seed) for seed in seeds}
    runs = list(nominal.values())
    print(f"nominal: {sum(r.inserted for r in runs)}/{len(runs)} pegs in the hole, outcomes "
          f"{sorted({r.outcome for r in runs})}")
    print(f"  sim time per run   {stats([r.sim_time for r in runs])} s")
    print(f"  wall time per run  {stats([r.wall_time for r in runs])} s  (learning the skills: "
          f"{stats([r.learn_wall_time for r in runs])} s)")
    print(f"  real-time factor   {stats([r.sim_time / r.wall_time for r in runs])}")
    print("  per skill (first execution): |F| mean, |F| max (N), tactile sum mean (N)")
    for skill in ("home", "pre_grasp", "grasp", "extract", "transfer", "align", "insert", "retract"):
        e = [r.skill(skill) for r in runs]
        tag = "contact" if skill in CONTACT_SKILLS else ""
        print(f"    {skill:9s} {tag:7s} mean {stats([x.mean_force for x in e])}  max {stats([x.peak_force for x in e])}"
              f"  tactile {stats([float(x.tactile.mean()) for x in e])}")
    free = [float(np.mean(np.concatenate([r.skill(s).force for s in FREE]))) for r in runs]
    print(f"  free motion |F| mean {stats(free)} N")

    print("\nanomalies (peaks in the skill that shows them; nominal of the same seeds in brackets)")
    for label, (skill, plan, setup) in PLANS.items():
        done = [run_assembly(seed, plan, setup=setup) for seed in seeds]
        happened = [r for r in done if any(h.label == label for h in r.anomalies)]
        peaks = np.array([signal_peaks(r, skill) for r in done])
        base = np.array([signal_peaks(nominal[r.seed], skill) for r in done])
        print(f"  {label:27s} happened {len(happened)}/{len(done)}, peg in the hole {sum(r.inserted for r in done)}"
              f"/{len(done)}, outcomes {sorted({r.outcome for r in done})}, in skills "
              f"{sorted({h.skill for r in done for h in r.anomalies if h.label == label})}")
        print(f"    {skill}: |F| max {stats(list(peaks[:, 0]))}  [{stats(list(base[:, 0]))}]")
        print(f"    {skill}: tactile min {stats(list(peaks[:, 1]))}  [{stats(list(base[:, 1]))}]")
        print(f"    {skill}: ext. torque max {stats(list(peaks[:, 2]))}  [{stats(list(base[:, 2]))}]")
        skipped = [reason for r in done for _, reason in r.skipped]
        if skipped:
            print(f"    skipped: {skipped}")


if __name__ == "__main__":
    main()
