"""``evaluate recovery``: run a task N times in simulation with anomalies, the
introspection container around every skill and the recovery manager in charge, the
learning carried from run to run (one store), as a user's robot would.

The task is a plug-in (``tasks/plugin.py``); its simulation makes each run's cell
(seed + i), the injector and the simulated human as the teacher. Anomalies are drawn
per skill execution (``anomaly_rate``) from the given labels; the task's persistent
label among them (``anomalies.persistent``) puts its obstacle in place in every run,
where it stays. Each run goes through the task's episode (as under the task runner
node): its start, its re-entry hook and its end, whose record (``RunResult.end``; in
kitting what was placed, taken back and handed again) says whether the run completed.
The summary says how many runs did, how often the human was needed, how the runs after
the last human request went, the recoveries attempted and succeeded per label, and the
learned reverse distribution. The task graph is drawn into the store before the first
run and after the last (``graph_before``/``graph_after`` .dot and .png).
"""
from __future__ import annotations

import json
import logging
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from smach_introspection.storage import atomic_write
from smach_introspection.tasks.registry import DEFAULT_TASK

LOG = logging.getLogger(__name__)
#: the detectors that flag in the live container: the best of ``evaluate detection``
LIVE_DETECTORS = ("gradient", "level.gradient", "level.end_state")
#: s before a recovery decision in which a contact with the persistent obstacle makes
#: it a recovery from that obstacle (the flag comes within a period of the contact, the
#: decision after the diagnosis window of 0.2 s)
CONTACT_WINDOW = 0.5


@dataclass(frozen=True)
class RecoveryRunConfig:
    models: Path
    store: Path
    runs: int = 50
    seed: int = 0
    #: the labels drawn (the task's persistent one: its obstacle in every run); None:
    #: the task's accidental labels
    anomalies: tuple[str, ...] | None = None
    anomaly_rate: float = 0.3
    objects: int = 4
    detectors: tuple[str, ...] = LIVE_DETECTORS
    #: the task: a registered name or ``module:attr`` (``tasks/registry.py``)
    task: str = DEFAULT_TASK

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs must be >= 1, got {self.runs}")
        if not 0.0 <= self.anomaly_rate <= 1.0:
            raise ValueError(f"anomaly_rate must be in [0, 1], got {self.anomaly_rate}")
        if self.objects < 1:
            raise ValueError(f"objects must be >= 1, got {self.objects}")


@dataclass
class RunResult:
    """One run: what happened and how it ended. ``end`` is the episode's end record
    (``dataclasses.asdict`` of what ``Episode.finish`` returned: ``completed`` and the
    task's own fields, e.g. kitting's ``placed``)."""

    run: int
    seed: int
    outcome: str
    sim_time: float
    injected: list[dict[str, Any]] = field(default_factory=list)  # label, onset, skill
    recoveries: list[dict[str, Any]] = field(default_factory=list)
    human_requests: int = 0
    completed: bool = False  # as the task's episode says
    end: dict[str, Any] = field(default_factory=dict)


