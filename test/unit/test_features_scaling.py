"""Scalers fitted on nominal data (z-score of eq. 5.6, min-max, the constants of eq.
4.53), their JSON files, and the FeaturePipeline a skill model is saved with."""
from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import numpy as np
import pytest

from smach_introspection.features.extract import BOOK_FEATURES, ColumnSelector, FeatureExtractor
from smach_introspection.features.feature_pipeline import FeaturePipeline, load_pipeline, save_pipeline
from smach_introspection.features.raw import RAW_CHANNELS
from smach_introspection.features.scaling import (
    BOOK_DIVISORS, ConstantScaler, FeatureFileError, MinMaxScaler, NotFittedError, Standardizer,
    load_scaler, save_scaler, scaler_from_dict)
from smach_introspection.dataset import Dataset

SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED", Path(__file__).resolve().parents[3] / "shared")) \
    / "datasets" / "birl-kitting-skill4"


def nominal(rng, n=3):
    return [rng.normal([1.0, -2.0, 10.0], [0.5, 2.0, 0.01], size=(rng.integers(40, 80), 3))
            for _ in range(n)]


def raw_sequences(rng, n=3):
    scale = rng.uniform(0.01, 20, len(RAW_CHANNELS))
    return [rng.normal(size=(rng.integers(30, 60), len(RAW_CHANNELS))) * scale + scale
            for _ in range(n)]


# ------------------------------------------------------------------------ scalers


def test_standardizer_pools_the_nominal_sequences():
    data = [np.array([[0.0, 1.0], [2.0, 1.0]]), np.array([[4.0, 3.0]])]
    scaler = Standardizer().fit(data, ["a", "b"])
    np.testing.assert_allclose(scaler.mean_, [2.0, 5.0 / 3.0])
    np.testing.assert_allclose(scaler.std_, [np.sqrt(8.0 / 3.0), np.sqrt(8.0 / 9.0)])  # ddof 0
    assert scaler.n_samples_ == 3 and scaler.feature_names_ == ("a", "b")
    np.testing.assert_allclose(scaler.transform([4.0, 3.0]),
                               [2.0 / np.sqrt(8 / 3), (4 / 3) / np.sqrt(8 / 9)])


