"""A task graph from unstructured demonstrations (book 3.3.1, 6.4.1, Figs. 6.7-6.8).

A hand-written task (a plug-in, ``tasks/plugin.py``; kitting by default) names its
skills and wires them by hand. Here the task is shown instead, as whole, untagged
kinesthetic demonstrations, and its structure is learned from them:

1. **Demonstrations** (:func:`record_whole_task_demos`): in the simulated cell, the
   task's nominal run (``TaskPlugin.nominal_run``: its scripted per-skill paths;
   kitting: home, then pre-pick ... retract per object, then home, on the objects the
   simulated human really puts down, their place and yaw varying with the seed) chained
   into one continuous trajectory per demonstration, with each skill's duration varied
   by ``duration_jitter``. The true skill of every frame is kept, for the evaluation
   only.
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
4. **Comparison** (:func:`compare_with_task`) with the hand-written graph, see there.

Each step has its module in ``tasks.learning`` (``recording``, ``segmentation``,
``graph``, ``metrics``); this module runs them in order and keeps their public names.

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

import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from .plugin import TaskPlugin

from .learning.graph import (
    LearnedTaskGraph,
    Primitive,
    build_graph,
    dmp_rmse,
    fit_primitive_dmp,
    learn_task_graph,
    primitive_names,
    transition_counts,
)
from .learning.metrics import (
    boundaries,
    compare_with_task,
    edit_distance,
    majority_mapping,
    match_boundaries,
    prf,
    task_transitions,
)
from .learning.recording import (
    SIGNALS,
    DemoConfig,
    WholeTaskDemo,
    load_demos,
    record_whole_task_demo,
    record_whole_task_demos,
    save_demos,
    true_segments,
)
from .learning.segmentation import (
    Segment,
    SegmentationConfig,
    merge_short_runs,
    segment_demos,
    segments_from_labels,
    standardise,
)

__all__ = [
    "SIGNALS", "DemoConfig", "LearnedTaskGraph", "Primitive", "Segment",
    "SegmentationConfig", "TaskLearningResult", "WholeTaskDemo", "boundaries", "build_graph",
    "compare_with_task", "dmp_rmse", "edit_distance", "fit_primitive_dmp",
    "learn_from_demonstrations", "learn_task_graph", "load_demos",
    "majority_mapping", "match_boundaries", "merge_short_runs", "prf", "primitive_names",
    "record_whole_task_demo", "record_whole_task_demos", "save_demos", "segment_demos",
    "segments_from_labels", "standardise", "task_transitions", "transition_counts",
    "true_segments",
]


@dataclass
class TaskLearningResult:
    demos: list[WholeTaskDemo]
    learned: LearnedTaskGraph
    task_graph: Any
    comparison: dict[str, Any]
    seconds: dict[str, float]


def learn_from_demonstrations(task: TaskPlugin, demo_config: DemoConfig | None = None,
                              segmentation: SegmentationConfig | None = None,
                              tolerance: float = 0.25,
                              demos: Sequence[WholeTaskDemo] | None = None,
                              progress: Callable[[str], None] | None = None) -> TaskLearningResult:
    """Record ``task``'s whole demonstrations (unless ``demos`` are given), segment,
    build the graph and the DMPs, and compare with the hand-written task. ``task_graph``
    is the hand-written task's graph drawn the same way, from the demonstrated skill
    sequences (true labels)."""
    segmentation = segmentation or SegmentationConfig()
    say = progress or (lambda text: None)
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    if demos is None:
        demo_config = demo_config or DemoConfig()
        demos = record_whole_task_demos(task, demo_config, lambda i, d: say(
            f"demonstration {i + 1}/{demo_config.n_demos} (seed {d.seed}): {d.times[-1]:.1f} s"))
    demos = list(demos)
    seconds["record"] = time.perf_counter() - started
    started = time.perf_counter()
    paths, model = segment_demos(demos, segmentation)
    seconds["segment"] = time.perf_counter() - started
    started = time.perf_counter()
    learned = learn_task_graph(demos, paths, segmentation.min_duration)
    seconds["graph_and_dmps"] = time.perf_counter() - started
    comparison = compare_with_task(demos, learned, task, tolerance)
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
