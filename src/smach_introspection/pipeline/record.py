"""Record runs of a task in simulation as a dataset (``docs/dataset-format.md`` layout).

The task is a plug-in (``tasks/plugin.py``): its simulation makes the cell and the
injector, the task learns its skills and builds its machine. Each run is one seed: a
new cell (objects, noise), the skills learned from their scripted demonstrations, then
the task with all sensors on and, if asked, anomalies injected.
Every skill execution becomes one trial of that skill: ``anomalous`` when an anomaly's
onset falls inside it (its label and time go to the trial's JSON), ``nominal``
otherwise, except that an execution without an anomaly that comes after one in the
same run is not written (``after_anomaly`` in the run's trial counts) unless
``keep_after_anomaly``: once an anomaly happened, the cell is no longer the one the
skills were taught in (a dropped object on the table, an obstacle that stays, an
empty hand for the rest of the cycle), so what follows is no evidence of nominal behaviour: such
"nominal" executions can hold drops as deep as collisions. Without ``keep_nominal``
only the anomalous executions are written (``nominal_not_kept``): a recording made for
its anomalies alone, the diagnoser's windows. The CSV columns are the
raw channels (``features.raw.RAW_CHANNELS``), so any feature set can be computed from a
recording later. A ``runs.json`` beside the dataset
lists each run's seed, outcome and injected anomalies.
"""
from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from smach_introspection.dataset import Anomaly, DatasetInfo, DatasetWriter, Kind
from smach_introspection.features.raw import RAW_CHANNELS
from smach_introspection.storage import atomic_write
from smach_introspection.tasks.plugin import AnomalyKinds, TaskPlugin

from .recorder import RecordingRobot, Segment

LOG = logging.getLogger(__name__)

#: the words users write (``--anomalies``, the experiment YAML's ``anomalies``): every
#: label of the task (or what the command draws at random), its accidental labels, none
RANDOM = "random"
ACCIDENTAL = "accidental"
NONE = "none"


def parse_anomalies(text: str, kinds: AnomalyKinds,
                    random: Sequence[str] | None = None) -> tuple[str, ...]:
    """The labels anomalies are drawn from (per skill execution, at the anomaly rate):
    ``none`` → (); ``random`` → ``random`` (default: every label of the task,
    ``kinds.labels``, the persistent one drawn like the others); ``accidental`` → the
    task's accidental labels; else a comma list of the task's labels."""
    text = text.strip()
    if text == NONE:
        return ()
    if text == RANDOM:
        return tuple(kinds.labels if random is None else random)
    if text == ACCIDENTAL:
        return kinds.accidental
    labels = tuple(label.strip() for label in text.split(",") if label.strip())
    unknown = [label for label in labels if label not in kinds.labels]
    if unknown or not labels:
        raise ValueError(f"unknown anomaly labels {unknown or [text]}; use {NONE}, {RANDOM}, "
                         f"{ACCIDENTAL} or a comma-separated list of {', '.join(kinds.labels)}")
    return labels


@dataclass(frozen=True)
class RecordConfig:
    out: Path
    runs: int = 1
    seed: int = 0
    anomalies: tuple[str, ...] = ()  # the labels drawn from (parse_anomalies); () none
    objects: int = 6
    anomaly_rate: float = 0.15  # probability of an anomaly per skill execution, when anomalies are on
    #: Each run scales each skill's duration by a factor drawn in 1 ± this, so that
    #: nominal executions differ in speed too (as a person's tempo would).
    speed_variation: float = 0.15
    #: Write the executions that follow an anomaly in a run as nominal (see above).
    keep_after_anomaly: bool = False
    #: Write the nominal executions at all. A run's nominal executions come before its
    #: first anomaly, so mostly the first object's: many runs of them skew the skill
    #: models toward that object's paths (and then flag the moves to the other
    #: objects). Off for more diagnosis windows alone.
    keep_nominal: bool = True
    #: Index of the first run (run i uses seed + i and is named run<first_run + i>): a
    #: recording split over processes names its runs as one recording would.
    first_run: int = 0

    def __post_init__(self) -> None:
        if self.runs < 1 or self.objects < 1:
            raise ValueError("runs and objects must be at least 1")
        if self.first_run < 0:
            raise ValueError("first_run must be >= 0")
        if not 0.0 <= self.anomaly_rate <= 1.0:
            raise ValueError("anomaly_rate must be in [0, 1]")
        if not 0.0 <= self.speed_variation < 0.5:
            raise ValueError("speed_variation must be in [0, 0.5)")
        if not self.keep_nominal and (not self.anomalies or self.anomaly_rate == 0.0):
            raise ValueError("without the nominal executions and with no anomalies there is "
                             "nothing to record")


