"""The detection protocol's scoring of one execution."""
import numpy as np
import pytest

from smach_introspection.introspection.scoring import score_execution, tally

TIMES = np.arange(0.0, 10.0, 0.1)


def _flags(*at):
    flags = np.zeros(len(TIMES), dtype=bool)
    for t in at:
        flags[int(round(t * 10))] = True
    return flags


def test_nominal_execution_is_a_false_positive_if_flagged_at_all():
    assert score_execution("s", TIMES, _flags(), [], 1.0).tn == 1
    outcome = score_execution("s", TIMES, _flags(9.9), [], 1.0)
    assert (outcome.fp, outcome.tn) == (1, 0)


@pytest.mark.parametrize("flag_at, expected", [
    (5.5, dict(tp=1, fn=0, fp=0)), (4.0, dict(tp=1, fn=0, fp=0)),   # within +-1 s
    (6.2, dict(tp=0, fn=1, fp=0)),                                    # too late
    (3.5, dict(tp=0, fn=1, fp=1)),                                    # too early: also an FP
])
def test_anomalous_execution_needs_a_flag_within_the_tolerance(flag_at, expected):
    outcome = score_execution("s", TIMES, _flags(flag_at), [5.0], 1.0)
    assert {k: getattr(outcome, k) for k in expected} == expected


def test_early_flag_and_a_timely_one_count_both_and_the_delay_is_the_timely_one():
    outcome = score_execution("s", TIMES, _flags(1.0, 5.3), [5.0], 1.0)
    assert (outcome.tp, outcome.fp) == (1, 1)
    assert outcome.delay == pytest.approx(0.3)


def test_tally_gives_precision_recall_f1_accuracy_per_skill_and_overall():
    outcomes = [score_execution("a", TIMES, _flags(5.2), [5.0], 1.0, ["slip"]),   # tp
                score_execution("a", TIMES, _flags(), [5.0], 1.0, ["bump"]),    # fn
                score_execution("b", TIMES, _flags(2.0), [], 1.0),        # fp
                score_execution("b", TIMES, _flags(), [], 1.0)]           # tn
    summary = tally(outcomes)
    assert (summary["tp"], summary["fn"], summary["fp"], summary["tn"]) == (1, 1, 1, 1)
    assert summary["precision"] == 0.5 and summary["recall"] == 0.5 and summary["f1"] == 0.5
    assert summary["accuracy"] == 0.5 and summary["nominal_flagged_rate"] == 0.5
    assert summary["mean_detection_delay"] == pytest.approx(0.2)
    assert summary["per_skill"]["a"]["recall"] == 0.5
    assert summary["per_skill"]["b"]["precision"] == 0.0
    assert summary["recall_per_label"] == {"bump": {"executions": 1, "recall": 0.0},
                                           "slip": {"executions": 1, "recall": 1.0}}
