"""Resumable phases of a long experiment: each phase writes into a folder of its own,
and a finished phase is not redone unless what it depends on changed.

Layout of an experiment folder ``out``::

    out/<phase>/               what the phase wrote (moved there only once it finished)
    out/.<phase>.partial/      the folder of a phase that is running or was interrupted
    out/phases/<phase>.json    fingerprint, result (JSON), seconds, finished at

A phase's fingerprint is a hash of its settings (the config it reads), the fingerprints
of the phases it reads from and ``PHASES_VERSION``. A phase is skipped when its state
file has the same fingerprint and its folder exists; otherwise it runs again (from an
empty ``.partial`` folder) and so does every phase after it that depends on it. An
interrupted run (Ctrl-C, a crash, a killed machine) loses only the phase it was in.
"""
from __future__ import annotations

import hashlib
import json
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from smach_introspection.storage import atomic_write

LOG = logging.getLogger(__name__)
#: bump when a phase's code changes what it produces, so old folders are redone
PHASES_VERSION = 1


class PhaseError(RuntimeError):
    """A phase failed; the message names it."""


@dataclass
class PhaseContext:
    """What a running phase gets: its folder, the finished phases' folders and results."""

    name: str
    folder: Path                       # write here (the .partial folder)
    out: Path                          # the experiment folder
    results: dict[str, Any] = field(default_factory=dict)  # earlier phases' results

    def input(self, phase: str) -> Path:
        """The folder of a finished phase this one reads from."""
        return self.out / phase


@dataclass(frozen=True)
class Phase:
    name: str
    run: Callable[[PhaseContext], dict[str, Any]]   # returns a JSON-able result
    settings: Callable[[], Any] = lambda: None        # what it reads of the config
    after: tuple[str, ...] = ()                       # phases whose output it reads
    always: bool = False                              # cheap: redone every time (a report)


@dataclass
class PhaseOutcome:
    name: str
    skipped: bool
    seconds: float
    result: dict[str, Any]


def fingerprint(settings: Any, upstream: Sequence[str]) -> str:
    text = json.dumps({"settings": settings, "upstream": list(upstream),
                       "version": PHASES_VERSION}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class PhaseRunner:
    """Run ``phases`` in order into ``out``, skipping the finished ones."""

    def __init__(self, out: str | Path, phases: Sequence[Phase]) -> None:
        self.out = Path(out)
        self.phases = list(phases)
        names = [p.name for p in self.phases]
        if len(set(names)) != len(names):
            raise ValueError(f"phase names repeat: {names}")
        for i, phase in enumerate(self.phases):
            missing = [a for a in phase.after if a not in names[:i]]
            if missing:
                raise ValueError(f"phase {phase.name} reads {missing}, which do not run before it")
            if phase.name == "phases" or phase.name.startswith("."):
                raise ValueError(f"bad phase name {phase.name!r}")

    def state(self, name: str) -> dict[str, Any] | None:
        """A finished phase's state file, or None (missing or unreadable)."""
        path = self.out / "phases" / f"{name}.json"
        try:
            state = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as error:
            LOG.warning("phase %s: state file %s unreadable (%s): the phase is redone",
                        name, path, error)
            return None
        return state if isinstance(state, dict) and "fingerprint" in state else None

    def run(self, until: str | None = None, redo: Sequence[str] = (),
            report: Callable[[str, str], None] | None = None) -> list[PhaseOutcome]:
        """Run every phase (up to and including ``until``); ``redo`` names phases to run
        again even if finished. ``report(phase, text)`` hears of each start and end."""
        names = [p.name for p in self.phases]
        for name in [*redo, *([until] if until else [])]:
            if name not in names:
                raise ValueError(f"unknown phase {name!r} (phases: {', '.join(names)})")
        say = report or (lambda phase, text: None)
        prints: dict[str, str] = {}
        results: dict[str, Any] = {}
        outcomes = []
        self.out.mkdir(parents=True, exist_ok=True)
        for phase in self.phases:
            prints[phase.name] = fingerprint(phase.settings(), [prints[a] for a in phase.after])
            state = self.state(phase.name)
            done = (state is not None and state["fingerprint"] == prints[phase.name]
                    and (self.out / phase.name).is_dir() and not phase.always
                    and phase.name not in redo)
            if done:
                results[phase.name] = state.get("result", {})
                outcomes.append(PhaseOutcome(phase.name, True, float(state.get("seconds", 0.0)),
                                             results[phase.name]))
                say(phase.name, "finished earlier (%.0f s), kept" % state.get("seconds", 0.0))
            else:
                outcomes.append(self._run_one(phase, prints[phase.name], results, say))
                results[phase.name] = outcomes[-1].result
            if phase.name == until:
                break
        return outcomes

    def _run_one(self, phase: Phase, print_: str, results: dict[str, Any], say) -> PhaseOutcome:
        partial = self.out / f".{phase.name}.partial"
        if partial.exists():
            shutil.rmtree(partial)
        partial.mkdir(parents=True)
        (self.out / "phases" / f"{phase.name}.json").unlink(missing_ok=True)
        say(phase.name, "running")
        started = time.monotonic()
        context = PhaseContext(phase.name, partial, self.out, dict(results))
        try:
            result = phase.run(context) or {}
        except KeyboardInterrupt:
            say(phase.name, "interrupted; it runs again next time")
            raise
        except Exception as error:
            raise PhaseError(f"phase {phase.name} failed: {error}") from error
        seconds = time.monotonic() - started
        final = self.out / phase.name
        if final.exists():
            shutil.rmtree(final)
        partial.rename(final)
        atomic_write(self.out / "phases" / f"{phase.name}.json", json.dumps(
            {"fingerprint": print_, "result": result, "seconds": round(seconds, 2),
             "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=1, default=str) + "\n")
        say(phase.name, "done in %.0f s" % seconds)
        return PhaseOutcome(phase.name, False, seconds, result)
