"""Anomaly diagnosis: which anomaly a window around a flag shows (book 5.5, 5.6), with a
calibrated probability for every label.

Two families, both scikit-learn classifiers on windows (``fit(X, y)`` with ``X`` a list
of (L, d) arrays; ``predict``, ``predict_proba``, ``classes_``):

- :class:`HMMDiagnoser` (book 5.5, Alg. 1): one HMM per anomaly class (default the
  sticky HDP-VAR(1)-HMM of ``smach_introspection.models``, optionally chosen by
  ``ModelSelection``: k folds x restarts, best held-out likelihood); a window gets the
  class whose model gives it the largest log-likelihood.
- :class:`FeatureDiagnoser` (book 5.6): the 31 features per channel
  (``window_features.py``) -> standardisation -> the ``k`` most relevant by hypothesis
  tests -> one of the classifiers of the book's Table 5.4 (``CLASSIFIERS``); its
  ``"knn_dtw"`` entry is a k-nearest-neighbour classifier under DTW on the normalised
  raw windows (tslearn), not on features. Or ``"ensemble"`` (ours, the default of
  ``evaluate diagnosis --method features``): the soft vote of three of them (random
  forest, logistic regression and an RBF support vector machine), each weighting the
  classes by their inverse frequency, so that a skill's rare anomalies are not drawn
  into its most frequent one, as a single classifier tends to do.

Probabilities. Every diagnoser is calibrated on data its models did not see:

- HMMDiagnoser: scores are the per-class log-likelihoods divided by the number of
  modelled samples of the window (``len - order``), so that a temperature fitted on
  one window length transfers to another; ``predict_proba = softmax(scores / T)``. T
  minimises the log-loss of out-of-fold scores: inner stratified folds of the training
  windows, class models fitted on the other folds (windows whose class has no window
  left in the other folds are not used), under a weak log-normal prior on T around 1
  (sd 2 in log T) so that perfectly separated out-of-fold scores still give a finite
  T. Fallback, when fewer than two out-of-fold
  windows can be scored (e.g. one window per class): T = 1 nat per sample,
  ``calibrated_ = False``.
- FeatureDiagnoser: ``sklearn.calibration.CalibratedClassifierCV`` (temperature
  scaling by default; "sigmoid" and "isotonic" available) with
  ``cv = min(calibration_folds, smallest class count)`` stratified folds and
  ``ensemble=False`` (out-of-fold predictions calibrate the model refitted on all
  windows, so the labels are those of the uncalibrated classifier under temperature
  scaling). Fallback, when the smallest class has a single window: the classifier's
  own ``predict_proba`` or the softmax of its ``decision_function``,
  ``calibrated_ = False``.
- A training set with one class gives probability 1 to it.

``cross_validation.cross_validate_diagnosis`` cross-validates them.
"""
from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp, softmax
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.model_selection import StratifiedKFold
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.validation import check_is_fitted

from .window_features import RelevanceSelector, WindowFeatures
from .windows import WindowsInput, as_window_list, to_time_series_array

LOG = logging.getLogger(__name__)

#: The book's Table 5.4, in its order.
CLASSIFIERS: tuple[str, ...] = ("bernoulli_nb", "gaussian_nb", "decision_tree", "random_forest",
                                "linear_svc", "logistic_regression", "sgd", "ridge", "knn_dtw")
#: Ours, beyond the book: see ``make_classifier``.
EXTRA_CLASSIFIERS: tuple[str, ...] = ("ensemble",)
DIAGNOSERS: tuple[str, ...] = ("hmm", *CLASSIFIERS, *EXTRA_CLASSIFIERS)
CALIBRATION_METHODS = ("temperature", "sigmoid", "isotonic")
#: sd of the prior on log T of HMMDiagnoser's temperature (see _fit_temperature)
TEMPERATURE_PRIOR_SD = 2.0


