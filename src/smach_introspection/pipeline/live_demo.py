"""``smach-introspection demo`` (``make demo TASK=NAME``): the task's experiment when its
folder has no models yet, then the live system (``launch/demo.launch task:=NAME``) for a
few task runs, then a table of what happened in them.

The experiment is resumable, so a second demo reuses its models and report. Each live
launch gets a folder of its own, ``DIR/live/NNN`` (never overwritten): the runs'
outcomes (``results.json``, written by the task runner), what recovery learned
(``store/``), the summary (``summary.json``) and roslaunch's log (``roslaunch.log``).
Learning starts from nothing in each launch, so every demo shows the recovery past the
task's persistent obstacle being taught.

This module runs roslaunch as a child process and reads its files; it imports nothing of
ROS, so the CLI stays usable where ROS is not installed (it then says so).
"""
from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import subprocess
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from smach_introspection.storage import atomic_write
from smach_introspection.tasks.registry import DEFAULT_TASK

LOG = logging.getLogger(__name__)
PACKAGE = "smach_introspection"
LAUNCH = "demo.launch"


class DemoError(RuntimeError):
    """The live part could not run (no ROS, roslaunch failed or timed out)."""


@dataclass(frozen=True)
class LiveDemoConfig:
    experiment: Path
    runs: int = 3
    objects: int = 4
    seed: int = 100
    timeout: float = 900.0  # wall s for the whole launch
    launch_args: tuple[str, ...] = field(default_factory=tuple)  # extra name:=value
    task: str = DEFAULT_TASK  # a registered name or module:attr (the launch file's task:=)

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ValueError(f"runs must be >= 1, got {self.runs}")
        if self.timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {self.timeout}")
        bad = [a for a in self.launch_args if ":=" not in a]
        if bad:
            raise ValueError(f"launch arguments are name:=value, got {bad}")


def default_demo_folder(task: str, quick: bool = False) -> Path:
    """Where the demo of the task named ``task`` goes by default: ``runs/demo`` (with
    ``quick`` ``runs/demo-quick``) for the default task, ``runs/<task>-demo...`` for another."""
    name = "demo-quick" if quick else "demo"
    return Path("runs") / (name if task == DEFAULT_TASK else f"{task}-{name}")


def next_live_folder(experiment: Path) -> Path:
    """``experiment/live/NNN``, one more than the highest there (created)."""
    live = experiment / "live"
    live.mkdir(parents=True, exist_ok=True)
    numbers = [int(p.name) for p in live.iterdir() if p.is_dir() and p.name.isdigit()]
    folder = live / f"{max(numbers, default=0) + 1:03d}"
    folder.mkdir()
    return folder


def check_ros() -> None:
    """roslaunch is on PATH and finds this package (``source tools/env.sh``)."""
    if shutil.which("roslaunch") is None:
        raise DemoError("roslaunch is not on PATH: run `make demo`, or `source tools/env.sh` first")
    if not any((Path(p) / "package.xml").is_file() and (Path(p) / "launch" / LAUNCH).is_file()
               for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p):
        raise DemoError(f"ROS_PACKAGE_PATH has no {PACKAGE} with launch/{LAUNCH}: "
                        f"`source tools/env.sh` from the checkout first")


def run_live(config: LiveDemoConfig, folder: Path, say: Callable[[str], None] = print) -> dict[str, Any]:
    """roslaunch the demo into ``folder``; the runs' results (``results.json``)."""
    check_ros()
    results = folder / "results.json"
    command = ["roslaunch", PACKAGE, LAUNCH, f"task:={config.task}",
               f"experiment:={config.experiment.resolve()}",
               f"runs:={config.runs}", f"objects:={config.objects}", f"seed:={config.seed}",
               f"store:={(folder / 'store').resolve()}", f"results:={results.resolve()}",
               "exit_when_done:=true", *config.launch_args]
    say("live: " + " ".join(command))
    env = {**os.environ, "ROS_HOME": os.environ.get("ROS_HOME", str((folder / "ros").resolve())),
           "PYTHONUNBUFFERED": "1"}
    log_path = folder / "roslaunch.log"
    started = time.monotonic()
    with open(log_path, "w") as log:
        child = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env,
                                 start_new_session=True)
        try:
            _follow(child, log_path, config.timeout, say)
        finally:
            _stop(child)
    if not results.is_file():
        tail = log_path.read_text(errors="replace").splitlines()[-25:]
        raise DemoError(f"the live runs wrote no {results} (roslaunch exit {child.returncode}, "
                        f"log {log_path}):\n" + "\n".join(tail))
    say(f"live: {config.runs} runs in {time.monotonic() - started:.0f} s (log {log_path})")
    return json.loads(results.read_text())


def _follow(child: subprocess.Popen, log_path: Path, timeout: float, say: Callable[[str], None]) -> None:
    """Wait for roslaunch, passing the task runner's run lines and the viewer's address on
    (reading only what the log gained since the last look: it grows for minutes)."""
    deadline = time.monotonic() + timeout
    keep = ("task_runner: run ", "viewer: serving", "taught behaviours loaded")
    partial = ""
    with open(log_path, errors="replace") as log:
        while child.poll() is None:
            if time.monotonic() > deadline:
                raise DemoError(f"the live runs took longer than {timeout:.0f} s (log {log_path})")
            time.sleep(0.5)
            *lines, partial = (partial + log.read()).split("\n")
            for line in lines:
                if any(k in line for k in keep):
                    say("  " + line.split("]: ", 1)[-1][:200])


