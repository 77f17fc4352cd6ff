"""Task graph from unstructured demonstrations: segmentation finds the boundaries of known
primitives, the graph counts their transitions, a DMP per primitive reproduces its
segment, the comparison metrics are the ones computed by hand, and the CLI refuses bad
arguments."""
from __future__ import annotations

import json

import numpy as np
import pytest

from smach_introspection.cli import main
from smach_introspection.tasks.kitting.plugin import PER_OBJECT
from smach_introspection.tasks.registry import load_task
from smach_introspection.tasks.task_learning import (
    DemoConfig,
    LearnedTaskGraph,
    Segment,
    SegmentationConfig,
    WholeTaskDemo,
    boundaries,
    build_graph,
    compare_with_task,
    dmp_rmse,
    edit_distance,
    fit_primitive_dmp,
    learn_task_graph,
    load_demos,
    majority_mapping,
    match_boundaries,
    merge_short_runs,
    prf,
    save_demos,
    segment_demos,
    task_transitions,
    transition_counts,
    true_segments,
)

KITTING = load_task("kitting")

DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # pointing down (x, y, z, w)


def synthetic_demo(plan, rng, seed=0, noise=2e-4):
    """A continuous demonstration through (label, goal, gripper width, duration) steps:
    in each, the hand heads for the goal at a constant speed (reached at the end), the
    velocity settling in 50 ms, the gripper at a level per step: piecewise linear
    dynamics, the kind of primitive a VAR state describes."""
    x, v = np.array([0.4, 0.0, 0.4]), np.zeros(3)
    pos, vel, grip, labels = [], [], [], []
    dt = 0.01
    for label, goal, width, duration in plan:
        goal = np.asarray(goal, float) + rng.normal(0, 0.005, 3)
        n = int(duration * rng.uniform(0.9, 1.1) / dt)
        target = (goal - x) / (n * dt)
        for _ in range(n):
            v = v + (target - v) * dt / 0.05
            x = x + dt * v
            pos.append(x)
            vel.append(v)
            grip.append(width)
            labels.append(label)
    positions = np.array(pos) + rng.normal(0, noise, (len(labels), 3))
    return WholeTaskDemo(np.arange(len(labels)) * dt, positions, np.tile(DOWN, (len(labels), 1)),
                         np.array(vel), np.array(grip), np.array(labels), seed)


def loop_plan():
    """A -> B -> C twice: out along x, down, back up and home (three distinct motions)."""
    one = [("A", [0.6, 0.0, 0.4], 0.08, 1.5), ("B", [0.6, 0.0, 0.2], 0.04, 1.5),
           ("C", [0.4, 0.0, 0.4], 0.08, 1.5)]
    return one + one


def kitting_plan():
    """The kitting skills in the hand-written order, one object (a cartoon of the cell)."""
    grasp, release = [0.45, -0.3, 0.05], [0.45, 0.3, 0.08]
    up = lambda p: [p[0], p[1], p[2] + 0.12]  # noqa: E731
    return [("home", [0.3, 0.0, 0.5], 0.08, 1.5), ("pre_pick", up(grasp), 0.08, 1.5),
            ("pick", grasp, 0.05, 1.0), ("lift", up(grasp), 0.05, 1.0),
            ("pre_place", up(release), 0.05, 2.0), ("place", release, 0.08, 1.0),
            ("retract", up(release), 0.08, 1.0), ("home", [0.3, 0.0, 0.5], 0.08, 1.5)]


FAST = SegmentationConfig(n_iter=100, n_states=6, seed=0)


@pytest.fixture(scope="module")
def loops():
    rng = np.random.default_rng(3)
    demos = [synthetic_demo(loop_plan(), rng, seed=i) for i in range(3)]
    paths, model = segment_demos(demos, FAST)
    return demos, paths, model


# --- segmentation and graph on a synthetic task ---------------------------------------

