"""``smach-introspection experiment --task NAME``: the whole offline pipeline of a task,
from nothing, seeded, as resumable phases (``pipeline/phases.py``). The task is a
plug-in (``tasks/plugin.py``, ``task:`` in the config; kitting by default):

1. ``skills``       scripted kinesthetic demonstrations -> one Cartesian DMP per skill
2. ``nominal``      nominal executions of the task (one simulated cell per run)
3. ``anomalous``    executions with injected anomalies, their onsets labelled
4. ``models``       ``train``: features, one model with calibrated detectors per skill,
                    the diagnoser -> the bundle the live system loads
5. ``identification``, ``detection``, ``diagnosis``: the book's offline measurements
6. ``timing``       the online path's cost per sample, against a plain peer
7. ``recovery``     task runs with the recovery manager: the task's accidental
                    anomalies, and its persistent obstacle, which a human teaches the
                    robot past once
8. ``report``       ``summary.json`` and ``report.html`` (redone every time; cheap)

Recordings run on ``jobs`` processes, one run per job; the two recovery experiments
run side by side (each carries its learning from run to run, so each is sequential).
The phases that simulate the task have its name in their fingerprint, except the
default task's (an experiment folder of it from before the task was a setting is kept).
"""
from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any, Callable

import numpy as np

from smach_introspection.storage import atomic_write

from smach_introspection.tasks.plugin import TaskPlugin
from smach_introspection.tasks.registry import DEFAULT_TASK

from .experiment_config import ExperimentConfig
from .phases import Phase, PhaseContext

LOG = logging.getLogger(__name__)
EXPERIMENT_PHASES = ("skills", "nominal", "anomalous", "diagnosis_runs", "models",
                     "identification", "detection", "diagnosis", "timing", "recovery", "report")


def experiment_phases(config: ExperimentConfig, task: TaskPlugin) -> list[Phase]:
    """The phases of ``task``'s experiment with ``config``."""
    from . import experiment_evaluation as evaluation
    from .report import write_report

    c = config

    def of_task(settings: Any) -> Any:
        """A simulating phase's settings, with the task's name unless it is the default."""
        return settings if task.name == DEFAULT_TASK else {"task": task.name, "settings": settings}

    return [
        Phase("skills", lambda ctx: learn_skills(ctx, c, task),
              lambda: of_task([c.section("skills"), c.record.objects])),
        Phase("nominal", lambda ctx: record(ctx, c, task, "nominal"),
              lambda: of_task([c.record.objects, c.section("record")["nominal"]])),
        Phase("anomalous", lambda ctx: record(ctx, c, task, "anomalous"),
              lambda: of_task([c.record.objects, c.section("record")["anomalous"]])),
        Phase("diagnosis_runs", lambda ctx: record(ctx, c, task, "diagnosis"),
              lambda: of_task([c.record.objects, c.section("record")["diagnosis"]])),
        Phase("models", lambda ctx: train_models(ctx, c), lambda: c.section("train"),
              after=("nominal", "anomalous", "diagnosis_runs")),
        Phase("identification", lambda ctx: evaluation.identification(ctx, c),
              lambda: [c.section("evaluate"), c.section("train")], after=("nominal", "anomalous")),
        Phase("detection", lambda ctx: evaluation.detection(ctx, c),
              lambda: [c.section("evaluate"), c.section("train")], after=("nominal", "anomalous")),
        Phase("diagnosis", lambda ctx: evaluation.diagnosis(ctx, c),
              lambda: [c.section("evaluate"), c.section("train")],
              after=("anomalous", "diagnosis_runs")),
        Phase("timing", lambda ctx: evaluation.timing(ctx, c), lambda: c.section("timing"),
              after=("nominal", "models")),
        Phase("recovery", lambda ctx: recovery(ctx, c, task), lambda: of_task(c.section("recovery")),
              after=("models",)),
        Phase("report", lambda ctx: write_report(ctx, c, task), always=True,
              after=EXPERIMENT_PHASES[:-1]),
    ]


# --- 1. skills ---------------------------------------------------------------------------

