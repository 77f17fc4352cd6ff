"""`record --task kitting` writes every skill execution of a simulated run as a trial."""
from __future__ import annotations

import json

import numpy as np
import pytest

from smach_introspection.cli import main
from smach_introspection.features.raw import RAW_CHANNELS
from smach_introspection.dataset import Anomaly, Dataset
from smach_introspection.pipeline.record import label_segments, parse_anomalies
from smach_introspection.pipeline.recorder import Segment


def test_record_one_nominal_run(tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["record", "--task", "kitting", "--runs", "1", "--objects", "1", "--seed", "5", "--out", str(out)]) == 0
    assert "succeeded" in capsys.readouterr().out
    data = Dataset.open(out)
    assert data.info.features == RAW_CHANNELS and data.info.rate_hz == 100
    assert data.skills() == sorted(["home", "pre_pick", "pick", "lift", "pre_place", "place", "retract"])
    homes = list(data.trials("home", "nominal"))
    assert [t.name for t in homes] == ["run000_seed5_home0", "run000_seed5_home1"]
    (pick,) = data.trials("pick", "nominal")
    width = pick.values[:, RAW_CHANNELS.index("gripper.width")]
    assert width[0] > 0.07 and 0.02 < width[-1] < 0.07  # open before, closed on the object
    (lift,) = data.trials("lift", "nominal")
    assert np.mean(lift.values[-10:, RAW_CHANNELS.index("wrench.force.z")]) > 0.2  # carrying weight
    runs = json.loads((out / "runs.json").read_text())
    assert runs[0]["seed"] == 5 and runs[0]["outcome"] == "succeeded" and runs[0]["anomalies"] == []
    # the dataset names its task
    assert data.info.name == "smach-introspection-sim-kitting"
    assert data.info.source == "smach-introspection record --task kitting"


def test_record_with_injected_anomalies_labels_the_right_trials(tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["record", "--task", "kitting", "--runs", "1", "--objects", "1", "--anomalies", "object_slip",
                 "--anomaly-rate", "1", "--out", str(out)]) == 0
    runs = json.loads((out / "runs.json").read_text())
    (slip,) = runs[0]["anomalies"]
    assert slip["label"] == "object_slip"
    data = Dataset.open(out)
    anomalous = [t for skill in data.skills() for t in data.trials(skill, "anomalous")]
    assert len(anomalous) == 1 and anomalous[0].skill in ("lift", "pre_place")
    (trial,) = anomalous
    assert trial.anomalies == (Anomaly("object_slip", slip["time"]),)
    assert trial.times[0] <= slip["time"] <= trial.times[-1]
    tactile = trial.values[:, [i for i, c in enumerate(RAW_CHANNELS) if c.startswith("tactile.")]].sum(axis=1)
    before, after = tactile[trial.times < slip["time"]], tactile[trial.times > slip["time"] + 0.5]
    assert before.mean() > 1.0 and after.mean() < 0.2 * before.mean()  # the object left the fingers
    # what follows the slip (an empty hand placing nothing) is not written as nominal
    nominal = [t for skill in data.skills() for t in data.trials(skill, "nominal")]
    assert all(t.times[-1] <= slip["time"] for t in nominal)
    after_slip = runs[0]["trials"]["after_anomaly"]
    assert after_slip >= 1 and len(nominal) + 1 + after_slip == sum(runs[0]["trials"].values())


def test_an_anomalies_only_recording_writes_no_nominal_execution(tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["record", "--task", "kitting", "--runs", "1", "--objects", "1", "--anomalies", "object_slip",
                 "--anomaly-rate", "1", "--no-nominal", "--out", str(out)]) == 0
    (run,) = json.loads((out / "runs.json").read_text())
    data = Dataset.open(out)
    assert all(not list(data.trials(skill, "nominal")) for skill in data.skills())
    (trial,) = [t for skill in data.skills() for t in data.trials(skill, "anomalous")]
    assert trial.anomalies[0].label == "object_slip"
    # the executions before the slip were simulated and counted, not written
    assert run["trials"]["nominal_not_kept"] >= 3 and "nominal" not in run["trials"]
    assert main(["record", "--task", "kitting", "--no-nominal", "--out", str(tmp_path / "x")]) == 2
    assert "nothing to record" in capsys.readouterr().err


def test_anomaly_argument_parsing_takes_the_tasks_labels():
    from smach_introspection.tasks.plugin import AnomalyKinds

    kinds = AnomalyKinds(accidental=("bump", "slip"), skills={"bump": ("a",), "slip": ("b",)},
                         persistent="jam")
    assert parse_anomalies("none", kinds) == ()
    assert parse_anomalies("random", kinds) == ("bump", "slip", "jam")
    assert parse_anomalies("random", kinds, random=kinds.accidental) == ("bump", "slip")
    assert parse_anomalies("accidental", kinds) == ("bump", "slip")
    assert parse_anomalies("slip, jam", kinds) == ("slip", "jam")
    with pytest.raises(ValueError, match=r"unknown anomaly labels \['object_slip'\].*bump, slip, jam"):
        parse_anomalies("slip,object_slip", kinds)


def test_kittings_random_anomalies_are_every_label_of_its_cell():
    from smach_introspection.tasks.registry import load_task

    kinds = load_task("kitting").simulation().anomalies
    assert parse_anomalies("random", kinds) == (
        "human_collision", "human_collision_with_object", "tool_collision", "object_slip",
        "no_object", "wall_collision")
    assert parse_anomalies("object_slip, no_object", kinds) == ("object_slip", "no_object")


def test_an_unknown_task_is_an_error_naming_the_known_ones(tmp_path, capsys):
    assert main(["record", "--task", "juggle", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "unknown task 'juggle'" in err and "kitting" in err and "reach_back" in err
    # a task with no simulated scene cannot be recorded
    assert main(["record", "--task", "reach_back", "--out", str(tmp_path)]) == 2
    assert "has no simulated scene" in capsys.readouterr().err


def test_bad_arguments_are_usage_errors(tmp_path, capsys):
    assert main(["record", "--task", "kitting", "--runs", "0", "--out", str(tmp_path)]) == 2
    assert "at least 1" in capsys.readouterr().err


def test_anomalies_are_assigned_to_the_execution_they_happen_in():
    a = Segment("pick", 0, np.array([1.0, 1.5, 2.0]), np.zeros((3, 2)))
    b = Segment("lift", 0, np.array([2.01, 3.0]), np.zeros((2, 2)))
    paired = label_segments([a, b], [("object_slip", 2.5), ("human_collision", 0.5)])
    assert paired == [(a, []), (b, [Anomaly("object_slip", 2.5)])]


def test_a_grasp_on_nothing_closes_to_the_end_inside_pick(tmp_path):
    # the grasp waits for the fingers to stall: on air they close fully, in pick, so its
    # trial shows the anomaly instead of ending while the fingers still move
    out = tmp_path / "rec"
    assert main(["record", "--task", "kitting", "--runs", "1", "--objects", "1", "--anomalies", "no_object",
                 "--anomaly-rate", "1", "--out", str(out)]) == 0
    data = Dataset.open(out)
    (trial,) = [t for skill in data.skills() for t in data.trials(skill, "anomalous")]
    assert trial.skill == "pick" and trial.anomalies[0].label == "no_object"
    width = trial.values[:, RAW_CHANNELS.index("gripper.width")]
    assert width[-1] < 0.01 < 0.03 < width[trial.times <= trial.anomalies[0].time][-1]
    assert trial.times[-1] - trial.anomalies[0].time > 0.3