def _stop(child: subprocess.Popen) -> None:
    """SIGINT (roslaunch shuts its nodes down), then harder."""
    for sig, wait in ((signal.SIGINT, 20.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if child.poll() is not None:
            return
        try:
            os.killpg(child.pid, sig)
        except ProcessLookupError:
            return
        try:
            child.wait(wait)
        except subprocess.TimeoutExpired:
            continue


@dataclass(frozen=True)
class LiveRunRow:
    """One live task run as the demo's table shows it."""
    run: int
    outcome: str
    completed: bool
    end: dict[str, Any]            # the episode's end fields but completed, as the run has them
    injected: dict[str, int]       # label -> anomalies injected (an obstacle contact once per skill)
    recoveries: int
    actions: dict[str, int]        # recovery action -> count
    human_requests: int            # asked or demonstrated
    demonstrations: int
    sim_time: float | None
    wall_time: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"run": self.run, "outcome": self.outcome, "completed": self.completed,
                "end": dict(self.end), "injected": dict(self.injected),
                "recoveries": self.recoveries, "actions": dict(self.actions),
                "human_requests": self.human_requests, "demonstrations": self.demonstrations,
                "sim_time": self.sim_time, "wall_time": self.wall_time}


@dataclass(frozen=True)
class LiveSummary:
    """The live runs of one launch; :meth:`to_dict` is its ``summary.json``."""
    runs: tuple[LiveRunRow, ...]
    completed: int
    completion_rate: float | None   # None without runs
    demonstrations: int
    taught: tuple[str, ...]         # the recoveries learned from demonstrations

    def to_dict(self) -> dict[str, Any]:
        return {"runs": [r.to_dict() for r in self.runs], "completed": self.completed,
                "completion_rate": self.completion_rate, "demonstrations": self.demonstrations,
                "taught": list(self.taught)}


def summarise_live(results: dict[str, Any]) -> LiveSummary:
    """Per run and overall: completed, the episode's end (whatever fields the task's
    episode gives), anomalies injected (contacts with a persistent obstacle counted once
    per skill execution), recoveries by action, human requests."""
    rows = []
    for run in results.get("runs", []):
        injected = [a for a in run.get("injected", []) if a.get("skill")]
        actions = Counter(e["action"] for e in run.get("events", []))
        end = {k: v for k, v in (run.get("end") or {}).items() if k != "completed"}
        rows.append(LiveRunRow(
            run=run["run"], outcome=run["outcome"], completed=bool(run.get("completed")), end=end,
            injected=dict(Counter(a["label"] for a in injected)),
            recoveries=len(run.get("events", [])), actions=dict(actions),
            human_requests=actions.get("asked", 0) + actions.get("demonstrated", 0),
            demonstrations=actions.get("demonstrated", 0),
            sim_time=run.get("sim_time"), wall_time=run.get("wall_time")))
    completed = sum(r.completed for r in rows)
    return LiveSummary(runs=tuple(rows), completed=completed,
                       completion_rate=completed / len(rows) if rows else None,
                       demonstrations=sum(r.demonstrations for r in rows),
                       taught=tuple(results.get("taught", [])))


def _end_text(end: dict[str, Any]) -> str:
    return ", ".join(f"{k} {'yes' if v is True else 'no' if v is False else v}" for k, v in end.items()) or "-"


def format_live(summary: LiveSummary) -> str:
    lines = ["%-4s %-10s %-9s %-10s %-40s %-40s %s" % ("run", "outcome", "completed", "recoveries",
                                                       "actions", "injected", "end")]
    for r in summary.runs:
        injected = ", ".join(f"{k} x{v}" for k, v in sorted(r.injected.items())) or "-"
        actions = ", ".join(f"{k} {v}" for k, v in sorted(r.actions.items())) or "-"
        lines.append("%-4d %-10s %-9s %-10d %-40s %-40s %s" % (
            r.run, r.outcome, "yes" if r.completed else "no", r.recoveries, actions, injected,
            _end_text(r.end)))
    rate = summary.completion_rate
    lines.append(f"completed {summary.completed}/{len(summary.runs)} runs"
                 + (f" ({rate:.0%})" if rate is not None else "")
                 + f"; {summary.demonstrations} demonstrations; taught: {', '.join(summary.taught) or '-'}")
    return "\n".join(lines)


def save_live_summary(summary: LiveSummary, folder: Path) -> Path:
    return atomic_write(folder / "summary.json", json.dumps(summary.to_dict(), indent=1) + "\n")


__all__ = ["DemoError", "LiveDemoConfig", "LiveRunRow", "LiveSummary", "check_ros",
           "default_demo_folder", "format_live",
           "next_live_folder", "run_live", "save_live_summary", "summarise_live"]