def learn_skills(ctx: PhaseContext, config: ExperimentConfig, task: TaskPlugin) -> dict[str, Any]:
    """Demonstrate each skill once in a cell of ``skills.seed`` (the scripted paths,
    recorded as the arm followed them), fit its DMP, save it, and measure how well the
    DMP reproduces its demonstration."""
    from smach_introspection.dmp import CartesianDMP
    from smach_introspection.tasks.demonstrations import record_demonstration

    robot, world = task.simulation().make(config.skills.seed, objects=config.record.objects)
    rows = {}
    try:
        for name, demo in task.demonstrations(world).items():
            shown = record_demonstration(robot, demo)
            dmp = CartesianDMP().fit(shown.times, shown.positions, shown.quaternions)
            dmp.save(ctx.folder / f"{name}.json")
            t = shown.times - shown.times[0]
            _, positions, *_ = dmp.rollout(t_end=float(t[-1]), dt=float(np.median(np.diff(t))))
            n = min(len(positions), len(shown.positions))
            error = np.linalg.norm(positions[:n] - shown.positions[:n], axis=1)
            rows[name] = {"duration_s": round(float(t[-1]), 3), "samples": int(len(t)),
                          "path_length_m": round(float(np.sum(np.linalg.norm(
                              np.diff(shown.positions, axis=0), axis=1))), 4),
                          "reproduction_rmse_mm": round(float(np.sqrt(np.mean(error ** 2))) * 1e3, 3)}
    finally:
        robot.close()
    return {"skills": rows}


# --- 2-3. recordings ---------------------------------------------------------------------

def _record_one(job: tuple[str, Path, int, int, int, str, float, bool]) -> dict[str, Any]:
    """One recorded run of the task named first into its own folder (a worker process)."""
    from dataclasses import asdict

    from smach_introspection.tasks.registry import load_task

    from .record import RecordConfig, parse_anomalies, record_task

    name, out, run, seed, objects, anomalies, anomaly_rate, keep_nominal = job
    task = load_task(name)
    labels = () if anomaly_rate == 0 else parse_anomalies(anomalies, task.simulation().anomalies)
    summary, = record_task(task, RecordConfig(out=out, runs=1, seed=seed, first_run=run,
                                              anomalies=labels, objects=objects,
                                              anomaly_rate=anomaly_rate, keep_nominal=keep_nominal))
    return asdict(summary)


def record(ctx: PhaseContext, config: ExperimentConfig, task: TaskPlugin, kind: str) -> dict[str, Any]:
    """``kind`` runs (nominal, anomalous, or diagnosis: their anomalous executions only),
    one per job, merged into one dataset."""
    from .parallel import parallel_map

    batch = getattr(config.record, kind)
    if batch.runs == 0:
        return {"runs": 0, "succeeded": 0, "trials": {}, "anomalies": {}, "sim_time_s": 0.0}
    staging = ctx.folder / "runs"
    jobs = [(config.task, staging / f"run{i:03d}", i, batch.seed + i, config.record.objects,
             batch.anomalies, batch.anomaly_rate, kind != "diagnosis")
            for i in range(batch.runs)]
    summaries = parallel_map(_record_one, jobs, config.jobs, f"record {kind}", unit="run")
    dataset = ctx.folder / "dataset"
    merge_datasets([job[1] for job in jobs], dataset)
    atomic_write(dataset / "runs.json", json.dumps(summaries, indent=1) + "\n")
    shutil.rmtree(staging)
    trials: dict[str, int] = {}
    for s in summaries:
        for k, n in s["trials"].items():
            trials[k] = trials.get(k, 0) + n
    labels: dict[str, int] = {}
    for s in summaries:
        for a in s["anomalies"]:
            labels[a["label"]] = labels.get(a["label"], 0) + 1
    return {"runs": len(summaries), "succeeded": sum(s["outcome"] == "succeeded" for s in summaries),
            "trials": trials, "anomalies": dict(sorted(labels.items())),
            "sim_time_s": round(sum(s["sim_time"] for s in summaries), 1)}


