"""A task graph from unstructured demonstrations (book 3.3.1, 6.4.1, Figs. 6.7-6.8).

The hand-written kitting task (``kitting.py``) names its seven skills and wires them
by hand. Here the task is shown instead, as whole, untagged kinesthetic
demonstrations, and its structure is learned from them:

1. **Demonstrations** (:func:`record_whole_task_demos`): in the simulated cell, the
   scripted per-skill paths of ``kitting.skill_demonstrations`` chained into one
   continuous trajectory per demonstration (home, then pre-pick ... retract per object,
   then home), on the objects the simulated human really puts down (their place and yaw
   vary with the seed), with each skill's duration varied by ``duration_jitter``. The
   true skill of every frame is kept, for the evaluation only.
2. **Segmentation** (:func:`segment_demos`): the sticky HDP-VAR(1)-HMM (family
   ``shdp-var`` of ``config/models.yaml``) fitted jointly on all demonstrations, on a few
   kinematic signals (TCP position, linear velocity, gripper width), standardised over
   all of them and downsampled to ``rate_hz``; each demonstration's Viterbi path (the
   book's eq. 6.1 takes the per-sample argmax; Viterbi gives the jointly most likely
   path, which flickers less) is cut into runs of one state, and a run shorter than
   ``min_duration`` is merged into its longer neighbour.
3. **Primitives and graph** (:func:`learn_task_graph`): a primitive is one hidden state
   (the book's set M of states used); the graph is a ``TaskGraph`` with milestone
   ``N0`` "start" and one milestone "after P<k>" per primitive; primitive ``P<j>``
   following ``P<i>`` n times is the behaviour ``P<j>`` from "after P<i>" to "after
   P<j>" with count n (the book's T_ij, as frequencies rather than the 0/1 of 3.3.1),
   and consecutive behaviours are counted as transitions. One ``CartesianDMP`` per
   primitive is fitted on its exemplar: the instance of median duration.
4. **Comparison** (:func:`compare_with_kitting`) with the hand-written graph, see there.

Deviations from the book:
- the demonstrations are scripted and streamed to the simulated arm. That is
  kinesthetic teaching in spirit, since what is recorded is what the arm did;
- the human's waiting times between objects are not recorded (the arm is at rest then);
- no F/T or tactile signals are used. The book segments on kinematics too and keeps
  the others for introspection;
- the VAR prior is stronger than the book's K = 10 I (``prior_strength``, see
  ``SegmentationConfig``);
- the decoder is Viterbi, not eq. 6.1's per-sample argmax (``decoder="posterior"``);
- T counts transitions instead of marking them 0/1.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from smach_introspection.dmp import CartesianDMP
from smach_introspection.dmp.quaternion import quat_make_continuous
from smach_introspection.robot import Pose, Robot

from .demonstrations import Demonstration, move_to, via_point_path
from .kitting import SKILLS, KittingConfig, above

#: the skill order of the hand-written task, per object (``build_kitting_task``)
PER_OBJECT: tuple[str, ...] = ("pre_pick", "pick", "lift", "pre_place", "place", "retract")
SIGNALS: dict[str, int] = {"position": 3, "velocity": 3, "gripper": 1, "orientation": 4}


# --- 1. demonstrations ------------------------------------------------------------------

@dataclass(frozen=True)
class DemoConfig:
    """How the whole-task demonstrations are recorded (lengths m, durations s)."""

    n_demos: int = 6
    n_objects: int = 2
    seed: int = 0
    #: each skill's duration is its ``KittingConfig`` duration times U(1 - j, 1 + j)
    duration_jitter: float = 0.15
    #: the first Home starts this far (uniform direction in the horizontal plane) from home
    start_offset: float = 0.12
    grasp_time: float = 0.6     # s the hand stays still while the fingers close (as SkillState)
    release_time: float = 0.4   # s while they open
    object_timeout: float = 20.0

    def __post_init__(self) -> None:
        if self.n_demos < 1:
            raise ValueError(f"need at least one demonstration, got n_demos={self.n_demos}")
        if not 1 <= self.n_objects <= 6:
            raise ValueError(f"n_objects must be 1..6 (the box has six slots), got {self.n_objects}")
        if not 0 <= self.duration_jitter < 1:
            raise ValueError(f"duration_jitter must be in [0, 1), got {self.duration_jitter}")
        if self.start_offset < 0 or self.grasp_time < 0 or self.release_time < 0:
            raise ValueError("start_offset, grasp_time and release_time must be >= 0")


@dataclass
class WholeTaskDemo:
    """One continuous demonstration at the control rate: ``times`` (T,), ``positions``
    (T, 3), ``quaternions`` (T, 4), ``velocities`` (T, 3), ``gripper`` (T,) and, for the
    evaluation only, the true skill of each frame (``skills`` (T,) of str)."""

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    velocities: np.ndarray
    gripper: np.ndarray
    skills: np.ndarray
    seed: int = 0

    def __post_init__(self) -> None:
        n = len(self.times)
        for name in ("positions", "quaternions", "velocities", "gripper", "skills"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} rows for {n} times")

    def __len__(self) -> int:
        return len(self.times)

    def signals(self, names: Sequence[str]) -> np.ndarray:
        """The columns of ``names`` (keys of ``SIGNALS``) side by side, (T, d)."""
        columns = {"position": self.positions, "velocity": self.velocities,
                   "gripper": self.gripper[:, None], "orientation": self.quaternions}
        unknown = [n for n in names if n not in columns]
        if unknown or not names:
            raise ValueError(f"unknown signals {unknown or list(names)} (known: {sorted(columns)})")
        return np.hstack([columns[n] for n in names])


def true_segments(labels: Sequence[Any]) -> list[tuple[Any, int, int]]:
    """Runs of equal labels as (label, start, end) with ``end`` exclusive."""
    labels = list(labels)
    runs, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            runs.append((labels[start], start, i))
            start = i
    return runs


def _skill_path(name: str, start: Pose, goal: Pose, duration: float, top: float) -> Demonstration:
    """The scripted path of skill ``name`` (as ``kitting.skill_demonstrations``: straight,
    and an arc at height ``top`` over the box wall for pre_place)."""
    a, b = start.position, goal.position
    if name == "pre_place":
        points = [a, np.array([*(a[:2] + 0.25 * (b[:2] - a[:2])), top]),
                  np.array([*(a[:2] + 0.75 * (b[:2] - a[:2])), top]), b]
        quats = [start.orientation, start.orientation, goal.orientation, goal.orientation]
    else:
        points, quats = [a, b], [start.orientation, goal.orientation]
    return via_point_path(points, quats, duration)


def record_whole_task_demo(robot: Robot, world: Any, config: DemoConfig | None = None,
                           kitting: KittingConfig | None = None,
                           rng: np.random.Generator | None = None, n_objects: int | None = None,
                           seed: int = 0) -> WholeTaskDemo:
    """Guide ``robot`` through the whole kitting task once, as one continuous
    trajectory, and return what it did. ``world`` is a ``KittingWorld`` (the simulated
    human); each object is taken where the world says it is."""
    config = config or DemoConfig()
    kitting = kitting or KittingConfig()
    rng = rng if rng is not None else np.random.default_rng(seed)
    n_objects = config.n_objects if n_objects is None else n_objects
    h = kitting.approach_height
    frames: list[tuple[Any, str]] = []

    def duration(name: str) -> float:
        j = config.duration_jitter
        return kitting.durations[name] * float(rng.uniform(1 - j, 1 + j))

    def stream(path: Demonstration, skill: str) -> None:
        for p, q in zip(path.positions[1:], path.quaternions[1:]):
            robot.command_pose(Pose(p, q))
            frames.append((robot.step(), skill))

    def still(seconds: float, skill: str) -> None:
        for _ in range(int(math.ceil(seconds / robot.control_period))):
            frames.append((robot.step(), skill))

    home = world.home_pose
    angle = float(rng.uniform(0, 2 * np.pi))
    start = Pose(home.position + config.start_offset * np.array([np.cos(angle), np.sin(angle), 0.0]),
                 home.orientation)
    robot.open_gripper()
    if not move_to(robot, start):
        raise RuntimeError(f"the arm did not reach the demonstration's start {start.position}")
    stream(_skill_path("home", start, home, duration("home"), 0.0), "home")
    here = home
    for k in range(n_objects):
        obj = world.next_object(robot, config.object_timeout)   # not recorded: the arm waits
        if obj is None:
            raise RuntimeError(f"object {k + 1} did not come within {config.object_timeout} s")
        grasp, release = obj.grasp_pose, world.release_pose(obj, k)
        pre_grasp, pre_release = above(grasp, h), above(release, h)
        top = max(pre_grasp.position[2], pre_release.position[2]) + kitting.transfer_clearance
        goals = {"pre_pick": pre_grasp, "pick": grasp, "lift": pre_grasp,
                 "pre_place": pre_release, "place": release, "retract": pre_release}
        for name in PER_OBJECT:
            stream(_skill_path(name, here, goals[name], duration(name), top), name)
            here = goals[name]
            if name == "pick":          # the gripper acts at the skill's end, as in SkillState
                robot.close_gripper()
                still(config.grasp_time, name)
            elif name == "place":
                robot.open_gripper()
                still(config.release_time, name)
    stream(_skill_path("home", here, home, duration("home"), 0.0), "home")
    dt = robot.control_period
    return WholeTaskDemo(
        times=np.arange(len(frames)) * dt,   # the waits cut out: one continuous clock
        positions=np.array([f.pose.position for f, _ in frames]),
        quaternions=quat_make_continuous(np.array([f.pose.orientation for f, _ in frames])),
        velocities=np.array([f.twist.linear for f, _ in frames]),
        gripper=np.array([f.gripper_width for f, _ in frames]),
        skills=np.array([s for _, s in frames]),
        seed=seed)


def record_whole_task_demos(config: DemoConfig | None = None,
                            progress: Callable[[int, WholeTaskDemo], None] | None = None
                            ) -> list[WholeTaskDemo]:
    """``config.n_demos`` demonstrations in fresh simulated cells, demonstration i with
    seed ``config.seed + i`` (where the human puts the objects, the durations, the
    start pose and the sensor noise all follow it)."""
    from smach_introspection.robot.sim.config import SimConfig
    from smach_introspection.robot.sim.human import SimulatedHuman
    from smach_introspection.robot.sim.robot import SimRobot

    config = config or DemoConfig()
    demos = []
    for i in range(config.n_demos):
        seed = config.seed + i
        robot = SimRobot(SimConfig(seed=seed, objects=max(config.n_objects, 1)))
        try:
            human = SimulatedHuman(robot.cell, n_objects=config.n_objects)
            demo = record_whole_task_demo(robot, human, config,
                                          rng=np.random.default_rng([seed, 7]), seed=seed)
        finally:
            robot.close()
        demos.append(demo)
        if progress is not None:
            progress(i, demo)
    return demos


_DEMO_ARRAYS = ("times", "positions", "quaternions", "velocities", "gripper", "skills")


def save_demos(demos: Sequence[WholeTaskDemo], path: Any) -> Any:
    """Write demonstrations to one ``.npz`` (plain arrays, no pickles), atomically."""
    import io

    from smach_introspection.storage import atomic_write

    arrays = {"seeds": np.array([d.seed for d in demos], dtype=np.int64)}
    for i, demo in enumerate(demos):
        for name in _DEMO_ARRAYS:
            value = getattr(demo, name)
            arrays[f"{name}_{i}"] = value.astype(str) if name == "skills" else value
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return atomic_write(path, buffer.getvalue())


def load_demos(path: Any) -> list[WholeTaskDemo]:
    """The demonstrations of :func:`save_demos` (ValueError for another file)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            seeds = data["seeds"]
            return [WholeTaskDemo(*(data[f"{name}_{i}"] for name in _DEMO_ARRAYS), seed=int(seed))
                    for i, seed in enumerate(seeds)]
    except (KeyError, OSError, ValueError) as error:
        raise ValueError(f"{path}: not a file of whole-task demonstrations ({error})") from None


