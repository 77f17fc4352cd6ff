"""introspection/model_store.py: the trained bundle on disk (features, introspectors, an
HMM diagnoser) — exact round trips, atomic replacement, corrupt files refused."""
from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression

from smach_introspection.features.extract import ColumnSelector
from smach_introspection.features.feature_pipeline import FeaturePipeline
from smach_introspection.features.scaling import Standardizer
from smach_introspection.introspection import model_store
from smach_introspection.introspection.classifiers import FeatureDiagnoser, HMMDiagnoser
from smach_introspection.introspection.introspector import SkillIntrospector
from smach_introspection.introspection.model_store import (BundleError, IntrospectionBundle,
                                                           load_bundle, load_diagnoser,
                                                           save_bundle, save_diagnoser)
from smach_introspection.models import StickyHDPVARHMM

COLUMNS = ("a", "b", "c")


def _sequence(rng, n=60, phase=0.0):
    t = np.arange(n) / 10.0
    return np.column_stack([np.sin(t + phase), np.cos(2 * t), 0.1 * t]) + 0.05 * rng.standard_normal((n, 3))


def _window(rng, kind):
    x = 0.1 * rng.standard_normal((21, 3))
    if kind == "spike":
        x[8:12, 0] += 4.0
    else:
        x[5:, 1] += np.linspace(0, 3, 16)
    return x


@pytest.fixture(scope="module")
def bundle():
    rng = np.random.default_rng(0)
    pipeline = FeaturePipeline(ColumnSelector(COLUMNS), "all", Standardizer(), rate_hz=10.0)
    raw = {"left": [_sequence(rng) for _ in range(4)], "right": [_sequence(rng, phase=2.0) for _ in range(4)]}
    pipeline.fit([s for seqs in raw.values() for s in seqs])
    estimator = StickyHDPVARHMM(n_states=3, n_iter=15, random_state=0)
    introspectors = {skill: SkillIntrospector(estimator, {"gradient": {}, "hidden_state": {}, "loglik": {}},
                                              calibration_folds=2, random_state=1)
                     .fit([pipeline.transform(s) for s in seqs]) for skill, seqs in raw.items()}
    windows = [_window(rng, k) for k in ("spike", "ramp") * 4]
    labels = np.array(["spike", "ramp"] * 4)
    diagnoser = HMMDiagnoser(estimator=StickyHDPVARHMM(n_states=2, n_iter=10), random_state=0)
    diagnoser.fit(windows, labels)
    return IntrospectionBundle(pipeline, introspectors, diagnoser, window=1.0,
                               metadata={"datasets": ["x"], "counts": (1, 2)})


def _trace(intro, x):
    monitor = intro.monitor()
    steps = [monitor.step(sample) for sample in x]
    return np.array([s.loglik for s in steps]), [s.flags for s in steps]


def test_round_trip_is_exact(bundle, tmp_path):
    manifest = save_bundle(bundle, tmp_path / "models")
    assert manifest == tmp_path / "models" / "bundle.json"
    loaded = load_bundle(tmp_path / "models")
    assert loaded.skills == ["left", "right"] and loaded.rate_hz == 10.0
    assert loaded.feature_names == bundle.feature_names and loaded.window == 1.0
    assert loaded.metadata == {"datasets": ["x"], "counts": (1, 2)}
    rng = np.random.default_rng(5)
    raw = _sequence(rng, phase=0.3)
    assert np.array_equal(loaded.pipeline.transform(raw), bundle.pipeline.transform(raw))
    x = bundle.pipeline.transform(raw)
    x[30] += 8.0  # an anomaly: the detectors flag the same samples
    for skill in bundle.skills:
        ll0, flags0 = _trace(bundle.introspectors[skill], x)
        ll1, flags1 = _trace(loaded.introspectors[skill], x)
        assert np.array_equal(ll0, ll1, equal_nan=True) and flags0 == flags1
    windows = [_window(rng, k) for k in ("spike", "ramp", "spike")]
    d0, d1 = bundle.diagnoser, loaded.diagnoser
    assert loaded.classes == ["ramp", "spike"] == [str(c) for c in d0.classes_]
    assert d1.temperature_ == d0.temperature_ and d1.calibrated_ == d0.calibrated_
    assert np.array_equal(d1.predict_proba(windows), d0.predict_proba(windows))
    assert type(d1.estimator) is StickyHDPVARHMM and d1.estimator.n_states == 2
    assert d1.get_params()["random_state"] == 0
    # identification over the loaded models
    assert loaded.identifier().identify(x)[-1] in ("left", "right")


