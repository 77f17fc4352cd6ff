"""Primitives, the task graph and their DMPs (step 3 of ``tasks.task_learning``): one
primitive per hidden state used, a ``TaskGraph`` of the primitives' successions, and
one ``CartesianDMP`` per primitive fitted on its exemplar."""
from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from smach_introspection.dmp import CartesianDMP

from .recording import WholeTaskDemo
from .segmentation import Segment, segments_from_labels


@dataclass
class Primitive:
    """A movement primitive: hidden state ``state``, named ``name``; its segment
    instances, the exemplar the DMP was fitted on, and how well the DMP reproduces
    it (position RMSE, m) and the other instances from their own start and goal."""

    name: str
    state: int
    instances: list[Segment]
    exemplar: Segment
    dmp: CartesianDMP
    reproduction_rmse: float
    instance_rmse: float

    def to_dict(self, dt: float) -> dict[str, Any]:
        return {"name": self.name, "state": self.state, "instances": len(self.instances),
                "mean_duration": float(np.mean([s.length for s in self.instances])) * dt,
                "exemplar": {"demo": self.exemplar.demo, "start": self.exemplar.start,
                             "end": self.exemplar.end},
                "reproduction_rmse": self.reproduction_rmse, "instance_rmse": self.instance_rmse,
                "dmp": self.dmp.to_dict()}


@dataclass
class LearnedTaskGraph:
    """What was learned: the primitives (with DMPs), each demonstration's primitive
    sequence, the primitive transition counts (``transitions[a][b]``: how often b
    directly followed a; ``starts``/``ends``: first/last primitive counts) and the same
    as a ``TaskGraph`` (``graph``) for drawing and for the recovery code."""

    primitives: dict[str, Primitive]
    sequences: list[list[str]]
    segments: list[tuple[str, Segment]]
    transitions: dict[str, dict[str, int]]
    starts: dict[str, int]
    ends: dict[str, int]
    graph: Any
    dt: float = 0.01
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"format": "smach_introspection.learned_task_graph", "version": 1,
                "dt": self.dt, "info": self.info,
                "primitives": {n: p.to_dict(self.dt) for n, p in self.primitives.items()},
                "sequences": self.sequences, "transitions": self.transitions,
                "starts": self.starts, "ends": self.ends,
                "segments": [{"primitive": n, "demo": s.demo, "start": s.start, "end": s.end}
                             for n, s in self.segments],
                "task_graph": self.graph.to_dict()}

    def save(self, path: Any) -> Any:
        """Write :meth:`to_dict` as JSON, atomically. Each primitive's DMP loads back
        with ``CartesianDMP.from_dict``, the graph with ``TaskGraph.from_dict``."""
        import json

        from smach_introspection.storage import atomic_write
        return atomic_write(path, json.dumps(self.to_dict(), indent=1) + "\n")


def primitive_names(segments: Sequence[Segment]) -> dict[int, str]:
    """State -> "P<k>", numbered in order of first appearance (demonstration by
    demonstration), so that the names read along the task."""
    names: dict[int, str] = {}
    for s in sorted(segments, key=lambda s: (s.demo, s.start)):
        names.setdefault(s.state, f"P{len(names)}")
    return names


def transition_counts(sequences: Sequence[Sequence[str]]) -> tuple[dict[str, dict[str, int]],
                                                                   dict[str, int], dict[str, int]]:
    """(transitions[a][b], starts, ends) counted over the sequences."""
    transitions: dict[str, dict[str, int]] = {}
    for seq in sequences:
        for a, b in zip(seq, seq[1:]):
            row = transitions.setdefault(a, {})
            row[b] = row.get(b, 0) + 1
    starts = dict(Counter(seq[0] for seq in sequences if seq))
    ends = dict(Counter(seq[-1] for seq in sequences if seq))
    return transitions, starts, ends


