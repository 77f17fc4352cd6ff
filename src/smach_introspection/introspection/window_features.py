"""The book's 31 features per channel of an anomaly window (5.6.2), and their relevance
by hypothesis tests (5.6.3) — numpy/scipy only, as scikit-learn transformers.

Per channel ``x = (x_1 .. x_n)`` (names ``<channel>__<feature>``):

====  =============================  =====================================================
 #    feature                        definition (book eq.)
====  =============================  =====================================================
 1    mean                           (5.8)
 2    std                            population std, 1/n (5.9)
 3    mean_diff                      mean of x_{i+1} - x_i over the n-1 differences (5.10)
 4    mean_abs_diff                  mean of |x_{i+1} - x_i| over the n-1 differences (5.11)
 5    abs_energy                     sum of x_i^2 (5.12)
 6-9  autocorrelation_lag{1..4}      R_k = sum_t (x_t - mu)(x_{t+k} - mu) / ((n-k) sigma^2) (5.13)
 10   autocorrelation_mean           mean of R_l over the lags l = 1 .. n-1 (5.14)
 11   autocorrelation_std            population std of R_l over l = 1 .. n-1 (5.15)
12-16 ar_coefficient_{1..5}          phi_1..phi_5 of an AR(10) with intercept, by least
                                     squares (conditional maximum likelihood) (5.16)
17-21 partial_autocorrelation_lag{1..5}  Durbin-Levinson on the sample autocorrelation (5.17)
22-26 fft_real_{0..4}                Re F_k, F_k = sum_m x_m exp(-2 pi i m k / n) (5.18)
27-31 fft_angle_{0..4}               arg F_k in radians, four-quadrant (5.19)
====  =============================  =====================================================

Book corrections (the standard definitions, as in tsfresh, which the book's features
come from): 5.10-5.11 divide by n where there are n-1 differences (we take the mean of
the differences); 5.14-5.15 run the lags to n, but R_n has no pair of samples (lags 1 ..
n-1, whose count is the 1/(n-1) of those equations); 5.16 says "AR(5)" and "unit
variance" for an AR(10) whose noise variance is estimated (we keep the 5 lag
coefficients phi_1..phi_5; the intercept phi_0 only restates the mean); 5.18 drops the
imaginary unit of the DFT kernel and writes the samples as "a_m = exp(2 pi i f m dt)"
(they are the window's values); 5.19 is arctan(imag / real), which loses the quadrant
(we use atan2 = numpy.angle).

Fallbacks, so that every window gives finite features:

- a constant channel (std <= 1e-9 |mean|): autocorrelations, AR and partial
  autocorrelation coefficients are 0 (no dynamics to describe);
- a lag >= n has no pairs: its autocorrelation / partial autocorrelation is 0; one
  sample: mean_diff, mean_abs_diff and the autocorrelation mean/std are 0;
- the AR order is reduced to ``min(10, (n - 2) // 2)`` so that the least squares have
  at least p + 2 equations for p + 1 unknowns (coefficients above it are 0);
  rank-deficient regressors get the minimum-norm solution;
- Durbin-Levinson stops (higher lags 0) once the prediction-error variance vanishes;
- a Fourier coefficient below 1e-9 of sum |x| is set to exactly 0 (angle 0), so round-off
  does not give a constant or symmetric signal random angles of ±pi; windows shorter
  than 2k - 1 samples have no F_k beyond the Nyquist bin: 0.

Contact features (ours, not in the book; ``WindowFeatures(contact=True)``), three per
window, from the force and torque of the wrist's wrench in physical units (N, N m):

- ``contact__peak_force``: log(1 + max_t |F_t|): how hard the hit was (it spans 1 to
  500 N over the anomaly classes, hence the log);
- ``contact__lever_at_peak``: |tau| / sqrt(|F|^2 + f0^2) at that sample: for a single
  contact force, |tau| / |F| is the distance from the sensor to the force's line of
  action, i.e. *where* on the hand or tool the contact is (f0 = ``force_floor``, 1 N,
  keeps it near 0 when there is no contact);
- ``contact__lever_mean``: sum |tau_t| |F_t| / sum (|F_t|^2 + f0^2), the same distance
  weighted by force over the window (robust to one noisy peak sample).

Why: the book's 31 features describe each channel alone; a hand that runs into a tool
on the table and an object it carries that catches an obstacle reach similar forces,
but at different points (a few cm from the F/T sensor against about ten).
"""
from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.feature_selection import SelectorMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from .windows import WindowsInput, as_window_list