def test_layout_checksums_and_no_pickle(bundle, tmp_path):
    save_bundle(bundle, tmp_path / "m")
    files = sorted(p.relative_to(tmp_path / "m").as_posix() for p in (tmp_path / "m").rglob("*")
                   if p.is_file())
    assert "features.json" in files and "skills/left.json" in files
    assert "skills/left.model.npz" in files and "diagnoser/diagnoser.json" in files
    assert "diagnoser/class_0.npz" in files and "diagnoser/class_1.json" in files
    assert all(f.endswith((".json", ".npz")) for f in files)
    manifest = json.loads((tmp_path / "m" / "bundle.json").read_text())
    assert set(manifest["files"]) == set(files) - {"bundle.json"}
    assert manifest["skills"] == {"left": "skills/left.json", "right": "skills/right.json"}
    assert manifest["classes"] == ["ramp", "spike"] and manifest["rate_hz"] == 10.0
    for npz in (tmp_path / "m").rglob("*.npz"):  # loadable without pickle
        with np.load(npz, allow_pickle=False) as data:
            assert data.files
    assert not list(tmp_path.glob(".m.*")), "a staging or old directory was left behind"


def test_unsafe_skill_names_get_plain_file_names(bundle, tmp_path):
    odd = IntrospectionBundle(bundle.pipeline, {"../pick up": bundle.introspectors["left"],
                                                "class_0": bundle.introspectors["right"]})
    save_bundle(odd, tmp_path / "m")
    manifest = json.loads((tmp_path / "m" / "bundle.json").read_text())
    assert manifest["skills"] == {"../pick up": "skills/skill_0.json", "class_0": "skills/skill_1.json"}
    assert load_bundle(tmp_path / "m").skills == ["../pick up", "class_0"]
    assert load_bundle(tmp_path / "m").diagnoser is None


def test_replaces_a_bundle_but_nothing_else(bundle, tmp_path):
    target = tmp_path / "m"
    save_bundle(IntrospectionBundle(bundle.pipeline, {"left": bundle.introspectors["left"]}), target)
    save_bundle(bundle, target)
    assert load_bundle(target).skills == ["left", "right"]
    other = tmp_path / "notes"
    other.mkdir()
    (other / "important.txt").write_text("keep me")
    with pytest.raises(BundleError, match="refusing to replace"):
        save_bundle(bundle, other)
    assert (other / "important.txt").read_text() == "keep me"
    (tmp_path / "file").write_text("x")
    with pytest.raises(BundleError, match="not a directory"):
        save_bundle(bundle, tmp_path / "file")
    empty = tmp_path / "empty"
    empty.mkdir()
    save_bundle(bundle, empty)  # an empty directory is fine
    assert model_store.is_bundle(empty)


