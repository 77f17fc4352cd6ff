"""``smach-introspection experiment`` (the default task, kitting) end to end on a tiny config: every phase
runs, summary.json and report.html hold what the phases measured, and a second run
redoes only what its config changed."""
from __future__ import annotations

import json
import re

import pytest

from smach_introspection.cli import main
from smach_introspection.pipeline.experiment import EXPERIMENT_PHASES

# jobs 1: everything in this process (a unit test worker); the recordings on worker
# processes are tested below
TINY = """
jobs: 1
record:
  objects: 2
  nominal: {runs: 2, seed: 3000}
  anomalous: {runs: 4, seed: 4000, anomaly_rate: 0.5}
  diagnosis: {runs: 2, seed: 5000, anomaly_rate: 0.5}
train: {set: {n_iter: 10}, calibration_folds: 0}
evaluate: {folds: 2, diagnosis_folds: 2}
recovery:
  objects: 1
  accidental: {runs: 1, seed: 1000, anomaly_rate: 0.3}
  persistent: {runs: 1, seed: 2000}
timing: {executions: 2, repeats: 1, long_run: 1200}
"""
HEADLINE = ("identification_accuracy", "detection_f1", "diagnosis_accuracy",
            "accidental_completion_rate", "persistent_completion_rate")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    root = tmp_path_factory.mktemp("experiment")
    config = root / "tiny.yaml"
    config.write_text(TINY)
    out = root / "out"
    assert main(["experiment", "--config", str(config), "--out", str(out)]) == 0
    return config, out


@pytest.mark.timeout(300)
def test_every_phase_ran_and_the_summary_holds_its_numbers(experiment):
    _, out = experiment
    for phase in EXPERIMENT_PHASES:
        assert json.loads((out / "phases" / f"{phase}.json").read_text())["fingerprint"]
    assert (out / "models" / "bundle").is_dir()
    summary = json.loads((out / "summary.json").read_text())
    for key in HEADLINE:
        assert 0.0 <= summary[key] <= 1.0, key
    assert summary["task"] == "kitting" and summary["config"]["task"] == "kitting"
    assert summary["elapsed_s"] == pytest.approx(sum(summary["phase_seconds"].values()), abs=0.2)
    assert set(summary["phase_seconds"]) == set(EXPERIMENT_PHASES) - {"report"}
    assert summary["online_us_per_sample"] > 0 and summary["online_peer_ratio"] > 0
    runs = summary["results"]["recovery"]
    assert runs["accidental"]["runs"] == 1 and runs["persistent"]["runs"] == 1
    # what the recordings say matches the datasets on disk
    nominal = summary["results"]["nominal"]
    csvs = list((out / "nominal" / "dataset" / "skills").glob("*/nominal/*.csv"))
    assert len(csvs) == nominal["trials"]["nominal"] > 0
    assert len(json.loads((out / "nominal" / "dataset" / "runs.json").read_text())) == 2
    # the diagnosis runs add anomalous executions only, and their windows are diagnosed
    extra = summary["results"]["diagnosis_runs"]
    assert extra["runs"] == 2 and "nominal" not in extra["trials"]
    assert not list((out / "diagnosis_runs" / "dataset" / "skills").glob("*/nominal/*.csv"))
    def anomalies(kind):
        files = list((out / kind / "dataset" / "skills").glob("*/anomalous/*.json"))
        return len(files), sum(len(json.loads(f.read_text())["anomalies"]) for f in files)
    extra_trials, extra_anomalies = anomalies("diagnosis_runs")
    assert extra_trials == extra["trials"]["anomalous"] > 0
    headline = summary["results"]["diagnosis"]["methods"]["features"]
    assert headline["windows"] + summary["results"]["diagnosis"]["skipped"] \
        == anomalies("anomalous")[1] + extra_anomalies
    diagnosis = summary["results"]["diagnosis"]
    curve = diagnosis["learning_curve"]
    assert [p["train_fraction"] for p in curve] == [0.25, 0.5, 0.75, 1.0]
    trained = [p["trained_per_fold"] for p in curve]
    assert trained == sorted(trained) and trained[0] < trained[-1]
    assert curve[-1]["accuracy"] == diagnosis["methods"][diagnosis["headline"]]["accuracy"]


def test_the_report_shows_every_table_and_its_figures_exist(experiment):
    _, out = experiment
    page = (out / "report.html").read_text()
    for heading in ("Headline", "Skills", "Recorded executions", "Introspection models",
                    "Skill identification", "Anomaly detection", "Diagnosis", "Recovery",
                    "Online path timing"):
        assert f"<h2>{heading}" in page, heading
    images = re.findall(r'<img src="([^"]+)"', page)
    assert any("signals.png" in i for i in images) and any("confusion_" in i for i in images)
    assert any("graph_after" in i for i in images)
    for image in images:
        assert (out / image).is_file(), image
    assert "0.971" in page     # the book's diagnosis number beside ours
    assert "<h1>Kitting experiment</h1>" in page
    assert "<h3>Learning curve: features" in page