def merge_datasets(parts: list[Path], target: Path) -> None:
    """Move the trials of dataset folders of the same robot and columns into one."""
    from smach_introspection.dataset import Dataset

    info = None
    for part in parts:
        opened = Dataset.open(part)
        if info is None:
            info = opened.info
            atomic_write(target / "dataset.json", info.to_json())
        elif (opened.info.features, opened.info.rate_hz) != (info.features, info.rate_hz):
            raise ValueError(f"{part}: other columns or rate than {parts[0]}")
        for path in sorted((part / "skills").glob("*/*/*")):
            destination = target / path.relative_to(part)
            if destination.exists():
                raise ValueError(f"{destination} is recorded twice (from {part})")
            destination.parent.mkdir(parents=True, exist_ok=True)
            path.rename(destination)


def datasets(ctx: PhaseContext, *kinds: str) -> list[Path]:
    """The datasets the phases ``kinds`` recorded; diagnosis_runs' only if it recorded any."""
    return [ctx.input(kind) / "dataset" for kind in kinds
            if kind != "diagnosis_runs" or (ctx.input(kind) / "dataset").is_dir()]


# --- 4. models ---------------------------------------------------------------------------

def train_models(ctx: PhaseContext, config: ExperimentConfig) -> dict[str, Any]:
    from dataclasses import asdict

    from smach_introspection.introspection.training import TrainConfig, train

    t = config.train
    _, report = train(TrainConfig(
        datasets=tuple(datasets(ctx, "nominal", "anomalous", "diagnosis_runs")),
        out=ctx.folder / "bundle",
        model=t.model, overrides=dict(t.set), window=t.window, channels=t.channels,
        detectors=tuple(t.detectors), diagnoser=t.diagnoser,
        calibration_folds=t.calibration_folds, seed=t.seed, jobs=config.jobs,
        false_alarm=t.false_alarm))
    text = report.format().replace(str(ctx.folder), str(ctx.out / ctx.name))
    atomic_write(ctx.folder / "train_report.txt", text + "\n")
    return {"bundle": "models/bundle", "seconds": round(report.seconds, 1),
            "skills": [asdict(s) for s in report.skills], "level": list(report.level),
            "diagnoser_classes": dict(report.diagnoser_classes),
            "features": len(report.feature_names), "rate_hz": report.rate_hz}


# --- 7. recovery -------------------------------------------------------------------------

def _recovery_one(job: tuple[str, dict[str, Any], Any]) -> dict[str, Any]:
    """One recovery experiment (a worker process); progress lines go to ``queue``."""
    from .recovery_runs import RecoveryRunConfig, run_recovery, save_summary

    kind, settings, queue = job
    config = RecoveryRunConfig(**settings)

    def progress(r):
        if queue is not None:
            queue.put((kind, r.run, r.outcome, len(r.recoveries), r.human_requests))

    summary = run_recovery(config, progress)
    save_summary(summary, Path(settings["store"]).with_suffix(".json"))
    return summary.to_dict()


def recovery(ctx: PhaseContext, config: ExperimentConfig, task: TaskPlugin) -> dict[str, Any]:
    """The accidental and the persistent experiment (the task's accidental labels; its
    persistent one, if it has one), each with its own store: side by side on two
    processes, or one after the other with ``jobs`` 1."""
    r = config.recovery
    kinds = task.simulation().anomalies
    bundle = ctx.input("models") / "bundle"
    plans = {"accidental": (r.accidental, kinds.accidental)}
    if kinds.persistent is not None:
        plans["persistent"] = (r.persistent, (kinds.persistent,))
    jobs = {kind: {"models": bundle, "store": ctx.folder / kind, "runs": batch.runs,
                   "seed": batch.seed, "anomalies": labels,
                   "anomaly_rate": batch.anomaly_rate, "objects": r.objects, "task": config.task}
            for kind, (batch, labels) in plans.items() if batch.runs > 0}
    if not jobs:
        return {}
    if config.jobs == 1:   # one after the other, in this process
        from .parallel import progress_bar

        summaries = {}
        for kind, job in jobs.items():
            with progress_bar(job["runs"], f"recovery {kind}", "run") as bar:
                summaries[kind] = _recovery_one((kind, job, _Ticks(bar)))
    else:
        summaries = _recovery_side_by_side(jobs, config.jobs)
    out = {}
    for kind, summary in summaries.items():
        summary.update(anomaly_outcomes(summary["per_run"]))
        summary["graphs"] = {when: {k: str(Path(v).relative_to(ctx.folder)) for k, v in files.items()}
                             for when, files in summary.get("graphs", {}).items()}
        out[kind] = {k: v for k, v in summary.items() if k not in ("per_run", "config")}
    return out