# --- Table 5.4 ---------------------------------------------------------------------------
def make_classifier(name: str, random_state=None, **params):
    """A fresh classifier of the book's Table 5.4 (``CLASSIFIERS``), with its settings:

    bernoulli_nb: alpha = 1, uniform class prior, features binarised at their mean
    (the pipeline standardises first, so the threshold is 0); gaussian_nb, decision_tree,
    random_forest, linear_svc, ridge: scikit-learn defaults; logistic_regression:
    defaults but ``max_iter=1000`` (100 does not converge on 500 features); sgd: defaults
    on standardised features; knn_dtw: :class:`KNNDTW` with n_neighbors = 2 and a
    warping window of 10 samples (Sakoe-Chiba radius); ensemble (not in the book): the
    soft vote of a random forest, a logistic regression (``max_iter=2000``) and an RBF
    SVC with probabilities, all with ``class_weight="balanced"``. ``params`` override.
    """
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.linear_model import LogisticRegression, RidgeClassifier, SGDClassifier
    from sklearn.naive_bayes import BernoulliNB, GaussianNB
    from sklearn.svm import LinearSVC
    from sklearn.tree import DecisionTreeClassifier
    factories = {
        "bernoulli_nb": lambda: BernoulliNB(alpha=1.0, binarize=0.0, fit_prior=False),
        "gaussian_nb": GaussianNB,
        "decision_tree": lambda: DecisionTreeClassifier(random_state=random_state),
        "random_forest": lambda: RandomForestClassifier(random_state=random_state),
        "linear_svc": lambda: LinearSVC(random_state=random_state),
        "logistic_regression": lambda: LogisticRegression(max_iter=1000),
        "sgd": lambda: SGDClassifier(random_state=random_state),
        "ridge": RidgeClassifier,
        "knn_dtw": lambda: KNNDTW(n_neighbors=2, sakoe_chiba_radius=10),
        "ensemble": lambda: _ensemble(random_state),
    }
    if name not in factories:
        raise ValueError(f"unknown classifier {name!r}; choose one of "
                         f"{CLASSIFIERS + EXTRA_CLASSIFIERS}")
    return factories[name]().set_params(**params)


def _ensemble(random_state):
    from sklearn.ensemble import RandomForestClassifier, VotingClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.svm import SVC
    return VotingClassifier([
        ("random_forest", RandomForestClassifier(class_weight="balanced",
                                                 random_state=random_state)),
        ("logistic_regression", LogisticRegression(max_iter=2000, class_weight="balanced")),
        ("svc", SVC(probability=True, class_weight="balanced", random_state=random_state)),
    ], voting="soft")


def _tslearn_knn():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="h5py not installed")
        from tslearn.neighbors import KNeighborsTimeSeriesClassifier
    return KNeighborsTimeSeriesClassifier