# --- 2. segmentation --------------------------------------------------------------------

@dataclass(frozen=True)
class SegmentationConfig:
    """The model and the post-processing of the segmentation."""

    signals: tuple[str, ...] = ("position", "velocity", "gripper")
    rate_hz: float = 10.0          # downsampled rate the model sees
    family: str = "shdp-var"       # of config/models.yaml; the keys below override it
    n_states: int = 12             # weak-limit truncation K (more than the 7 skills)
    n_iter: int = 150
    kappa: float = 50.0
    #: weight (in samples) of the MNIW prior's mean M = 0 on the VAR coefficients. With
    #: the book's 10 (K = 10 I) smooth 10-20 Hz data can make a state a near random walk
    #: (A ~ I), blind to where the hand is and how wide the gripper: pick (down) and lift
    #: (up) then share one state (3 of 4 fits on seeds 0-5 lost a skill so). 300 pulls A
    #: towards 0, so a state's intercept (its level) counts too (0 of 8 fits lost one).
    #: Chosen on the demonstrations of seeds 0-5 (2 objects), checked on seeds 100-105
    #: (README).
    prior_strength: float = 300.0
    min_duration: float = 0.5      # s: shorter runs of a state are merged away
    decoder: str = "viterbi"       # or "posterior" (the book's eq. 6.1, per-sample argmax)
    seed: int = 0
    model_config: str | None = None   # path of a models.yaml (None: the package's)

    def __post_init__(self) -> None:
        unknown = [s for s in self.signals if s not in SIGNALS]
        if unknown or not self.signals:
            raise ValueError(f"unknown signals {unknown or list(self.signals)} (known: {sorted(SIGNALS)})")
        if self.rate_hz <= 0 or self.min_duration < 0:
            raise ValueError("rate_hz must be positive and min_duration >= 0")
        if self.n_states < 2 or self.n_iter < 1:
            raise ValueError(f"need n_states >= 2 and n_iter >= 1, got {self.n_states}, {self.n_iter}")
        if self.decoder not in ("viterbi", "posterior"):
            raise ValueError(f"decoder must be viterbi or posterior, got {self.decoder!r}")


