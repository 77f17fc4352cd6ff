"""The book's feature vector (eq. 4.50-4.53 / 5.3-5.7), the identity extractor, and
features of dataset trials (the real Baxter recordings included)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from smach_introspection.features.extract import (
    BOOK_FEATURES, EXTERNAL_TORQUE_FEATURES, GRIPPER_FEATURE, POSE_FEATURES, ColumnSelector, FeatureError,
    FeatureExtractor,
    extractor_for, extractor_from_dict, trial_features)
from smach_introspection.features.raw import RAW_CHANNELS, channel_slice
from smach_introspection.dataset import Dataset, DatasetInfo, DatasetWriter

SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED", Path(__file__).resolve().parents[3] / "shared")) \
    / "datasets" / "birl-kitting-skill4"


def known_raw() -> np.ndarray:
    """A raw vector whose features are easy by hand."""
    x = np.zeros(len(RAW_CHANNELS))
    x[channel_slice("wrench.force")] = [3.0, 4.0, 0.0]  # norm 5
    x[channel_slice("wrench.torque")] = [1.0, 2.0, -2.0]  # norm 3
    x[channel_slice("pose.position")] = [0.4, 0.1, 0.9]
    x[channel_slice("pose.orientation")] = [0.0, 0.0, 0.6, 0.8]
    x[channel_slice("twist.linear")] = [0.0, 0.3, 0.4]  # norm 0.5
    x[channel_slice("twist.angular")] = [2.0, -3.0, 6.0]  # norm 7
    x[channel_slice("tactile.left")] = [0.0, 2.0] * 14  # mean 1, population std 1
    x[channel_slice("tactile.right")] = 5.0  # constant: std 0
    x[channel_slice("gripper")] = 0.02
    x[channel_slice("joint.external_torque")] = [1.0, 2.0, 0.0, -2.0, 0.0, 0.0, 0.0]  # norm 3
    return x


EXPECTED = {
    "wrench.force.x": 3.0, "wrench.force.y": 4.0, "wrench.force.z": 0.0,
    "wrench.torque.x": 1.0, "wrench.torque.y": 2.0, "wrench.torque.z": -2.0,
    "wrench.force.norm": 5.0, "wrench.torque.norm": 3.0,
    "twist.linear.x": 0.0, "twist.linear.y": 0.3, "twist.linear.z": 0.4,
    "twist.angular.x": 2.0, "twist.angular.y": -3.0, "twist.angular.z": 6.0,
    "twist.linear.norm": 0.5, "twist.angular.norm": 7.0,
    "tactile.left.std": 1.0, "tactile.right.std": 0.0,
}


def test_book_features_by_hand():
    extractor = FeatureExtractor(include_external_torque=False, include_gripper=False)
    assert extractor.feature_names == BOOK_FEATURES == tuple(EXPECTED)
    assert extractor.n_features == 18 and extractor.n_inputs == 83
    row = extractor.transform(known_raw()[None, :])[0]
    np.testing.assert_allclose(row, list(EXPECTED.values()), rtol=1e-12, atol=1e-12)
    # population standard deviation (1/28, eq. 4.52), not the sample one (1/27)
    assert row[BOOK_FEATURES.index("tactile.left.std")] != pytest.approx(np.sqrt(28 / 27))
    np.testing.assert_allclose(extractor.transform_sample(known_raw()), row, rtol=1e-12, atol=1e-12)


def test_gripper_and_external_torques_follow_the_book_vector_by_default():
    extractor = FeatureExtractor()
    assert extractor.feature_names == BOOK_FEATURES + (GRIPPER_FEATURE,) + EXTERNAL_TORQUE_FEATURES
    row = extractor.transform_sample(known_raw())
    np.testing.assert_allclose(row[18:], [0.02, 1.0, 2.0, 0.0, -2.0, 0.0, 0.0, 0.0, 3.0])
    # a recording without them (older ones, an arm without the estimate): the book's 18
    columns = [c for c in RAW_CHANNELS if not c.startswith("joint.")]
    assert extractor_for(columns).feature_names == BOOK_FEATURES + (GRIPPER_FEATURE,)
    columns.remove(GRIPPER_FEATURE)
    assert extractor_for(columns).feature_names == BOOK_FEATURES
    old = extractor_from_dict({"class": "FeatureExtractor", "input_channels": list(RAW_CHANNELS)})
    assert old.feature_names == BOOK_FEATURES  # a bundle saved before they existed


def test_tactile_std_uses_each_pads_own_taxels():
    # eq. 4.52 writes l_i in s_r; the right pad's std must come from the right taxels
    x = known_raw()
    x[channel_slice("tactile.right")] = np.arange(28.0)
    row = FeatureExtractor(include_external_torque=False, include_gripper=False).transform_sample(x)
    assert row[-1] == pytest.approx(np.arange(28.0).std())
    assert row[-2] == pytest.approx(1.0)


def test_pose_is_appended_as_it_is_when_asked():
    extractor = FeatureExtractor(include_pose=True)
    assert extractor.feature_names == (BOOK_FEATURES + (GRIPPER_FEATURE,) + EXTERNAL_TORQUE_FEATURES
                                       + POSE_FEATURES)
    row = extractor.transform_sample(known_raw())
    np.testing.assert_allclose(row[27:], [0.4, 0.1, 0.9, 0.0, 0.0, 0.6, 0.8])


def test_transform_sample_equals_transform_row_for_row():
    rng = np.random.default_rng(0)
    raw = rng.normal(size=(300, len(RAW_CHANNELS))) * rng.uniform(0.01, 50, len(RAW_CHANNELS))
    for extractor in (FeatureExtractor(), FeatureExtractor(include_pose=True)):
        matrix = extractor.transform(raw)
        out = np.empty(extractor.n_features)
        for i in range(len(raw)):
            got = extractor.transform_sample(raw[i], out=out)
            assert got is out
            np.testing.assert_allclose(got, matrix[i], rtol=1e-13, atol=1e-13)
    # a non-contiguous view and a list are accepted too
    strided = np.repeat(raw[:1], 2, axis=1)[0, ::2]
    np.testing.assert_allclose(FeatureExtractor().transform_sample(strided),
                               FeatureExtractor().transform(raw[:1])[0])
    np.testing.assert_allclose(FeatureExtractor().transform_sample(list(raw[0])),
                               FeatureExtractor().transform(raw[:1])[0])


def test_input_columns_are_found_by_name_in_any_order():
    rng = np.random.default_rng(1)
    raw = rng.normal(size=(20, len(RAW_CHANNELS)))
    order = rng.permutation(len(RAW_CHANNELS))
    shuffled = FeatureExtractor([RAW_CHANNELS[i] for i in order])
    np.testing.assert_allclose(shuffled.transform(raw[:, order]), FeatureExtractor().transform(raw))
    np.testing.assert_allclose(shuffled.transform_sample(raw[3, order]), FeatureExtractor().transform(raw)[3])


def test_wrong_input_is_a_clear_error():
    no_tactile = [c for c in RAW_CHANNELS if not c.startswith("tactile.right")]
    with pytest.raises(FeatureError, match=r"no column tactile\.right\.0"):
        FeatureExtractor(no_tactile)
    extractor = FeatureExtractor()
    with pytest.raises(FeatureError, match=r"\(T, 83\)"):
        extractor.transform(np.zeros((4, 75)))
    with pytest.raises(FeatureError, match="83 input values"):
        extractor.transform_sample(np.zeros(75))
    with pytest.raises(FeatureError, match="out must be"):
        extractor.transform_sample(np.zeros(83), out=np.zeros(17))


def test_column_selector_takes_named_columns_as_they_are():
    selector = ColumnSelector(("a", "b", "c"), ["c", "a"])
    assert selector.feature_names == ("c", "a")
    x = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(selector.transform(x), x[:, [2, 0]])
    np.testing.assert_array_equal(selector.transform_sample(x[1]), [5.0, 3.0])
    assert ColumnSelector(("a", "b")).feature_names == ("a", "b")
    with pytest.raises(FeatureError, match="no column d"):
        ColumnSelector(("a", "b"), ["d"])


def test_extractor_for_and_dict_round_trip():
    assert isinstance(extractor_for(RAW_CHANNELS), FeatureExtractor)
    assert isinstance(extractor_for(("fx", "fy")), ColumnSelector)
    for extractor in (FeatureExtractor(include_pose=True), ColumnSelector(("a", "b", "c"), ["b"])):
        again = extractor_from_dict(extractor.to_dict())
        assert again == extractor and again.feature_names == extractor.feature_names
    with pytest.raises(FeatureError, match="unknown extractor class"):
        extractor_from_dict({"class": "Magic", "input_channels": ["a"]})
    with pytest.raises(FeatureError, match="input_channels"):
        extractor_from_dict({"class": "ColumnSelector"})


def test_trial_features_of_a_raw_dataset_resampled(tmp_path):
    info = DatasetInfo(name="sim", rate_hz=50, features=RAW_CHANNELS)
    writer = DatasetWriter(tmp_path / "ds", info)
    t = np.arange(0, 1.0, 0.02) + 0.003
    raw = np.tile(known_raw(), (len(t), 1))
    raw[:, 0] = 3.0 + t  # force x ramps: interpolation is exact
    writer.write("pick", "nominal", "run", t, raw)
    data = Dataset.open(tmp_path / "ds")
    (trial,) = data.trials("pick", "nominal")
    extractor = extractor_for(data.info.features)
    times, feats = trial_features(trial, data.info, extractor)
    np.testing.assert_allclose(times, t)
    np.testing.assert_allclose(feats[:, 6], np.hypot(3.0 + t, 4.0), rtol=1e-7)
    times, feats = trial_features(trial, data.info, extractor, rate_hz=100)
    np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-9)
    assert times[0] == pytest.approx(t[0]) and times[-1] <= t[-1] + 1e-9
    np.testing.assert_allclose(feats[:, 0], 3.0 + times, rtol=1e-7)
    with pytest.raises(FeatureError, match="other columns"):
        trial_features(trial, data.info, FeatureExtractor(RAW_CHANNELS[::-1]))


def test_real_baxter_dataset_through_the_identity_extractor():
    assert SHARED.is_dir(), f"shared dataset missing at {SHARED}"
    data = Dataset.open(SHARED)
    extractor = extractor_for(data.info.features)
    assert isinstance(extractor, ColumnSelector)
    assert extractor.feature_names == data.info.features
    trials = list(data.trials("4", "nominal"))
    for trial in trials:
        times, feats = trial_features(trial, data.info, extractor)
        np.testing.assert_array_equal(feats, trial.values)
    # resampled to 100 Hz: a uniform grid that passes through the 10 Hz samples
    times, fine = trial_features(trials[0], data.info, extractor, rate_hz=100)
    np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-6)
    coarse = fine[::10]
    np.testing.assert_allclose(coarse, trials[0].values[: len(coarse)], atol=1e-4)
