"""What the recovery manager has learned, kept in a folder so that it survives a restart
or a crash; every file is written atomically (no pickle: JSON and ``npz``)::

    graph.json                    the task graph (recovery/graph.py)
    policies.json                 the reverse-execution and human-interaction policies
    taught/<name>.taught.json     a taught behaviour: its description (format
                                  ``smach_introspection.taught_behaviour``, version 2),
                                  naming the two files below when it has them
    taught/<name>.runs.npz        the model input of its real runs that worked
    taught/<name>.introspector.*  its introspection model (``SkillIntrospector.save``)
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from smach_introspection.dmp import CartesianDMP
from smach_introspection.introspection.introspector import SkillIntrospector
from smach_introspection.storage import atomic_write

from .graph import TaskGraph
from .policies import (
    HumanInteractionPolicy,
    ReverseExecutionPolicy,
    policies_from_dict,
    policies_to_dict,
)
from .taught import MAX_WHERE, TaughtBehaviour

TAUGHT_FORMAT = "smach_introspection.taught_behaviour"
TAUGHT_VERSION = 2


@dataclass
class Learned:
    """What a store held: the graph, the policies, and each taught behaviour with its
    introspection model (None until it has one)."""

    graph: TaskGraph
    reverse: ReverseExecutionPolicy | None
    human: HumanInteractionPolicy | None
    taught: list[tuple[TaughtBehaviour, SkillIntrospector | None]]


class RecoveryStore:
    """The folder ``root`` (see the module's docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def save_learning(self, graph: TaskGraph, reverse: ReverseExecutionPolicy,
                      human: HumanInteractionPolicy) -> None:
        """The graph and the policies (small: after every change)."""
        graph.save(self.root / "graph.json")
        atomic_write(self.root / "policies.json",
                     json.dumps(policies_to_dict(reverse, human), indent=1) + "\n")

    def save_taught(self, taught: TaughtBehaviour, model: SkillIntrospector | None,
                    files: bool) -> None:
        """A taught behaviour's description (``<name>.taught.json``, which names its
        files); with ``files`` its recorded runs and its ``model`` as well. Without, only
        the description is rewritten (new positions in ``where``): the files it names
        are those written last."""
        folder = self.root / "taught"
        meta = {"format": TAUGHT_FORMAT, "version": TAUGHT_VERSION, "label": taught.label,
                "behaviour": taught.behaviour, "state": taught.state, "name": taught.name,
                "offset": taught.offset.tolist(), "orientation": taught.orientation.tolist(),
                "duration": taught.duration, "dmp": taught.dmp.to_dict(),
                "trained_on": taught.trained_on, "where": [w.tolist() for w in taught.where]}
        runs = folder / f"{taught.name}.runs.npz"
        if taught.runs and (files or runs.exists()):
            meta["runs"] = runs.name
            if files:
                buffer = io.BytesIO()
                np.savez(buffer, *[np.asarray(r, dtype=float) for r in taught.runs])
                atomic_write(runs, buffer.getvalue())
        introspector = folder / f"{taught.name}.introspector.json"
        if model is not None and (files or introspector.exists()):
            if files:
                model.save(folder / f"{taught.name}.introspector")
            meta["introspector"] = introspector.name
        atomic_write(folder / f"{taught.name}.taught.json", json.dumps(meta) + "\n")

    def load(self, behaviours: set[str] | frozenset[str]) -> Learned | None:
        """What the store holds (None when it holds nothing yet); a taught behaviour of
        a behaviour not in ``behaviours`` (the task's skills) is an error."""
        if not (self.root / "graph.json").exists():
            return None
        graph = TaskGraph.load(self.root / "graph.json")
        reverse = human = None
        policies = self.root / "policies.json"
        if policies.exists():
            try:
                reverse, human = policies_from_dict(json.loads(policies.read_text()))
            except ValueError as error:
                raise ValueError(f"{policies}: {error}") from None
        taught = []
        for path in sorted((self.root / "taught").glob("*.taught.json")):
            try:
                taught.append(_read_taught(path, behaviours))
            except (ValueError, KeyError, TypeError, OSError) as error:
                raise ValueError(f"{path}: cannot load the taught behaviour ({error})") from None
        return Learned(graph, reverse, human, taught)


def _read_taught(path: Path, behaviours: set[str] | frozenset[str]
                 ) -> tuple[TaughtBehaviour, SkillIntrospector | None]:
    meta = json.loads(path.read_text())
    if meta.get("format") != TAUGHT_FORMAT:
        raise ValueError(f"not a {TAUGHT_FORMAT} file")
    if meta.get("version") != TAUGHT_VERSION:
        raise ValueError(f"version {meta.get('version')!r} is not supported (reads {TAUGHT_VERSION})")
    if meta["behaviour"] not in behaviours:
        raise ValueError(f"behaviour {meta['behaviour']!r} is not in this task")
    taught = TaughtBehaviour(str(meta["label"]), str(meta["behaviour"]), str(meta["state"]),
                             str(meta["name"]), CartesianDMP.from_dict(meta["dmp"]),
                             np.asarray(meta["offset"], dtype=float),
                             np.asarray(meta["orientation"], dtype=float), float(meta["duration"]),
                             trained_on=int(meta["trained_on"]),
                             where=[np.asarray(w, dtype=float).reshape(3)
                                    for w in meta["where"]][-MAX_WHERE:])
    if "runs" in meta:
        with np.load(path.parent / _plain_name(meta["runs"]), allow_pickle=False) as runs:
            taught.runs = [runs[k] for k in sorted(runs.files, key=lambda k: int(k.split("_")[1]))]
    model = None
    if "introspector" in meta:
        model = SkillIntrospector.load(path.parent / _plain_name(meta["introspector"]))
    return taught, model


def _plain_name(name: Any) -> str:
    """A file name from a taught behaviour's description: no directories in it."""
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or name.startswith("."):
        raise ValueError(f"bad file name {name!r}")
    return name


__all__ = ["Learned", "RecoveryStore", "TAUGHT_FORMAT", "TAUGHT_VERSION"]