@dataclass(frozen=True)
class Segment:
    """Samples ``start`` .. ``end`` (exclusive, at the demonstration's rate) of
    demonstration ``demo``, in hidden state ``state``."""

    demo: int
    state: int
    start: int
    end: int

    @property
    def length(self) -> int:
        return self.end - self.start


def standardise(sequences: Sequence[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """z-scores with one mean and scale over all sequences (a constant column keeps
    scale 1), so that every demonstration is in the same units."""
    stacked = np.concatenate(sequences)
    mean, scale = stacked.mean(axis=0), stacked.std(axis=0)
    scale[scale < 1e-12] = 1.0
    return [(s - mean) / scale for s in sequences], mean, scale


def merge_short_runs(labels: np.ndarray, min_length: int) -> np.ndarray:
    """Relabel every run shorter than ``min_length`` samples as its longer neighbour
    (the shortest run first, until none is left), so that a state visited for a few
    samples at a transition does not make a segment of its own."""
    labels = np.asarray(labels).copy()
    while True:
        runs = true_segments(labels)
        if len(runs) < 2:
            return labels
        i = min(range(len(runs)), key=lambda r: runs[r][2] - runs[r][1])
        label, start, end = runs[i]
        if end - start >= min_length:
            return labels
        before = runs[i - 1] if i > 0 else None
        after = runs[i + 1] if i + 1 < len(runs) else None
        neighbour = max((r for r in (before, after) if r is not None), key=lambda r: r[2] - r[1])
        labels[start:end] = neighbour[0]


def segments_from_labels(labels: Sequence[np.ndarray], min_length: int = 1) -> list[Segment]:
    """The runs of every demonstration's state path, short ones merged."""
    out = []
    for d, z in enumerate(labels):
        for state, start, end in true_segments(merge_short_runs(np.asarray(z), min_length)):
            out.append(Segment(d, int(state), start, end))
    return out


def segment_demos(demos: Sequence[WholeTaskDemo], config: SegmentationConfig | None = None
                  ) -> tuple[list[np.ndarray], Any]:
    """Fit the sticky HDP-VAR-HMM on all demonstrations together; return each
    demonstration's state path at its own rate (the downsampled path held) and the
    fitted model."""
    from smach_introspection.models.config import load_model_config

    config = config or SegmentationConfig()
    if not demos:
        raise ValueError("no demonstrations to segment")
    step = max(1, int(round(1.0 / (config.rate_hz * float(np.median(np.diff(demos[0].times)))))))
    raw = [d.signals(config.signals)[::step] for d in demos]
    sequences, _, _ = standardise(raw)
    model = load_model_config(config.model_config).make(
        config.family, n_states=config.n_states, n_iter=config.n_iter, kappa=config.kappa,
        prior_strength=config.prior_strength, random_state=config.seed)
    model.fit(sequences)
    paths = []
    for demo, seq in zip(demos, sequences):
        z = model.predict(seq) if config.decoder == "viterbi" else model.predict_proba(seq).argmax(axis=1)
        paths.append(np.repeat(z, step)[:len(demo)])
    return paths, model


# --- 3. primitives, graph, DMPs ---------------------------------------------------------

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


# --- 4. comparison with the hand-written graph ------------------------------------------

def kitting_transitions() -> set[tuple[str, str]]:
    """The skill-to-skill transitions of the hand-written task, read off
    ``build_kitting_task``'s state machine: from each skill state's ``succeeded``, through
    the states that move no arm (NEXT_OBJECT, COUNT), to the next skill states. (Built
    with placeholder robot, world and DMPs: only its wiring is read.) Home -> Home (a
    task with no objects) is left out: a skill repeated back to back is one segment, so
    no segmentation can show a transition from a skill to itself."""
    from smach_introspection.skills import SkillState

    from .kitting import build_kitting_task

    task = build_kitting_task(None, None, {s: CartesianDMP() for s in SKILLS})  # type: ignore[arg-type]
    children = task.get_children()

    def reached(label: str | None, seen: set[str]) -> set[str]:
        if label is None or label not in children or label in seen:
            return set()           # a container outcome, or a loop of arm-less states
        state = children[label]
        if isinstance(state, SkillState):
            return {state.name}
        seen = seen | {label}
        return set().union(*(reached(t, seen) for t in task.get_transitions(label).values()))

    edges = set()
    for label, state in children.items():
        if isinstance(state, SkillState):
            target = task.get_transitions(label).get("succeeded")
            edges |= {(state.name, b) for b in reached(target, set()) if b != state.name}
    return edges


def boundaries(labels: Sequence[Any]) -> list[int]:
    """Indices where the label changes (the start of every run but the first)."""
    return [start for _, start, _ in true_segments(labels)[1:]]


def match_boundaries(truth: Sequence[int], found: Sequence[int], tolerance: int) -> int:
    """How many found boundaries match a true one within ``tolerance`` samples, each
    true and each found boundary used at most once (closest pairs first)."""
    pairs = sorted((abs(t - f), i, j) for i, t in enumerate(truth) for j, f in enumerate(found)
                   if abs(t - f) <= tolerance)
    used_t, used_f, hits = set(), set(), 0
    for _, i, j in pairs:
        if i not in used_t and j not in used_f:
            used_t.add(i)
            used_f.add(j)
            hits += 1
    return hits


def prf(hits: int, n_true: int, n_found: int) -> dict[str, float]:
    """precision = hits / found, recall = hits / true, F1 their harmonic mean (0 when
    undefined)."""
    precision = hits / n_found if n_found else 0.0
    recall = hits / n_true if n_true else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"precision": precision, "recall": recall, "f1": f1}


def majority_mapping(found: Sequence[Sequence[str]], truth: Sequence[Sequence[str]]
                     ) -> tuple[dict[str, str], float]:
    """Each primitive -> the skill most of its frames belong to, and the frame accuracy
    under that mapping (frames whose primitive maps to their true skill / all frames).
    Several primitives may map to one skill (over-segmentation costs boundary precision,
    not accuracy); a skill no primitive maps to loses all its frames."""
    counts: dict[str, Counter] = {}
    for f_seq, t_seq in zip(found, truth):
        for p, s in zip(f_seq, t_seq):
            counts.setdefault(p, Counter())[s] += 1
    mapping = {p: c.most_common(1)[0][0] for p, c in counts.items()}
    total = sum(len(t) for t in truth)
    right = sum(c[mapping[p]] for p, c in counts.items())
    return mapping, right / total if total else 0.0


def _collapse(seq: Sequence[str]) -> list[str]:
    return [x for i, x in enumerate(seq) if i == 0 or seq[i - 1] != x]


def edit_distance(a: Sequence[str], b: Sequence[str]) -> int:
    """Levenshtein distance (insertions, deletions, substitutions of one element)."""
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        prev, row[0] = row[0], i
        for j, y in enumerate(b, 1):
            prev, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, prev + (x != y))
    return row[-1]


