"""``smach-introspection evaluate`` on the real Baxter skill (shared/datasets)."""
import json
import os
from pathlib import Path

import numpy as np
import pytest

from smach_introspection.cli import main

SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED",
                             Path(__file__).resolve().parents[3] / "shared"))
BIRL = SHARED / "datasets" / "birl-kitting-skill4"


@pytest.fixture
def birl():
    if not BIRL.is_dir():
        pytest.fail(f"the shared dataset is missing: {BIRL} (set SMACH_INTROSPECTION_SHARED)")
    return str(BIRL)


def test_detection_on_real_recordings_writes_every_method(birl, tmp_path, capsys):
    out = tmp_path / "detection.json"
    code = main(["evaluate", "detection", "--dataset", birl, "--set", "n_iter=60",
                 "--set", "covariance_type=diag", "--json", str(out)])
    assert code == 0
    report = json.loads(out.read_text())
    results = report["results"]
    # no gripper or tactile channels on this robot: no level watch
    assert set(results) == {"loglik", "loglik_derivative", "gradient", "hidden_state",
                            "end_state"}
    assert report["level"] is None
    for r in results.values():
        assert r["nominal_executions"] == 7 and r["anomalous_executions"] == 6
        assert r["tp"] + r["fn"] == 6 and r["tn"] <= 7
        assert 0.0 <= r["f1"] <= 1.0 and set(r["per_skill"]) == {"4"}
    assert max(r["f1"] for r in results.values()) >= 0.8   # seen: 1.0 (gradient)
    assert report["overrides"] == {"n_iter": 60, "covariance_type": "diag"}
    assert "gradient" in capsys.readouterr().out


def test_detection_side_by_side_over_model_families(birl, tmp_path, capsys):
    out = tmp_path / "compare.json"
    code = main(["evaluate", "detection", "--dataset", birl, "--model", "hmm,shdp-var",
                 "--method", "gradient,loglik", "--set", "n_iter=30", "--set", "order=1",
                 "--set", "covariance_type=diag", "--json", str(out)])
    assert code == 0
    report = json.loads(out.read_text())
    assert report["models"] == ["hmm", "shdp-var"] and report["model"] == "hmm"
    assert set(report["results_by_model"]) == {"hmm", "shdp-var"}
    assert report["results"] == report["results_by_model"]["hmm"]
    for results in report["results_by_model"].values():
        assert set(results) == {"gradient", "loglik"}
        assert all(r["tp"] + r["fn"] == 6 for r in results.values())
    table = capsys.readouterr().out.split("model ")[-1].splitlines()
    rows = [line.split()[:2] for line in table[1:] if line.strip()]
    assert rows == [["hmm", "gradient"], ["hmm", "loglik"], ["shdp-var", "gradient"],
                    ["shdp-var", "loglik"]]
    # a parameter no listed family has is an error, one some of them have is fine
    assert main(["evaluate", "detection", "--dataset", birl, "--model", "hmm,shdp",
                 "--set", "kapa=3"]) == 2
    assert "no family of hmm, shdp has it" in capsys.readouterr().err


def test_detection_with_a_level_watch_reports_its_detectors_and_combinations(birl, tmp_path,
                                                                             capsys):
    out = tmp_path / "level.json"
    code = main(["evaluate", "detection", "--dataset", birl, "--set", "n_iter=30",
                 "--set", "covariance_type=diag", "--level", "force.norm",
                 "--method", "gradient,level.end_state,gradient+level", "--json", str(out)])
    assert code == 0
    report = json.loads(out.read_text())
    assert report["level"] == {"channels": ["robotiq_force_sensor.wrench.force.norm.dividedby10"],
                               "model": "shdp", "detectors": ["gradient", "end_state"]}
    results = report["results"]
    assert set(results) == {"gradient", "level.end_state", "gradient+level"}
    # or-ing in more detectors can only add flags
    assert results["gradient+level"]["tp"] >= results["gradient"]["tp"]
    assert (results["gradient+level"]["nominal_flagged_rate"]
            >= results["gradient"]["nominal_flagged_rate"])
    assert main(["evaluate", "detection", "--dataset", birl, "--level", "none",
                 "--method", "gradient+level"]) == 2
    assert "unknown method" in capsys.readouterr().err
    assert main(["evaluate", "detection", "--dataset", birl, "--level-model", "magic"]) == 2
    assert "unknown model family" in capsys.readouterr().err


