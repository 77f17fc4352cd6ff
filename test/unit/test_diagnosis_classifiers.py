"""Anomaly diagnosers (book 5.5 Alg. 1 and 5.6, Table 5.4; ``introspection/classifiers.py``):
every one learns a separable multichannel problem, returns probabilities that are
probability vectors, and is calibrated on data its models did not see."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.metrics import log_loss

from smach_introspection.introspection.classifiers import (
    CLASSIFIERS,
    DIAGNOSERS,
    KNNDTW,
    FeatureDiagnoser,
    HMMDiagnoser,
    make_classifier,
    make_diagnoser,
)
from smach_introspection.introspection.cross_validation import cross_validate_diagnosis
from smach_introspection.introspection.windows import windows_from_dataset
from smach_introspection.models import StickyHDPHMM

SHARED = Path(os.environ.get("SMACH_INTROSPECTION_SHARED", Path(__file__).resolve().parents[3] / "shared")) \
    / "datasets" / "birl-kitting-skill4"
FAST_HMM = {"n_iter": 20, "n_states": 5}


def shapes(n_per_class: int, seed: int, n_classes: int = 4, noise: float = 0.3, length: int = 40):
    """3-channel windows whose class is a signal shape around the middle: a step up in
    channel 0, a spike in channel 1, an oscillation in channel 2, a ramp down in channel
    0; random onsets (±3 samples), amplitudes and phases, white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)
    X, y = [], []
    for c in range(n_classes):
        for _ in range(n_per_class):
            w = noise * rng.standard_normal((length, 3))
            onset = length // 2 + int(rng.integers(-3, 4))
            a = rng.uniform(2.0, 3.0)
            if c == 0:
                w[onset:, 0] += a
            elif c == 1:
                w[onset:onset + 3, 1] += 2 * a
            elif c == 2:
                w[:, 2] += a * np.sin(2 * np.pi * t / 8 + rng.uniform(0, 2 * np.pi))
            else:
                w[:, 0] -= a * np.clip((t - onset) / 10, 0, 1)
            X.append(w)
            y.append(f"class{c}")
    return X, np.array(y)


def params(name):
    return FAST_HMM if name == "hmm" else {}


def check_proba(p, n, n_classes):
    assert p.shape == (n, n_classes)
    assert np.all((p >= 0) & (p <= 1)) and np.isfinite(p).all()
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-9)


@pytest.fixture(scope="module")
def separable():
    return shapes(10, seed=0), shapes(6, seed=1)


@pytest.mark.parametrize("name", DIAGNOSERS)
def test_every_diagnoser_learns_a_separable_four_class_problem(name, separable):
    (X, y), (X_test, y_test) = separable
    model = make_diagnoser(name, random_state=0, **params(name)).fit(X, y)
    assert list(model.classes_) == ["class0", "class1", "class2", "class3"]
    assert model.calibrated_
    p = model.predict_proba(X_test)
    check_proba(p, len(X_test), 4)
    predicted = model.predict(X_test)
    assert np.mean(predicted == y_test) >= 0.9
    np.testing.assert_array_equal(predicted, model.classes_[p.argmax(axis=1)])


def test_the_ensemble_is_a_class_balanced_soft_vote():
    vote = make_classifier("ensemble", random_state=3)
    assert vote.voting == "soft"
    assert [name for name, _ in vote.estimators] == ["random_forest", "logistic_regression", "svc"]
    assert all(est.class_weight == "balanced" for _, est in vote.estimators)
    with pytest.raises(ValueError, match="ensemble"):
        make_classifier("ensembl")


def test_table_5_4_registry_and_settings():
    assert CLASSIFIERS == ("bernoulli_nb", "gaussian_nb", "decision_tree", "random_forest",
                           "linear_svc", "logistic_regression", "sgd", "ridge", "knn_dtw")
    nb = make_classifier("bernoulli_nb")
    assert (nb.alpha, nb.binarize, nb.fit_prior) == (1.0, 0.0, False)
    knn = make_classifier("knn_dtw")
    assert isinstance(knn, KNNDTW) and (knn.n_neighbors, knn.sakoe_chiba_radius) == (2, 10)
    assert make_classifier("random_forest", random_state=3, n_estimators=7).n_estimators == 7
    with pytest.raises(ValueError, match="unknown classifier"):
        make_classifier("svm_rbf")
    with pytest.raises(ValueError, match="unknown diagnoser"):
        make_diagnoser("nearest_centroid")
    # scikit-learn conventions: parameters round-trip through clone
    hmm = clone(HMMDiagnoser(n_iter=7, calibration=None))
    assert hmm.get_params()["n_iter"] == 7 and hmm.calibration is None
    fd = clone(FeatureDiagnoser(classifier="ridge", k=20))
    assert (fd.classifier, fd.k) == ("ridge", 20)


def test_feature_diagnoser_accepts_any_scikit_learn_classifier(separable):
    from sklearn.neighbors import KNeighborsClassifier
    (X, y), (X_test, y_test) = separable
    model = FeatureDiagnoser(KNeighborsClassifier(3), k=30, random_state=0).fit(X, y)
    assert np.mean(model.predict(X_test) == y_test) >= 0.9
    check_proba(model.predict_proba(X_test), len(X_test), 4)


