"""A task's run loop contract: how a run starts, what a re-entry may change, and what
"completed" means. The in-process recovery runs (pipeline/recovery_runs.py) and the
task runner node (ros/task_runner_node.py) both drive a task through its ``Episode``,
so the two run loops cannot disagree on any of the three.

A run is::

    episode.begin(machine)                  # fresh userdata (and world) for this run
    outcome = machine.execute()
    end = episode.finish(machine, outcome)  # a dataclass with at least ``completed``

and :func:`install_recovery` puts the recovery manager on the machine with the
episode's re-entry hook and episode starts.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import smach_introspection.core as smach
from smach_introspection.recovery.manager import RecoveryConfig, RecoveryManager, Teacher
from smach_introspection.skills import LiveIntrospection


@dataclass(frozen=True)
class Reentry:
    """What the recovery manager may do when it re-enters the task: ``hook(ud, state)``
    returns the state to go to (the one given, another skill or one of ``targets``);
    ``keys`` are the userdata it reads and writes; ``targets`` the states beyond the
    skills it may choose, each with the skill whose start the arm goes back to first
    (or None)."""

    hook: Callable[[Any, str], str] | None = None
    keys: tuple[str, ...] = ()
    targets: Mapping[str, str | None] = field(default_factory=dict)


class RunEnd(Protocol):
    """What a task says about a run that ended (a dataclass: its fields go into the
    run's outcome record)."""

    completed: bool


@dataclass(frozen=True)
class TaskRun:
    """The end of a run of a task that only knows its outcome."""

    completed: bool


class Episode(Protocol):
    """How a task is run again and again under the recovery manager."""

    #: states whose start begins a new episode (``RecoveryConfig.episode_start``)
    starts: tuple[str, ...]
    reentry: Reentry

    def begin(self, machine: smach.StateMachine) -> None:
        """Before each run: start the task's userdata (and what it knows of the world) afresh."""

    def finish(self, machine: smach.StateMachine, outcome: str) -> RunEnd:
        """After each run (also one that raised, with outcome ``"error"``)."""


@dataclass(frozen=True)
class PlainEpisode:
    """A task whose run is one execution of its machine: no episode starts, no
    re-entry hook, completed when it succeeded."""

    starts: tuple[str, ...] = ()
    reentry: Reentry = Reentry()

    def begin(self, machine: smach.StateMachine) -> None:
        return None

    def finish(self, machine: smach.StateMachine, outcome: str) -> TaskRun:
        return TaskRun(completed=outcome == "succeeded")


def install_recovery(machine: smach.StateMachine, episode: Episode, live: LiveIntrospection,
                     teacher: Teacher, config: RecoveryConfig | None = None,
                     store: str | Path | None = None) -> RecoveryManager:
    """The recovery manager installed on ``machine`` with ``episode``'s starts and
    re-entry (``config``'s own ``episode_start`` is replaced by the episode's)."""
    config = dataclasses.replace(config or RecoveryConfig(), episode_start=tuple(episode.starts))
    reentry = episode.reentry
    return RecoveryManager(machine, live, teacher, config, store=store, reentry=reentry.hook,
                           reentry_keys=reentry.keys, reentry_targets=reentry.targets).install()


__all__ = ["Episode", "PlainEpisode", "Reentry", "RunEnd", "TaskRun", "install_recovery"]
