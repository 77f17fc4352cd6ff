"""The experiment's YAML config (pipeline/experiment_config.py)."""
from __future__ import annotations

import pytest

from smach_introspection.pipeline.experiment_config import (
    DEFAULT_CONFIG,
    ExperimentConfig,
    ExperimentConfigError,
    load_experiment_config,
)


def write(tmp_path, text):
    path = tmp_path / "exp.yaml"
    path.write_text(text)
    return path


def test_the_default_file_is_the_dataclass_defaults():
    loaded = load_experiment_config()
    assert loaded.source == str(DEFAULT_CONFIG)
    for section in ("skills", "record", "train", "evaluate", "recovery", "timing"):
        assert loaded.section(section) == ExperimentConfig().section(section), section


def test_a_partial_file_keeps_the_other_defaults_and_types(tmp_path):
    config = load_experiment_config(write(tmp_path, """
record:
  nominal: {runs: 2}
train:
  detectors: gradient, loglik
  set: {n_iter: 7}
"""))
    assert config.record.nominal.runs == 2 and config.record.nominal.seed == 3000
    assert config.record.anomalous == ExperimentConfig().record.anomalous
    assert config.train.detectors == ("gradient", "loglik")
    assert config.train.set == {"n_iter": 7}


@pytest.mark.parametrize("text, message", [
    ("recod: {}", "unknown key.*recod"),
    ("record: {nominal: {runz: 2}}", r"record\.nominal: unknown key.*runz"),
    ("jobs: two", r"\.jobs: expected a number"),
    ("record: {nominal: {runs: 2.5}}", "expected a whole number"),
    ("record: {nominal: {runs: 0}}", r"record\.nominal\.runs must be >= 1"),
    ("record: {nominal: {anomaly_rate: 0.2}}", "nominal.anomaly_rate must be 0"),
    ("train: {set: 3}", "expected a mapping"),
    ("evaluate: {folds: 1}", "folds must be >= 2"),
    ("[1, 2]", "expected a mapping"),
    ("a: [", "invalid YAML"),
])
def test_mistakes_name_the_file_and_the_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ExperimentConfigError, match=message) as error:
        load_experiment_config(path)
    assert str(path) in str(error.value)


def test_a_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ExperimentConfigError, match="does not exist"):
        load_experiment_config(tmp_path / "nope.yaml")


def test_the_task_comes_from_the_file_and_the_command_overrides_it(tmp_path):
    from smach_introspection.pipeline.experiment_config import task_config

    assert load_experiment_config().task == "kitting"
    path = tmp_path / "reach.yaml"
    path.write_text("task: reach_back\n")
    assert load_experiment_config(path).task == "reach_back"
    assert load_experiment_config(path, task="kitting").task == "kitting"
    assert load_experiment_config(path, task="my_package.tasks:Peg").task == "my_package.tasks:Peg"
    with pytest.raises(ExperimentConfigError, match="task: unknown task 'juggle': give one of assembly, kitting"):
        load_experiment_config(path, task="juggle")
    path.write_text("task: 3\n")
    with pytest.raises(ExperimentConfigError, match="task: expected a string"):
        load_experiment_config(path)
    # the configs every task shares, unless it has its own
    assert task_config(None) == task_config("kitting") == task_config("reach_back") == DEFAULT_CONFIG
    assert task_config("kitting", "demo").name == task_config("my.tasks:Peg", "demo").name == "demo.yaml"
    assert task_config("kitting", "quick").name == "quick.yaml"
    with pytest.raises(ExperimentConfigError, match="no config kind 'fast'"):
        task_config("kitting", "fast")


def test_a_tasks_own_config_wins_over_the_shared_one(tmp_path, monkeypatch):
    from smach_introspection.pipeline import experiment_config as ec

    monkeypatch.setattr(ec, "CONFIG_DIR", tmp_path)
    (tmp_path / "kitting_demo.yaml").write_text("task: kitting\n")
    assert ec.task_config("kitting", "demo") == tmp_path / "kitting_demo.yaml"
    assert ec.task_config("kitting", "quick") == ec.KIND_CONFIGS["quick"]
    assert ec.task_config("kitting") == ec.DEFAULT_CONFIG