def compare_with_kitting(demos: Sequence[WholeTaskDemo], learned: LearnedTaskGraph,
                         tolerance: float = 0.25) -> dict[str, Any]:
    """The learned graph against the hand-written kitting task.

    - ``primitives`` vs ``skills``: how many of each (7 skills: Home is one skill used
      twice).
    - boundaries: a true boundary is a frame where the demonstrated skill changes, a
      found one where the primitive changes (after merging short runs); a found boundary
      within ``tolerance`` s of a true one is a hit (one-to-one, closest first), pooled
      over demonstrations: precision = hits / found, recall = hits / true, F1 = 2PR/(P+R).
    - ``mapping``: primitive -> skill by majority of frames; ``frame_accuracy`` under it.
    - structure: each demonstration's primitive sequence mapped to skills (repeats
      collapsed) against its true skill sequence (``sequences_equal``, mean normalised
      edit distance), and the set of learned skill transitions against the hand-written
      ones (``kitting_transitions``): precision/recall, missing, extra, and
      ``structure_matches`` when the two sets are equal. ``not_demonstrated``: the
      hand-written transitions the demonstrations never show (retract -> pre_pick with
      one object), which no learning could find.
    """
    dt = learned.dt
    found_frames = []
    for d, demo in enumerate(demos):
        frames = np.empty(len(demo), dtype=object)
        for name, s in learned.segments:
            if s.demo == d:
                frames[s.start:s.end] = name
        found_frames.append(list(frames))
    true_frames = [list(d.skills) for d in demos]
    tol = int(round(tolerance / dt))
    hits = n_true = n_found = 0
    offsets = []
    for f, t in zip(found_frames, true_frames):
        tb, fb = boundaries(t), boundaries(f)
        hits += match_boundaries(tb, fb, tol)
        n_true += len(tb)
        n_found += len(fb)
        offsets += [min(abs(x - y) for y in fb) * dt for x in tb] if fb else []
    mapping, accuracy = majority_mapping(found_frames, true_frames)
    mapped = [_collapse([mapping[p] for p in seq]) for seq in learned.sequences]
    truth = [[s for s, _, _ in true_segments(t)] for t in true_frames]
    learned_edges = {(a, b) for seq in mapped for a, b in zip(seq, seq[1:])}
    shown = {(a, b) for seq in truth for a, b in zip(seq, seq[1:])}
    written = kitting_transitions()
    edge_hits = len(learned_edges & written)
    skills_used = sorted(set(SKILLS) & {s for t in true_frames for s in t})
    return {
        "tolerance_s": tolerance,
        "n_primitives": len({p for seq in learned.sequences for p in seq}),
        "n_skills": len(skills_used),
        "boundaries": {"true": n_true, "found": n_found, "hits": hits, **prf(hits, n_true, n_found),
                       "mean_offset_s": float(np.mean(offsets)) if offsets else None},
        "mapping": mapping,
        "skills_without_primitive": [s for s in skills_used if s not in mapping.values()],
        "frame_accuracy": accuracy,
        "sequences_equal": sum(m == t for m, t in zip(mapped, truth)),
        "n_demos": len(demos),
        "mean_edit_distance": float(np.mean([edit_distance(m, t) / len(t)
                                             for m, t in zip(mapped, truth)])),
        "mapped_sequences": mapped,
        "transitions": {**prf(edge_hits, len(written), len(learned_edges)),
                        "missing": sorted(written - learned_edges),
                        "extra": sorted(learned_edges - written),
                        "not_demonstrated": sorted(written - shown)},
        "structure_matches": learned_edges == written,
    }