AR_ORDER = 10
N_AUTOCORR_LAGS = 4
N_AR = 5
N_PACF = 5
N_FFT = 5
_CONSTANT_RTOL = 1e-9
_FFT_RTOL = 1e-9

FEATURE_NAMES: tuple[str, ...] = (
    "mean", "std", "mean_diff", "mean_abs_diff", "abs_energy",
    *(f"autocorrelation_lag{k}" for k in range(1, N_AUTOCORR_LAGS + 1)),
    "autocorrelation_mean", "autocorrelation_std",
    *(f"ar_coefficient_{k}" for k in range(1, N_AR + 1)),
    *(f"partial_autocorrelation_lag{k}" for k in range(1, N_PACF + 1)),
    *(f"fft_real_{k}" for k in range(N_FFT)),
    *(f"fft_angle_{k}" for k in range(N_FFT)),
)
N_FEATURES = len(FEATURE_NAMES)
assert N_FEATURES == 31


CONTACT_FEATURE_NAMES: tuple[str, ...] = ("contact__peak_force", "contact__lever_at_peak",
                                           "contact__lever_mean")
#: f0 of the contact features' lever arm, N
FORCE_FLOOR = 1.0
_FORCE_AXES = tuple(f"wrench.force.{a}" for a in "xyz")
_TORQUE_AXES = tuple(f"wrench.torque.{a}" for a in "xyz")


def contact_channels(channels) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """(force columns, torque columns) of a window whose channels are ``channels``: the
    norms ``wrench.force.norm`` / ``wrench.torque.norm`` if both are there, else the
    three axes of each; None when the channels hold neither."""
    index = {str(c): i for i, c in enumerate(channels)}
    if "wrench.force.norm" in index and "wrench.torque.norm" in index:
        return (index["wrench.force.norm"],), (index["wrench.torque.norm"],)
    if all(c in index for c in _FORCE_AXES + _TORQUE_AXES):
        return tuple(index[c] for c in _FORCE_AXES), tuple(index[c] for c in _TORQUE_AXES)
    return None


def contact_features(window, force: Sequence[int], torque: Sequence[int],
                     force_floor: float = FORCE_FLOOR) -> np.ndarray:
    """The three contact features (module docstring) of one (L, d) window whose columns
    ``force`` and ``torque`` hold the force and torque (one norm column or three axes)."""
    w = np.asarray(window, dtype=float)
    f = np.abs(w[:, force[0]]) if len(force) == 1 else np.linalg.norm(w[:, list(force)], axis=1)
    tau = np.abs(w[:, torque[0]]) if len(torque) == 1 else np.linalg.norm(w[:, list(torque)], axis=1)
    floor = float(force_floor) ** 2
    peak = int(np.argmax(f))
    return np.array([np.log1p(f[peak]), tau[peak] / np.sqrt(f[peak] ** 2 + floor),
                     float(tau @ f) / float(f @ f + len(f) * floor)])


def feature_names(channels) -> list[str]:
    """``<channel>__<feature>`` for every channel, channel-major (as the columns of
    :func:`window_features`)."""
    return [f"{c}__{f}" for c in channels for f in FEATURE_NAMES]


def window_features(window) -> np.ndarray:
    """The 31 features of every channel of one window (L, d), channel-major: (31 d,)."""
    w = np.asarray(window, dtype=float)
    if w.ndim == 1:
        w = w[:, None]
    if w.ndim != 2 or len(w) == 0:
        raise ValueError(f"a window is a non-empty (L, d) array, got shape {w.shape}")
    if not np.isfinite(w).all():
        raise ValueError("a window must not hold NaN or infinite values")
    return np.concatenate([_channel_features(w[:, j]) for j in range(w.shape[1])])


def _channel_features(x: np.ndarray) -> np.ndarray:
    n = len(x)
    out = np.zeros(N_FEATURES)
    mu = x.mean()
    sigma = x.std()
    diff = np.diff(x)
    out[0] = mu
    out[1] = sigma
    out[2] = diff.mean() if n > 1 else 0.0
    out[3] = np.abs(diff).mean() if n > 1 else 0.0
    out[4] = float(x @ x)
    constant = sigma == 0.0 or sigma <= _CONSTANT_RTOL * abs(mu)
    i = 5
    if not constant and n > 1:
        sums = _lagged_products(x - mu)             # sum_t y_t y_{t+k}, k = 0 .. n-1
        lags = np.arange(1, n)
        r = sums[1:] / ((n - lags) * sigma ** 2)    # 5.13 for every lag 1 .. n-1
        k = min(N_AUTOCORR_LAGS, n - 1)
        out[i:i + k] = r[:k]
        out[i + 4] = r.mean()
        out[i + 5] = r.std()
        out[11:11 + N_AR] = ar_coefficients(x, AR_ORDER)[:N_AR]
        out[16:16 + N_PACF] = partial_autocorrelation(x, N_PACF, _sums=sums)
    spectrum = np.fft.rfft(x)[:N_FFT]
    spectrum = np.where(np.abs(spectrum) <= _FFT_RTOL * np.abs(x).sum(), 0.0, spectrum)
    out[21:21 + len(spectrum)] = spectrum.real
    out[26:26 + len(spectrum)] = np.angle(spectrum)
    return out