class _Ticks:
    """A queue's ``put`` that advances a bar (the in-process stand-in for the queue)."""

    def __init__(self, bar) -> None:
        self.bar = bar

    def put(self, item) -> None:
        self.bar.update()


def _recovery_side_by_side(jobs: dict[str, dict[str, Any]], n_jobs: int) -> dict[str, Any]:
    """Each recovery experiment in a process of its own (spawned: pybullet and numba
    state are not fork-safe); their runs reported through a queue to a bar each."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from .parallel import progress_bar, quiet_stdout

    context = multiprocessing.get_context("spawn")
    with context.Manager() as manager:
        queue = manager.Queue()
        bars = {kind: progress_bar(job["runs"], f"recovery {kind}", "run") for kind, job in jobs.items()}
        try:
            with ProcessPoolExecutor(min(n_jobs, len(jobs)), mp_context=context,
                                     initializer=quiet_stdout) as pool:
                futures = {kind: pool.submit(_recovery_one, (kind, job, queue))
                           for kind, job in jobs.items()}
                while not all(f.done() for f in futures.values()) or not queue.empty():
                    try:
                        kind, run, outcome, recoveries, asked = queue.get(timeout=0.5)
                    except Exception:  # queue.Empty through the manager's proxy
                        continue
                    bars[kind].update()
                    LOG.info("recovery %s: run %d %s, %d recoveries, %d human requests",
                             kind, run, outcome, recoveries, asked)
                return {kind: f.result() for kind, f in futures.items()}
        finally:
            for bar in bars.values():
                bar.close()


def anomaly_outcomes(per_run: list[dict[str, Any]]) -> dict[str, Any]:
    """Per injected anomaly: was it recovered from?

    ``anomaly_recovery_rate`` (the book's recovery success rate, 4.4.4: per anomaly): an
    anomaly is recovered when its run completed (every object the human left in the
    box) and no demonstration was asked from its onset up to the next injected
    anomaly's onset (the end of the run for the last one): the robot got over it by
    itself (a reverse execution, or a recovery taught in an earlier run). A
    demonstration before a run's first injected anomaly (a false alarm that kept coming
    back) is attributed to none and counted in ``unattributed_demonstrations``.

    ``anomaly_recovery_rate_strict``: every anomaly of a run with any demonstration
    counts as not recovered, also those recovered from before it."""
    injected = recovered = strict = unattributed = 0
    for run in per_run:
        onsets = sorted(float(a["time"]) for a in run["injected"])
        demonstrations = [float(e["time"]) for e in run["recoveries"]
                          if e["action"] == "demonstrated"]
        injected += len(onsets)
        unattributed += sum(1 for t in demonstrations if not onsets or t < onsets[0])
        if not run["completed"]:
            continue
        strict += 0 if demonstrations else len(onsets)
        ends = onsets[1:] + [float("inf")]
        recovered += sum(1 for start, end in zip(onsets, ends)
                         if not any(start <= t < end for t in demonstrations))
    return {"anomalies_injected": injected, "anomalies_recovered": recovered,
            "anomaly_recovery_rate": recovered / injected if injected else None,
            "anomalies_recovered_strict": strict,
            "anomaly_recovery_rate_strict": strict / injected if injected else None,
            "unattributed_demonstrations": unattributed}


def run_experiment(config: ExperimentConfig, out: Path, until: str | None = None,
                   redo: tuple[str, ...] = (),
                   say: Callable[[str, str], None] | None = None):
    """Run (or resume) the experiment of ``config.task`` into ``out`` (a ``TaskError``,
    a ValueError, for a task that cannot be loaded or simulated)."""
    from smach_introspection.tasks.registry import load_task

    from .phases import PhaseRunner

    task = load_task(config.task)
    task.simulation()   # a task that cannot be simulated is refused before any phase runs
    return PhaseRunner(out, experiment_phases(config, task)).run(until=until, redo=redo, report=say)