def test_segmentation_finds_known_primitive_boundaries_and_counts_their_transitions(loops):
    demos, paths, _ = loops
    learned = learn_task_graph(demos, paths, min_duration=0.5)
    result = compare_with_task(demos, learned, KITTING, tolerance=0.25)
    assert result["boundaries"]["true"] == 15          # 5 changes in each of 3 demos
    assert result["boundaries"]["f1"] >= 0.9
    assert result["frame_accuracy"] >= 0.9
    assert 3 <= result["n_primitives"] <= 6            # a motion may get two states, not more
    m = result["mapping"]
    assert sorted(set(m.values())) == ["A", "B", "C"]
    assert result["sequences_equal"] == 3
    # primitive transition counts, summed under the mapping: A->B and B->C twice per
    # demonstration, C->A once, nothing else
    counted: dict = {}
    for a, row in learned.transitions.items():
        for b, n in row.items():
            counted[(m[a], m[b])] = counted.get((m[a], m[b]), 0) + n
    assert counted == {("A", "B"): 6, ("B", "C"): 6, ("C", "A"): 3}
    assert sum(learned.starts.values()) == 3 and {m[p] for p in learned.starts} == {"A"}
    # the graph: one behaviour per (previous, next) primitive pair, counted once per time
    graph = learned.graph
    assert sum(b.count for b in graph.behaviours.values()) == sum(map(len, learned.sequences))
    for b in graph.behaviours.values():
        before = graph.nodes[b.start].label.removeprefix("after ")
        expected = learned.starts.get(b.name, 0) if b.start == "N0" else \
            learned.transitions[before].get(b.name, 0)
        assert b.count == expected
    assert sum(graph.transitions.values()) == sum(len(q) - 1 for q in learned.sequences)
    json.dumps(learned.to_dict())                      # JSON-ready throughout


def test_each_primitive_dmp_reproduces_its_segments(loops):
    demos, paths, _ = loops
    learned = learn_task_graph(demos, paths, min_duration=0.5)
    for primitive in learned.primitives.values():
        e = primitive.exemplar
        travel = np.linalg.norm(demos[e.demo].positions[e.end - 1] - demos[e.demo].positions[e.start])
        assert travel > 0.1                            # m: every primitive is a motion here
        assert primitive.reproduction_rmse < 0.03 * travel   # its own exemplar
        assert primitive.instance_rmse < 0.1 * travel        # the others, their start to goal
        assert primitive.exemplar in primitive.instances
        assert primitive.dmp.duration_ == pytest.approx((e.length - 1) * 0.01)


def test_the_learned_graph_file_gives_back_its_dmps_and_task_graph(loops, tmp_path):
    from smach_introspection.dmp import CartesianDMP
    from smach_introspection.recovery.graph import TaskGraph

    demos, paths, _ = loops
    learned = learn_task_graph(demos, paths, min_duration=0.5)
    data = json.loads(learned.save(tmp_path / "g.json").read_text())
    assert set(data["primitives"]) == set(learned.primitives)
    for name, primitive in learned.primitives.items():
        dmp = CartesianDMP.from_dict(data["primitives"][name]["dmp"])
        np.testing.assert_allclose(dmp.position_weights_, primitive.dmp.position_weights_)
    assert TaskGraph.from_dict(data["task_graph"]).to_dict() == learned.graph.to_dict()
    assert data["sequences"] == learned.sequences


def test_dmp_of_a_segment_and_its_error_on_another_motion():
    rng = np.random.default_rng(0)
    demo = synthetic_demo(loop_plan()[:2], rng, noise=0.0)
    first, second = [Segment(0, 0, s, e) for _, s, e in true_segments(demo.skills)]
    dmp = fit_primitive_dmp(demo, first)
    assert dmp.duration_ == pytest.approx(demo.times[first.end - 1])
    assert dmp_rmse(dmp, demo, first) < 1e-3
    np.testing.assert_allclose(dmp.goal_position_, demo.positions[first.end - 1])


# --- pieces, by hand ----------------------------------------------------------------

def test_short_runs_are_merged_into_the_longer_neighbour():
    z = np.array([0] * 5 + [1] * 2 + [2] * 8 + [3] + [2] * 3)
    np.testing.assert_array_equal(merge_short_runs(z, 3), [0] * 5 + [2] * 14)
    assert merge_short_runs(np.array([4, 4]), 10).tolist() == [4, 4]
    assert true_segments("aabccc") == [("a", 0, 2), ("b", 2, 3), ("c", 3, 6)]
    assert boundaries("aabccc") == [2, 3]


def test_boundary_matching_precision_recall_f1_by_hand():
    assert match_boundaries([10, 20, 30], [11, 25, 29, 50], 2) == 2
    assert match_boundaries([10], [9, 11], 2) == 1     # one-to-one
    assert match_boundaries([10, 12], [11], 2) == 1
    scores = prf(2, 3, 4)
    assert scores["precision"] == 0.5 and scores["recall"] == pytest.approx(2 / 3)
    assert scores["f1"] == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
    assert prf(0, 3, 0) == {"precision": 0.0, "recall": 0.0, "f1": 0.0}