def _lagged_products(y: np.ndarray) -> np.ndarray:
    """sum_{t=0}^{n-1-k} y_t y_{t+k} for k = 0 .. n-1 (by FFT for long windows)."""
    n = len(y)
    if n <= 256:
        return np.correlate(y, y, mode="full")[n - 1:]
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(y, size)
    return np.fft.irfft(f * np.conj(f), size)[:n]


def ar_coefficients(x, order: int = AR_ORDER) -> np.ndarray:
    """phi_1..phi_order of x_t = phi_0 + sum_i phi_i x_{t-i} + e_t by least squares
    (conditional maximum likelihood); 0 for a constant series, and for the lags above
    the reduced order ``min(order, (n - 2) // 2)`` of a short one."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    out = np.zeros(order)
    p = min(order, (n - 2) // 2)
    sigma, mu = x.std(), x.mean()
    if p < 1 or sigma == 0.0 or sigma <= _CONSTANT_RTOL * abs(mu):
        return out
    y = (x - mu) / sigma  # conditioning only: slopes are invariant with an intercept
    design = np.empty((n - p, p + 1))
    for lag in range(1, p + 1):
        design[:, lag - 1] = y[p - lag:n - lag]
    design[:, p] = 1.0
    coef, *_ = np.linalg.lstsq(design, y[p:], rcond=None)
    out[:p] = coef[:p]
    return out


def partial_autocorrelation(x, n_lags: int = N_PACF, *, _sums: np.ndarray | None = None) -> np.ndarray:
    """alpha(1)..alpha(n_lags) by the Durbin-Levinson recursion on the biased sample
    autocorrelation (denominator n: positive semi-definite, so |alpha| <= 1)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    out = np.zeros(n_lags)
    sigma, mu = x.std(), x.mean()
    if n < 2 or sigma == 0.0 or sigma <= _CONSTANT_RTOL * abs(mu):
        return out
    sums = _lagged_products(x - mu) if _sums is None else _sums
    rho = sums / sums[0]
    kmax = min(n_lags, n - 1)
    phi = np.zeros(kmax + 1)
    variance = 1.0
    for k in range(1, kmax + 1):
        num = rho[k] - phi[1:k] @ rho[k - 1:0:-1]
        if variance <= 1e-12:
            break
        a = float(np.clip(num / variance, -1.0, 1.0))
        prev = phi[1:k].copy()
        phi[1:k] = prev - a * prev[::-1]
        phi[k] = a
        variance *= 1.0 - a * a
        out[k - 1] = a
    return out


class WindowFeatures(WindowsInput, TransformerMixin, BaseEstimator):
    """Windows (a list of (L, d) arrays, or an (n, L, d) array) -> (n, 31 d) features.

    ``channel_names`` name the columns (default ``ch0``, ``ch1``, ...); see
    :func:`feature_names` and the module docstring for the features. ``contact=True``
    appends the three contact features when the channels name the wrench
    (:func:`contact_channels`; windows in N and N m); ``force_floor`` is their f0.
    Fitted: ``n_channels_``, ``contact_columns_`` ((force, torque) columns, or None),
    ``feature_names_out_``.
    """

    def __init__(self, channel_names=None, contact: bool = False,
                 force_floor: float = FORCE_FLOOR):
        self.channel_names = channel_names
        self.contact = contact
        self.force_floor = force_floor

    def fit(self, X, y=None):
        windows = as_window_list(X)
        if not windows:
            raise ValueError("no windows given")
        d = windows[0].shape[1]
        names = (list(self.channel_names) if self.channel_names is not None
                 else [f"ch{j}" for j in range(d)])
        if len(names) != d:
            raise ValueError(f"{len(names)} channel names for {d} channels")
        if not (np.isfinite(self.force_floor) and self.force_floor > 0):
            raise ValueError(f"force_floor must be > 0, got {self.force_floor!r}")
        self.n_channels_ = d
        self.contact_columns_ = contact_channels(names) if self.contact else None
        out = feature_names(names)
        if self.contact_columns_ is not None:
            out += list(CONTACT_FEATURE_NAMES)
        self.feature_names_out_ = np.asarray(out, dtype=object)
        return self

    def _one(self, window: np.ndarray) -> np.ndarray:
        book = window_features(window)
        columns = getattr(self, "contact_columns_", None)  # None in files from before contact
        if columns is None:
            return book
        return np.concatenate([book, contact_features(window, *columns, self.force_floor)])

    def transform(self, X):
        check_is_fitted(self, "n_channels_")
        windows = as_window_list(X, n_channels=self.n_channels_)
        return np.vstack([self._one(w) for w in windows]) if windows else \
            np.empty((0, len(self.feature_names_out_)))

    def get_feature_names_out(self, input_features=None):
        check_is_fitted(self, "n_channels_")
        return self.feature_names_out_.copy()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.requires_fit = True
        return tags


