"""Cross-validation of an anomaly diagnoser (``classifiers``) on labelled windows:
stratified k-fold (or group k-fold) splits, augmentation (``augmentation.py``) inside
the training folds only, synthetic windows never tested, and the scores of the
out-of-fold diagnoses."""
from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from sklearn.base import clone
from sklearn.metrics import accuracy_score, confusion_matrix, f1_score, log_loss
from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

from .augmentation import augment_sparse_classes
from .classifiers import align_proba, make_diagnoser
from .windows import as_window_list


@dataclass
class DiagnosisReport:
    """Cross-validated diagnosis. ``confusion[i, j]`` counts windows of class
    ``classes[i]`` diagnosed as ``classes[j]``; ``proba`` columns follow ``classes``.
    ``y_true``/``y_pred``/``proba`` cover the tested (real) windows in ``tested``
    order; ``folds`` holds each fold's test indices into the given ``X``."""
    accuracy: float
    macro_f1: float
    confusion: np.ndarray
    classes: np.ndarray
    log_loss: float
    y_true: np.ndarray
    y_pred: np.ndarray
    proba: np.ndarray
    tested: np.ndarray
    folds: list[np.ndarray] = field(default_factory=list)
    synthetic_per_fold: list[int] = field(default_factory=list)
    trained_per_fold: list[int] = field(default_factory=list)   # real training windows


def cross_validate_diagnosis(X, y, method="random_forest", folds: int = 5, seed: int = 0, *,
                                   augment_min_count: int | None = None, synthetic=None,
                             groups=None,
                             method_params: Mapping | None = None,
                             augment_params: Mapping | None = None,
                             train_fraction: float = 1.0) -> DiagnosisReport:
    """Stratified k-fold cross-validation of a diagnoser on real windows.

    ``method``: a name of ``DIAGNOSERS`` (built by :func:`make_diagnoser` with
    ``random_state=seed`` and ``method_params``) or an unfitted classifier on windows
    (cloned per fold). ``folds`` is capped at the largest class count (a class with
    fewer windows than folds is missing from some training folds: its windows there
    cannot be diagnosed right, which the scores show). ``groups`` (e.g. trial ids)
    keeps windows of one group in one fold (StratifiedGroupKFold).

    ``augment_min_count``: inside every training fold, sparse classes are augmented to
    that many windows (:func:`augmentation.augment_sparse_classes`, ``augment_params``)
    from that fold's training windows only. Windows marked in ``synthetic`` (e.g. made
    beforehand) are never tested and, since they may have been built from windows of a
    test fold, not trained on either: they are dropped, with a warning.

    ``train_fraction`` < 1 trains every fold on that share of its training windows (drawn
    per class, at least one of each) and tests on the whole test fold: points of a
    learning curve, which tell whether more recordings would still pay.
    """
    if not 0.0 < train_fraction <= 1.0:
        raise ValueError(f"train_fraction must be in (0, 1], got {train_fraction}")
    windows = as_window_list(X)
    y = np.asarray(y)
    if len(windows) != len(y):
        raise ValueError(f"{len(windows)} windows but {len(y)} labels")
    real = np.ones(len(y), dtype=bool)
    if synthetic is not None:
        synthetic = np.asarray(synthetic, dtype=bool)
        if synthetic.shape != y.shape:
            raise ValueError("synthetic must be one flag per window")
        if synthetic.any():
            warnings.warn(f"cross_validate_diagnosis: dropping {int(synthetic.sum())} synthetic windows "
                          f"(never tested; augment inside the folds with augment_min_count)",
                          stacklevel=2)
        real = ~synthetic
    index = np.flatnonzero(real)
    y_real = y[index]
    classes = np.unique(y_real)
    if len(classes) < 2:
        raise ValueError("diagnosis needs at least two classes of real windows")
    _, counts = np.unique(y_real, return_counts=True)
    n_splits = min(int(folds), int(counts.max()), len(index))
    if n_splits < 2:
        raise ValueError("too few windows for 2 folds")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "least populated class has ... members"
        if groups is None:
            splitter = StratifiedKFold(n_splits, shuffle=True, random_state=seed)
            splits = list(splitter.split(np.zeros(len(index)), y_real))
        else:
            g = np.asarray(groups)[index]
            splitter = StratifiedGroupKFold(n_splits, shuffle=True, random_state=seed)
            splits = list(splitter.split(np.zeros(len(index)), y_real, g))
    y_pred = np.empty(len(index), dtype=object)
    proba = np.zeros((len(index), len(classes)))
    fold_tests, n_synth, n_trained = [], [], []
    for f, (train, test) in enumerate(splits):
        if train_fraction < 1.0:
            train = _stratified_share(train, y_real[train], train_fraction, seed * 1000 + f)
        train_w = [windows[index[i]] for i in train]
        train_y = y_real[train]
        n_trained.append(len(train))
        made = 0
        if augment_min_count:
            aug = augment_sparse_classes(train_w, train_y, augment_min_count,
                                         random_state=seed * 1000 + f, **dict(augment_params or {}))
            train_w, train_y, made = aug.X, aug.y, int(aug.synthetic.sum())
        model = (make_diagnoser(method, random_state=seed, **dict(method_params or {}))
                 if isinstance(method, str) else clone(method))
        model.fit(train_w, train_y)
        test_w = [windows[index[i]] for i in test]
        if not real[index[test]].all():  # cannot happen: the split is over real windows only
            raise RuntimeError("a synthetic window reached a test fold")
        p = align_proba(np.asarray(model.predict_proba(test_w), dtype=float), model.classes_, classes)
        proba[test] = p
        y_pred[test] = np.asarray(model.predict(test_w), dtype=object)
        fold_tests.append(index[test])
        n_synth.append(made)
    y_pred = y_pred.astype(y_real.dtype) if y_real.dtype.kind in "US" else y_pred
    clipped = np.clip(proba, 1e-15, 1.0)
    return DiagnosisReport(
        accuracy=float(accuracy_score(y_real, y_pred)),
        macro_f1=float(f1_score(y_real, y_pred, labels=classes, average="macro", zero_division=0)),
        confusion=confusion_matrix(y_real, y_pred, labels=classes),
        classes=classes,
        log_loss=float(log_loss(y_real, clipped / clipped.sum(axis=1, keepdims=True),
                                labels=classes)),
        y_true=y_real, y_pred=y_pred, proba=proba, tested=index,
        folds=fold_tests, synthetic_per_fold=n_synth, trained_per_fold=n_trained)


def _stratified_share(rows: np.ndarray, labels: np.ndarray, share: float,
                      seed: int) -> np.ndarray:
    """``share`` of ``rows`` drawn per label (at least one of each), in their order."""
    rng = np.random.default_rng(seed)
    kept = []
    for label in np.unique(labels):
        of_label = rows[labels == label]
        kept.append(rng.choice(of_label, max(1, round(share * len(of_label))), replace=False))
    return np.sort(np.concatenate(kept))