class KNNDTW(WindowsInput, ClassifierMixin, BaseEstimator):
    """k nearest neighbours under DTW (``tslearn.neighbors.KNeighborsTimeSeriesClassifier``)
    on windows normalised per channel.

    ``normalize``: ``"global"`` (default) z-normalises every channel with the mean and
    std of the training windows (amplitudes stay comparable between windows: a 30 N
    collision stays larger than a 5 N one); ``"per_window"`` z-normalises each window
    on its own (shape only); None uses the raw values. A constant channel keeps std 1.
    ``sakoe_chiba_radius`` bounds the warping (None: unconstrained). ``weights``:
    "distance" (default) weighs the neighbours by 1 / distance, which breaks the ties
    a vote of 2 neighbours often has and gives graded probabilities; "uniform" is the
    plain vote.
    """

    def __init__(self, n_neighbors: int = 2, sakoe_chiba_radius: int | None = 10,
                 weights: str = "distance", normalize: str | None = "global", n_jobs=None):
        self.n_neighbors = n_neighbors
        self.sakoe_chiba_radius = sakoe_chiba_radius
        self.weights = weights
        self.normalize = normalize
        self.n_jobs = n_jobs

    def _scale(self, data: np.ndarray) -> np.ndarray:
        if self.normalize is None:
            return data
        if self.normalize == "global":
            return (data - self.mean_) / self.scale_
        if self.normalize == "per_window":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(data, axis=1, keepdims=True)
                std = np.nanstd(data, axis=1, keepdims=True)
            std = np.where(std > 0, std, 1.0)
            return (data - mean) / std
        raise ValueError(f"normalize must be 'global', 'per_window' or None, got {self.normalize!r}")

    def fit(self, X, y):
        data = to_time_series_array(X)
        y = np.asarray(y)
        self.mean_ = np.nanmean(data, axis=(0, 1))
        std = np.nanstd(data, axis=(0, 1))
        self.scale_ = np.where(std > 0, std, 1.0)
        params = (None if self.sakoe_chiba_radius is None else
                  {"global_constraint": "sakoe_chiba",
                   "sakoe_chiba_radius": int(self.sakoe_chiba_radius)})
        self.knn_ = _tslearn_knn()(n_neighbors=min(int(self.n_neighbors), len(y)), metric="dtw",
                                   metric_params=params, weights=self.weights,
                                   n_jobs=self.n_jobs)
        self.knn_.fit(self._scale(data), y)
        self.classes_ = self.knn_.classes_
        return self

    def predict_proba(self, X):
        check_is_fitted(self, "knn_")
        with np.errstate(divide="ignore", invalid="ignore"):  # 1/0 for an exact match
            return self.knn_.predict_proba(self._scale(to_time_series_array(X)))

    def predict(self, X):
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True  # tslearn's padding of shorter windows
        return tags


# --- calibration helpers -------------------------------------------------------------------
class _OneClass(ClassifierMixin, BaseEstimator):
    """What a training set with a single class can say: that class, probability 1."""

    def fit(self, X, y):
        self.classes_ = np.unique(y)
        return self

    def predict_proba(self, X):
        return np.ones((len(X), 1))

    def predict(self, X):
        return np.repeat(self.classes_, len(X))


def _probabilities(model, X) -> np.ndarray:
    if hasattr(model, "predict_proba"):
        return np.asarray(model.predict_proba(X), dtype=float)
    scores = np.asarray(model.decision_function(X), dtype=float)
    if scores.ndim == 1:
        scores = np.column_stack([-scores, scores])
    return softmax(scores, axis=1)


def _fit_calibrated(base, X, y, method: str | None, folds: int, random_state):
    """(fitted model, calibrated?) — CalibratedClassifierCV when every class has >= 2
    samples, else the bare classifier (see the module docstring)."""
    classes, counts = np.unique(y, return_counts=True)
    if len(classes) < 2:
        return _OneClass().fit(X, y), False
    if method is not None and method not in CALIBRATION_METHODS:
        raise ValueError(f"calibration must be one of {CALIBRATION_METHODS} or None, got {method!r}")
    n_splits = min(int(folds), int(counts.min()))
    if method is None or n_splits < 2:
        if method is not None:
            LOG.info("class counts %s: too few for calibration folds, probabilities are the "
                     "classifier's own (uncalibrated)", dict(zip(classes.tolist(), counts.tolist())))
        return clone(base).fit(X, y), False
    seed = None if random_state is None else int(np.random.default_rng(random_state).integers(2**31))
    cv = StratifiedKFold(n_splits, shuffle=True, random_state=seed)
    model = CalibratedClassifierCV(clone(base), method=method, cv=cv, ensemble=False)
    return model.fit(X, y), True


def align_proba(proba: np.ndarray, model_classes, classes) -> np.ndarray:
    """Columns of ``proba`` (ordered as ``model_classes``) reordered to ``classes``; a
    class the model never saw gets probability 0."""
    out = np.zeros((len(proba), len(classes)))
    index = {c: i for i, c in enumerate(classes)}
    for j, c in enumerate(model_classes):
        out[:, index[c]] = proba[:, j]
    return out