def test_identification_needs_two_skills_worth_of_data_but_runs_on_one(birl, capsys):
    assert main(["evaluate", "identification", "--dataset", birl, "--set", "n_iter=30",
                 "--method", "loglik"]) == 0
    assert "loglik" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--method", "magic"], "unknown method"),
    (["--set", "n_iter"], "KEY=VALUE"),
    (["--set", "kapa=5"], "kapa"),
    (["--model", "nope"], "unknown model family"),
    (["--skills", "9"], "no trials of skills"),
    (["--channels", "sonar"], "sonar"),
])
def test_bad_arguments_get_a_clear_error(birl, capsys, argv, message):
    assert main(["evaluate", "detection", "--dataset", birl, *argv]) == 2
    assert message in capsys.readouterr().err


def test_diagnosis_on_real_recordings(birl, tmp_path):
    out = tmp_path / "diagnosis.json"
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--window", "1.0", "--folds", "3",
                 "--json", str(out)]) == 0
    result = json.loads(out.read_text())["results"]
    assert result["windows"] == 6 and result["classes"] == ["human_collision", "tool_collision"]
    assert np.sum(result["confusion"]) == 6
    assert result["class_counts"] == {"human_collision": 1, "tool_collision": 5}
    assert 0.0 <= result["accuracy"] <= 1.0


def test_diagnosis_on_a_share_of_each_training_fold(birl, tmp_path, capsys):
    out = tmp_path / "diagnosis.json"
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--window", "1.0", "--folds", "3",
                 "--train-fraction", "0.5", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["train_fraction"] == 0.5
    # 4 training windows per fold in full: 2 of its 3 or 4 tool collisions are kept, and
    # the one human collision where it is in the training fold (twice of three)
    assert sorted(report["results"]["trained_per_fold"]) == [2, 3, 3]
    assert np.sum(report["results"]["confusion"]) == 6
    assert "training windows per fold" in capsys.readouterr().out
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--train-fraction", "0"]) == 2
    assert "train_fraction must be in (0, 1]" in capsys.readouterr().err


def test_diagnosis_needs_two_classes(birl, tmp_path, capsys):
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--window", "30"]) == 2
    assert "at least 2 anomaly classes" in capsys.readouterr().err


def test_plots_are_written_as_png(birl, tmp_path):
    plots = tmp_path / "plots"
    assert main(["evaluate", "detection", "--dataset", birl, "--set", "n_iter=30",
                 "--method", "loglik,gradient", "--plots", str(plots)]) == 0
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--folds", "3",
                 "--plots", str(plots)]) == 0
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["4_gradient.png", "4_loglik.png", "diagnosis_confusion.png",
                     "roc_loglik_c.png"]
    for path in plots.iterdir():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_diagnosis_windows_can_be_asymmetric(birl, tmp_path):
    out = tmp_path / "diagnosis.json"
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--window", "0.5", "--after", "1.5",
                 "--folds", "3", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert (report["window"], report["after"]) == (0.5, 1.5)
    assert report["results"]["windows"] == 6


def test_diagnosis_windows_can_be_padded_and_without_contact_features(birl, tmp_path):
    out = tmp_path / "diagnosis.json"
    assert main(["evaluate", "diagnosis", "--dataset", birl, "--window", "30", "--partial", "pad",
                 "--no-contact", "--folds", "3", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert (report["partial"], report["contact"]) == ("pad", False)
    assert report["results"]["windows"] == 6 and report["results"]["skipped"] == []


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "recovery"], "needs --models DIR"),
    (["evaluate", "recovery", "--models", "m", "--anomalies", "meteor"], "unknown anomaly labels ['meteor']"),
    (["evaluate", "recovery", "--models", "m", "--task", "juggle"], "unknown task 'juggle'"),
    (["evaluate", "recovery", "--models", "m", "--task", "reach_back"], "has no simulated scene"),
    (["evaluate", "recovery", "--models", "m", "--runs", "0"], "runs must be >= 1"),
    (["evaluate", "detection"], "detection needs --dataset DIR"),
])
def test_evaluate_arguments_are_checked_per_kind(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_evaluate_recovery_refuses_a_missing_bundle(tmp_path, capsys):
    assert main(["evaluate", "recovery", "--models", str(tmp_path / "none"), "--runs", "1",
                 "--store", str(tmp_path / "store")]) == 2
    assert "evaluate recovery:" in capsys.readouterr().err
