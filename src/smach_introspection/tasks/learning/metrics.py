"""How a learned task compares with the task's hand-written state machine (step 4 of
``tasks.task_learning``): boundary precision and recall, the majority mapping of
primitives to skills, sequence edit distances and the graphs' transitions."""
from __future__ import annotations

from collections import Counter
from typing import Any, Sequence

import numpy as np

from smach_introspection.dmp import CartesianDMP

from ..plugin import TaskError, TaskPlugin
from .graph import LearnedTaskGraph
from .recording import WholeTaskDemo, true_segments


def task_transitions(plugin: TaskPlugin) -> set[tuple[str, str]]:
    """The skill-to-skill transitions of the task's hand-written state machine
    (``plugin.build``): from each skill state's ``succeeded``, through the states that
    move no arm (waiting for an object, counting it), to the next skill states. (Built with no
    robot, no world and placeholder DMPs: only its wiring is read.) A skill to itself
    (home to home, in a run with nothing to do) is left out: a skill repeated back
    to back is one segment, so no segmentation can show it."""
    from smach_introspection.skills import SkillState

    try:
        task = plugin.build(None, None, {s: CartesianDMP() for s in plugin.skills})  # type: ignore[arg-type]
    except Exception as error:  # a task whose build reads its robot or world
        raise TaskError(f"task {plugin.name!r}: its state machine cannot be built without a robot "
                        f"and a world, so its transitions cannot be read ({error})") from error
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


def compare_with_task(demos: Sequence[WholeTaskDemo], learned: LearnedTaskGraph,
                      plugin: TaskPlugin, tolerance: float = 0.25) -> dict[str, Any]:
    """The learned graph against the task's hand-written state machine.

    - ``primitives`` vs ``skills``: how many of each (kitting's 7 skills: Home is one
      skill used twice).
    - boundaries: a true boundary is a frame where the demonstrated skill changes, a
      found one where the primitive changes (after merging short runs); a found boundary
      within ``tolerance`` s of a true one is a hit (one-to-one, closest first), pooled
      over demonstrations: precision = hits / found, recall = hits / true, F1 = 2PR/(P+R).
    - ``mapping``: primitive -> skill by majority of frames; ``frame_accuracy`` under it.
    - structure: each demonstration's primitive sequence mapped to skills (repeats
      collapsed) against its true skill sequence (``sequences_equal``, mean normalised
      edit distance), and the set of learned skill transitions against the hand-written
      ones (``task_transitions``): precision/recall, missing, extra, and
      ``structure_matches`` when the two sets are equal. ``not_demonstrated``: the
      hand-written transitions the demonstrations never show (on to the next object's
      first skill, in demonstrations of one object), which no learning could find.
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
    written = task_transitions(plugin)
    edge_hits = len(learned_edges & written)
    skills_used = sorted(set(plugin.skills) & {s for t in true_frames for s in t})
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
