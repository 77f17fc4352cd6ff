"""The evaluation protocol's fold loops on synthetic skills with known anomalies, and the
results they return."""
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from smach_introspection.introspection.evaluation import (
    DetectionScores, DiagnosisResult, Execution, IdentificationScores, LabelRecall, SkillData,
    _run_folds, _split, evaluate_detection, evaluate_identification)
from smach_introspection.introspection.identification import score_identification, summarise
from smach_introspection.introspection.scoring import score_execution, tally
from smach_introspection.models import StickyHDPVARHMM
from smach_introspection.models.synthetic import SwitchingVAR

RATE = 10.0


def _skills():
    data = {}
    for i in range(2):
        process = SwitchingVAR.random(n_modes=2, n_features=3, seed=i, noise_scale=0.3)
        runs, _ = process.sample_many(10, (120, 160), seed=3)
        data[f"s{i}"] = SkillData(f"s{i}", nominal=[
            Execution(np.arange(len(r)) / RATE, r * 5.0 + 2.0) for r in runs[:6]])
        for r in runs[6:]:
            bumped = r * 5.0 + 2.0
            bumped[80:95] += 8.0                                      # an anomaly at 8.0 s
            data[f"s{i}"].anomalous.append(
                Execution(np.arange(len(r)) / RATE, bumped, (8.0,), ("bump",)))
    return data


def test_detection_protocol_counts_every_held_out_execution_once():
    data = _skills()
    estimator = StickyHDPVARHMM(n_states=4, n_iter=60)
    result = evaluate_detection(data, estimator, ["gradient", "hidden_state"], folds=3,
                                tolerance=1.0)
    for method in ("gradient", "hidden_state"):
        r = result[method]
        assert r.nominal_executions == 12 and r.anomalous_executions == 8
        assert r.tn + r.nominal_flagged_rate * 12 == 12
        assert r.tp + r.fn == 8
        assert r.recall >= 0.75 and r.nominal_flagged_rate <= 0.25
        assert set(r.per_skill) == {"s0", "s1"}
        assert sum(s.tp for s in r.per_skill.values()) == r.tp
        assert r.recall_per_label["bump"].executions == 8
        assert r.recall_per_label["bump"].recall == r.recall
        assert 0.0 <= r.mean_detection_delay <= 1.0


def test_identification_over_folds_with_one_scaler_for_all_skills():
    data = _skills()
    result = evaluate_identification(data, StickyHDPVARHMM(n_states=4, n_iter=60), folds=3)
    for method in ("loglik", "gradient"):
        r = result[method]
        assert r.executions == 12 and r.accuracy >= 0.9
        assert set(r.per_skill) == {"s0", "s1"}
        assert sum(s.executions for s in r.per_skill.values()) == 12
        assert sum(sum(row.values()) for row in r.confusion.values()) == 12


def test_skills_with_too_few_nominal_runs_are_skipped():
    data = _skills()
    data["s1"].nominal = data["s1"].nominal[:1]
    result = evaluate_detection(data, StickyHDPVARHMM(n_states=4, n_iter=30), ["gradient"])
    assert set(result["gradient"].per_skill) == {"s0"}


def test_recorded_runs_are_folded_whole_across_skills_and_kinds():
    # names as `record` writes them: every execution of a run goes to one fold, so test
    # executions come from seeds (cells, objects, noise) their models never saw
    data = _skills()
    for s, item in data.items():
        for i, e in enumerate(item.nominal + item.anomalous):
            e.name = f"run{i % 5:03d}_seed{100 + i % 5}_{s}{i}"
    assert data["s0"].nominal[0].run == "run000_seed100"
    fold_of = _run_folds(data, 3, seed=0)
    assert sorted(fold_of) == [f"run{i:03d}_seed{100 + i}" for i in range(5)]
    assert sorted(set(fold_of.values())) == [0, 1, 2]
    for item in data.values():
        for executions in (item.nominal, item.anomalous):
            folds = _split(executions, fold_of, 3)
            assert sorted(np.concatenate(folds).tolist()) == list(range(len(executions)))
            for f, test in enumerate(folds):
                assert {executions[i].run for i in test} <= {r for r, g in fold_of.items() if g == f}
    result = evaluate_detection(data, StickyHDPVARHMM(n_states=4, n_iter=30), ["gradient"])
    assert result["gradient"].nominal_executions == 12
    # names without a run, or fewer runs than folds: folds over executions as before
    data["s1"].nominal[0].name = "trial_7"
    assert _run_folds(data, 3, seed=0) is None


def test_a_combined_method_flags_when_either_detector_does():
    data = _skills()
    traces = []
    result = evaluate_detection(data, StickyHDPVARHMM(n_states=4, n_iter=40),
                                ["gradient", "loglik", "gradient+loglik"], folds=3,
                                keep_traces=traces)
    for trace in traces:
        either = trace.flags["gradient"] | trace.flags["loglik"]
        assert np.array_equal(trace.flags["gradient+loglik"], either)
    combined, parts = result["gradient+loglik"], (result["gradient"], result["loglik"])
    assert combined.tp >= max(p.tp for p in parts)
    assert combined.tn <= min(p.tn for p in parts)


def test_scores_write_the_json_of_the_evaluate_command():
    outcomes = [score_execution("s0", np.arange(5.0), [0, 0, 1, 0, 0], (2.0,), 1.0, ("bump",)),
                score_execution("s0", np.arange(5.0), [0, 0, 0, 0, 0], (), 1.0),
                score_execution("s1", np.arange(5.0), [1, 0, 0, 0, 0], (), 1.0)]
    scores = DetectionScores.of(outcomes)
    assert scores.to_dict() == tally(outcomes)
    assert list(scores.to_dict()) == list(tally(outcomes))
    assert scores.per_skill["s1"].nominal_flagged_rate == 1.0
    assert scores.recall_per_label == {"bump": LabelRecall(1, 1.0)}
    with pytest.raises(FrozenInstanceError):
        scores.tp = 3
    identified = [score_identification("a", ["b", "a", "a"]),
                  score_identification("b", [None, "a"])]
    scores = IdentificationScores.of(identified)
    assert scores.to_dict() == summarise(identified)
    assert list(scores.to_dict()) == list(summarise(identified))
    assert scores.confusion == {"a": {"a": 1}, "b": {"a": 1}} and scores.accuracy == 0.5


def test_a_diagnosis_result_writes_lists_in_its_json():
    result = DiagnosisResult("ensemble", 3, (("pick", "run0_pick1", "slip", 2.5, "too early"),),
                             0.5, 0.4, 0.7, ("slip", "wall"), ((1, 0), (1, 1)), (2, 2),
                             {"slip": 1, "wall": 2})
    assert result.to_dict() == {
        "method": "ensemble", "windows": 3,
        "skipped": [["pick", "run0_pick1", "slip", 2.5, "too early"]],
        "accuracy": 0.5, "macro_f1": 0.4, "log_loss": 0.7, "classes": ["slip", "wall"],
        "confusion": [[1, 0], [1, 1]], "trained_per_fold": [2, 2],
        "class_counts": {"slip": 1, "wall": 2}}