def build_graph(sequences: Sequence[Sequence[str]], labels: dict[str, str] | None = None) -> Any:
    """The ``TaskGraph`` of primitive sequences: milestone N0 "start" and N<k+1> "after
    P<k>" (in order of first appearance); behaviour b from "after a" (or start) to
    "after b" counted once per time b followed a; consecutive behaviours counted as
    transitions. ``labels``: extra text per primitive for the milestone labels."""
    from smach_introspection.recovery.graph import Behaviour, Node, TaskGraph

    labels = labels or {}
    graph = TaskGraph()
    graph.add_node(Node("N0", "milestone", "start"))
    node: dict[str, str] = {}
    for seq in sequences:
        for name in seq:
            if name not in node:
                node[name] = f"N{len(node) + 1}"
                text = f"after {name}" + (f" ({labels[name]})" if name in labels else "")
                graph.add_node(Node(node[name], "milestone", text))
    for seq in sequences:
        before: str | None = None
        previous_key: str | None = None
        for name in seq:
            start = "N0" if before is None else node[before]
            key = f"{start}->{node[name]}:{name}"
            if key not in graph.behaviours:
                graph.add_behaviour(Behaviour(name, start, node[name]))
            graph.record_run(key)
            if previous_key is not None:
                graph.record_transition(previous_key, key)
            before, previous_key = name, key
    return graph


def fit_primitive_dmp(demo: WholeTaskDemo, segment: Segment) -> CartesianDMP:
    """A ``CartesianDMP`` of one segment's TCP path (time from 0)."""
    sl = slice(segment.start, segment.end)
    times = demo.times[sl] - demo.times[segment.start]
    return CartesianDMP().fit(times, demo.positions[sl], demo.quaternions[sl])


def dmp_rmse(dmp: CartesianDMP, demo: WholeTaskDemo, segment: Segment, dt: float = 0.02) -> float:
    """Position RMSE (m) between the DMP run (integration step ``dt``) from the
    segment's start to its goal, over its duration, and the segment (both on the
    segment's normalised time)."""
    sl = slice(segment.start, segment.end)
    p, q = demo.positions[sl], demo.quaternions[sl]
    duration = float(demo.times[segment.end - 1] - demo.times[segment.start])
    t, x, *_ = dmp.rollout((p[0], q[0]), (p[-1], q[-1]), duration=duration, dt=dt,
                           t_end=duration)
    u = np.linspace(0.0, 1.0, len(p))
    ut = t / max(t[-1], 1e-9)
    rolled = np.column_stack([np.interp(u, ut, x[:, i]) for i in range(3)])
    return float(np.sqrt(np.mean(np.sum((rolled - p) ** 2, axis=1))))


def learn_task_graph(demos: Sequence[WholeTaskDemo], paths: Sequence[np.ndarray],
                     min_duration: float = 0.5, min_dmp_samples: int = 10,
                     max_checked: int = 4) -> LearnedTaskGraph:
    """Segments, primitives, transition counts, graph and one DMP per primitive from
    the state paths of ``segment_demos``. The DMP is checked on at most
    ``max_checked`` other instances (a rollout each)."""
    dt = float(np.median(np.diff(demos[0].times)))
    segments = segments_from_labels(paths, max(1, int(round(min_duration / dt))))
    names = primitive_names(segments)
    named = [(names[s.state], s) for s in segments]
    sequences = [[n for n, s in named if s.demo == d] for d in range(len(demos))]
    transitions, starts, ends = transition_counts(sequences)
    primitives: dict[str, Primitive] = {}
    for state, name in names.items():
        instances = [s for n, s in named if n == name]
        usable = [s for s in instances if s.length >= min_dmp_samples] or instances
        lengths = np.array([s.length for s in usable])
        exemplar = usable[int(np.argsort(lengths)[len(lengths) // 2])]
        if exemplar.length < 3:
            continue   # a sliver left by a tiny min_duration: nothing to learn a motion from
        dmp = fit_primitive_dmp(demos[exemplar.demo], exemplar)
        others = [s for s in usable if s != exemplar and s.length >= 3][:max_checked]
        primitives[name] = Primitive(
            name, state, instances, exemplar, dmp, dmp_rmse(dmp, demos[exemplar.demo], exemplar),
            float(np.mean([dmp_rmse(dmp, demos[s.demo], s) for s in others])) if others else float("nan"))
    return LearnedTaskGraph(primitives, sequences, named, transitions, starts, ends,
                            build_graph(sequences), dt)