def test_majority_mapping_and_frame_accuracy_by_hand():
    mapping, accuracy = majority_mapping([["a", "a", "b", "b", "b"], ["c"]],
                                         [["x", "x", "x", "y", "y"], ["y"]])
    assert mapping == {"a": "x", "b": "y", "c": "y"}
    assert accuracy == pytest.approx(5 / 6)
    assert edit_distance(["a", "b", "c"], ["a", "c"]) == 1
    assert edit_distance(["a", "b"], ["b", "a"]) == 2


def test_transition_counts_and_graph_by_hand():
    seqs = [["P0", "P1", "P2", "P1", "P2"], ["P0", "P1", "P2"]]
    transitions, starts, ends = transition_counts(seqs)
    assert transitions == {"P0": {"P1": 2}, "P1": {"P2": 3}, "P2": {"P1": 1}}
    assert starts == {"P0": 2} and ends == {"P2": 2}
    graph = build_graph(seqs, {"P1": "~pick"})
    counts = {b.key: b.count for b in graph.behaviours.values()}
    assert counts == {"N0->N1:P0": 2, "N1->N2:P1": 2, "N2->N3:P2": 3, "N3->N2:P1": 1}
    assert graph.nodes["N2"].label == "after P1 (~pick)"
    assert graph.transitions[("N2->N3:P2", "N3->N2:P1")] == 1
    from smach_introspection.recovery.graph import TaskGraph
    assert TaskGraph.from_dict(graph.to_dict()).to_dict() == graph.to_dict()
    assert '"N3" -> "N2" [label="P1 (1)"]' in graph.to_dot()


def _learned_from(demos, frames):
    """A LearnedTaskGraph whose segments are the runs of ``frames`` (per demo)."""
    segments, sequences = [], []
    for d, labels in enumerate(frames):
        runs = true_segments(labels)
        segments += [(name, Segment(d, 0, s, e)) for name, s, e in runs]
        sequences.append([name for name, _, _ in runs])
    return LearnedTaskGraph({}, sequences, segments, *transition_counts(sequences),
                            graph=build_graph(sequences))


def test_comparison_with_the_hand_written_task_by_hand():
    labels = np.repeat(["home", *PER_OBJECT, "home"], 50)
    demo = WholeTaskDemo(np.arange(400) * 0.01, np.zeros((400, 3)), np.tile(DOWN, (400, 1)),
                         np.zeros((400, 3)), np.zeros(400), labels)
    renamed = {s: f"P{i}" for i, s in enumerate(["home", *PER_OBJECT])}
    perfect = _learned_from([demo], [[renamed[s] for s in labels]])
    result = compare_with_task([demo], perfect, KITTING, tolerance=0.25)
    assert result["n_primitives"] == 7 and result["n_skills"] == 7
    assert result["boundaries"]["f1"] == 1.0 and result["frame_accuracy"] == 1.0
    assert result["sequences_equal"] == 1 and result["mean_edit_distance"] == 0.0
    # one object: retract -> pre_pick is never shown, the rest is the hand-written chain
    assert result["transitions"]["missing"] == [("retract", "pre_pick")]
    assert result["transitions"]["not_demonstrated"] == [("retract", "pre_pick")]
    assert result["transitions"]["precision"] == 1.0 and not result["structure_matches"]
    # pick's end found 0.4 s late (beyond 0.25 s) and pre_place split in two
    shifted = [renamed[s] for s in labels]
    shifted[150:190] = ["P2"] * 40
    shifted[225:250] = ["P9"] * 25
    worse = compare_with_task([demo], _learned_from([demo], [shifted]), KITTING, tolerance=0.25)
    b = worse["boundaries"]
    assert (b["true"], b["found"], b["hits"]) == (7, 8, 6)
    assert worse["frame_accuracy"] == pytest.approx((400 - 40) / 400)   # 40 lift frames under pick
    assert worse["mapping"]["P9"] == "pre_place" and worse["n_primitives"] == 8


def test_the_hand_written_transitions_are_read_off_the_tasks_state_machine():
    chain = ["pre_pick", "pick", "lift", "pre_place", "place", "retract"]
    assert task_transitions(KITTING) == {("home", "pre_pick"), *zip(chain, chain[1:]),
                                         ("retract", "pre_pick"), ("retract", "home")}