# --- relevance --------------------------------------------------------------------------
TESTS = ("kruskal", "mannwhitney", "anova")


def relevance_scores(features, labels, test: str = "kruskal") -> tuple[np.ndarray, np.ndarray]:
    """(scores, p-values) of every feature column: score = -log p of the hypothesis
    test "the feature's distribution is the same in every class" (book 5.20).

    ``test``: ``"kruskal"`` (Kruskal-Wallis H over all classes), ``"mannwhitney"``
    (one class against the rest for each class, the smallest p times the number of
    classes — Bonferroni —, capped at 1; a single test for two classes), ``"anova"``
    (one-way F test). A feature constant over the samples (or a test that cannot be
    computed) gets p = 1, score 0; p is floored at 1e-300 so scores stay finite.
    """
    F = np.asarray(features, dtype=float)
    y = np.asarray(labels)
    if F.ndim != 2 or len(F) != len(y):
        raise ValueError(f"features (n, m) and labels (n,) must match, got {F.shape}, {y.shape}")
    if test not in TESTS:
        raise ValueError(f"test must be one of {TESTS}, got {test!r}")
    classes = np.unique(y)
    pvalues = np.ones(F.shape[1])
    if len(classes) >= 2 and F.shape[1]:
        groups = [F[y == c] for c in classes]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # constant columns: handled below
            if test == "kruskal":
                p = stats.kruskal(*groups, axis=0).pvalue
            elif test == "anova":
                p = stats.f_oneway(*groups, axis=0).pvalue
            else:
                rest = [F[y != c] for c in classes]
                ps = np.vstack([stats.mannwhitneyu(g, r, axis=0).pvalue
                                for g, r in zip(groups, rest)])
                ps = np.where(np.isnan(ps), 1.0, ps)
                p = ps[0] if len(classes) == 2 else np.minimum(1.0, len(classes) * ps.min(axis=0))
        p = np.asarray(p, dtype=float)
        constant = np.ptp(F, axis=0) == 0
        pvalues = np.where(np.isfinite(p) & ~constant, p, 1.0)
    pvalues = np.clip(pvalues, 1e-300, 1.0)
    return -np.log(pvalues), pvalues


def select_relevant(features, labels, k: int, test: str = "kruskal") -> tuple[np.ndarray, np.ndarray]:
    """(indices of the ``k`` most relevant features, best first; all scores).

    Ties keep the column order (stable sort), so the result is deterministic."""
    scores, _ = relevance_scores(features, labels, test)
    order = np.argsort(-scores, kind="stable")
    return order[:max(0, min(int(k), len(order)))], scores


class RelevanceSelector(SelectorMixin, BaseEstimator):
    """Keep the ``k`` features with the largest -log p (:func:`relevance_scores`).

    ``k="all"`` or ``k`` >= the feature count keeps every feature (still ranked in
    ``ranking_``). Fitted: ``scores_``, ``pvalues_``, ``ranking_`` (column indices best
    first), ``support_``.
    """

    def __init__(self, k: int | str = 100, test: str = "kruskal"):
        self.k = k
        self.test = test

    def fit(self, X, y):
        X = validate_data(self, X, dtype=float)
        self.scores_, self.pvalues_ = relevance_scores(X, y, self.test)
        self.ranking_ = np.argsort(-self.scores_, kind="stable")
        m = X.shape[1]
        k = m if self.k == "all" else int(self.k)
        if k < 1:
            raise ValueError(f"k must be >= 1 or 'all', got {self.k!r}")
        support = np.zeros(m, dtype=bool)
        support[self.ranking_[:min(k, m)]] = True
        self.support_ = support
        return self

    def _get_support_mask(self):
        check_is_fitted(self, "support_")
        return self.support_
