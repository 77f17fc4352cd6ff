"""Augmentation of sparse anomaly classes by DTW barycentres (book 5.4, Fig. 5.3;
``introspection/augmentation.py``) and the rule that synthetic windows are never tested
(``cross_validation.cross_validate_diagnosis``)."""
from __future__ import annotations

import numpy as np
import pytest
from dtaidistance import dtw_ndim

from smach_introspection.introspection.augmentation import augment_sparse_classes
from smach_introspection.introspection.classifiers import FeatureDiagnoser
from smach_introspection.introspection.cross_validation import cross_validate_diagnosis


def shapes(counts: dict[int, int], seed: int = 0, length: int = 40, noise: float = 0.3):
    """Class 0: a step up in channel 0; 1: a spike in channel 1; 2: an oscillation in
    channel 2 (random onsets, amplitudes and phases; white noise)."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)
    X, y = [], []
    for c, n in counts.items():
        for _ in range(n):
            w = noise * rng.standard_normal((length, 3))
            onset = length // 2 + int(rng.integers(-3, 4))
            a = rng.uniform(2.0, 3.0)
            if c == 0:
                w[onset:, 0] += a
            elif c == 1:
                w[onset:onset + 3, 1] += 2 * a
            else:
                w[:, 2] += a * np.sin(2 * np.pi * t / 8 + rng.uniform(0, 2 * np.pi))
            X.append(w)
            y.append(f"class{c}")
    return X, np.array(y)


def dtw(a, b) -> float:
    return dtw_ndim.distance(np.ascontiguousarray(a), np.ascontiguousarray(b))  # independent of tslearn


@pytest.mark.parametrize("method", ["random_centroids", "kmeans"])
def test_sparse_classes_reach_the_requested_count_with_windows_like_their_class(method):
    X, y = shapes({0: 10, 1: 3, 2: 2})
    aug = augment_sparse_classes(X, y, 8, random_state=0, method=method)
    counts = {c: int(np.sum(aug.y == c)) for c in np.unique(aug.y)}
    assert counts == {"class0": 10, "class1": 8, "class2": 8}
    assert aug.synthetic.sum() == 11 and not aug.synthetic[:len(X)].any()
    for i in range(len(X)):  # the real windows come first, unchanged
        np.testing.assert_array_equal(aug.X[i], X[i])
        assert aug.y[i] == y[i]
    synthetic = [(w, label) for w, label, s in zip(aug.X, aug.y, aug.synthetic) if s]
    for w, label in synthetic:
        assert w.shape == (40, 3) and np.isfinite(w).all()
        own = np.mean([dtw(w, x) for x, c in zip(X, y) if c == label])
        nearest_other = min(dtw(w, x) for x, c in zip(X, y) if c != label)
        assert own < nearest_other, label
    # not copies of one another (Dirichlet-weighted barycentres + jitter)
    ws = [w for w, _ in synthetic]
    assert min(np.abs(a - b).max() for i, a in enumerate(ws) for b in ws[:i]) > 1e-3


def test_augmentation_is_reproducible_and_leaves_full_classes_alone():
    X, y = shapes({0: 5, 1: 2})
    a = augment_sparse_classes(X, y, 4, random_state=7)
    b = augment_sparse_classes(X, y, 4, random_state=7)
    assert len(a.X) == 9 and a.synthetic.sum() == 2  # class1: 2 real + 2 synthetic
    assert all(np.array_equal(u, v) for u, v in zip(a.X, b.X))
    same = augment_sparse_classes(X, y, 2, random_state=7)
    assert len(same.X) == len(X) and not same.synthetic.any()


def test_a_single_window_class_gets_jittered_copies():
    X, y = shapes({0: 4, 1: 1})
    aug = augment_sparse_classes(X, y, 3, random_state=0, jitter=0.05)
    source = X[4]
    copies = [w for w, label, s in zip(aug.X, aug.y, aug.synthetic) if s and label == "class1"]
    assert len(copies) == 2
    for w in copies:
        scale = 0.05 * source.std(axis=0)
        assert 0 < np.abs(w - source).max() < 6 * scale.max()
    no_jitter = augment_sparse_classes(X, y, 3, random_state=0, jitter=0.0)
    assert all(np.array_equal(w, source) for w, s in zip(no_jitter.X, no_jitter.synthetic) if s)


def test_augmentation_rejects_bad_arguments():
    X, y = shapes({0: 2, 1: 2})
    with pytest.raises(ValueError, match="labels"):
        augment_sparse_classes(X, y[:-1], 4)
    with pytest.raises(ValueError, match="method"):
        augment_sparse_classes(X, y, 4, method="smote")
    with pytest.raises(ValueError, match="N_b"):
        augment_sparse_classes(X, y, 4, windows_per_centroid=1)


def test_evaluation_augments_inside_training_folds_and_never_tests_synthetic_windows():
    X, y = shapes({0: 12, 1: 4, 2: 4}, seed=3)
    report = cross_validate_diagnosis(X, y, "logistic_regression", folds=4, seed=0,
                                      augment_min_count=8)
    assert all(n > 0 for n in report.synthetic_per_fold)  # sparse classes augmented per fold
    tested = np.concatenate(report.folds)
    assert sorted(tested) == list(range(len(X)))  # every real window tested exactly once
    assert report.accuracy >= 0.9 and report.confusion.sum() == len(X)
    assert list(report.classes) == ["class0", "class1", "class2"]

    # windows augmented beforehand: they are dropped, never tested nor trained on
    aug = augment_sparse_classes(X, y, 8, random_state=0)
    with pytest.warns(UserWarning, match="dropping 8 synthetic windows"):
        pre = cross_validate_diagnosis(aug.X, aug.y, "logistic_regression", folds=4, seed=0,
                                 synthetic=aug.synthetic)
    tested = np.concatenate(pre.folds)
    assert not aug.synthetic[tested].any() and len(tested) == len(X)
    assert pre.confusion.sum() == len(X)


def test_evaluation_with_an_estimator_groups_and_class_order():
    X, y = shapes({0: 6, 1: 6}, seed=4)
    groups = np.repeat(np.arange(6), 2)  # two windows per trial: kept in one fold
    report = cross_validate_diagnosis(X, y, FeatureDiagnoser("gaussian_nb"), folds=3, seed=1,
                                groups=groups)
    for fold in report.folds:
        assert not set(groups[fold]) & set(groups[np.setdiff1d(np.arange(12), fold)])
    assert report.proba.shape == (12, 2)
    np.testing.assert_allclose(report.proba.sum(axis=1), 1.0)
    with pytest.raises(ValueError, match="two classes"):
        cross_validate_diagnosis(X[:6], y[:6], "ridge")