def test_a_crash_while_saving_keeps_the_old_bundle(bundle, tmp_path, monkeypatch):
    target = tmp_path / "m"
    save_bundle(IntrospectionBundle(bundle.pipeline, {"left": bundle.introspectors["left"]}), target)

    def crash(*args, **kwargs):
        raise OSError("disk full")
    monkeypatch.setattr(model_store, "save_diagnoser", crash)
    with pytest.raises(OSError, match="disk full"):
        save_bundle(bundle, target)
    assert load_bundle(target).skills == ["left"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m"]


def test_corrupt_or_foreign_bundles_are_refused(bundle, tmp_path):
    save_bundle(bundle, tmp_path / "m")
    root = tmp_path / "m"
    with pytest.raises(BundleError, match="no such models directory"):
        load_bundle(tmp_path / "missing")
    with pytest.raises(BundleError, match="not a model bundle"):
        load_bundle(tmp_path)
    npz = root / "skills" / "left.model.npz"
    original = npz.read_bytes()
    npz.write_bytes(original[:-10] + b"0123456789")
    with pytest.raises(BundleError, match="checksum"):
        load_bundle(root)
    npz.write_bytes(original)
    (root / "diagnoser" / "class_1.json").unlink()
    with pytest.raises(BundleError, match="missing from the bundle"):
        load_bundle(root)
    save_bundle(bundle, root)
    manifest_path = root / "bundle.json"
    manifest = json.loads(manifest_path.read_text())
    for change, message in ((lambda m: m.update(version=99), "version 99"),
                            (lambda m: m.update(format="other"), "not a smach_introspection"),
                            (lambda m: m["skills"].update(left="../../etc/passwd"), "inside the bundle"),
                            (lambda m: m.update(feature_names=["x"]), "feature_names differ"),
                            (lambda m: m.update(files={}), "no file checksums")):
        edited = json.loads(json.dumps(manifest))
        change(edited)
        manifest_path.write_text(json.dumps(edited))
        with pytest.raises(BundleError, match=message):
            load_bundle(root)
    manifest_path.write_text("{not json")
    with pytest.raises(BundleError, match="not a readable"):
        load_bundle(root)


def test_diagnoser_files(bundle, tmp_path):
    path = save_diagnoser(bundle.diagnoser, tmp_path / "d")
    loaded = load_diagnoser(tmp_path / "d")
    assert loaded.classes_.tolist() == bundle.diagnoser.classes_.tolist()
    meta = json.loads(path.read_text())
    for key, value, message in (("temperature", -1.0, "temperature must be > 0"),
                                ("classes", ["spike"], "one model file per class"),
                                ("scale", [0.0, 1.0, 1.0], "scale > 0"),
                                ("version", 2, "version 2"),
                                ("estimator", {"class": "Pickle", "params": {}}, "unknown estimator")):
        path.write_text(json.dumps({**meta, key: value}))
        with pytest.raises(BundleError, match=message):
            load_diagnoser(tmp_path / "d")
    path.write_text(json.dumps({**meta, "models": {"ramp": "../class_0", "spike": "class_1"}}))
    with pytest.raises(BundleError, match="plain name"):
        load_diagnoser(path)
    with pytest.raises(BundleError, match="not fitted"):
        save_diagnoser(HMMDiagnoser(), tmp_path / "e")


def test_a_bundle_checks_its_parts(bundle):
    with pytest.raises(BundleError, match="at least one skill"):
        IntrospectionBundle(bundle.pipeline, {})
    with pytest.raises(BundleError, match="needs its window"):
        IntrospectionBundle(bundle.pipeline, bundle.introspectors, bundle.diagnoser)
    narrow = FeaturePipeline(ColumnSelector(COLUMNS, ["a", "b"]), "all", Standardizer(), 10.0)
    narrow.fit([np.random.default_rng(1).standard_normal((20, 3))])
    with pytest.raises(BundleError, match="features"):
        IntrospectionBundle(narrow, bundle.introspectors)
    with pytest.raises(BundleError, match="not fitted"):
        IntrospectionBundle(bundle.pipeline, {"x": SkillIntrospector(StickyHDPVARHMM())})


class _Homemade(LogisticRegression):
    """A classifier type no bundle trusts."""


def _feature_diagnoser(classifier="ensemble"):
    rng = np.random.default_rng(3)
    windows = [_window(rng, k) for k in ("spike", "ramp") * 6]
    return FeatureDiagnoser(classifier, k=10, random_state=0).fit(
        windows, np.array(["spike", "ramp"] * 6)), windows


def test_a_feature_diagnoser_is_saved_with_skops_and_loaded_with_trusted_types(bundle, tmp_path):
    diagnoser, windows = _feature_diagnoser()
    path = save_diagnoser(diagnoser, tmp_path / "d")
    meta = json.loads(path.read_text())
    assert meta["kind"] == "features" and meta["channels"] == 3
    assert meta["classes"] == ["ramp", "spike"] and (tmp_path / "d" / "diagnoser.skops").is_file()
    loaded = load_diagnoser(tmp_path / "d")
    assert isinstance(loaded, FeatureDiagnoser)
    np.testing.assert_allclose(loaded.predict_proba(windows), diagnoser.predict_proba(windows))
    # in a bundle: the round trip and the checksums cover it
    with_features = IntrospectionBundle(bundle.pipeline, bundle.introspectors, diagnoser, 1.0)
    save_bundle(with_features, tmp_path / "m")
    again = load_bundle(tmp_path / "m").diagnoser
    np.testing.assert_allclose(again.predict_proba(windows), diagnoser.predict_proba(windows))
    for key, value, message in (("classes", ["ramp", "other"], "has classes"),
                                ("channels", 4, "reads 3 channels"),
                                ("file", "../diagnoser.skops", "plain name"),
                                ("kind", "oracle", "unknown diagnoser kind")):
        path.write_text(json.dumps({**meta, key: value}))
        with pytest.raises(BundleError, match=message):
            load_diagnoser(tmp_path / "d")
    path.write_text(json.dumps(meta))
    blob = tmp_path / "d" / "diagnoser.skops"
    blob.write_bytes(blob.read_bytes()[:1000])                         # damaged
    with pytest.raises(BundleError, match="cannot be loaded"):
        load_diagnoser(tmp_path / "d")
    homemade, _ = _feature_diagnoser(_Homemade(max_iter=500))
    save_diagnoser(homemade, tmp_path / "h")
    with pytest.raises(BundleError, match="Untrusted"):
        load_diagnoser(tmp_path / "h")


def test_the_diagnoser_reads_unscaled_features(bundle, tmp_path):
    rng = np.random.default_rng(5)
    scaled = rng.standard_normal((7, 3))
    np.testing.assert_allclose(bundle.diagnosis_window(scaled),
                               bundle.pipeline.scaler.inverse_transform(scaled))
    save_bundle(bundle, tmp_path / "m")
    manifest_path = tmp_path / "m" / "bundle.json"
    manifest = json.loads(manifest_path.read_text())
    assert manifest["diagnoser_input"] == "features"
    np.testing.assert_allclose(load_bundle(tmp_path / "m").diagnosis_window(scaled),
                               bundle.pipeline.scaler.inverse_transform(scaled))
    for other in ("model_input", None):
        manifest_path.write_text(json.dumps({**manifest, "diagnoser_input": other}))
        with pytest.raises(BundleError, match="diagnoser_input must be 'features'.*train it again"):
            load_bundle(tmp_path / "m")


def test_a_bundle_owns_its_diagnosis_window_and_diagnoses_model_input(bundle, tmp_path):
    from smach_introspection.introspection.bundle import DiagnosisUnavailable, Verdict
    from smach_introspection.introspection.windows import WindowSpec

    save_bundle(bundle, tmp_path / "m")
    loaded = load_bundle(tmp_path / "m")   # the manifest's window and rate, no new field
    assert loaded.window_spec == bundle.window_spec == WindowSpec(1.0, 1.0, 10.0)
    assert loaded.window_spec.length == 21
    rng = np.random.default_rng(7)
    for kind in ("spike", "ramp"):
        raw = np.vstack([0.1 * rng.standard_normal((10, 3)), _window(rng, kind),
                         0.1 * rng.standard_normal((10, 3))])
        times = 5.0 + np.arange(len(raw)) / 10.0
        verdict = loaded.diagnose(times, loaded.pipeline.scaler.transform(raw), times[20])
        p = bundle.diagnoser.predict_proba([raw[10:31]])[0]   # unscaled, as in training
        expected = Verdict.of(bundle.classes, p)   # (scaled and back: round-off apart)
        assert verdict.label == expected.label and verdict.probability == pytest.approx(p.max())
        assert list(verdict.probabilities.values()) == pytest.approx(p, rel=1e-9)
        assert verdict.label == kind and list(verdict.probabilities) == bundle.classes
    # another window: the same grid rate, other halves
    short = loaded.window_spec.with_halves(after=0.5)
    assert (short.before, short.after, short.length) == (1.0, 0.5, 16)
    with pytest.raises(DiagnosisUnavailable, match="two"):
        loaded.diagnose(times[:1], raw[:1], times[0])
    with pytest.raises(DiagnosisUnavailable, match="no diagnoser"):
        IntrospectionBundle(bundle.pipeline, bundle.introspectors).diagnose(times, raw, times[20])