# --- book 5.6: features + Table 5.4 ----------------------------------------------------------
class FeatureDiagnoser(WindowsInput, ClassifierMixin, BaseEstimator):
    """Pipeline(WindowFeatures -> StandardScaler -> RelevanceSelector(k) -> classifier),
    calibrated (module docstring); ``classifier="knn_dtw"`` classifies the raw windows
    with :class:`KNNDTW` instead.

    ``classifier``: a name of ``CLASSIFIERS`` or an unfitted scikit-learn classifier;
    ``classifier_params`` override its settings; ``k``: features kept (the book: 100 to
    200 of 558), ``test``: the relevance test (``window_features.relevance_scores``);
    ``calibration``: "temperature", "sigmoid", "isotonic" or None. ``contact``: add the
    window's contact features (``window_features``, ours) when ``channel_names`` name
    the wrench — the windows must then be in physical units (N, N m), not standardised.
    Fitted: ``classes_``, ``model_`` (the calibrated tail), ``pipeline_`` (the whole
    fitted Pipeline on windows), ``calibrated_``.
    """

    def __init__(self, classifier="random_forest", k: int | str = 100, test: str = "kruskal",
                 calibration: str | None = "temperature", calibration_folds: int = 3,
                 channel_names=None, classifier_params: Mapping | None = None,
                 contact: bool = True, random_state=None):
        self.classifier = classifier
        self.k = k
        self.test = test
        self.calibration = calibration
        self.calibration_folds = calibration_folds
        self.channel_names = channel_names
        self.classifier_params = classifier_params
        self.contact = contact
        self.random_state = random_state

    @property
    def _raw(self) -> bool:
        if isinstance(self.classifier, str):
            return self.classifier == "knn_dtw"
        return isinstance(self.classifier, KNNDTW)

    def _classifier(self):
        params = dict(self.classifier_params or {})
        if isinstance(self.classifier, str):
            return make_classifier(self.classifier, self.random_state, **params)
        return clone(self.classifier).set_params(**params)

    def fit(self, X, y):
        windows = as_window_list(X)
        y = np.asarray(y)
        if len(windows) != len(y) or not len(y):
            raise ValueError(f"{len(windows)} windows and {len(y)} labels")
        self.classes_ = np.unique(y)
        if self._raw:
            self.features_ = None
            data = to_time_series_array(windows)
            self.model_, self.calibrated_ = _fit_calibrated(
                self._classifier(), data, y, self.calibration, self.calibration_folds,
                self.random_state)
            self.pipeline_ = self.model_
        else:
            self.features_ = WindowFeatures(self.channel_names, contact=self.contact).fit(windows)
            F = self.features_.transform(windows)
            tail = Pipeline([("scale", StandardScaler()),
                             ("select", RelevanceSelector(self.k, self.test)),
                             ("clf", self._classifier())])
            with warnings.catch_warnings():
                # the ensemble's SVC(probability=True): deprecated in scikit-learn 1.9 (we pin
                # 1.9.1); its replacement, CalibratedClassifierCV(cv=5), fails on classes of
                # fewer than 5 windows, which libsvm's internal Platt scaling handles
                warnings.filterwarnings("ignore", message="The `probability` parameter was deprecated",
                                        category=FutureWarning)
                self.model_, self.calibrated_ = _fit_calibrated(
                    tail, F, y, self.calibration, self.calibration_folds, self.random_state)
            self.pipeline_ = Pipeline([("features", self.features_), ("model", self.model_)])
        return self

    def _inputs(self, X):
        windows = as_window_list(X)
        return to_time_series_array(windows) if self.features_ is None \
            else self.features_.transform(windows)

    def predict_proba(self, X):
        check_is_fitted(self, "model_")
        p = _probabilities(self.model_, self._inputs(X))
        return align_proba(p, self.model_.classes_, self.classes_)

    def predict(self, X):
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


