"""The dataset layout (docs/dataset-format.md): reading the real Baxter recordings, writing atomically,
and clear errors on malformed files."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from smach_introspection.dataset import Anomaly, Dataset, DatasetError, DatasetInfo, DatasetWriter
from smach_introspection.storage import atomic_write

# The project's shared/ folder sits beside the checkout (as in CI); another place can be
# given with SMACH_INTROSPECTION_SHARED.
SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED", Path(__file__).resolve().parents[3] / "shared")) \
    / "datasets" / "birl-kitting-skill4"


def test_reads_the_real_baxter_skill():
    assert SHARED.is_dir(), f"shared dataset missing at {SHARED}"
    data = Dataset.open(SHARED)
    assert data.info.rate_hz == 10 and len(data.info.features) == 16
    assert data.skills() == ["4"]
    nominal = list(data.trials("4", "nominal"))
    anomalous = list(data.trials("4", "anomalous"))
    assert (len(nominal), len(anomalous)) == (7, 6)
    for trial in nominal + anomalous:
        assert trial.values.shape == (len(trial.times), 16)
        assert np.all(np.isfinite(trial.values))
        assert 0.08 < np.median(np.diff(trial.times)) < 0.12  # 10 Hz
    for trial in anomalous:
        assert trial.is_anomalous
        assert all(trial.times[0] <= a.time <= trial.times[-1] + 1.0 for a in trial.anomalies)
    assert {a.label for t in anomalous for a in t.anomalies} <= {
        "human_collision", "tool_collision", "object_slip", "no_object", "wall_collision",
        "human_collision_with_object"}


def make(tmp_path) -> DatasetWriter:
    return DatasetWriter(tmp_path / "ds", DatasetInfo(name="t", rate_hz=100, features=("fx", "fy")))


def test_write_then_read_round_trip(tmp_path):
    writer = make(tmp_path)
    t = np.arange(5) / 100
    v = np.column_stack([np.sin(t), np.cos(t)])
    writer.write("pick", "nominal", "run1", t, v)
    writer.write("pick", "anomalous", "run2", t, v, [Anomaly("object_slip", 0.02)])
    data = Dataset.open(tmp_path / "ds")
    (nominal,) = data.trials("pick", "nominal")
    np.testing.assert_allclose(nominal.values, v, rtol=1e-8)
    (anomalous,) = data.trials("pick", "anomalous")
    assert anomalous.anomalies == (Anomaly("object_slip", 0.02),)
    assert not [p for p in (tmp_path / "ds").rglob("*.tmp")]


def test_rows_with_missing_values_are_dropped_and_counted(tmp_path, caplog):
    make(tmp_path).write("pick", "nominal", "run", np.arange(3.0), np.ones((3, 2)))
    path = tmp_path / "ds/skills/pick/nominal/run.csv"
    path.write_text("time,fx,fy\n0,1,2\n1,,2\n2,nan,3\n3,1,1\n")
    trial = Dataset.open(tmp_path / "ds").read_trial("pick", "nominal", "run")
    assert trial.dropped_rows == 2 and list(trial.times) == [0, 3]
    assert "dropped 2 rows" in caplog.text


@pytest.mark.parametrize("content, message", [
    ("time,fy,fx\n0,1,2\n", "header does not match"),
    ("time,fx,fy\n0,1,2\n1,2\n", "run.csv"),
    ("time,fx,fy\n1,1,2\n0,1,2\n", "increase strictly"),
    ("time,fx,fy\n", "no samples"),
])
def test_malformed_csv_names_the_file(tmp_path, content, message):
    make(tmp_path).write("pick", "nominal", "run", np.arange(3.0), np.ones((3, 2)))
    (tmp_path / "ds/skills/pick/nominal/run.csv").write_text(content)
    with pytest.raises(DatasetError, match=message):
        Dataset.open(tmp_path / "ds").read_trial("pick", "nominal", "run")


def test_bad_writes_and_labels_are_rejected(tmp_path):
    writer = make(tmp_path)
    with pytest.raises(DatasetError, match="shape"):
        writer.write("pick", "nominal", "x", np.arange(3.0), np.ones((3, 3)))
    with pytest.raises(DatasetError, match="needs at least one anomaly"):
        writer.write("pick", "anomalous", "x", np.arange(3.0), np.ones((3, 2)))
    with pytest.raises(DatasetError, match="plain names"):
        writer.write("../up", "nominal", "x", np.arange(3.0), np.ones((3, 2)))
    writer.write("pick", "anomalous", "y", np.arange(3.0), np.ones((3, 2)), [Anomaly("slip", 1.0)])
    (tmp_path / "ds/skills/pick/anomalous/y.json").write_text("{broken")
    with pytest.raises(DatasetError, match="y.json: not a readable label file"):
        Dataset.open(tmp_path / "ds").read_trial("pick", "anomalous", "y")
    with pytest.raises(DatasetError, match="no skill 'place'"):
        list(Dataset.open(tmp_path / "ds").trials("place"))
    with pytest.raises(DatasetError, match="exists with other features"):
        DatasetWriter(tmp_path / "ds", DatasetInfo(name="t", rate_hz=100, features=("fz",)))
    with pytest.raises(DatasetError, match="no dataset.json"):
        Dataset.open(tmp_path)


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    target = tmp_path / "model.json"
    atomic_write(target, json.dumps({"v": 1}))

    def broken_fsync(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, json.dumps({"v": 2}))
    assert json.loads(target.read_text()) == {"v": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]
