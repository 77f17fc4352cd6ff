"""`smach-introspection train`: datasets (docs/dataset-format.md) -> a model bundle; the errors it
gives for input that cannot be trained."""
from __future__ import annotations

import json

import numpy as np
import pytest

from smach_introspection.cli import main
from smach_introspection.features.raw import RAW_CHANNELS
from smach_introspection.introspection.model_store import load_bundle
from smach_introspection.dataset import Anomaly, DatasetInfo, DatasetWriter

RATE = 100.0
FAST = ["--set", "n_iter=10", "--calibration-folds", "2", "--window", "0.2"]
FX, VX = RAW_CHANNELS.index("wrench.force.x"), RAW_CHANNELS.index("twist.linear.x")


def _trial(rng, skill, n=80, anomaly=None, at=40):
    """Raw channels of one execution: a skill-specific motion plus sensor noise; an
    anomaly adds a force spike ("bump") or a velocity step ("stall") at sample ``at``."""
    t = np.arange(n) / RATE
    raw = 0.02 * rng.standard_normal((n, len(RAW_CHANNELS)))
    raw[:, 9:13] = [0.0, 0.0, 0.0, 1.0]  # a unit quaternion
    raw[:, VX] += (0.2 if skill == "reach" else -0.2) * np.sin(np.pi * t / t[-1])
    if anomaly == "bump":
        raw[at:at + 5, FX] += 6.0
    elif anomaly == "stall":
        raw[at:, VX] = 0.0
    return t + 10.0, raw


def _write(root, nominal=3, anomalous=3, labels=("bump", "stall"), skills=("reach", "back"),
           columns=RAW_CHANNELS, rate=RATE, seed=0):
    rng = np.random.default_rng(seed)
    writer = DatasetWriter(root, DatasetInfo("synthetic", rate, tuple(columns)))
    for skill in skills:
        for i in range(nominal):
            t, raw = _trial(rng, skill)
            writer.write(skill, "nominal", f"n{i}", t, raw[:, :len(columns)])
    for label in labels:
        for i in range(anomalous):
            t, raw = _trial(rng, "reach", anomaly=label)
            writer.write("reach", "anomalous", f"{label}{i}", t, raw[:, :len(columns)],
                         [Anomaly(label, float(t[40]))])
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("train") / "data")


def test_train_writes_a_bundle(dataset, tmp_path, capsys):
    out = tmp_path / "models"
    assert main(["train", "--dataset", str(dataset), "--out", str(out), *FAST]) == 0
    printed = capsys.readouterr().out
    assert "features: 27 at 100 Hz" in printed
    assert "diagnoser: window-feature ensemble on +-window windows: bump 3, stall 3" in printed
    lines = {line.split()[0]: line.split() for line in printed.splitlines() if line.split()}
    assert lines["reach"][1:4] == ["3", "240", "6"] and lines["back"][1:4] == ["3", "240", "0"]
    bundle = load_bundle(out)
    assert bundle.skills == ["back", "reach"] and bundle.rate_hz == 100.0
    assert bundle.classes == ["bump", "stall"] and bundle.window == 0.2
    assert bundle.pipeline.input_channels == RAW_CHANNELS and bundle.pipeline.n_features == 27
    watched = ["tactile.left.std", "tactile.right.std", "gripper.width"]
    assert "level watch: " + ", ".join(watched) in printed
    for intro in bundle.introspectors.values():
        assert sorted(intro.detectors_) == ["gradient", "hidden_state", "loglik"]
        assert intro.detector_names[3:] == ["level.gradient", "level.end_state"]
        assert [bundle.feature_names[i] for i in intro.level_channels_] == watched
        assert type(intro.level_.model_).__name__ == "StickyHDPHMM"
    meta = bundle.metadata
    assert meta["level"] == {"channels": watched, "model": "shdp"}
    assert type(bundle.diagnoser).__name__ == "FeatureDiagnoser" and meta["diagnoser"] == "features"
    assert meta["model"] == "shdp-var" and meta["overrides"] == {"n_iter": 10}
    assert meta["skills"]["reach"] == {"nominal": 3, "samples": 240, "anomalous": 6}
    assert meta["diagnoser_windows"] == {"bump": 3, "stall": 3}
    # one scaler for all skills: the models compare (identification works)
    rng = np.random.default_rng(9)
    t, raw = _trial(rng, "back")
    assert bundle.identifier().identify(bundle.pipeline.transform(raw))[-1] == "back"
    # the diagnoser tells the two anomalies apart on new windows
    from smach_introspection.introspection.windows import cut_window
    windows = []
    for label in ("bump", "stall"):
        t, raw = _trial(rng, "reach", anomaly=label)
        windows.append(cut_window(t, bundle.pipeline.transform(raw), t[40], 0.2, 0.2, length=41).values)
    assert bundle.diagnoser.predict(windows).tolist() == ["bump", "stall"]


def test_train_pools_datasets_and_options(dataset, tmp_path, capsys):
    second = _write(tmp_path / "more", nominal=2, anomalous=1, labels=("bump",), seed=1)
    out = tmp_path / "models"
    code = main(["train", "--dataset", str(dataset), "--dataset", str(second), "--out", str(out),
                 "--skills", "reach", "--detectors", "gradient", "--channels", "wrench+twist",
                 "--rate", "50", "--model", "hmm", "--set", "n_iter=5", "--window", "0.2",
                 "--diagnoser", "hmm"])
    assert code == 0, capsys.readouterr().err
    bundle = load_bundle(out)
    assert bundle.skills == ["reach"] and bundle.rate_hz == 50.0
    assert bundle.pipeline.n_features == 16
    assert list(bundle.introspectors["reach"].detectors_) == ["gradient"]
    assert bundle.introspectors["reach"].level_ is None      # no gripper or tactile channel
    assert "level watch: none" in capsys.readouterr().out
    assert bundle.metadata["skills"]["reach"]["nominal"] == 5
    assert bundle.metadata["diagnoser_windows"] == {"bump": 4, "stall": 3}
    assert type(bundle.introspectors["reach"].model_).__name__ == "GaussianHMM"
    assert type(bundle.diagnoser).__name__ == "HMMDiagnoser"
    assert bundle.metadata["diagnoser"] == "hmm"
    # training again replaces the bundle
    assert main(["train", "--dataset", str(dataset), "--out", str(out), *FAST]) == 0
    assert load_bundle(out).skills == ["back", "reach"]