@dataclass
class RecoverySummary:
    """What ``evaluate recovery`` reports (:meth:`to_dict`: its ``summary.json``, which the
    experiment's report reads by these names)."""

    completion_rate: float
    #: a task whose episode counts ``placed`` objects (kitting): objects in the box over
    #: objects handed over (a run can finish with fewer: an object that slipped out of
    #: reach, or that the human took away); None for other tasks
    placed_rate: float | None
    human_requests: int
    #: the runs after the last one that asked the human
    unaided_rate_after_learning: float | None
    runs_after_learning: int
    #: the runs after the first that needed a demonstration: completed with nobody asked
    unaided_after_demonstration_rate: float | None
    runs_after_demonstration: int
    #: ... completed without another demonstration (the persistent anomaly passed with
    #: what was taught; the human may still have been asked where to resume after
    #: another anomaly)
    no_demonstration_after_demonstration_rate: float | None
    #: ... completed, with every recovery from a contact with the persistent obstacle
    #: made without the human (None without the persistent anomaly)
    obstacle_unaided_after_demonstration_rate: float | None
    runs: int
    recoveries: dict[str, dict[str, int]]   # label -> attempted, succeeded
    reverse_distribution: list[dict[str, Any]]
    taught: list[str]
    config: dict[str, Any]
    elapsed_s: float
    per_run: list[RunResult]
    #: the task graph before the first run and after the last: files by format
    graphs: dict[str, dict[str, str]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def run_recovery(config: RecoveryRunConfig, progress=None) -> RecoverySummary:
    """Run the experiment; returns (and the caller may save) its summary."""
    from smach_introspection.introspection.model_store import load_bundle
    from smach_introspection.skills import IntrospectionSettings, LiveIntrospection, SampleTap
    from smach_introspection.tasks.episode import install_recovery
    from smach_introspection.tasks.registry import load_task

    task = load_task(config.task)
    sim = task.simulation()
    kinds = sim.anomalies
    labels = kinds.accidental if config.anomalies is None else tuple(config.anomalies)
    unknown = [label for label in labels if label not in kinds.labels]
    if unknown:
        raise ValueError(f"task {task.name!r} has no anomalies {unknown} (its labels: "
                         f"{', '.join(kinds.labels)})")
    persistent = kinds.persistent is not None and kinds.persistent in labels
    random_labels = tuple(label for label in labels if label != kinds.persistent)
    started = time.monotonic()
    results: list[RunResult] = []
    manager = None
    for i in range(config.runs):
        seed = config.seed + i
        bundle = load_bundle(config.models)     # fresh each run: taught models come from the store
        robot, world = sim.make(seed, objects=config.objects)
        try:
            skills = task.learn_skills(robot, world)
            injector = sim.injector(robot, world, seed, random_labels, config.anomaly_rate,
                                    persistent=persistent)
            tap = SampleTap(robot)
            machine = task.build(tap, world, skills)
            episode = sim.episode(world, tap)
            live = LiveIntrospection(bundle, tap, IntrospectionSettings(detectors=config.detectors))
            manager = install_recovery(machine, episode, live, sim.teacher(world, injector),
                                       store=config.store)
            if i == 0:
                graphs = {"before": _draw(manager.graph, config.store, "graph_before")}
            episode.begin(machine)
            start = robot.now()
            outcome = machine.execute()
            end = asdict(episode.finish(machine, outcome))
            events = [asdict(e) for e in manager.events]
            result = RunResult(i, seed, outcome, robot.now() - start,
                               [{"label": a.label, "time": round(a.time, 3), "skill": a.skill}
                                for a in injector.log], events,
                               sum(e["action"] in ("asked", "demonstrated") for e in events),
                               bool(end.get("completed")), end)
        finally:
            robot.close()
        results.append(result)
        LOG.info("run %d (seed %d): %s, %s, %d recoveries, %d human requests", i, seed,
                 result.outcome, _end_text(result.end), len(result.recoveries), result.human_requests)
        if progress is not None:
            progress(result)
    if manager is not None:
        graphs["after"] = _draw(manager.graph, config.store, "graph_after")
    summary = summarise(results, manager, config, time.monotonic() - started, kinds.persistent)
    summary.graphs = graphs
    return summary


def _end_text(end: dict[str, Any]) -> str:
    """A run's end record in a log line: its fields but ``completed``."""
    return ", ".join(f"{k} {v}" for k, v in end.items() if k != "completed") or "-"


def _draw(graph, folder: Path, name: str) -> dict[str, str]:
    """The task graph as ``folder/name.dot`` and, with Graphviz installed, ``.png``."""
    from smach_introspection.recovery.graph import TaskGraphError, render_png

    dot = graph.to_dot()
    out = {"dot": str(atomic_write(folder / f"{name}.dot", dot))}
    try:
        out["png"] = str(render_png(dot, folder / f"{name}.png"))
    except TaskGraphError as error:
        LOG.warning("task graph %s: no PNG (%s)", name, error)
    return out


def summarise(results: list[RunResult], manager, config: RecoveryRunConfig,
              elapsed: float, persistent: str | None) -> RecoverySummary:
    """The summary of ``results``; ``persistent``: the task's persistent label (None: it
    has none), whose contacts are recoveries from the obstacle."""
    completed = [r.completed for r in results]
    requests = [r.human_requests for r in results]
    last = max((i for i, n in enumerate(requests) if n), default=-1)
    after = completed[last + 1:]
    # the runs after the first that needed a demonstration: completed with nobody asked
    taught_in = next((i for i, r in enumerate(results)
                      if any(e["action"] == "demonstrated" for e in r.recoveries)), None)
    later = [] if taught_in is None else results[taught_in + 1:]
    following = [r.completed and r.human_requests == 0 for r in later]
    # ... completed without another demonstration (the persistent anomaly passed with
    # what was taught; the human may still have been asked where to resume after
    # another anomaly)
    untaught = [r.completed and not any(e["action"] == "demonstrated" for e in r.recoveries)
                for r in later]
    # ... completed, with every recovery from a contact with the persistent obstacle
    # made without the human (the questions after other anomalies are not about it)
    passed = [r.completed and not any(_asked(e) and _at_obstacle(e, r, persistent)
                                      for e in r.recoveries)
              for r in later]
    placed = [r.end["placed"] for r in results if "placed" in r.end]
    attempted, succeeded = Counter(), Counter()
    for r in results:
        for e in r.recoveries:
            if e["action"] == "gave_up":
                continue
            attempted[e["label"]] += 1
            succeeded[e["label"]] += bool(e["succeeded"])
    return RecoverySummary(
        completion_rate=float(np.mean(completed)),
        placed_rate=float(np.mean(placed)) / config.objects if placed else None,
        human_requests=int(sum(requests)),
        unaided_rate_after_learning=float(np.mean(after)) if after else None,
        runs_after_learning=len(after),
        unaided_after_demonstration_rate=float(np.mean(following)) if following else None,
        runs_after_demonstration=len(following),
        no_demonstration_after_demonstration_rate=float(np.mean(untaught)) if untaught else None,
        obstacle_unaided_after_demonstration_rate=(
            float(np.mean(passed)) if passed and persistent is not None
            and persistent in (config.anomalies or ()) else None),
        runs=len(results),
        recoveries={label: {"attempted": attempted[label], "succeeded": succeeded[label]}
                    for label in sorted(attempted)},
        reverse_distribution=manager.reverse.table() if manager is not None else [],
        taught=sorted(t.state for t in manager.taught.values()) if manager is not None else [],
        config={k: str(v) if isinstance(v, Path) else v for k, v in asdict(config).items()},
        elapsed_s=round(elapsed, 1),
        per_run=list(results),
    )


def _asked(event: dict[str, Any]) -> bool:
    return event["action"] in ("asked", "demonstrated")


def _at_obstacle(event: dict[str, Any], run: RunResult, persistent: str | None) -> bool:
    """A recovery from a contact with the persistent obstacle (label ``persistent``):
    one came in the ``CONTACT_WINDOW`` before the decision."""
    return any(a["label"] == persistent and event["time"] - CONTACT_WINDOW <= a["time"] <= event["time"]
               for a in run.injected)


def save_summary(summary: RecoverySummary, path: str | Path) -> Path:
    return atomic_write(path, json.dumps(summary.to_dict(), indent=1) + "\n")