def test_standardizer_gives_zero_mean_unit_std_and_the_same_sample_by_sample():
    rng = np.random.default_rng(0)
    data = nominal(rng)
    scaler = Standardizer().fit(data)
    pooled = scaler.transform(np.concatenate(data))
    np.testing.assert_allclose(pooled.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(pooled.std(axis=0), 1.0, rtol=1e-12)
    out = np.empty(3)
    for row, expected in zip(np.concatenate(data), pooled):
        np.testing.assert_array_equal(scaler.transform_sample(row, out=out), expected)
    np.testing.assert_allclose(scaler.inverse_transform(pooled), np.concatenate(data), rtol=1e-12)


def test_constant_features_get_scale_one_and_are_logged(caplog):
    x = np.column_stack([np.arange(10.0), np.full(10, 7.0), np.full(10, 0.3)])
    with caplog.at_level(logging.WARNING, logger="smach_introspection.features.scaling"):
        scaler = Standardizer().fit(x, ["ramp", "seven", "third"])
    assert scaler.constant_ == (1, 2)
    assert "2 feature(s) constant" in caplog.text and "seven" in caplog.text
    y = scaler.transform(np.array([[4.5, 8.0, 0.3]]))
    np.testing.assert_allclose(y, [[0.0, 1.0, 0.0]], atol=1e-12)  # centred, not blown up
    assert np.all(np.isfinite(scaler.transform(x)))


def test_minmax_maps_the_nominal_range_and_keeps_outliers_outside():
    rng = np.random.default_rng(1)
    data = nominal(rng)
    pooled = np.concatenate(data)
    scaler = MinMaxScaler().fit(data)
    y = scaler.transform(pooled)
    np.testing.assert_allclose(y.min(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(y.max(axis=0), 1.0, atol=1e-12)
    lo, hi = pooled.min(axis=0), pooled.max(axis=0)
    x = lo + 1.5 * (hi - lo)  # beyond the nominal max: stays visible
    np.testing.assert_allclose(scaler.transform(x), 1.5)
    sym = MinMaxScaler((-1.0, 1.0)).fit(data)
    np.testing.assert_allclose(sym.transform(lo), -1.0)
    np.testing.assert_allclose(sym.transform((lo + hi) / 2), 0.0, atol=1e-12)
    const = MinMaxScaler((-1.0, 1.0)).fit(np.column_stack([np.arange(5.0), np.full(5, 2.0)]))
    assert const.constant_ == (1,)
    np.testing.assert_allclose(const.transform([4.0, 2.0]), [1.0, -1.0])
    with pytest.raises(ValueError, match="a < b"):
        MinMaxScaler((1.0, 1.0))


def test_constant_scaler_uses_the_book_divisors_by_name():
    scaler = ConstantScaler().fit(feature_names=BOOK_FEATURES)
    x = np.arange(1.0, 19.0)
    y = scaler.transform(x)
    expected = x / np.array([BOOK_DIVISORS.get(n, 1.0) for n in BOOK_FEATURES])
    np.testing.assert_allclose(y, expected)
    names = list(BOOK_FEATURES)
    assert y[names.index("wrench.force.x")] == pytest.approx(0.1)  # f_x / 10
    assert y[names.index("wrench.torque.norm")] == pytest.approx(8.0 / 0.4)  # n_t / 0.4
    assert y[names.index("twist.linear.norm")] == pytest.approx(15.0 / 0.4)  # n_l / 0.4
    assert y[names.index("twist.angular.norm")] == pytest.approx(16.0)  # n_a as it is
    assert y[names.index("tactile.right.std")] == pytest.approx(18.0 / 250)  # s_r / 250
    assert ConstantScaler([2.0, 4.0]).transform([2.0, 2.0]).tolist() == [1.0, 0.5]


def test_fit_and_use_errors():
    with pytest.raises(NotFittedError):
        Standardizer().transform([1.0])
    with pytest.raises(ValueError, match="2 NaN or infinite"):
        Standardizer().fit(np.array([[1.0, np.nan], [np.inf, 1.0]]))
    with pytest.raises(ValueError, match="different widths"):
        Standardizer().fit([np.zeros((3, 2)), np.zeros((3, 3))])
    scaler = Standardizer().fit(np.random.default_rng(2).normal(size=(10, 3)))
    with pytest.raises(ValueError, match="fitted on 3 features, got 4"):
        scaler.transform(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="feature names"):
        Standardizer().fit(np.zeros((3, 2)), ["only one"])


@pytest.mark.parametrize("scaler", [Standardizer(), MinMaxScaler((-1.0, 2.0)), ConstantScaler()])
def test_scaler_file_round_trip_is_exact(tmp_path, scaler):
    rng = np.random.default_rng(3)
    data = [rng.normal(size=(50, 18)) * 7 + 3 for _ in range(2)]
    scaler.fit(data, BOOK_FEATURES)
    path = save_scaler(scaler, tmp_path / "scaler.json")
    again = load_scaler(path)
    assert type(again) is type(scaler) and again.feature_names_ == BOOK_FEATURES
    test = rng.normal(size=(20, 18)) * 9
    np.testing.assert_array_equal(again.transform(test), scaler.transform(test))
    assert not list(tmp_path.glob("*.tmp"))


def test_corrupt_or_incompatible_scaler_files_are_clear_errors(tmp_path):
    good = Standardizer().fit(np.random.default_rng(4).normal(size=(20, 2))).to_dict()
    path = tmp_path / "s.json"
    with pytest.raises(FeatureFileError, match="no such scaler file"):
        load_scaler(path)
    path.write_text('{"format": "smach_introspection.scaler", "vers')
    with pytest.raises(FeatureFileError, match="not a readable scaler file"):
        load_scaler(path)
    cases = {
        "not a smach_introspection.scaler": {**good, "format": "other"},
        "version 99 is not supported": {**good, "version": 99},
        "unknown scaler class 'Robust'": {**good, "class": "Robust"},
        "scale values must be positive": {**good, "scale": [1.0, -1.0]},
        "offset has 3 values, scale 2": {**good, "offset": [0.0, 0.0, 0.0]},
        "scale must be a non-empty list": {**good, "scale": "wide"},
        "feature_names must be null or 2 names": {**good, "feature_names": ["a"]},
    }
    for message, data in cases.items():
        path.write_text(json.dumps(data))
        with pytest.raises(FeatureFileError, match=message):
            load_scaler(path)
    path.write_text(json.dumps({**good, "offset": [0.0, None]}))
    with pytest.raises(FeatureFileError, match="offset"):
        load_scaler(path)
    assert isinstance(scaler_from_dict(good), Standardizer)


# ----------------------------------------------------------------------- pipeline


def test_pipeline_fits_on_selected_features_and_samples_equal_rows():
    rng = np.random.default_rng(5)
    sequences = raw_sequences(rng)
    pipeline = FeaturePipeline(FeatureExtractor(), "wrench+tactile", Standardizer(), rate_hz=100)
    assert pipeline.n_features == 10 and pipeline.feature_names[-2:] == ("tactile.left.std", "tactile.right.std")
    with pytest.raises(RuntimeError, match="not fitted"):
        pipeline.transform(sequences[0])
    pipeline.fit(sequences)
    features = FeatureExtractor().transform(np.concatenate(sequences))
    selected = features[:, list(range(8)) + [16, 17]]
    np.testing.assert_allclose(pipeline.scaler.mean_, selected.mean(axis=0), rtol=1e-12)
    y = pipeline.transform(np.concatenate(sequences))
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=1e-10)
    np.testing.assert_allclose(y.std(axis=0), 1.0, rtol=1e-10)
    test = raw_sequences(rng, 1)[0] * 1.3
    expected = pipeline.transform(test)
    out = np.empty(pipeline.n_features)
    for row, want in zip(test, expected):
        assert pipeline.transform_sample(row, out=out) is out
        np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)


def test_pipeline_without_scaler_and_with_the_book_constants():
    rng = np.random.default_rng(6)
    raw = raw_sequences(rng, 1)[0]
    plain = FeaturePipeline(FeatureExtractor(), "norms", None).fit([raw])
    np.testing.assert_array_equal(plain.transform(raw), FeatureExtractor().transform(raw)[:, [6, 7, 14, 15, 16, 17]])
    np.testing.assert_array_equal(plain.transform_sample(raw[0]), plain.transform(raw)[0])
    book = FeaturePipeline(FeatureExtractor(), "all", ConstantScaler()).fit([raw])
    f = FeatureExtractor().transform(raw)
    np.testing.assert_allclose(book.transform(raw)[:, 7], f[:, 7] / 0.4)
    np.testing.assert_allclose(book.transform_sample(raw[0]), book.transform(raw)[0], rtol=1e-15)


def test_pipeline_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    sequences = raw_sequences(rng)
    for pipeline in (FeaturePipeline(FeatureExtractor(include_pose=True), "wrench+pose", MinMaxScaler(), 10.0),
                     FeaturePipeline(FeatureExtractor(), "book", Standardizer())):
        pipeline.fit(sequences)
        path = save_pipeline(pipeline, tmp_path / "model" / "features.json")
        again = load_pipeline(path)
        assert again.feature_names == pipeline.feature_names and again.rate_hz == pipeline.rate_hz
        assert again.extractor == pipeline.extractor and again.channels == pipeline.channels
        test = raw_sequences(rng, 1)[0]
        np.testing.assert_array_equal(again.transform(test), pipeline.transform(test))
        np.testing.assert_array_equal(again.transform_sample(test[0]), pipeline.transform_sample(test[0]))


def test_corrupt_or_inconsistent_pipeline_files(tmp_path):
    rng = np.random.default_rng(8)
    pipeline = FeaturePipeline(FeatureExtractor(), "wrench", Standardizer()).fit(raw_sequences(rng))
    good = pipeline.to_dict()
    path = tmp_path / "features.json"
    path.write_bytes(b"\x00\xff garbage")
    with pytest.raises(FeatureFileError, match="not a readable feature pipeline file"):
        load_pipeline(path)
    cases = {
        "not a smach_introspection.feature_pipeline": {**good, "format": "smach_introspection.model"},
        "version 2 is not supported": {**good, "version": 2},
        "now select": {**good, "feature_names": good["feature_names"][:-1]},
        "scaler has 8 features, the channel set 'tactile' selects 2": {**good, "channels": "tactile"},
        "fitted on features .*wrench.*the pipeline selects .*twist": {**good, "channels": "twist"},
        "matches no feature": {**good, "channels": "wrnch"},
        "unknown extractor class": {**good, "extractor": {"class": "X", "input_channels": ["a"]}},
        "scaler: not a smach_introspection.scaler": {**good, "scaler": {"format": "?"}},
        "rate_hz must be positive": {**good, "rate_hz": -5},
    }
    for message, data in cases.items():
        path.write_text(json.dumps(data))
        with pytest.raises(FeatureFileError, match=message):
            load_pipeline(path)


def test_pipeline_on_the_real_baxter_dataset(tmp_path):
    assert SHARED.is_dir(), f"shared dataset missing at {SHARED}"
    data = Dataset.open(SHARED)
    nominal_trials = list(data.trials("4", "nominal"))
    pipeline = FeaturePipeline(ColumnSelector(data.info.features), "wrench", Standardizer(), rate_hz=10)
    with pytest.raises(ValueError, match="nominal trials only"):
        pipeline.fit_trials(list(data.trials("4", "anomalous")), data.info)
    pipeline.fit_trials(nominal_trials, data.info)
    assert pipeline.n_features == 8 and all("wrench" in n for n in pipeline.feature_names)
    y = pipeline.transform(np.concatenate([t.values for t in nominal_trials]))
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=0.05)  # resampled vs raw rows
    np.testing.assert_allclose(y.std(axis=0), 1.0, atol=0.05)
    again = load_pipeline(save_pipeline(pipeline, tmp_path / "features.json"))
    anomalous = next(data.trials("4", "anomalous")).values
    np.testing.assert_array_equal(again.transform(anomalous), pipeline.transform(anomalous))
    np.testing.assert_allclose(again.transform_sample(anomalous[5]), pipeline.transform(anomalous)[5],
                               rtol=1e-12, atol=1e-12)