# --- book 5.5: one HMM per class -----------------------------------------------------------
class HMMDiagnoser(WindowsInput, ClassifierMixin, BaseEstimator):
    """One model per anomaly class; predict = argmax log-likelihood (book Alg. 1).

    ``estimator``: an unfitted model of ``smach_introspection.models`` (anything with
    ``fit(list_of_sequences)`` and ``log_likelihood(sequences)``); default
    ``StickyHDPVARHMM(order=order, n_states=n_states, n_iter=n_iter)`` (the book's
    K = 10 for diagnosis; ``n_iter`` small by default: windows are short).
    ``selection``: None fits each class once; True or a dict of
    ``ModelSelection`` arguments (``n_folds``, ``n_restarts``, ``n_jobs``; default 3 and
    3) keeps the best of k folds x restarts by held-out likelihood, for classes with
    >= 2 windows. ``standardize`` z-scores every channel with the mean and std of all
    training windows (book 5.6) before any model sees them. ``calibration``:
    "temperature" or None (T = 1); see the module docstring.

    Fitted: ``classes_``, ``models_`` (class -> model), ``temperature_``,
    ``calibrated_``. ``decision_function`` gives the per-sample log-likelihoods.
    """

    def __init__(self, estimator=None, n_states: int = 10, n_iter: int = 50, order: int = 1,
                 selection: bool | Mapping | None = None, standardize: bool = True,
                 calibration: str | None = "temperature", calibration_folds: int = 3,
                 random_state=None):
        self.estimator = estimator
        self.n_states = n_states
        self.n_iter = n_iter
        self.order = order
        self.selection = selection
        self.standardize = standardize
        self.calibration = calibration
        self.calibration_folds = calibration_folds
        self.random_state = random_state

    def _base(self):
        if self.estimator is not None:
            return clone(self.estimator)
        from smach_introspection.models import StickyHDPVARHMM
        return StickyHDPVARHMM(order=self.order, n_states=self.n_states, n_iter=self.n_iter)

    def _fit_class(self, windows: list[np.ndarray], seed: int):
        model = self._base()
        if "random_state" in model.get_params():
            model.set_params(random_state=seed)
        if self.selection and len(windows) >= 2:
            from smach_introspection.models.selection import ModelSelection
            options = {"n_folds": 3, "n_restarts": 3}
            if isinstance(self.selection, Mapping):
                options.update(self.selection)
            return ModelSelection(model, random_state=seed, **options).fit(windows).best_estimator_
        return model.fit(windows)

    def _fit_models(self, windows, y, classes, seeds) -> dict:
        return {c: self._fit_class([w for w, label in zip(windows, y) if label == c], seeds[c])
                for c in classes}

    def _transform(self, windows):
        if not self.standardize:
            return windows
        return [(w - self.mean_) / self.scale_ for w in windows]

    @staticmethod
    def _scores(models: Mapping, classes, windows) -> np.ndarray:
        out = np.full((len(windows), len(classes)), -np.inf)
        for j, c in enumerate(classes):
            if c not in models:
                continue
            model = models[c]
            order = int(getattr(model, "order_", 0))
            ll = np.asarray(model.log_likelihood(windows), dtype=float)
            out[:, j] = ll / np.array([max(len(w) - order, 1) for w in windows])
        return out

    def fit(self, X, y):
        windows = as_window_list(X)
        y = np.asarray(y)
        if len(windows) != len(y) or not len(y):
            raise ValueError(f"{len(windows)} windows and {len(y)} labels")
        if self.calibration not in (None, "temperature"):
            raise ValueError(f"calibration must be 'temperature' or None, got {self.calibration!r}")
        self.classes_ = np.unique(y)
        pooled = np.concatenate(windows)
        self.mean_ = pooled.mean(axis=0)
        std = pooled.std(axis=0)
        self.scale_ = np.where(std > 0, std, 1.0)
        windows = self._transform(windows)
        root = np.random.SeedSequence(self.random_state if not isinstance(
            self.random_state, np.random.Generator) else int(self.random_state.integers(2**63)))
        seeds = root.generate_state(2 * len(self.classes_) + 1)
        final = {c: int(seeds[j]) % 2**31 for j, c in enumerate(self.classes_)}
        inner = {c: int(seeds[len(self.classes_) + j]) % 2**31 for j, c in enumerate(self.classes_)}
        self.models_ = self._fit_models(windows, y, self.classes_, final)
        self.temperature_, self.calibrated_ = 1.0, False
        if self.calibration == "temperature" and len(self.classes_) >= 2:
            scores, truth = self._out_of_fold(windows, y, inner, int(seeds[-1]) % 2**31)
            if len(truth) >= 2:
                self.temperature_ = _fit_temperature(scores, truth)
                self.calibrated_ = True
            else:
                LOG.info("too few windows per class for out-of-fold calibration: T = 1")
        return self

    def _out_of_fold(self, windows, y, seeds, split_seed):
        _, counts = np.unique(y, return_counts=True)
        n_splits = min(int(self.calibration_folds), int(counts.max()))
        if n_splits < 2:
            return np.empty((0, len(self.classes_))), np.empty(0, dtype=int)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "least populated class has 1 member"
            folds = list(StratifiedKFold(n_splits, shuffle=True, random_state=split_seed)
                         .split(np.zeros(len(y)), y))
        rows, truth = [], []
        index = {c: j for j, c in enumerate(self.classes_)}
        for train, test in folds:
            present = np.unique(y[train])
            test = np.array([i for i in test if y[i] in set(present)], dtype=int)
            if len(present) < 2 or not len(test):
                continue
            models = self._fit_models([windows[i] for i in train], y[train], present, seeds)
            rows.append(self._scores(models, self.classes_, [windows[i] for i in test]))
            truth.extend(index[c] for c in y[test])
        if not rows:
            return np.empty((0, len(self.classes_))), np.empty(0, dtype=int)
        return np.vstack(rows), np.asarray(truth, dtype=int)

    def decision_function(self, X):
        """Per-class log-likelihood per modelled sample, (n, n_classes)."""
        check_is_fitted(self, "models_")
        windows = self._transform(as_window_list(X, n_channels=len(self.mean_)))
        return self._scores(self.models_, self.classes_, windows)

    def log_likelihoods(self, X):
        """Per-class total log-likelihood of each window, (n, n_classes)."""
        check_is_fitted(self, "models_")
        windows = self._transform(as_window_list(X, n_channels=len(self.mean_)))
        return np.column_stack([self.models_[c].log_likelihood(windows) for c in self.classes_])

    def predict_proba(self, X):
        return softmax(self.decision_function(X) / self.temperature_, axis=1)

    def predict(self, X):
        return self.classes_[np.argmax(self.decision_function(X), axis=1)]


