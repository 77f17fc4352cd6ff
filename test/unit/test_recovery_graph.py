"""The task graph (book 6.3; ``recovery/graph.py``): milestones from the skills,
exploring nodes N_ij and N_ijk from taught recoveries, counts, JSON and DOT/PNG."""
from __future__ import annotations

import json

import pytest

from smach_introspection.recovery import TaskGraph, TaskGraphError, render_png

KITTING = ("home", "pre_pick", "pick", "lift", "pre_place", "place", "retract")


def test_milestones_and_behaviours_follow_the_skills():
    g = TaskGraph.chain(KITTING)
    assert list(g.nodes) == [f"N{i}" for i in range(8)]
    assert g.nodes["N0"].label == "start" and g.nodes["N5"].label == "after pre_place"
    assert [(b.name, b.start, b.goal) for b in g.leaving("N4")] == [("pre_place", "N4", "N5")]
    with pytest.raises(TaskGraphError, match="distinct"):
        TaskGraph.chain(["a", "a"])
    with pytest.raises(TaskGraphError, match="milestone labels"):
        TaskGraph.chain(["a", "b"], labels=["x"])


def test_a_taught_recovery_adds_an_exploring_branch_to_the_same_milestone():
    g = TaskGraph.chain(KITTING)
    taught, then = g.add_exploring_node("pre_place", "over_the_lid", "wall_collision")
    assert (taught.start, taught.goal, taught.kind, taught.label) == \
        ("N4", "N4.1", "demonstrated", "wall_collision")
    assert (then.name, then.start, then.goal) == ("pre_place", "N4.1", "N5")
    assert g.nodes["N4.1"].kind == "exploring" and g.nodes["N4.1"].parent == "N4"
    assert g.recoveries("N4->N5:pre_place", "wall_collision") == [taught]
    assert g.recoveries("N4->N5:pre_place", "tool_collision") == []
    # the skill keeps its place first among the behaviours that leave N4
    assert [b.name for b in g.leaving("N4")] == ["pre_place", "over_the_lid"]
    # "pre_place" now names two behaviours: the key says which
    with pytest.raises(TaskGraphError, match="2 behaviours are named 'pre_place'"):
        g.behaviour("pre_place")
    second, _ = g.add_exploring_node("N4->N5:pre_place", "around_the_lid", "wall_collision")
    assert second.goal == "N4.2"
    # a recovery for the branch's own continuation: N_ijk on that branch
    deeper, rest = g.add_exploring_node(then.key, "higher", "wall_collision")
    assert (deeper.start, deeper.goal, rest.goal) == ("N4.1", "N4.1.1", "N5")
    assert g.nodes["N4.1.1"].parent == "N4.1"


def test_counts_of_runs_transitions_and_reversals():
    g = TaskGraph.chain(KITTING)
    for _ in range(3):
        g.record_run("lift")
        g.record_transition("lift", "pre_place")
    g.record_transition("retract", "pre_pick")          # the next object
    g.record_reversal("lift", "human_collision_with_object", "pick")
    g.record_reversal("lift", "human_collision_with_object", "pick")
    assert g.behaviour("lift").count == 3
    assert g.transitions[("N3->N4:lift", "N4->N5:pre_place")] == 3
    assert g.transitions[("N6->N7:retract", "N1->N2:pre_pick")] == 1
    assert g.reversals[("N3->N4:lift", "human_collision_with_object", "N2->N3:pick")] == 2
    with pytest.raises(TaskGraphError, match="no behaviour 'fly'"):
        g.record_run("fly")
    with pytest.raises(TaskGraphError, match="anomaly label"):
        g.record_reversal("lift", "", "pick")


def test_json_round_trip_atomic_save_and_corrupt_files(tmp_path):
    g = TaskGraph.chain(KITTING)
    g.add_exploring_node("pre_place", "over_the_lid", "wall_collision")
    g.record_run("pick")
    g.record_transition("pick", "lift")
    g.record_reversal("lift", "object_slip", "pick")
    path = g.save(tmp_path / "graph.json")
    assert [p.name for p in tmp_path.iterdir()] == ["graph.json"]   # no temporary file left
    assert TaskGraph.load(path) == g
    data = json.loads(path.read_text())
    for broken, message in (
            ({**data, "format": "other"}, "not a smach_introspection.task_graph"),
            ({**data, "version": 9}, "version 9"),
            ({**data, "nodes": data["nodes"][:3]}, "unknown node"),
            ({**data, "transitions": [["pick", "lift", -1]]}, "counts are integers"),
            ({**data, "nodes": [{"id": "X1", "kind": "milestone", "label": ""}]}, "node ids"),
            ({k: v for k, v in data.items() if k != "behaviours"}, "malformed")):
        path.write_text(json.dumps(broken))
        with pytest.raises(TaskGraphError, match=message):
            TaskGraph.load(path)
    path.write_text("{not json")
    with pytest.raises(TaskGraphError, match="not JSON"):
        TaskGraph.load(path)
    with pytest.raises(TaskGraphError, match="cannot read"):
        TaskGraph.load(tmp_path / "missing.json")


def test_dot_and_png_show_the_new_node(tmp_path):
    g = TaskGraph.chain(KITTING)
    before = g.to_dot("kitting")
    taught, _ = g.add_exploring_node("pre_place", "over_the_lid", "wall_collision")
    g.record_reversal("lift", "human_collision_with_object", "pick")
    after = g.to_dot("kitting", active=["N4.1", taught.key])
    assert "N4.1" not in before and '"N4.1" [label="N4.1: over_the_lid (wall_collision)", ' \
        'shape=diamond, style=filled' in after
    assert '"N4" -> "N4.1" [label="over_the_lid (0)", color=blue, penwidth=2, ' in after
    assert '"N3" -> "N2" [label="human_collision_with_object: lift->pick (1)", style=dashed' in after
    small = render_png(before, tmp_path / "before.png").read_bytes()
    big = render_png(after, tmp_path / "after.png").read_bytes()
    assert small[:8] == big[:8] == b"\x89PNG\r\n\x1a\n" and len(big) > len(small)
    with pytest.raises(TaskGraphError, match="dot failed"):
        render_png("digraph {", tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()
