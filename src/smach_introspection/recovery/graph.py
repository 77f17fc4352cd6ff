"""The task graph of SPAIR (book 1.4, 6.3): milestones joined by behaviours, and the
exploring nodes that recoveries add.

- A **milestone** ``N<i>`` is a phase of the task that was achieved ("the object is
  above the box"); milestones come from the task's skills in order (:meth:`TaskGraph.chain`).
- A **behaviour** is a skill that leads from one node to another. Every traversal is
  counted, and so is every transition from one behaviour to the next (the book's T).
- An **exploring node** ``N<i>.<j>`` is added when a human teaches a recovery for a
  behaviour that starts at ``N<i>`` (eq. 6.4): the taught behaviour leads from ``N<i>``
  to the new node, and the interrupted skill continues from there to its goal, a new
  branch to the same milestone. A recovery taught for a behaviour that starts at an
  exploring node adds ``N<i>.<j>.<k>`` on that branch (the book's N_ijk).
- A **reverse transition** records that, after anomaly ``label`` in behaviour ``a``,
  the robot re-entered behaviour ``b`` (book 6.5), with its count.

The graph is plain data: JSON via :meth:`TaskGraph.save` (atomic) and
:meth:`TaskGraph.load` (validated), DOT via :meth:`TaskGraph.to_dot`, PNG via Graphviz's
``dot`` (:func:`render_png`).
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from smach_introspection.storage import atomic_write

FORMAT = "smach_introspection.task_graph"
VERSION = 1
NodeKind = Literal["milestone", "exploring"]
BehaviourKind = Literal["skill", "demonstrated"]
_NODE_ID = re.compile(r"^N\d+(\.\d+)*$")


class TaskGraphError(ValueError):
    """A graph operation or file that does not make sense (unknown node, duplicate
    behaviour, corrupt file)."""


@dataclass
class Node:
    id: str
    kind: NodeKind = "milestone"
    label: str = ""

    @property
    def parent(self) -> str | None:
        """The node an exploring node branches from (``N2.1`` -> ``N2``), None for a
        milestone."""
        return self.id.rsplit(".", 1)[0] if "." in self.id else None


@dataclass
class Behaviour:
    """``name`` (a skill, or a taught recovery) from node ``start`` to node ``goal``.
    ``label``: the anomaly a demonstrated behaviour was taught for."""
    name: str
    start: str
    goal: str
    kind: BehaviourKind = "skill"
    label: str = ""
    count: int = 0

    @property
    def key(self) -> str:
        return f"{self.start}->{self.goal}:{self.name}"


@dataclass
class TaskGraph:
    nodes: dict[str, Node] = field(default_factory=dict)
    behaviours: dict[str, Behaviour] = field(default_factory=dict)
    #: (behaviour key, next behaviour key) -> count
    transitions: dict[tuple[str, str], int] = field(default_factory=dict)
    #: (behaviour key, anomaly label, re-entered behaviour key) -> count
    reversals: dict[tuple[str, str, str], int] = field(default_factory=dict)

    # -- building ---------------------------------------------------------------------
    @classmethod
    def chain(cls, skills: Sequence[str], labels: Sequence[str] | None = None) -> "TaskGraph":
        """Milestones ``N0 .. N<n>`` with skill ``i`` from ``N<i>`` to ``N<i+1>``.
        ``labels`` name the milestones (default: "start", then "after <skill>")."""
        if not skills:
            raise TaskGraphError("a task graph needs at least one skill")
        if len(set(skills)) != len(skills):
            raise TaskGraphError(f"skills must be distinct, got {list(skills)}")
        names = list(labels) if labels is not None else \
            ["start", *(f"after {s}" for s in skills)]
        if len(names) != len(skills) + 1:
            raise TaskGraphError(f"{len(skills)} skills need {len(skills) + 1} milestone labels")
        graph = cls()
        for i, label in enumerate(names):
            graph.add_node(Node(f"N{i}", "milestone", label))
        for i, skill in enumerate(skills):
            graph.add_behaviour(Behaviour(skill, f"N{i}", f"N{i + 1}"))
        return graph

    def add_node(self, node: Node) -> Node:
        if not _NODE_ID.match(node.id):
            raise TaskGraphError(f"node ids look like N3 or N3.1, got {node.id!r}")
        if node.id in self.nodes:
            raise TaskGraphError(f"node {node.id} exists already")
        if node.parent is not None and node.parent not in self.nodes:
            raise TaskGraphError(f"node {node.id}: its parent {node.parent} is not in the graph")
        self.nodes[node.id] = node
        return node

    def add_behaviour(self, behaviour: Behaviour) -> Behaviour:
        for end in (behaviour.start, behaviour.goal):
            if end not in self.nodes:
                raise TaskGraphError(f"behaviour {behaviour.name!r}: unknown node {end}")
        if not behaviour.name:
            raise TaskGraphError("a behaviour needs a name")
        if behaviour.key in self.behaviours:
            raise TaskGraphError(f"behaviour {behaviour.key} exists already")
        self.behaviours[behaviour.key] = behaviour
        return behaviour

    def add_exploring_node(self, interrupted: str, recovery: str, label: str) -> tuple[Behaviour, Behaviour]:
        """A recovery taught for anomaly ``label`` in behaviour ``interrupted`` (a key
        or a name with one behaviour, see :meth:`behaviour`): a new node after its start
        node, the taught behaviour ``recovery`` to it, and the interrupted skill again
        from it to its goal (eq. 6.4). Returns (taught, continuation)."""
        old = self.behaviour(interrupted)
        siblings = [n for n in self.nodes if self.nodes[n].parent == old.start]
        node = self.add_node(Node(f"{old.start}.{len(siblings) + 1}", "exploring",
                                  f"{recovery} ({label})"))
        taught = self.add_behaviour(Behaviour(recovery, old.start, node.id, "demonstrated", label))
        then = self.add_behaviour(Behaviour(old.name, node.id, old.goal, old.kind, old.label))
        return taught, then

    # -- lookup -----------------------------------------------------------------------
    def behaviour(self, key_or_name: str) -> Behaviour:
        """A behaviour by key, or by name when exactly one behaviour has it."""
        if key_or_name in self.behaviours:
            return self.behaviours[key_or_name]
        named = [b for b in self.behaviours.values() if b.name == key_or_name]
        if len(named) == 1:
            return named[0]
        if not named:
            raise TaskGraphError(f"no behaviour {key_or_name!r} (known: "
                                 f"{sorted({b.name for b in self.behaviours.values()})})")
        raise TaskGraphError(f"{len(named)} behaviours are named {key_or_name!r}: give a key "
                             f"({', '.join(b.key for b in named)})")

    def leaving(self, node: str) -> list[Behaviour]:
        """The behaviours that start at ``node``: the skill first, then the taught ones."""
        if node not in self.nodes:
            raise TaskGraphError(f"unknown node {node}")
        found = [b for b in self.behaviours.values() if b.start == node]
        return sorted(found, key=lambda b: b.kind != "skill")

    def recoveries(self, behaviour: str, label: str) -> list[Behaviour]:
        """The behaviours taught for anomaly ``label`` where ``behaviour`` starts."""
        start = self.behaviour(behaviour).start
        return [b for b in self.leaving(start) if b.kind == "demonstrated" and b.label == label]

    # -- counting ---------------------------------------------------------------------
    def record_run(self, behaviour: str) -> None:
        """One traversal of ``behaviour``."""
        self.behaviour(behaviour).count += 1

    def record_transition(self, before: str, after: str) -> None:
        key = (self.behaviour(before).key, self.behaviour(after).key)
        self.transitions[key] = self.transitions.get(key, 0) + 1

    def record_reversal(self, behaviour: str, label: str, reentered: str) -> None:
        if not label:
            raise TaskGraphError("a reverse transition needs the anomaly label")
        key = (self.behaviour(behaviour).key, label, self.behaviour(reentered).key)
        self.reversals[key] = self.reversals.get(key, 0) + 1

    # -- storage ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT, "version": VERSION,
            "nodes": [{"id": n.id, "kind": n.kind, "label": n.label} for n in self.nodes.values()],
            "behaviours": [{"name": b.name, "start": b.start, "goal": b.goal, "kind": b.kind,
                            "label": b.label, "count": b.count} for b in self.behaviours.values()],
            "transitions": [[a, b, n] for (a, b), n in self.transitions.items()],
            "reversals": [[a, label, b, n] for (a, label, b), n in self.reversals.items()],
        }

    @classmethod
    def from_dict(cls, data: Any, where: str = "task graph") -> "TaskGraph":
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise TaskGraphError(f"{where}: not a {FORMAT} document")
        if data.get("version") != VERSION:
            raise TaskGraphError(f"{where}: version {data.get('version')!r} is not supported "
                                 f"(reads {VERSION})")
        graph = cls()
        try:
            for n in data["nodes"]:
                if n["kind"] not in ("milestone", "exploring"):
                    raise TaskGraphError(f"node {n['id']}: unknown kind {n['kind']!r}")
                graph.add_node(Node(str(n["id"]), n["kind"], str(n["label"])))
            for b in data["behaviours"]:
                if b["kind"] not in ("skill", "demonstrated"):
                    raise TaskGraphError(f"behaviour {b['name']}: unknown kind {b['kind']!r}")
                graph.add_behaviour(Behaviour(str(b["name"]), str(b["start"]), str(b["goal"]),
                                              b["kind"], str(b["label"]), count(b["count"])))
            for a, b, n in data["transitions"]:
                graph.transitions[(graph.behaviour(a).key, graph.behaviour(b).key)] = count(n)
            for a, label, b, n in data["reversals"]:
                graph.reversals[(graph.behaviour(a).key, str(label), graph.behaviour(b).key)] = count(n)
        except TaskGraphError as error:
            raise TaskGraphError(f"{where}: {error}") from None
        except (KeyError, TypeError, ValueError) as error:
            raise TaskGraphError(f"{where}: malformed ({type(error).__name__}: {error})") from None
        return graph

    def save(self, path: str | Path) -> Path:
        """Write the graph as JSON, atomically (a crash leaves the old file or the new)."""
        return atomic_write(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "TaskGraph":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except OSError as error:
            raise TaskGraphError(f"{path}: cannot read ({error.strerror or error})") from None
        except ValueError as error:
            raise TaskGraphError(f"{path}: not JSON ({error})") from None
        return cls.from_dict(data, str(path))

    # -- drawing ----------------------------------------------------------------------
    def to_dot(self, name: str = "task", active: Iterable[str] = ()) -> str:
        """Graphviz DOT: milestones as ellipses, exploring nodes as diamonds, behaviours
        as edges labelled with their name and count (taught ones bold and blue),
        reverse transitions dashed and red, from where the interrupted behaviour started
        to where the re-entered one starts; nodes or behaviour keys in ``active`` are
        highlighted."""
        active = set(active)
        lines = [f"digraph {_quote(name)} {{", "  rankdir=LR;",
                 '  node [fontname="Helvetica", fontsize=10];',
                 '  edge [fontname="Helvetica", fontsize=9];']
        for node in self.nodes.values():
            shape = "ellipse" if node.kind == "milestone" else "diamond"
            style = ', style=filled, fillcolor="#ffd54f"' if node.id in active else ""
            lines.append(f"  {_quote(node.id)} [label={_quote(f'{node.id}: {node.label}')}, "
                         f"shape={shape}{style}];")
        for b in self.behaviours.values():
            attrs = [f"label={_quote(f'{b.name} ({b.count})')}"]
            if b.kind == "demonstrated":
                attrs += ["color=blue", "penwidth=2"]
            if b.key in active:
                attrs += ['color="#ff8f00"', "penwidth=3"]
            lines.append(f"  {_quote(b.start)} -> {_quote(b.goal)} [{', '.join(attrs)}];")
        for (a, label, b), n in self.reversals.items():
            source, target = self.behaviours[a], self.behaviours[b]
            lines.append(f"  {_quote(source.start)} -> {_quote(target.start)} "
                         f"[label={_quote(f'{label}: {source.name}->{target.name} ({n})')}, "
                         f"style=dashed, color=red, constraint=false];")
        lines.append("}")
        return "\n".join(lines) + "\n"


def render_png(dot: str, path: str | Path, timeout: float = 30.0) -> Path:
    """Render DOT text to a PNG with Graphviz's ``dot`` (Debian: graphviz), atomically."""
    exe = shutil.which("dot")
    if exe is None:
        raise TaskGraphError("Graphviz's dot is not installed (Debian: apt install graphviz)")
    try:
        result = subprocess.run([exe, "-Tpng"], input=dot.encode(), capture_output=True,
                                timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise TaskGraphError(f"dot took longer than {timeout:g} s") from None
    if result.returncode != 0 or not result.stdout.startswith(b"\x89PNG"):
        raise TaskGraphError(f"dot failed: {result.stderr.decode(errors='replace').strip()}")
    return atomic_write(path, result.stdout)


def _quote(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def count(value: Any) -> int:
    """A stored count: an integer >= 0 (TaskGraphError, a ValueError, otherwise)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise TaskGraphError(f"counts are integers >= 0, got {value!r}")
    return value
