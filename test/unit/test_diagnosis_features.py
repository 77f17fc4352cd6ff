"""The 31 window features per channel of book 5.6.2 against hand computation, their
fallbacks, and relevance by hypothesis tests (``introspection/window_features.py``)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_toeplitz
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from smach_introspection.introspection.window_features import (
    CONTACT_FEATURE_NAMES,
    FEATURE_NAMES,
    RelevanceSelector,
    WindowFeatures,
    ar_coefficients,
    contact_channels,
    contact_features,
    partial_autocorrelation,
    relevance_scores,
    select_relevant,
    window_features,
)


def named(x) -> dict[str, float]:
    return dict(zip(FEATURE_NAMES, window_features(np.asarray(x, dtype=float))))


def test_there_are_31_named_features_per_channel():
    assert len(FEATURE_NAMES) == 31 == len(set(FEATURE_NAMES))
    windows = [np.random.default_rng(i).standard_normal((40, 3)) for i in range(4)]
    wf = WindowFeatures(channel_names=["fx", "fy", "nf"]).fit(windows)
    F = wf.transform(windows)
    names = wf.get_feature_names_out()
    assert F.shape == (4, 93) and len(names) == 93 == len(set(names))
    assert names[0] == "fx__mean" and names[31] == "fy__mean" and names[-1] == "nf__fft_angle_4"
    assert np.isfinite(F).all()
    # channel-major: the second channel's block is that channel's features alone
    np.testing.assert_allclose(F[0, 31:62], window_features(windows[0][:, 1]))
    assert list(WindowFeatures().fit(windows).get_feature_names_out()[:2]) == ["ch0__mean", "ch0__std"]


def test_features_of_a_short_window_by_hand():
    x = np.array([1.0, 2.0, 4.0, 7.0])
    f = named(x)
    var = 5.25  # population variance: (2.5^2 + 1.5^2 + 0.5^2 + 3.5^2) / 4
    assert f["mean"] == pytest.approx(3.5)
    assert f["std"] == pytest.approx(np.sqrt(var))
    assert f["mean_diff"] == pytest.approx(2.0)       # (1 + 2 + 3) / 3, not / 4 (eq. 5.10)
    assert f["mean_abs_diff"] == pytest.approx(2.0)
    assert f["abs_energy"] == pytest.approx(70.0)
    r = [4.75 / (3 * var), -6.5 / (2 * var), -8.75 / (1 * var)]  # eq. 5.13, lags 1..3
    for k in (1, 2, 3):
        assert f[f"autocorrelation_lag{k}"] == pytest.approx(r[k - 1])
    assert f["autocorrelation_lag4"] == 0.0           # lag >= n: no pair
    assert f["autocorrelation_mean"] == pytest.approx(np.mean(r))
    assert f["autocorrelation_std"] == pytest.approx(np.std(r))
    # n = 4 allows AR order 1: the least-squares slope of x_t on x_{t-1} with intercept
    assert f["ar_coefficient_1"] == pytest.approx(np.polyfit(x[:-1], x[1:], 1)[0])
    assert f["ar_coefficient_1"] == pytest.approx(69 / 42)
    assert all(f[f"ar_coefficient_{k}"] == 0.0 for k in range(2, 6))
    # partial autocorrelation: the last Yule-Walker coefficient at each order
    rho = np.array([21.0, 4.75, -6.5, -8.75]) / 21.0
    for k in (1, 2, 3):
        phi = solve_toeplitz(rho[:k], rho[1:k + 1])
        assert f[f"partial_autocorrelation_lag{k}"] == pytest.approx(phi[-1])
    assert f["partial_autocorrelation_lag4"] == f["partial_autocorrelation_lag5"] == 0.0
    # DFT: F_0 = 14, F_1 = 1 - 2i - 4 + 7i = -3 + 5i, F_2 = 1 - 2 + 4 - 7 = -4
    assert (f["fft_real_0"], f["fft_real_1"], f["fft_real_2"]) == pytest.approx((14.0, -3.0, -4.0))
    assert f["fft_angle_0"] == 0.0
    assert f["fft_angle_1"] == pytest.approx(np.arctan2(5.0, -3.0))  # second quadrant
    assert f["fft_angle_2"] == pytest.approx(np.pi)
    assert f["fft_real_3"] == f["fft_real_4"] == f["fft_angle_3"] == f["fft_angle_4"] == 0.0


def test_fft_of_a_sine_and_a_cosine():
    n = 64
    t = np.arange(n)
    f = named(np.sin(2 * np.pi * 2 * t / n))  # F_2 = -i n / 2
    assert f["fft_real_2"] == pytest.approx(0.0, abs=1e-9)
    assert f["fft_angle_2"] == pytest.approx(-np.pi / 2)
    for k in (0, 1, 3, 4):  # round-off bins are exactly 0, angle 0 (not a random ±pi)
        assert f[f"fft_real_{k}"] == 0.0 and f[f"fft_angle_{k}"] == 0.0
    assert f["mean"] == pytest.approx(0.0, abs=1e-12) and f["std"] == pytest.approx(np.sqrt(0.5))
    assert f["abs_energy"] == pytest.approx(n / 2)
    g = named(3.0 * np.cos(2 * np.pi * 1 * t / n) + 1.0)  # F_0 = n, F_1 = 3 n / 2
    assert g["fft_real_0"] == pytest.approx(n) and g["fft_real_1"] == pytest.approx(1.5 * n)
    assert g["fft_angle_1"] == pytest.approx(0.0, abs=1e-12)


def test_ar1_coefficient_and_partial_autocorrelation():
    rng = np.random.default_rng(3)
    n, phi = 4000, 0.7
    x = np.zeros(n)
    noise = rng.standard_normal(n)
    for t in range(1, n):
        x[t] = 0.5 + phi * x[t - 1] + noise[t]
    f = named(x)
    assert f["ar_coefficient_1"] == pytest.approx(phi, abs=0.04)
    assert all(abs(f[f"ar_coefficient_{k}"]) < 0.05 for k in range(2, 6))
    assert f["partial_autocorrelation_lag1"] == pytest.approx(phi, abs=0.04)
    assert all(abs(f[f"partial_autocorrelation_lag{k}"]) < 0.05 for k in range(2, 6))
    for k in range(1, 5):  # the autocorrelation of an AR(1) decays as phi^k
        assert f[f"autocorrelation_lag{k}"] == pytest.approx(phi ** k, abs=0.05)
    np.testing.assert_allclose(ar_coefficients(x, 10)[:5], [f[f"ar_coefficient_{k}"] for k in range(1, 6)])


def test_against_statsmodels_when_available():
    sm = pytest.importorskip("statsmodels.tsa.stattools")
    ar = pytest.importorskip("statsmodels.tsa.ar_model")
    x = np.cumsum(np.random.default_rng(5).standard_normal(200)) * 0.1
    x += np.sin(np.arange(200) / 5.0)
    np.testing.assert_allclose(partial_autocorrelation(x, 5), sm.pacf(x, nlags=5, method="ldb")[1:],
                               atol=1e-10)
    fit = ar.AutoReg(x, lags=10, trend="c").fit()
    np.testing.assert_allclose(ar_coefficients(x, 10), fit.params[1:], atol=1e-8)


@pytest.mark.parametrize("length", [1, 2, 3, 5, 12, 40])
def test_constant_and_short_channels_give_finite_documented_fallbacks(length):
    w = np.column_stack([np.full(length, 5.0), np.zeros(length),
                         np.random.default_rng(length).standard_normal(length)])
    F = window_features(w)
    assert F.shape == (93,) and np.isfinite(F).all()
    const = dict(zip(FEATURE_NAMES, F[:31]))
    assert const["mean"] == 5.0 and const["std"] == 0.0 and const["abs_energy"] == 25.0 * length
    assert const["mean_diff"] == const["mean_abs_diff"] == 0.0
    for name, value in const.items():
        if name.startswith(("autocorrelation", "ar_", "partial", "fft_angle")) or \
                (name.startswith("fft_real") and name != "fft_real_0"):
            assert value == 0.0, name
    assert const["fft_real_0"] == pytest.approx(5.0 * length)
    assert np.all(F[31:62] == 0.0)  # an all-zero channel: every feature is 0


def test_features_reject_nan_and_wrong_channel_counts():
    with pytest.raises(ValueError, match="NaN"):
        window_features(np.array([[1.0], [np.nan]]))
    wf = WindowFeatures().fit([np.ones((5, 2))])
    with pytest.raises(ValueError, match="channels"):
        wf.transform([np.ones((5, 3))])
    with pytest.raises(ValueError, match="channel names"):
        WindowFeatures(channel_names=["a"]).fit([np.ones((5, 2))])


def informative_problem(n=60, seed=0):
    rng = np.random.default_rng(seed)
    y = np.repeat(["a", "b", "c"], n // 3)
    F = rng.standard_normal((n, 6))
    F[:, 4] += np.select([y == "a", y == "b"], [0.0, 1.5], 3.0)  # informative
    F[:, 2] = 1.0                                               # constant
    return F, y


@pytest.mark.parametrize("test", ["kruskal", "mannwhitney", "anova"])
def test_relevance_ranks_the_informative_feature_first(test):
    F, y = informative_problem()
    scores, p = relevance_scores(F, y, test)
    assert np.argmax(scores) == 4 and p[4] < 1e-6
    assert p[2] == 1.0 and scores[2] == 0.0  # constant: irrelevant, no NaN
    assert np.isfinite(scores).all() and np.all((p > 0) & (p <= 1))
    top, _ = select_relevant(F, y, 2, test)
    assert top[0] == 4 and len(top) == 2


def test_relevance_selector_in_a_pipeline():
    rng = np.random.default_rng(1)
    windows, y = [], []
    for i in range(30):
        label = i % 2
        w = rng.standard_normal((32, 2))
        w[:, 1] += 4.0 * label  # the second channel's level tells the class
        windows.append(w)
        y.append(label)
    pipe = Pipeline([("features", WindowFeatures(["noise", "level"])), ("scale", StandardScaler()),
                     ("select", RelevanceSelector(k=3))]).fit(windows, y)
    kept = pipe.get_feature_names_out()
    assert len(kept) == 3 and "level__mean" in kept
    assert pipe.transform(windows).shape == (30, 3)
    selector = pipe.named_steps["select"]
    assert pipe.named_steps["features"].get_feature_names_out()[selector.ranking_[0]].startswith("level__")
    assert RelevanceSelector(k="all").fit(np.ones((4, 3)) * [1, 2, 3], [0, 0, 1, 1]).transform(
        np.ones((2, 3))).shape == (2, 3)
    with pytest.raises(ValueError, match="k must be"):
        RelevanceSelector(k=0).fit(np.eye(4), [0, 0, 1, 1])


WRENCH = [f"wrench.{q}.{a}" for q in ("force", "torque") for a in "xyz"]


def _hit(lever: float, peak: float, n: int = 31) -> np.ndarray:
    """A window of the wrench axes: a force along x rising to ``peak`` N at sample 20,
    applied ``lever`` m from the sensor along z (torque = r x F, along y)."""
    w = np.zeros((n, 6))
    w[:, 0] = peak * np.exp(-0.5 * ((np.arange(n) - 20) / 3.0) ** 2)
    w[:, 4] = lever * w[:, 0]
    return w


def test_contact_features_measure_the_peak_force_and_the_lever_arm():
    w = _hit(lever=0.08, peak=200.0)
    force, torque = contact_channels(WRENCH)
    peak, at_peak, mean = contact_features(w, force, torque, force_floor=1.0)
    assert peak == pytest.approx(np.log1p(200.0))
    assert at_peak == pytest.approx(0.08 * 200.0 / np.sqrt(200.0 ** 2 + 1.0))
    f = w[:, 0]
    assert mean == pytest.approx(0.08 * (f @ f) / (f @ f + len(f)))
    # a light touch: the floor keeps the lever of a vanishing force near 0
    assert contact_features(_hit(0.08, 0.05), force, torque)[1] < 0.01
    # from the norms, when the channels have them: the same values
    names = WRENCH + ["wrench.force.norm", "wrench.torque.norm"]
    with_norms = np.column_stack([w, np.abs(w[:, 0]), np.abs(w[:, 4])])
    assert contact_channels(names) == ((6,), (7,))
    np.testing.assert_allclose(contact_features(with_norms, *contact_channels(names)),
                               [peak, at_peak, mean])


def test_window_features_append_contact_features_only_when_asked_and_possible():
    windows = [_hit(0.02, 50.0), _hit(0.1, 30.0)]
    book = WindowFeatures(WRENCH).fit(windows)
    assert book.contact_columns_ is None and book.transform(windows).shape == (2, 6 * 31)
    contact = WindowFeatures(WRENCH, contact=True).fit(windows)
    F = contact.transform(windows)
    assert F.shape == (2, 6 * 31 + 3)
    assert list(contact.get_feature_names_out()[-3:]) == list(CONTACT_FEATURE_NAMES)
    np.testing.assert_array_equal(F[:, :-3], book.transform(windows))
    assert F[0, -2] < 0.03 < 0.09 < F[1, -2]                  # where the hand was hit
    # no wrench among the channels: the book's features alone, no error
    other = WindowFeatures(["a", "b", "c", "d", "e", "f"], contact=True).fit(windows)
    assert other.contact_columns_ is None and other.transform(windows).shape == (2, 6 * 31)
    assert contact_channels(["wrench.force.norm"]) is None
    with pytest.raises(ValueError, match="force_floor"):
        WindowFeatures(WRENCH, contact=True, force_floor=0.0).fit(windows)