# --- the whole pipeline -----------------------------------------------------------------

@dataclass
class TaskLearningResult:
    demos: list[WholeTaskDemo]
    learned: LearnedTaskGraph
    kitting_graph: Any
    comparison: dict[str, Any]
    seconds: dict[str, float]


def learn_from_demonstrations(demo_config: DemoConfig | None = None,
                              segmentation: SegmentationConfig | None = None,
                              tolerance: float = 0.25,
                              demos: Sequence[WholeTaskDemo] | None = None,
                              progress: Callable[[str], None] | None = None) -> TaskLearningResult:
    """Record (unless ``demos`` are given), segment, build the graph and the DMPs, and
    compare with the hand-written task. ``kitting_graph`` is the hand-written task's
    graph drawn the same way, from the demonstrated skill sequences (true labels)."""
    segmentation = segmentation or SegmentationConfig()
    say = progress or (lambda text: None)
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    if demos is None:
        demo_config = demo_config or DemoConfig()
        demos = record_whole_task_demos(demo_config, lambda i, d: say(
            f"demonstration {i + 1}/{demo_config.n_demos} (seed {d.seed}): {d.times[-1]:.1f} s"))
    demos = list(demos)
    seconds["record"] = time.perf_counter() - started
    started = time.perf_counter()
    paths, model = segment_demos(demos, segmentation)
    seconds["segment"] = time.perf_counter() - started
    started = time.perf_counter()
    learned = learn_task_graph(demos, paths, segmentation.min_duration)
    seconds["graph_and_dmps"] = time.perf_counter() - started
    comparison = compare_with_kitting(demos, learned, tolerance)
    mapping = comparison["mapping"]
    learned.graph = build_graph(learned.sequences, {p: f"~{mapping[p]}" for p in mapping})
    learned.info = {"n_demos": len(demos), "signals": list(segmentation.signals),
                    "rate_hz": segmentation.rate_hz, "family": segmentation.family,
                    "n_states": segmentation.n_states, "n_iter": segmentation.n_iter,
                    "kappa": segmentation.kappa, "prior_strength": segmentation.prior_strength,
                    "min_duration": segmentation.min_duration, "decoder": segmentation.decoder,
                    "seed": segmentation.seed, "active_states": int(model.n_active_states_),
                    "demo_seeds": [d.seed for d in demos]}
    truth = [[s for s, _, _ in true_segments(d.skills)] for d in demos]
    return TaskLearningResult(demos, learned, build_graph(truth), comparison, seconds)