def test_a_task_that_cannot_be_learned_from_whole_demonstrations_says_why(tmp_path, capsys):
    from smach_introspection.tasks.plugin import TaskError

    # reach_back's machine reads its robot (it measures home) and it has no simulated scene
    with pytest.raises(TaskError, match="cannot be built without a robot"):
        task_transitions(load_task("reach_back"))
    assert main(["learn-graph", "--task", "reach_back", "--out", str(tmp_path / "out")]) == 2
    assert "has no simulated scene" in capsys.readouterr().err
    assert main(["learn-graph", "--task", "juggle", "--out", str(tmp_path / "out")]) == 2
    assert "unknown task 'juggle'" in capsys.readouterr().err
    with pytest.raises(TaskError, match="has no nominal run"):
        next(iter(load_task("reach_back").nominal_run(None, None, None, float, 1)))


# --- files and the CLI ------------------------------------------------------------------

def test_demonstrations_round_trip_and_a_wrong_file_is_refused(tmp_path):
    rng = np.random.default_rng(1)
    demos = [synthetic_demo(loop_plan()[:2], rng, seed=s) for s in (4, 5)]
    path = save_demos(demos, tmp_path / "d.npz")
    again = load_demos(path)
    assert [d.seed for d in again] == [4, 5]
    np.testing.assert_array_equal(again[1].positions, demos[1].positions)
    assert list(again[0].skills) == list(demos[0].skills)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a file of whole-task demonstrations"):
        load_demos(tmp_path / "bad.npz")


@pytest.mark.parametrize("argv, message", [
    (["--demos", "0"], "at least one demonstration"),
    (["--objects", "0"], "n_objects must be at least 1"),
    (["--signals", "position,force"], "unknown signals ['force']"),
    (["--tolerance", "0"], "--tolerance must be positive"),
    (["--rate", "-1"], "rate_hz must be positive"),
    (["--states", "1"], "n_states >= 2"),
    (["--load-demos", "/nonexistent/demos.npz"], "not a file of whole-task demonstrations"),
])
def test_learn_graph_refuses_bad_arguments(tmp_path, capsys, argv, message):
    assert main(["learn-graph", "--out", str(tmp_path / "out"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_learn_graph_needs_out(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["learn-graph"])
    assert exit_.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_learn_graph_on_saved_demonstrations_writes_graph_and_comparison(tmp_path, capsys):
    rng = np.random.default_rng(2)
    demos = [synthetic_demo(kitting_plan(), rng, seed=i) for i in range(3)]
    save_demos(demos, tmp_path / "demos.npz")
    out = tmp_path / "out"
    assert main(["learn-graph", "--out", str(out), "--load-demos", str(tmp_path / "demos.npz"),
                 "--iterations", "40", "--states", "10", "--no-png"]) == 0
    printed = capsys.readouterr().out
    assert "for 7 skills; boundaries within 0.25 s: precision" in printed
    assert "frame accuracy under the majority mapping" in printed
    comparison = json.loads((out / "comparison.json").read_text())
    learned = json.loads((out / "learned_graph.json").read_text())
    assert comparison["n_demos"] == 3 and comparison["boundaries"]["true"] == 21
    assert set(learned["primitives"]) == set(comparison["mapping"])
    assert learned["task_graph"]["format"] == "smach_introspection.task_graph"
    assert (out / "learned_graph.dot").read_text().startswith('digraph "learned_graph"')
    assert "pre_pick (3)" in (out / "kitting_graph.dot").read_text()
    assert not (out / "demos.npz").exists() and not (out / "learned_graph.png").exists()


# --- the simulated cell (one short demonstration) ---------------------------------------

def test_a_whole_task_demonstration_in_the_cell_is_one_continuous_path():
    from smach_introspection.tasks.task_learning import record_whole_task_demos

    demo, = record_whole_task_demos(KITTING, DemoConfig(n_demos=1, n_objects=1, seed=3))
    order = [s for s, _, _ in true_segments(demo.skills)]
    assert order == ["home", *PER_OBJECT, "home"]
    steps = np.linalg.norm(np.diff(demo.positions, axis=0), axis=1)
    assert steps.max() < 0.01                          # no jumps: the waits are cut at rest
    runs = {s: (a, b) for s, a, b in true_segments(demo.skills)}
    a, b = runs["lift"]
    assert demo.gripper[a:b].max() < 0.075             # holding the object while lifting
    a, b = runs["pre_pick"]
    assert demo.gripper[a:b].min() > 0.075             # open before the grasp
    assert np.ptp(demo.positions[slice(*runs["pick"]), 2]) > 0.1   # down by the approach height