def test_feature_diagnoser_pipeline_keeps_k_relevant_features(separable):
    (X, y), _ = separable
    model = FeatureDiagnoser("logistic_regression", k=10, random_state=0).fit(X, y)
    steps = model.pipeline_.named_steps
    assert list(steps) == ["features", "model"]
    assert steps["features"].get_feature_names_out().shape == (93,)
    # the calibrated tail: StandardScaler -> RelevanceSelector(10) -> classifier
    tail = model.model_.calibrated_classifiers_[0].estimator
    assert list(tail.named_steps) == ["scale", "select", "clf"]
    assert tail.named_steps["select"].support_.sum() == 10
    assert model.pipeline_.predict_proba(X[:3]).shape == (3, 4)


def overlapping():
    """Three classes with heavy noise: out-of-fold scores overlap, so calibration matters."""
    return shapes(20, seed=0, n_classes=3, noise=1.5), shapes(30, seed=1, n_classes=3, noise=1.5)


@pytest.mark.parametrize("name", ["hmm", "gaussian_nb", "decision_tree", "random_forest",
                                  "linear_svc", "ridge"])
def test_calibration_does_not_worsen_held_out_log_loss(name):
    (X, y), (X_test, y_test) = overlapping()
    calibrated = make_diagnoser(name, random_state=0, **params(name)).fit(X, y)
    raw = make_diagnoser(name, random_state=0, calibration=None, **params(name)).fit(X, y)
    assert calibrated.calibrated_ and not raw.calibrated_
    p, q = calibrated.predict_proba(X_test), raw.predict_proba(X_test)
    loss = log_loss(y_test, np.clip(p, 1e-15, 1), labels=calibrated.classes_)
    raw_loss = log_loss(y_test, np.clip(q, 1e-15, 1), labels=raw.classes_)
    assert loss <= raw_loss + 0.01
    assert not np.all((p < 1e-6) | (p > 1 - 1e-6))  # graded, not all 0/1


def test_hmm_diagnoser_scores_and_temperature(separable):
    (X, y), (X_test, _) = separable
    model = HMMDiagnoser(random_state=0, **FAST_HMM).fit(X, y)
    assert set(model.models_) == set(model.classes_)
    assert 0 < model.temperature_ < np.inf
    scores = model.decision_function(X_test)
    total = model.log_likelihoods(X_test)
    order = model.models_["class0"].order_
    np.testing.assert_allclose(scores, total / (40 - order))  # per modelled sample
    np.testing.assert_allclose(model.predict_proba(X_test),
                               np.exp(scores / model.temperature_) /
                               np.exp(scores / model.temperature_).sum(1, keepdims=True))
    # reproducible under a seed
    again = HMMDiagnoser(random_state=0, **FAST_HMM).fit(X, y)
    np.testing.assert_allclose(again.decision_function(X_test), scores)


def test_hmm_diagnoser_takes_any_model_and_model_selection(separable):
    (X, y), (X_test, y_test) = separable
    three = np.isin(y, ["class0", "class1", "class2"])
    X3 = [x for x, keep in zip(X, three) if keep]
    gauss = HMMDiagnoser(estimator=StickyHDPHMM(n_states=4, n_iter=15), calibration=None,
                         random_state=1).fit(X3, y[three])
    assert type(gauss.models_["class0"]).__name__ == "StickyHDPHMM"
    chosen = HMMDiagnoser(selection={"n_folds": 2, "n_restarts": 1}, calibration=None,
                          random_state=1, **FAST_HMM).fit(X3, y[three])
    keep = np.isin(y_test, ["class0", "class1", "class2"])
    assert np.mean(chosen.predict([x for x, k in zip(X_test, keep) if k]) == y_test[keep]) >= 0.9


def test_singleton_and_single_class_training_fall_back_and_stay_valid(separable):
    (X, y), (X_test, _) = separable
    # one window of class3: no calibration folds for the feature classifier, and the
    # HMM diagnoser calibrates on the windows it can hold out
    idx = np.r_[np.flatnonzero(y != "class3"), np.flatnonzero(y == "class3")[:1]]
    Xs, ys = [X[i] for i in idx], y[idx]
    fd = FeatureDiagnoser("linear_svc", random_state=0).fit(Xs, ys)
    assert not fd.calibrated_
    check_proba(fd.predict_proba(X_test), len(X_test), 4)
    hmm = HMMDiagnoser(random_state=0, **FAST_HMM).fit(Xs, ys)
    assert hmm.calibrated_
    check_proba(hmm.predict_proba(X_test), len(X_test), 4)
    # a single class: that class, probability 1
    one = y == "class0"
    for model in (FeatureDiagnoser("ridge"), FeatureDiagnoser("knn_dtw"),
                  HMMDiagnoser(**FAST_HMM)):
        model.fit([x for x, k in zip(X, one) if k], y[one])
        assert list(model.predict(X_test[:2])) == ["class0", "class0"]
        np.testing.assert_allclose(model.predict_proba(X_test[:2]), 1.0)