def test_a_second_run_keeps_the_phases_and_a_change_redoes_its_own(experiment, capsys):
    config, out = experiment
    before = (out / "phases" / "models.json").read_text()
    assert main(["experiment", "--config", str(config), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("finished earlier") == len(EXPERIMENT_PHASES) - 1   # the report is redone
    assert (out / "phases" / "models.json").read_text() == before
    config.write_text(TINY.replace("timing: {executions: 2,", "timing: {executions: 3,"))
    assert main(["experiment", "--config", str(config), "--out", str(out),
                 "--until", "timing"]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"timing\s+running", printed)
    assert printed.count("finished earlier") == EXPERIMENT_PHASES.index("timing")
    assert json.loads((out / "phases" / "timing.json").read_text())["result"]["executions"] == 3


def test_bad_arguments_exit_2_with_a_message(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("record: {nominal: {runs: 0}}")
    assert main(["experiment", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "record.nominal.runs must be >= 1" in capsys.readouterr().err
    bad.write_text("evaluate: {diagnosis_learning_curve: [0.5, 1.5]}")
    assert main(["experiment", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "diagnosis_learning_curve must be shares in (0, 1)" in capsys.readouterr().err
    bad.write_text("record: {diagnosis: {runs: 10, seed: 4040}}")
    assert main(["experiment", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "record.anomalous and record.diagnosis share seeds" in capsys.readouterr().err
    assert main(["experiment", "--task", "kitting", "--out", str(tmp_path / "o"), "--until", "nope"]) == 2
    assert "unknown phase 'nope'" in capsys.readouterr().err
    assert main(["experiment", "--task", "juggle", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "task: unknown task 'juggle'" in err and "kitting, reach_back" in err
    assert main(["experiment", "--task", "reach_back", "--out", str(tmp_path / "r")]) == 2
    assert "task 'reach_back' has no simulated scene" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    bad.write_text("task: juggle")
    assert main(["experiment", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert f"{bad}: task: unknown task 'juggle'" in capsys.readouterr().err


def test_the_timing_refuses_unknown_skills_and_a_short_long_run(experiment):
    import numpy as np

    from smach_introspection.introspection.model_store import load_bundle
    from smach_introspection.pipeline.online_timing import time_online_path

    _, out = experiment
    bundle = load_bundle(out / "models" / "bundle")
    skill = bundle.skills[0]
    raw = np.zeros((20, len(bundle.pipeline.input_channels)))
    with pytest.raises(ValueError, match="without a model in the bundle: \\['nope'\\]"):
        time_online_path(bundle, [("nope", raw)], (skill, raw))
    with pytest.raises(ValueError, match="long run needs >= 1200 samples"):
        time_online_path(bundle, [(skill, raw)], (skill, raw))
    with pytest.raises(ValueError, match="no executions"):
        time_online_path(bundle, [], (skill, raw))


@pytest.mark.timeout(120)
def test_recordings_on_two_processes_merge_into_one_dataset(tmp_path):
    import dataclasses

    from smach_introspection.dataset import Dataset
    from smach_introspection.pipeline.experiment_config import (
        RecordBatch,
        RecordSection,
        load_experiment_config,
    )
    from smach_introspection.pipeline.experiment import run_experiment

    config = dataclasses.replace(load_experiment_config(), jobs=2, record=RecordSection(
        objects=1, nominal=RecordBatch(3, 3000), anomalous=RecordBatch(1, 4000, 0.5)))
    outcomes = run_experiment(config, tmp_path, until="nominal")
    assert [o.name for o in outcomes] == ["skills", "nominal"]
    dataset = Dataset.open(tmp_path / "nominal" / "dataset")
    runs = {name.split("_")[0] + "_" + name.split("_")[1]
            for skill in dataset.skills() for name in dataset.trial_names(skill, "nominal")}
    assert runs == {"run000_seed3000", "run001_seed3001", "run002_seed3002"}
    assert not (tmp_path / "nominal" / "runs").exists()      # the per-run folders are gone
    assert outcomes[1].result["runs"] == 3 and outcomes[1].result["succeeded"] == 3


def _run(injected, recoveries, completed=True):
    return {"injected": [{"label": "tool_collision", "time": t} for t in injected],
            "recoveries": [{"time": t, "action": a} for t, a in recoveries],
            "completed": completed}


def test_a_demonstration_counts_against_the_anomaly_it_followed_only():
    from smach_introspection.pipeline.experiment import anomaly_outcomes

    runs = [
        # recovered at 10, the anomaly at 20 ended in a demonstration, the one at 30 was fine
        _run([10.0, 20.0, 30.0], [(10.2, "asked"), (20.2, "reversed"), (24.0, "demonstrated"),
                                  (30.2, "taught")]),
        # a false alarm that came back before any anomaly: attributed to none
        _run([50.0], [(5.0, "reversed"), (9.0, "demonstrated"), (50.2, "reversed")]),
        # a run that did not complete recovers nothing
        _run([10.0], [(10.2, "reversed")], completed=False),
        _run([], []),
    ]
    out = anomaly_outcomes(runs)
    assert out["anomalies_injected"] == 5
    assert out["anomalies_recovered"] == 3
    assert out["anomaly_recovery_rate"] == pytest.approx(3 / 5)
    assert out["anomalies_recovered_strict"] == 0
    assert out["anomaly_recovery_rate_strict"] == 0.0
    assert out["unattributed_demonstrations"] == 1
    assert anomaly_outcomes([_run([], [])])["anomaly_recovery_rate"] is None