@dataclass
class RunSummary:
    run: int
    seed: int
    outcome: str
    sim_time: float
    trials: dict[str, int] = field(default_factory=dict)  # kind -> count
    anomalies: list[dict] = field(default_factory=list)
    durations: dict[str, float] = field(default_factory=dict)  # this run's skill durations (s)


def label_segments(
    segments: Sequence[Segment], anomalies: Sequence[tuple[str, float]]
) -> list[tuple[Segment, list[Anomaly]]]:
    """Pair each skill execution with the anomalies whose onset lies inside it."""
    paired = []
    for segment in segments:
        inside = [Anomaly(label, time) for label, time in anomalies if segment.start <= time <= segment.end]
        paired.append((segment, inside))
    return paired


def dataset_info(task: TaskPlugin, rate_hz: float) -> DatasetInfo:
    """What a recording of ``task`` in the simulated cell says about itself."""
    return DatasetInfo(name=f"smach-introspection-sim-{task.name}", rate_hz=round(rate_hz, 6),
                       features=RAW_CHANNELS,
                       robot="simulated Franka Panda (pybullet), wrist F/T, 2x4x7 tactile",
                       source=f"smach-introspection record --task {task.name}")


def record_task(task: TaskPlugin, config: RecordConfig) -> list[RunSummary]:
    """Record ``config.runs`` runs of ``task`` (one seed each) into ``config.out``."""
    # simulation() imports pybullet and the cell: heavy, and the CLI's --help must be fast
    sim = task.simulation()
    summaries: list[RunSummary] = []
    writer: DatasetWriter | None = None
    for i in range(config.runs):
        run, seed = config.first_run + i, config.seed + i
        robot, world = sim.make(seed, objects=config.objects)
        try:
            if writer is None:
                writer = DatasetWriter(config.out, dataset_info(task, 1.0 / robot.control_period))
            skills = task.learn_skills(robot, world)
            tempo = run_tempo(task, config, seed)
            recording = RecordingRobot(robot)
            injector = (sim.injector(robot, world, seed, config.anomalies, config.anomaly_rate,
                                     durations=tempo) if config.anomalies else None)
            start = robot.now()
            outcome = task.build(recording, world, skills, tempo).execute()
            truth = [(a.label, a.time) for a in injector.log] if injector is not None else []
            summary = RunSummary(run, seed, outcome, robot.now() - start,
                                 anomalies=[{"label": label, "time": time} for label, time in truth],
                                 durations=dict(tempo))
            first = min((time for _, time in truth), default=float("inf"))
            for segment, found in label_segments(recording.log.segments(), truth):
                kind: Kind = "anomalous" if found else "nominal"
                if not found and segment.start > first and not config.keep_after_anomaly:
                    summary.trials["after_anomaly"] = summary.trials.get("after_anomaly", 0) + 1
                    continue
                if not found and not config.keep_nominal:
                    summary.trials["nominal_not_kept"] = summary.trials.get("nominal_not_kept", 0) + 1
                    continue
                name = f"run{run:03d}_seed{seed}_{segment.skill}{segment.index}"
                writer.write(segment.skill, kind, name, segment.times, segment.values, found)
                summary.trials[kind] = summary.trials.get(kind, 0) + 1
        finally:
            robot.close()
        summaries.append(summary)
        LOG.info("run %d (seed %d): %s, %s", run, seed, summary.outcome, summary.trials)
        atomic_write(Path(config.out) / "runs.json", json.dumps([asdict(s) for s in summaries], indent=1))
    return summaries


def run_tempo(task: TaskPlugin, config: RecordConfig, seed: int) -> dict[str, float]:
    """This run's skill durations: the task's nominal ones, each scaled by its own random
    factor (stream ``[seed, 2]``, one draw per skill in the order of ``task.durations``)."""
    rng = np.random.default_rng([seed, 2])
    v = config.speed_variation
    return {skill: d * float(rng.uniform(1 - v, 1 + v)) for skill, d in task.durations.items()}