def test_knn_dtw_normalisation_options_and_variable_lengths(separable):
    (X, y), (X_test, y_test) = separable
    ragged = [x[: 36 + i % 5] for i, x in enumerate(X)]  # lengths 36..40
    for normalize in ("global", "per_window", None):
        knn = KNNDTW(normalize=normalize).fit(ragged, y)
        assert np.mean(knn.predict(X_test) == y_test) >= 0.9
    with pytest.raises(ValueError, match="normalize"):
        KNNDTW(normalize="minmax").fit(X, y)


def test_real_baxter_windows_run_through_every_family():
    """Six real anomalies (5 tool collisions, 1 human collision): too few to judge the
    accuracy, so this only checks that the diagnosers run and return valid outputs."""
    assert SHARED.is_dir(), f"shared dataset missing at {SHARED}"
    ws = windows_from_dataset(SHARED, window=2.0)
    for name, kwargs in (("hmm", {"n_iter": 10, "n_states": 5}), ("random_forest", {}),
                         ("knn_dtw", {})):
        report = cross_validate_diagnosis(ws.X, ws.y, name, folds=3, seed=0, method_params=kwargs)
        assert list(report.classes) == ["human_collision", "tool_collision"]
        assert report.confusion.sum() == 6 and 0.0 <= report.accuracy <= 1.0
        assert 0.0 <= report.macro_f1 <= 1.0 and np.isfinite(report.log_loss)
        check_proba(report.proba, 6, 2)
        assert set(report.y_pred) <= set(report.classes)


def _hits(n_per_class: int, seed: int):
    """Wrench windows of two collision kinds that differ only in where the force acts:
    the same random peak forces (5-300 N), applied 0.02 m or 0.1 m from the sensor."""
    rng = np.random.default_rng(seed)
    X, y = [], []
    for label, lever in (("near", 0.02), ("far", 0.1)):
        for _ in range(n_per_class):
            w = 0.2 * rng.standard_normal((31, 6))
            onset = int(rng.integers(8, 14))
            force = rng.uniform(5.0, 300.0) * np.clip((np.arange(31) - onset) / 5.0, 0.0, 1.0)
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            w[:, :3] += np.outer(force, direction)
            arm = np.cross(rng.normal(size=3), direction)
            arm *= lever / np.linalg.norm(arm)
            w[:, 3:] += np.cross(arm, np.outer(force, direction))
            X.append(w)
            y.append(label)
    return X, np.array(y)


def test_contact_features_tell_where_the_hand_was_hit():
    names = [f"wrench.{q}.{a}" for q in ("force", "torque") for a in "xyz"]
    (X, y), (X_test, y_test) = _hits(20, seed=0), _hits(40, seed=1)
    with_contact = FeatureDiagnoser("logistic_regression", k=20, channel_names=names,
                                    random_state=0).fit(X, y)
    assert list(with_contact.features_.get_feature_names_out()[-3:]) == [
        "contact__peak_force", "contact__lever_at_peak", "contact__lever_mean"]
    book_only = FeatureDiagnoser("logistic_regression", k=20, channel_names=names, contact=False,
                                 random_state=0).fit(X, y)
    accuracy = float(np.mean(with_contact.predict(X_test) == y_test))
    book_accuracy = float(np.mean(book_only.predict(X_test) == y_test))
    assert accuracy >= 0.95 and accuracy > book_accuracy + 0.05, (accuracy, book_accuracy)


class _CountingForest(FeatureDiagnoser):
    """A feature diagnoser that notes the labels of every training set it is fitted on."""
    fitted: list[np.ndarray] = []

    def fit(self, X, y):
        _CountingForest.fitted.append(np.asarray(y))
        return super().fit(X, y)


def test_a_learning_curve_point_trains_each_fold_on_its_share_of_every_class():
    X, y = shapes(20, seed=3, n_classes=3)
    y = y.copy()
    y[:17] = "class1"            # 3 class0, 37 class1, 20 class2
    _CountingForest.fitted = []
    whole = cross_validate_diagnosis(X, y, _CountingForest("random_forest"), folds=3, seed=0)
    full_sizes = [len(labels) for labels in _CountingForest.fitted]
    _CountingForest.fitted = []
    part = cross_validate_diagnosis(X, y, _CountingForest("random_forest"), folds=3, seed=0,
                              train_fraction=0.25)
    assert len(_CountingForest.fitted) == 3
    assert part.trained_per_fold == [len(labels) for labels in _CountingForest.fitted]
    assert whole.trained_per_fold == full_sizes
    for labels, full in zip(_CountingForest.fitted, full_sizes):
        assert set(labels) == {"class0", "class1", "class2"}  # the rare class kept once
        assert len(labels) <= 0.25 * full + 3
    assert part.confusion.sum() == whole.confusion.sum() == len(y)  # every window tested
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="train_fraction"):
            cross_validate_diagnosis(X, y, "random_forest", folds=3, train_fraction=bad)