def _fit_temperature(scores: np.ndarray, truth: np.ndarray, prior_sd: float = TEMPERATURE_PRIOR_SD) -> float:
    """T maximising sum_i log softmax(scores_i / T)[truth_i] + log N(log T; 0, prior_sd^2).

    The weak log-normal prior around T = 1 (one nat per sample) only matters when the
    out-of-fold scores separate the classes perfectly: the likelihood alone then keeps
    sharpening (T -> 0) and the estimate would be wherever the search stops."""
    rows = np.arange(len(truth))

    def loss(log_t: float) -> float:
        z = scores / np.exp(log_t)
        return float(-(z[rows, truth] - logsumexp(z, axis=1)).sum()
                     + 0.5 * (log_t / prior_sd) ** 2)

    result = minimize_scalar(loss, bounds=(-10.0, 10.0), method="bounded")
    return float(np.exp(result.x))


def make_diagnoser(name: str = "hmm", random_state=None, **params):
    """``"hmm"`` -> :class:`HMMDiagnoser`; a name of ``CLASSIFIERS`` ->
    :class:`FeatureDiagnoser` with that classifier. ``params`` go to the constructor."""
    if name == "hmm":
        return HMMDiagnoser(random_state=random_state, **params)
    if name in CLASSIFIERS or name in EXTRA_CLASSIFIERS:
        return FeatureDiagnoser(classifier=name, random_state=random_state, **params)
    raise ValueError(f"unknown diagnoser {name!r}; choose one of {DIAGNOSERS}")