def test_one_anomaly_class_gives_no_diagnoser(tmp_path, capsys):
    data = _write(tmp_path / "data", labels=("bump",))
    assert main(["train", "--dataset", str(data), "--out", str(tmp_path / "m"), *FAST]) == 0
    assert "not trained: it needs windows of at least 2 anomaly classes, found ['bump']" \
        in capsys.readouterr().out
    bundle = load_bundle(tmp_path / "m")
    assert bundle.diagnoser is None and bundle.window is None and bundle.classes == []


def _fails(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("smach-introspection train: ") and message in err, err


def test_clear_errors(dataset, tmp_path, capsys):
    out = ["--out", str(tmp_path / "m")]
    _fails(capsys, ["train", "--dataset", str(tmp_path / "nowhere"), *out], "is not a dataset")
    empty = tmp_path / "empty"
    DatasetWriter(empty, DatasetInfo("empty", RATE, RAW_CHANNELS))
    _fails(capsys, ["train", "--dataset", str(empty), *out], "hold no executions")
    only_anomalous = _write(tmp_path / "anomalous", nominal=0)
    _fails(capsys, ["train", "--dataset", str(only_anomalous), *out], "no nominal executions")
    other = _write(tmp_path / "other", columns=RAW_CHANNELS[:19], labels=())
    _fails(capsys, ["train", "--dataset", str(dataset), "--dataset", str(other), *out],
           "its columns differ")
    slow = _write(tmp_path / "slow", rate=50.0, labels=())
    _fails(capsys, ["train", "--dataset", str(dataset), "--dataset", str(slow), *out],
           "different rates [50.0, 100.0] Hz: give --rate")
    data = ["train", "--dataset", str(dataset), *out]
    _fails(capsys, [*data, "--set", "n_iter"], "--set needs KEY=VALUE")
    _fails(capsys, [*data, "--set", "bogus=1"], "unexpected keyword argument 'bogus'")
    _fails(capsys, [*data, "--set", "n_iter=abc"], "invalid parameters")
    _fails(capsys, [*data, "--model", "nope"], "unknown model family 'nope'")
    _fails(capsys, [*data, "--window", "0"], "--window must be > 0")
    _fails(capsys, [*data, "--rate", "-5"], "--rate must be > 0")
    _fails(capsys, [*data, "--detectors", "psychic"], "unknown detectors ['psychic']")
    _fails(capsys, [*data, "--skills", "juggle"], "no executions of skills ['juggle']")
    _fails(capsys, [*data, "--channels", "smell"], "smell")
    _fails(capsys, [*data, "--calibration-folds", "1"], "--calibration-folds")
    _fails(capsys, [*data, "--level", "sonar"], "--level: channel spec item 'sonar'")
    _fails(capsys, [*data, "--level-model", "nope"], "unknown model family 'nope'")
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "keep.txt").write_text("mine")
    _fails(capsys, ["train", "--dataset", str(dataset), "--out", str(notes), *FAST],
           "refusing to replace")
    assert (notes / "keep.txt").read_text() == "mine"
    assert not (tmp_path / "m").exists()


def test_train_help_lists_the_options(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for option in ("--dataset", "--out", "--model", "--set", "--rate", "--window", "--channels"):
        assert option in text


def test_false_positive_labels_count_as_nominal(tmp_path, capsys):
    data = _write(tmp_path / "data", anomalous=2)
    rng = np.random.default_rng(3)
    t, raw = _trial(rng, "back")
    DatasetWriter(data, DatasetInfo("synthetic", RATE, RAW_CHANNELS)).write(
        "back", "anomalous", "fp0", t, raw, [Anomaly("false_positive", float(t[10]))])
    assert main(["train", "--dataset", str(data), "--out", str(tmp_path / "m"), *FAST]) == 0
    meta = json.loads((tmp_path / "m" / "bundle.json").read_text())["metadata"]
    assert meta["skills"]["back"] == {"nominal": 4, "samples": 320, "anomalous": 0}


def test_false_alarm_reaches_every_detector_and_lowers_the_thresholds(dataset, tmp_path, capsys):
    outs = {}
    for name, extra in (("default", []), ("strict", ["--false-alarm", "0.0005"])):
        outs[name] = tmp_path / name
        assert main(["train", "--dataset", str(dataset), "--out", str(outs[name]), *FAST,
                     *extra]) == 0
    default, strict = (load_bundle(outs[k]).introspectors["reach"] for k in ("default", "strict"))
    for intro, expected in ((default, 0.01), (strict, 0.0005)):
        detectors = [*intro.detectors_.values(), *intro.level_.detectors_.values()]
        assert {d.false_alarm for d in detectors} == {expected}
    # a rarer false alarm asks for a more extreme score before flagging
    assert strict.detectors_["gradient"].threshold_ < default.detectors_["gradient"].threshold_
    assert main(["train", "--dataset", str(dataset), "--out", str(tmp_path / "bad"), *FAST,
                 "--false-alarm", "1.5"]) == 2
    assert "--false-alarm must be in (0, 1)" in capsys.readouterr().err
