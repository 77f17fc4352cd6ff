"""``evaluate recovery``'s summary (pipeline/recovery_runs.py): the rates it reports,
computed on hand-made run results."""
from __future__ import annotations

from pathlib import Path

import pytest

from smach_introspection.pipeline.recovery_runs import RecoveryRunConfig, RunResult, summarise


def run(i, completed, events=(), placed=4):
    """A run whose episode's end has ``placed`` (None: a task that places nothing)."""
    recoveries = [{"label": label, "action": action, "succeeded": ok} for label, action, ok in events]
    end = {"completed": completed, **({} if placed is None else {"placed": placed})}
    return RunResult(i, 100 + i, "succeeded" if completed else "failed", 60.0, [],
                     recoveries, sum(a in ("asked", "demonstrated") for _, a, _ in events),
                     completed=completed, end=end)


def test_the_rates_count_the_right_runs():
    results = [
        run(0, False, [("wall", "asked", False), ("wall", "asked", False), ("wall", "demonstrated", True)]),
        run(1, True, [("wall", "taught", True)]),
        run(2, True, [("wall", "taught", True), ("tool", "asked", True)]),
        run(3, False, [("wall", "taught", False)], placed=2),
        run(4, True, [("wall", "taught", True)]),
    ]
    config = RecoveryRunConfig(Path("m"), Path("s"), runs=5)
    summary = summarise(results, None, config, 1.0, "wall_collision")
    assert summary.completion_rate == pytest.approx(3 / 5)
    assert summary.placed_rate == pytest.approx((4 * 4 + 2) / 5 / 4)
    assert summary.human_requests == 4
    # after the last request (run 2): runs 3 and 4
    assert summary.unaided_rate_after_learning == pytest.approx(0.5) and summary.runs_after_learning == 2
    # after the first demonstration (run 0): runs 1-4, completed with nobody asked: 1 and 4
    assert summary.unaided_after_demonstration_rate == pytest.approx(0.5)
    assert summary.runs_after_demonstration == 4
    # ... and completed without another demonstration: 1, 2 and 4
    assert summary.no_demonstration_after_demonstration_rate == pytest.approx(0.75)
    assert summary.recoveries["wall"] == {"attempted": 7, "succeeded": 4}
    assert summary.recoveries["tool"] == {"attempted": 1, "succeeded": 1}


def test_without_a_demonstration_there_is_no_after():
    summary = summarise([run(0, True), run(1, True)], None,
                        RecoveryRunConfig(Path("m"), Path("s"), runs=2), 1.0, "wall_collision")
    assert summary.unaided_after_demonstration_rate is None
    assert summary.unaided_rate_after_learning == 1.0 and summary.runs_after_learning == 2


def test_the_obstacle_rate_counts_only_the_questions_after_a_contact_with_it():
    """A run passes the raised lid alone when no request followed a contact with it
    within CONTACT_WINDOW; a question after another anomaly does not count."""
    def contact_run(i, events, contacts, completed=True):
        r = run(i, completed, [(label, action, True) for label, action, _ in events])
        for e, (_, _, t) in zip(r.recoveries, events):
            e["time"] = t
        r.injected = [{"label": "wall_collision", "time": t, "skill": "pre_place"} for t in contacts]
        return r

    results = [
        contact_run(0, [("wall_collision", "demonstrated", 10.2)], [10.0]),
        contact_run(1, [("wall_collision", "taught", 10.2), ("tool_collision", "asked", 30.2)], [10.0]),
        contact_run(2, [("tool_collision", "asked", 10.3)], [10.0]),      # the lid, named a tool
        contact_run(3, [("wall_collision", "taught", 10.2)], [10.0], completed=False),
        contact_run(4, [("human_collision", "asked", 10.2)], [9.6]),     # 0.6 s before: another
    ]
    persistent = RecoveryRunConfig(Path("m"), Path("s"), runs=5, anomalies=("wall_collision",))
    summary = summarise(results, None, persistent, 1.0, "wall_collision")
    assert summary.obstacle_unaided_after_demonstration_rate == pytest.approx(2 / 4)
    assert summary.unaided_after_demonstration_rate == pytest.approx(0.0)
    accidental = summarise(results, None, RecoveryRunConfig(Path("m"), Path("s"), runs=5), 1.0,
                           "wall_collision")
    assert accidental.obstacle_unaided_after_demonstration_rate is None
    # a task with no persistent obstacle has no such rate, whatever the labels
    assert summarise(results, None, persistent, 1.0, None).obstacle_unaided_after_demonstration_rate is None


def test_a_run_result_has_no_task_fields_but_its_episodes_end():
    import dataclasses

    names = [f.name for f in dataclasses.fields(RunResult)]
    assert names == ["run", "seed", "outcome", "sim_time", "injected", "recoveries",
                     "human_requests", "completed", "end"]
    # the placed rate only where the episode's end counts placed objects
    results = [run(0, True, placed=None), run(1, False, placed=None)]
    config = RecoveryRunConfig(Path("m"), Path("s"), runs=2, task="reach_back")
    summary = summarise(results, None, config, 1.0, None)
    assert summary.placed_rate is None and summary.completion_rate == 0.5
    assert summary.config["task"] == "reach_back" and summary.per_run[0].end == {"completed": True}


def test_the_summary_file_has_the_keys_the_report_reads():
    import json

    summary = summarise([run(0, True, [("wall", "asked", True)]), run(1, False)], None,
                        RecoveryRunConfig(Path("m"), Path("s"), runs=2), 1.0, "wall_collision")
    summary.graphs = {"before": {"dot": "graph_before.dot"}}
    data = json.loads(json.dumps(summary.to_dict()))
    assert list(data) == [
        "completion_rate", "placed_rate", "human_requests", "unaided_rate_after_learning",
        "runs_after_learning", "unaided_after_demonstration_rate", "runs_after_demonstration",
        "no_demonstration_after_demonstration_rate", "obstacle_unaided_after_demonstration_rate",
        "runs", "recoveries", "reverse_distribution", "taught", "config", "elapsed_s", "per_run",
        "graphs"]
    assert [r["completed"] for r in data["per_run"]] == [True, False]
    assert [r["end"]["placed"] for r in data["per_run"]] == [4, 4]
    assert data["recoveries"] == {"wall": {"attempted": 1, "succeeded": 1}}
    assert data["config"]["models"] == "m" and data["graphs"]["before"]["dot"] == "graph_before.dot"
