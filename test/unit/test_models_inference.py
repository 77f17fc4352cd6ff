"""Inference on fitted HMMs (``models/base.py``, ``online.py``, ``_kernels.py``).

Every quantity is checked against a reference computed independently here:
- brute force over all K^T state paths, with emission densities from
  ``scipy.stats.multivariate_normal`` and the VAR regressors built by hand from the
  documented coefficient layout [A_1 ... A_r, intercept];
- hmmlearn's GaussianHMM for Gaussian models;
- a log-space forward / backward / Viterbi written with numpy and scipy, for models
  too large to enumerate and for outliers that underflow linear-space recursions.

Tests marked ``Regression`` guard bugs found by this file (fixed in the library).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.exceptions import NotFittedError

from smach_introspection.models import _kernels
from smach_introspection.models.base import HMMBase
from smach_introspection.models.emissions import EmissionParams
from smach_introspection.models.gaussian_hmm import GaussianHMM
from smach_introspection.models.online import FilterBank, FilterStep, OnlineFilter
from smach_introspection.models.synthetic import SwitchingVAR


# --- building models ------------------------------------------------------------------
def make_model(start, trans, coef, covars) -> HMMBase:
    model = HMMBase()
    model._set_fitted(np.asarray(start, float), np.asarray(trans, float),
                      EmissionParams(np.asarray(coef, float), np.asarray(covars, float)))
    return model


def random_covariance(rng, dim, kind="full", scale=1.0):
    if kind == "diag":
        return np.diag(rng.uniform(0.3, 2.0, dim)) * scale ** 2
    w = rng.standard_normal((dim, dim))
    return (w @ w.T / dim + 0.3 * np.eye(dim)) * scale ** 2


def random_params(rng, n_states, dim, order, kind="full"):
    """Random (start, trans, coef, covars): lag blocks small enough to stay stable,
    intercepts of order 1, distinct covariances."""
    start = rng.dirichlet(np.ones(n_states))
    trans = rng.dirichlet(np.ones(n_states), size=n_states)
    coef = np.empty((n_states, dim, dim * order + 1))
    for k in range(n_states):
        for lag in range(order):
            coef[k, :, lag * dim:(lag + 1) * dim] = (0.5 / (lag + 1)) * rng.uniform(
                -1, 1, (dim, dim)) / dim
        coef[k, :, -1] = rng.normal(0.0, 1.5, dim)
    covars = np.stack([random_covariance(rng, dim, kind) for _ in range(n_states)])
    return start, trans, coef, covars


def state_means(coef, sequence, order, t):
    """E[y_t | z_t = k, y_{t-1..t-r}] for every k, from the documented layout."""
    dim = sequence.shape[1]
    means = []
    for k in range(coef.shape[0]):
        mean = coef[k, :, -1].copy()                       # intercept: the last column
        for lag in range(1, order + 1):
            block = coef[k, :, (lag - 1) * dim:lag * dim]  # A_lag
            mean += block @ sequence[t - lag]
        means.append(mean)
    return means


def scipy_log_b(coef, covars, sequence, order):
    """(T - r, K) emission log-densities, independently of the library."""
    rows = []
    for t in range(order, len(sequence)):
        means = state_means(coef, sequence, order, t)
        rows.append([multivariate_normal(means[k], covars[k]).logpdf(sequence[t])
                     for k in range(coef.shape[0])])
    return np.array(rows)


def scipy_log_b_fast(coef, covars, sequence, order):
    """Same as :func:`scipy_log_b`, vectorised over time (for long sequences)."""
    length, dim = sequence.shape
    lags = [sequence[order - lag:length - lag] for lag in range(1, order + 1)]
    target = sequence[order:]
    out = np.empty((length - order, coef.shape[0]))
    for k in range(coef.shape[0]):
        mean = np.broadcast_to(coef[k, :, -1], target.shape).copy()
        for lag in range(1, order + 1):
            mean += lags[lag - 1] @ coef[k, :, (lag - 1) * dim:lag * dim].T
        out[:, k] = multivariate_normal(np.zeros(dim), covars[k]).logpdf(target - mean)
    return out


def _log(values):
    with np.errstate(divide="ignore"):
        return np.log(values)


# --- references -------------------------------------------------------------------------
def enumerate_paths(log_b, start, trans):
    """All K^T paths: (paths (P, T), joint log-probabilities (P,))."""
    length, n = log_b.shape
    paths = np.array(list(itertools.product(range(n), repeat=length)), dtype=np.int64)
    log_start, log_trans = _log(start), _log(trans)
    joint = log_start[paths[:, 0]] + log_b[0, paths[:, 0]]
    for t in range(1, length):
        joint = joint + log_trans[paths[:, t - 1], paths[:, t]] + log_b[t, paths[:, t]]
    return paths, joint


def brute_force(log_b, start, trans):
    """log p(Y), smoothed marginals, filtered marginals, best path and its log-prob."""
    length, n = log_b.shape
    paths, joint = enumerate_paths(log_b, start, trans)
    total = logsumexp(joint)
    weights = np.exp(joint - total)
    smoothed = np.zeros((length, n))
    for t in range(length):
        np.add.at(smoothed[t], paths[:, t], weights)
    filtered = np.zeros((length, n))
    for t in range(length):
        prefix_paths, prefix_joint = enumerate_paths(log_b[:t + 1], start, trans)
        w = np.exp(prefix_joint - logsumexp(prefix_joint))
        np.add.at(filtered[t], prefix_paths[:, t], w)
    best = int(np.argmax(joint))
    order = np.sort(joint)
    return dict(loglik=total, smoothed=smoothed, filtered=filtered, path=paths[best],
                best=joint[best], gap=order[-1] - order[-2], paths=paths, joint=joint)


def log_forward(log_b, start, trans):
    """Log-space forward: (L_T, normalised log filtered (T, K), increments (T,))."""
    log_start, log_trans = _log(start), _log(trans)
    length, n = log_b.shape
    log_alpha = np.empty((length, n))
    increments = np.empty(length)
    prev = None
    for t in range(length):
        if t == 0:
            unnorm = log_start + log_b[0]
        else:
            unnorm = logsumexp(prev[:, None] + log_trans, axis=0) + log_b[t]
        increments[t] = logsumexp(unnorm)
        prev = log_alpha[t] = unnorm - increments[t]
    return increments.sum(), log_alpha, increments


def log_posteriors(log_b, start, trans):
    total, log_alpha, _ = log_forward(log_b, start, trans)
    log_trans = _log(trans)
    length, n = log_b.shape
    log_beta = np.zeros((length, n))
    for t in range(length - 2, -1, -1):
        # shifted so that adding log_trans to a huge log-density loses no precision
        ahead = log_b[t + 1] + log_beta[t + 1]
        ahead = ahead - ahead.max()
        log_beta[t] = logsumexp(log_trans + ahead[None], axis=1)
    log_gamma = log_alpha + log_beta
    log_gamma -= logsumexp(log_gamma, axis=1, keepdims=True)
    return np.exp(log_gamma)


def log_viterbi(log_b, start, trans):
    log_start, log_trans = _log(start), _log(trans)
    length, n = log_b.shape
    score = log_start + log_b[0]
    offset = 0.0  # scores are kept shifted to a maximum of 0: no precision lost
    back = np.zeros((length, n), dtype=np.int64)
    for t in range(1, length):
        offset += score.max()
        cand = (score - score.max())[:, None] + log_trans
        back[t] = cand.argmax(axis=0)
        score = cand.max(axis=0) + log_b[t]
    path = np.empty(length, dtype=np.int64)
    path[-1] = score.argmax()
    for t in range(length - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return offset + score.max(), path


def pad(values, order):
    return np.concatenate([np.repeat(values[:1], order, axis=0), values]) if order else values


def assert_close_rel(actual, expected, tol=1e-8):
    """|actual - expected| <= tol * max(1, |expected|), elementwise."""
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    bound = tol * np.maximum(1.0, np.abs(expected))
    assert np.all(np.abs(actual - expected) <= bound), (
        f"max deviation {np.max(np.abs(actual - expected) - bound)} above tolerance")


# --- 1. exactness against brute force ---------------------------------------------------
SMALL_CASES = [
    # (id, K, order, covariance, modelled length, seed)
    ("gauss-full-K2", 2, 0, "full", 6, 1),
    ("gauss-full-K3", 3, 0, "full", 6, 2),
    ("gauss-diag-K3", 3, 0, "diag", 6, 3),
    ("var1-K3", 3, 1, "full", 5, 4),
    ("var1-diag-K2", 2, 1, "diag", 6, 5),
    ("var2-K3", 3, 2, "full", 5, 6),
    ("var2-K2", 2, 2, "full", 6, 7),
]


@pytest.fixture(params=SMALL_CASES, ids=[c[0] for c in SMALL_CASES])
def small_case(request):
    _, n_states, order, kind, modelled, seed = request.param
    rng = np.random.default_rng(seed)
    start, trans, coef, covars = random_params(rng, n_states, 2, order, kind)
    # data near the states' levels, with some spread so that several paths matter
    sequence = rng.normal(0.0, 1.5, (modelled + order, 2))
    model = make_model(start, trans, coef, covars)
    log_b = scipy_log_b(coef, covars, sequence, order)
    return dict(model=model, sequence=sequence, order=order, start=start, trans=trans,
                log_b=log_b, ref=brute_force(log_b, start, trans))


def test_emission_log_likelihoods_match_scipy(small_case):
    em = small_case["model"].emissions_
    np.testing.assert_allclose(em.log_likelihood(small_case["sequence"]), small_case["log_b"],
                               rtol=1e-12, atol=1e-12)


def test_log_likelihood_equals_sum_over_all_paths(small_case):
    model, seq, ref = small_case["model"], small_case["sequence"], small_case["ref"]
    out = model.log_likelihood(seq)
    assert out.shape == (1,)
    np.testing.assert_allclose(out[0], ref["loglik"], rtol=1e-12)
    np.testing.assert_allclose(model.score(seq), ref["loglik"], rtol=1e-12)
    modelled = len(seq) - small_case["order"]
    np.testing.assert_allclose(model.score_per_sample(seq), ref["loglik"] / modelled,
                               rtol=1e-12)


def test_predict_proba_equals_enumerated_marginals(small_case):
    model, seq, ref, order = (small_case[k] for k in ("model", "sequence", "ref", "order"))
    assert ref["smoothed"].max(axis=1).min() < 0.95  # the posterior is not degenerate
    gamma = model.predict_proba(seq)
    assert gamma.shape == (len(seq), model.n_states_)
    np.testing.assert_allclose(gamma, pad(ref["smoothed"], order), atol=1e-12)
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, atol=1e-12)


def test_filtered_probabilities_equal_enumerated_prefix_marginals(small_case):
    model, seq, ref, order = (small_case[k] for k in ("model", "sequence", "ref", "order"))
    alpha = model.filtered_probabilities(seq)
    assert alpha.shape == (len(seq), model.n_states_)
    np.testing.assert_allclose(alpha, pad(ref["filtered"], order), atol=1e-12)
    # the last filtered distribution is the last smoothed one
    np.testing.assert_allclose(alpha[-1], ref["smoothed"][-1], atol=1e-12)


def test_decode_is_the_argmax_path_with_its_joint_log_probability(small_case):
    model, seq, ref, order = (small_case[k] for k in ("model", "sequence", "ref", "order"))
    assert ref["gap"] > 1e-6  # the best path is unique for these seeds
    logprob, path = model.decode(seq)
    assert isinstance(logprob, float)
    np.testing.assert_allclose(logprob, ref["best"], rtol=1e-12)
    np.testing.assert_array_equal(path, pad(ref["path"], order))
    np.testing.assert_array_equal(model.predict(seq), path)
    assert path.dtype.kind == "i" and len(path) == len(seq)


def test_several_sequences_are_scored_separately():
    rng = np.random.default_rng(11)
    start, trans, coef, covars = random_params(rng, 3, 2, 1)
    model = make_model(start, trans, coef, covars)
    seqs = [rng.normal(size=(n, 2)) for n in (4, 6, 5)]
    expected = [brute_force(scipy_log_b(coef, covars, s, 1), start, trans)["loglik"]
                for s in seqs]
    np.testing.assert_allclose(model.log_likelihood(seqs), expected, rtol=1e-12)
    np.testing.assert_allclose(model.score(seqs), sum(expected), rtol=1e-12)
    # per modelled sample: the first sample of each VAR(1) sequence is conditioned on
    np.testing.assert_allclose(model.score_per_sample(seqs), sum(expected) / (3 + 5 + 4),
                               rtol=1e-12)


def test_var_likelihood_is_conditional_on_the_first_r_samples():
    """Changing the first r samples only changes the likelihood through the lags of
    later samples: with all lag blocks zero, it does not change at all."""
    rng = np.random.default_rng(12)
    start, trans, coef, covars = random_params(rng, 3, 2, 2)
    coef[:, :, :-1] = 0.0
    var2 = make_model(start, trans, coef, covars)
    gauss = make_model(start, trans, coef[:, :, -1:], covars)
    seq = rng.normal(size=(7, 2))
    moved = seq.copy()
    moved[:2] += 100.0
    np.testing.assert_allclose(var2.log_likelihood(seq), var2.log_likelihood(moved),
                               rtol=1e-14)
    # and it is the Gaussian likelihood of the samples after the first r
    np.testing.assert_allclose(var2.log_likelihood(seq), gauss.log_likelihood(seq[2:]),
                               rtol=1e-12)
    np.testing.assert_allclose(var2.predict_proba(seq)[2:], gauss.predict_proba(seq[2:]),
                               atol=1e-12)


def test_intercept_is_the_last_column_and_lag_blocks_are_in_order():
    """A VAR(2) whose A_1 = I and A_2 = 0 predicts y_{t-1} + c: shifting the intercept
    of every state by v is the same as shifting each y_t by v relative to y_{t-1}."""
    rng = np.random.default_rng(13)
    dim, n_states = 2, 2
    start, trans = np.array([0.6, 0.4]), np.array([[0.7, 0.3], [0.2, 0.8]])
    covars = np.stack([random_covariance(rng, dim) for _ in range(n_states)])
    intercepts = rng.normal(size=(n_states, dim))
    coef = np.zeros((n_states, dim, 2 * dim + 1))
    coef[:, :, :dim] = np.eye(dim)          # A_1
    coef[:, :, -1] = intercepts
    seq = np.cumsum(rng.normal(size=(6, dim)), axis=0)
    model = make_model(start, trans, coef, covars)
    # differences are Gaussian around the intercepts
    gauss = make_model(start, trans, intercepts[:, :, None], covars)
    diffs = np.diff(seq, axis=0)
    np.testing.assert_allclose(model.log_likelihood(seq), gauss.log_likelihood(diffs[1:]),
                               rtol=1e-12)
    # the same identity put in A_2 instead uses y_{t-2}
    swapped = np.zeros_like(coef)
    swapped[:, :, dim:2 * dim] = np.eye(dim)
    swapped[:, :, -1] = intercepts
    lag2 = make_model(start, trans, swapped, covars)
    np.testing.assert_allclose(lag2.log_likelihood(seq),
                               gauss.log_likelihood(seq[2:] - seq[:-2]), rtol=1e-12)
    assert not np.isclose(lag2.log_likelihood(seq)[0], model.log_likelihood(seq)[0])


# --- 2. agreement with hmmlearn ---------------------------------------------------------
def _hmmlearn_model(kind, seed, n_states=4, dim=3):
    from hmmlearn import hmm

    rng = np.random.default_rng(seed)
    h = hmm.GaussianHMM(n_components=n_states, covariance_type=kind, init_params="",
                        params="")
    h.startprob_ = rng.dirichlet(np.ones(n_states))
    trans = rng.dirichlet(np.ones(n_states), size=n_states) + 3 * np.eye(n_states)
    h.transmat_ = trans / trans.sum(axis=1, keepdims=True)
    h.means_ = rng.normal(0.0, 2.0, (n_states, dim))
    if kind == "diag":
        h.covars_ = rng.uniform(0.3, 2.0, (n_states, dim))
    else:
        h.covars_ = np.stack([random_covariance(rng, dim) for _ in range(n_states)])
    return h


@pytest.mark.parametrize("kind", ["full", "diag"])
def test_agrees_with_hmmlearn(kind):
    h = _hmmlearn_model(kind, seed=21 if kind == "full" else 22)
    x, _ = h.sample(400, random_state=5)
    ours = GaussianHMM.from_hmmlearn(h)
    assert ours.n_states_ == 4 and ours.n_features_in_ == 3 and ours.order_ == 0
    np.testing.assert_allclose(ours.emissions_.covars, h.covars_, rtol=1e-15)
    np.testing.assert_allclose(ours.score(x), h.score(x), rtol=1e-8)
    np.testing.assert_allclose(ours.predict_proba(x), h.predict_proba(x), atol=1e-8)
    logprob, path = ours.decode(x)
    h_logprob, h_path = h.decode(x, algorithm="viterbi")
    np.testing.assert_allclose(logprob, h_logprob, rtol=1e-8)
    np.testing.assert_array_equal(path, h_path)
    np.testing.assert_array_equal(ours.predict(x), h.predict(x))
    # several sequences: hmmlearn's lengths
    lengths = [150, 120, 130]
    parts = np.split(x, np.cumsum(lengths)[:-1])
    np.testing.assert_allclose(ours.score(parts), h.score(x, lengths=lengths), rtol=1e-8)
    np.testing.assert_allclose(ours.log_likelihood(parts),
                               [h.score(p) for p in parts], rtol=1e-8)


def test_hmmlearn_agreement_through_set_fitted():
    """The same hmmlearn model, built by hand through _set_fitted (diag covariances
    given as full diagonal matrices)."""
    h = _hmmlearn_model("diag", seed=23)
    x, _ = h.sample(300, random_state=6)
    model = make_model(h.startprob_, h.transmat_, h.means_[:, :, None],
                       np.stack([np.diag(np.diag(c)) for c in h.covars_]))
    np.testing.assert_allclose(model.score(x), h.score(x), rtol=1e-8)
    np.testing.assert_array_equal(model.predict(x), h.predict(x))


# --- 3. online == batch -----------------------------------------------------------------
def realistic_process(order, seed):
    """10 modes, 18 channels of very different units (1e-2 .. 1e2), correlated noise."""
    n_modes, dim = 10, 18
    base = SwitchingVAR.random(n_modes=n_modes, n_features=dim, order=max(order, 1),
                               mean_dwell=40.0, noise_scale=0.05, seed=seed)
    rng = np.random.default_rng(seed + 100)
    scales = np.logspace(-2, 2, dim)
    s, s_inv = np.diag(scales), np.diag(1.0 / scales)
    coefs = np.einsum("ij,krjl,lm->krim", s, base.coefs, s_inv)
    if order == 0:
        coefs = np.zeros_like(coefs)  # i.i.d. given the mode
    noise = np.stack([s @ (base.noise[k] + 0.05 ** 2 * 0.5 * random_covariance(rng, dim))
                      @ s for k in range(n_modes)])
    process = SwitchingVAR(coefs, base.biases * 3.0 @ s, noise, base.transmat)
    model_coef = np.concatenate(
        [coefs[:, :order].transpose(0, 2, 1, 3).reshape(n_modes, dim, dim * order),
         process.biases[:, :, None]], axis=2)
    start = rng.dirichlet(np.ones(n_modes))
    model = make_model(start, process.transmat, model_coef, noise)
    sequence, _ = process.sample(900, np.random.default_rng(seed + 200))
    return model, sequence


@pytest.fixture(scope="module", params=[0, 1, 2], ids=["gaussian", "var1", "var2"])
def realistic(request):
    order = request.param
    model, seq = realistic_process(order, seed=30 + order)
    em = model.emissions_
    log_b = scipy_log_b_fast(em.coef, em.covars, seq, order)
    total, log_alpha, increments = log_forward(log_b, model.startprob_, model.transmat_)
    filt = model.online_filter()
    steps = [filt.step(sample) for sample in seq]
    return dict(model=model, seq=seq, order=order, total=total, log_alpha=log_alpha,
                increments=increments, steps=steps, filter=filt)


def test_realistic_model_has_realistic_magnitudes(realistic):
    # the check below is only meaningful if L_t is large and the emissions are peaked
    assert abs(realistic["total"]) > 1e3
    assert realistic["model"].n_states_ == 10 and realistic["model"].n_features_in_ == 18
    assert realistic["model"].order_ == realistic["order"]


def test_online_loglik_equals_batch_prefix_loglik(realistic):
    model, seq, order, steps = (realistic[k] for k in ("model", "seq", "order", "steps"))
    for n in sorted({order + 1, order + 2, 17, 100, 333, 640, len(seq) - 1, len(seq)}):
        batch = model.log_likelihood(seq[:n])[0]
        assert_close_rel(steps[n - 1].loglik, batch)
    # and after every sample, the independent log-space forward
    cumulative = np.cumsum(realistic["increments"])
    assert_close_rel([s.loglik for s in steps[order:]], cumulative)
    assert_close_rel(realistic["filter"].loglik, model.log_likelihood(seq)[0])


def test_online_increments_sum_to_loglik(realistic):
    steps, order = realistic["steps"], realistic["order"]
    increments = np.array([s.increment for s in steps])
    logliks = np.array([s.loglik for s in steps])
    np.testing.assert_allclose(np.cumsum(increments), logliks, rtol=1e-12, atol=1e-9)
    assert_close_rel(increments[order:], realistic["increments"])


def test_online_ready_only_after_the_first_r_samples(realistic):
    steps, order, model = realistic["steps"], realistic["order"], realistic["model"]
    assert all(isinstance(s, FilterStep) for s in steps)
    assert [s.ready for s in steps[:order + 3]] == [False] * order + [True] * 3
    assert all(s.ready for s in steps[order:])
    for s in steps[:order]:
        assert s.loglik == 0.0 and s.increment == 0.0
        # before it is ready, a model reports its start distribution
        np.testing.assert_allclose(s.probs, model.startprob_, rtol=1e-12)
        assert s.state == int(np.argmax(model.startprob_))
    assert steps[order].loglik != 0.0


def test_online_filtered_distribution_equals_batch(realistic):
    model, seq, order, steps = (realistic[k] for k in ("model", "seq", "order", "steps"))
    probs = np.array([s.probs for s in steps])
    assert probs.shape == (len(seq), 10)
    batch = model.filtered_probabilities(seq)
    np.testing.assert_allclose(probs[order:], batch[order:], atol=1e-8)
    np.testing.assert_allclose(probs[order:], np.exp(realistic["log_alpha"]), atol=1e-8)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-10)
    states = np.array([s.state for s in steps])
    top2 = np.sort(batch, axis=1)[:, -2:]
    clear = (top2[:, 1] - top2[:, 0]) > 1e-6
    assert clear[order:].mean() > 0.95
    np.testing.assert_array_equal(states[order:][clear[order:]],
                                  batch[order:].argmax(axis=1)[clear[order:]])
    # the filter follows the switching process: several states are visited
    assert len(np.unique(states)) >= 3


def test_online_reset_replays_identically(realistic):
    seq, steps = realistic["seq"], realistic["steps"]
    filt = realistic["model"].online_filter()
    for sample in seq[:50]:
        filt.step(sample)
    assert filt.n_samples == 50
    filt.reset()
    assert filt.n_samples == 0 and filt.loglik == 0.0
    replay = [filt.step(sample) for sample in seq[:200]]
    for a, b in zip(replay, steps[:200]):
        assert a.loglik == b.loglik and a.increment == b.increment
        assert a.state == b.state and a.ready == b.ready
        np.testing.assert_array_equal(a.probs, b.probs)


def test_online_filter_is_independent_of_other_filters():
    model, seq = realistic_process(1, seed=40)
    first, second = model.online_filter(), model.online_filter()
    assert isinstance(first, OnlineFilter) and first is not second
    a = [first.step(s).loglik for s in seq[:30]]
    b = [second.step(s).loglik for s in seq[:30]]
    assert a == b


# --- 4. filter bank ---------------------------------------------------------------------
def _bank_models(dim=5):
    models = []
    for seed, (n_states, order) in enumerate([(3, 0), (5, 1), (10, 2), (4, 2), (2, 1)]):
        rng = np.random.default_rng(50 + seed)
        models.append(make_model(*random_params(rng, n_states, dim, order)))
    return models


def test_filter_bank_equals_separate_filters():
    models = _bank_models()
    rng = np.random.default_rng(59)
    seq = rng.normal(0.0, 1.5, (300, 5))
    bank = FilterBank(models)
    assert len(bank) == 5 and bank.names == ["0", "1", "2", "3", "4"]
    filters = [m.online_filter() for m in models]
    logliks = []
    for sample in seq:
        increments = bank.step(sample).copy()
        singles = [f.step(sample) for f in filters]
        # exactly the same arithmetic: padding coefficients are zeros
        np.testing.assert_array_equal(bank.loglik, [s.loglik for s in singles])
        np.testing.assert_array_equal(increments, [s.increment for s in singles])
        np.testing.assert_array_equal(bank.ready, [s.ready for s in singles])
        np.testing.assert_array_equal(bank.states(), [s.state for s in singles])
        for m, s in enumerate(singles):
            np.testing.assert_array_equal(bank.probs(m), s.probs)
        logliks.append(bank.loglik.copy())
    assert bank.n_samples == len(seq)
    # and each model's L_T is its batch log-likelihood
    batch = [m.log_likelihood(seq)[0] for m in models]
    assert_close_rel(logliks[-1], batch)
    # the readiness follows each model's order
    assert list(FilterBank(models).ready) == [False] * 5
    assert bank.ready.dtype == bool


def test_filter_bank_ready_and_states_before_ready():
    models = _bank_models()
    bank = FilterBank(models)
    orders = np.array([m.order_ for m in models])
    seq = np.random.default_rng(60).normal(size=(4, 5))
    for t, sample in enumerate(seq):
        bank.step(sample)
        np.testing.assert_array_equal(bank.ready, orders <= t)
        waiting = orders > t
        assert np.all(bank.loglik[waiting] == 0.0) and np.all(bank.increment[waiting] == 0.0)
        assert np.all(bank.loglik[~waiting] != 0.0)
        for m in np.flatnonzero(waiting):
            np.testing.assert_allclose(bank.probs(int(m)), models[m].startprob_, rtol=1e-12)
            assert bank.states()[m] == np.argmax(models[m].startprob_)
        # states never point at a padding state of a smaller model
        assert np.all(bank.states() < [m.n_states_ for m in models])


def test_filter_bank_reset():
    models = _bank_models()
    seq = np.random.default_rng(61).normal(size=(40, 5))
    bank = FilterBank(models)
    first = [bank.step(s).copy() for s in seq]
    bank.reset()
    assert bank.n_samples == 0 and not bank.ready.any() and np.all(bank.loglik == 0)
    second = [bank.step(s).copy() for s in seq]
    np.testing.assert_array_equal(first, second)


def test_filter_bank_from_dict_keeps_names():
    models = _bank_models()
    named = {"reach": models[0], "grasp": models[2], "place": models[1]}
    bank = FilterBank(named)
    assert bank.names == ["reach", "grasp", "place"] and len(bank) == 3
    reference = FilterBank([models[0], models[2], models[1]])
    for sample in np.random.default_rng(62).normal(size=(20, 5)):
        bank.step(sample)
        reference.step(sample)
    np.testing.assert_array_equal(bank.loglik, reference.loglik)
    np.testing.assert_array_equal(bank.probs("grasp"), reference.probs(1))
    assert len(bank.probs("grasp")) == 10 and len(bank.probs("reach")) == 3
    np.testing.assert_array_equal(bank.probs("place"), bank.probs(2))
    with pytest.raises(ValueError):
        bank.probs("no such skill")


def test_filter_bank_rejects_models_of_different_dimensions():
    rng = np.random.default_rng(63)
    a = make_model(*random_params(rng, 3, 5, 0))
    b = make_model(*random_params(rng, 3, 4, 1))
    with pytest.raises(ValueError, match="share their channels"):
        FilterBank([a, b])
    with pytest.raises(ValueError, match="share their channels"):
        FilterBank({"a": a, "b": b})


@pytest.mark.parametrize("empty", [[], {}, ()], ids=["list", "dict", "tuple"])
def test_empty_filter_bank_raises(empty):
    with pytest.raises(ValueError, match="at least one model"):
        FilterBank(empty)


# --- 5. robustness ----------------------------------------------------------------------
def _var2_model(dim=3, seed=70):
    return make_model(*random_params(np.random.default_rng(seed), 4, dim, 2))


@pytest.mark.parametrize("position", [0, 1, 2, 7])
@pytest.mark.parametrize("bad", ["too_long", "too_short", "scalar", "two_rows", "nan",
                                 "inf", "-inf"])
def test_bad_sample_raises_and_leaves_filter_unchanged(bad, position):
    dim = 3
    model = _var2_model(dim)
    seq = np.random.default_rng(71).normal(size=(12, dim))
    sample = {"too_long": np.zeros(dim + 1), "too_short": np.zeros(dim - 1),
              "scalar": np.float64(1.0), "two_rows": np.zeros((2, dim)),
              "nan": np.array([0.0, np.nan, 0.0]), "inf": np.array([np.inf, 0.0, 0.0]),
              "-inf": np.array([0.0, 0.0, -np.inf])}[bad]
    reference, filt = model.online_filter(), model.online_filter()
    expected = [reference.step(s) for s in seq]
    got = []
    for t, s in enumerate(seq):
        if t == position:
            before = (filt.n_samples, filt.loglik)
            with pytest.raises(ValueError):
                filt.step(sample)
            assert (filt.n_samples, filt.loglik) == before
        got.append(filt.step(s))
    for a, b in zip(got, expected):
        assert a.loglik == b.loglik and a.ready == b.ready and a.state == b.state
        np.testing.assert_array_equal(a.probs, b.probs)


def test_bad_sample_message_names_the_problem():
    bank = FilterBank([_var2_model()])
    with pytest.raises(ValueError, match="3 values"):
        bank.step(np.zeros(4))
    with pytest.raises(ValueError, match="NaN or infinite"):
        bank.step([0.0, np.nan, 1.0])


def _outlier_case(order, where):
    rng = np.random.default_rng(80 + order)
    start, trans, coef, covars = random_params(rng, 3, 2, order)
    model = make_model(start, trans, coef, covars)
    seq = rng.normal(size=(30, 2))
    seq[where] = [1e6, -1e6]
    return model, seq


@pytest.mark.parametrize("order", [0, 1])
@pytest.mark.parametrize("where", [0, 1, 15, 29])
def test_extreme_outlier_gives_no_nan(order, where):
    model, seq = _outlier_case(order, where)
    em = model.emissions_
    log_b = scipy_log_b_fast(em.coef, em.covars, seq, order)
    assert log_b.max(axis=1).min() < -1e9  # the outlier is far from every state
    start, trans = model.startprob_, model.transmat_
    total, log_alpha, _ = log_forward(log_b, start, trans)
    loglik = model.log_likelihood(seq)[0]
    assert np.isfinite(loglik)
    assert_close_rel(loglik, total, tol=1e-10)
    alpha = model.filtered_probabilities(seq)
    assert np.isfinite(alpha).all()
    np.testing.assert_allclose(alpha[order:], np.exp(log_alpha), atol=1e-10)
    gamma = model.predict_proba(seq)
    assert np.isfinite(gamma).all()
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(gamma[order:], log_posteriors(log_b, start, trans), atol=1e-8)
    logprob, path = model.decode(seq)
    best, best_path = log_viterbi(log_b, start, trans)
    assert np.isfinite(logprob)
    assert_close_rel(logprob, best, tol=1e-10)
    np.testing.assert_array_equal(path[order:], best_path)
    filt = model.online_filter()
    steps = [filt.step(s) for s in seq]
    assert all(np.isfinite(s.loglik) and np.isfinite(s.probs).all() for s in steps)
    assert_close_rel(filt.loglik, loglik, tol=1e-10)
    np.testing.assert_allclose([s.probs for s in steps[order:]], alpha[order:], atol=1e-8)


def _left_to_right():
    start = np.array([1.0, 0.0, 0.0])
    trans = np.array([[0.8, 0.2, 0.0], [0.0, 0.7, 0.3], [0.0, 0.0, 1.0]])
    means = np.array([[0.0, 0.0], [3.0, 1.0], [6.0, -1.0]])
    covars = np.stack([np.eye(2), np.diag([0.5, 2.0]), [[1.0, 0.3], [0.3, 1.0]]])
    return make_model(start, trans, means[:, :, None], covars)


def test_exact_zero_transitions_against_brute_force():
    model = _left_to_right()
    seq = np.array([[0.1, -0.2], [0.5, 0.3], [2.0, 1.0], [3.2, 0.4], [4.5, 0.0],
                    [6.1, -1.2]])
    em = model.emissions_
    log_b = scipy_log_b(em.coef, em.covars, seq, 0)
    ref = brute_force(log_b, model.startprob_, model.transmat_)
    assert np.isfinite(ref["loglik"])
    np.testing.assert_allclose(model.log_likelihood(seq)[0], ref["loglik"], rtol=1e-12)
    np.testing.assert_allclose(model.predict_proba(seq), ref["smoothed"], atol=1e-12)
    np.testing.assert_allclose(model.filtered_probabilities(seq), ref["filtered"],
                               atol=1e-12)
    logprob, path = model.decode(seq)
    np.testing.assert_allclose(logprob, ref["best"], rtol=1e-12)
    np.testing.assert_array_equal(path, ref["path"])
    assert np.all(np.diff(path) >= 0)  # left to right
    filt = model.online_filter()
    steps = [filt.step(s) for s in seq]
    np.testing.assert_allclose(steps[-1].loglik, ref["loglik"], rtol=1e-12)
    np.testing.assert_allclose([s.probs for s in steps], ref["filtered"], atol=1e-12)
    # states that cannot be reached yet have exactly zero probability
    assert steps[0].probs[1] == 0.0 and steps[0].probs[2] == 0.0
    assert steps[1].probs[2] == 0.0


def test_exact_zero_transitions_in_a_bank():
    model = _left_to_right()
    bank = FilterBank([model, _left_to_right()])
    seq = np.array([[0.0, 0.0], [3.0, 1.0], [6.0, -1.0], [6.0, -1.0]])
    for s in seq:
        bank.step(s)
    assert np.isfinite(bank.loglik).all()
    assert_close_rel(bank.loglik, [model.log_likelihood(seq)[0]] * 2, tol=1e-12)


def test_outlier_with_exact_zero_transitions_keeps_posteriors_normalised():
    # Regression (_kernels.posteriors): the scaled backward pass had no log-space
    # fallback (now it runs in log space). Here the outlier at t=1 is nearest to state 2,
    # which cannot be reached at t=1; every factor exp(row[k] - top) of the reachable
    # states underflows to 0, so beta is 0 on every state alpha puts mass on and
    # predict_proba's row 0 came out all zeros (not a distribution) instead of
    # [1, 0, 0]. The forward pass and the online filter handle the same input.
    start = np.array([1.0, 0.0, 0.0])
    trans = np.array([[0.9, 0.1, 0.0], [0.0, 0.9, 0.1], [0.0, 0.0, 1.0]])
    model = make_model(start, trans, np.array([0.0, 10.0, 20.0])[:, None, None],
                       np.ones((3, 1, 1)))
    seq = np.array([[0.0], [1e6], [0.0], [0.0]])
    log_b = scipy_log_b(model.emissions_.coef, model.emissions_.covars, seq, 0)
    ref = brute_force(log_b, start, trans)
    np.testing.assert_allclose(model.log_likelihood(seq)[0], ref["loglik"], rtol=1e-12)
    np.testing.assert_array_equal(model.predict(seq), ref["path"])
    gamma = model.predict_proba(seq)
    np.testing.assert_allclose(gamma.sum(axis=1), 1.0, atol=1e-10)
    np.testing.assert_allclose(gamma, ref["smoothed"], atol=1e-10)


def test_huge_finite_sample_does_not_poison_the_filter():
    # Regression (emissions.LOG_DENSITY_FLOOR): a finite sample whose squared
    # Mahalanobis distance overflows (here 1e200) made every emission log-likelihood
    # -inf; forward then subtracted -inf from -inf and returned NaN, and the online
    # filter's log filtered distribution became NaN for good. Acceptable outcomes: a
    # ValueError (filter unchanged, as for inf) or finite probabilities.
    model = _left_to_right()
    filt = model.online_filter()
    filt.step([0.0, 0.0])
    try:
        filt.step([1e200, 0.0])
    except ValueError:
        pass
    after = filt.step([0.0, 0.0])
    assert np.isfinite(after.probs).all() and not np.isnan(after.loglik)
    seq = np.array([[0.0, 0.0], [1e200, 0.0], [0.0, 0.0]])
    try:
        loglik = model.log_likelihood(seq)[0]
    except ValueError:
        return
    assert not np.isnan(loglik)
    assert np.isfinite(model.predict_proba(seq)).all()


def test_set_fitted_rejects_bad_probabilities():
    em = EmissionParams(np.zeros((2, 2, 1)), np.stack([np.eye(2)] * 2))
    good_start, good_trans = np.array([0.5, 0.5]), np.array([[0.9, 0.1], [0.2, 0.8]])
    bad = [
        (np.array([0.6, 0.6]), good_trans),                      # start sums to 1.2
        (np.array([1.5, -0.5]), good_trans),                     # negative entry
        (good_start, np.array([[0.9, 0.2], [0.2, 0.8]])),        # a row sums to 1.1
        (good_start, np.array([[1.1, -0.1], [0.2, 0.8]])),       # negative entry
        (good_start, np.array([[0.5, 0.5], [0.5, np.nan]])),     # NaN
        (np.array([1 / 3] * 3), good_trans),                     # wrong size
        (good_start, np.full((3, 3), 1 / 3)),                    # wrong size
        (good_start, np.array([0.5, 0.5])),                      # not a matrix
    ]
    for start, trans in bad:
        with pytest.raises(ValueError):
            HMMBase()._set_fitted(start, trans, em)
    model = HMMBase()
    model._set_fitted(good_start, good_trans, em)
    assert model.n_states_ == 2 and model.order_ == 0 and model.n_features_in_ == 2


@pytest.mark.parametrize("covariance", [
    [[1.0, 0.0], [0.0, -1.0]],     # negative eigenvalue
    [[1.0, 2.0], [2.0, 1.0]],      # symmetric indefinite
    [[0.0, 0.0], [0.0, 0.0]],      # singular
    [[1.0, 1.0], [1.0, 1.0]],      # singular
    [[np.nan, 0.0], [0.0, 1.0]],
], ids=["negative", "indefinite", "zero", "rank1", "nan-diagonal"])
def test_emission_params_reject_non_positive_definite_covariances(covariance):
    covars = np.stack([np.eye(2), np.array(covariance)])
    with pytest.raises(ValueError):
        EmissionParams(np.zeros((2, 2, 1)), covars)


@pytest.mark.parametrize("covariance", [
    [[1.0, 5.0], [0.5, 1.0]],      # its symmetric part [[1, 2.75], [2.75, 1]] is indefinite
    [[1.0, np.nan], [0.5, 1.0]],   # NaN above the diagonal
], ids=["asymmetric-indefinite", "nan-upper"])
def test_emission_params_reject_covariances_read_only_through_their_lower_half(covariance):
    # Regression (EmissionParams.__post_init__ now checks symmetry and finiteness):
    # cholesky reads only the lower triangle, so a matrix that is not symmetric, not
    # positive definite (x' S x < 0 for x = [1, -1]) or has NaN above the diagonal is
    # accepted and silently used as [[1, 0.5], [0.5, 1]], while ``covars`` keeps the
    # matrix that was given.
    covars = np.stack([np.eye(2), np.array(covariance)])
    with pytest.raises(ValueError):
        EmissionParams(np.zeros((2, 2, 1)), covars)


def test_emission_params_reject_inconsistent_shapes():
    with pytest.raises(ValueError, match="inconsistent"):
        EmissionParams(np.zeros((2, 2, 2)), np.stack([np.eye(2)] * 2))   # width 2, d 2
    with pytest.raises(ValueError, match="inconsistent"):
        EmissionParams(np.zeros((2, 2, 3)), np.stack([np.eye(2)] * 3))   # 3 covariances


# --- 6. sequence validation through the models --------------------------------------------
METHODS = ["log_likelihood", "score", "score_per_sample", "filtered_probabilities",
           "predict_proba", "decode", "predict"]


@pytest.fixture(scope="module", params=[0, 2], ids=["gaussian", "var2"])
def checked_model(request):
    rng = np.random.default_rng(90)
    return make_model(*random_params(rng, 3, 2, request.param))


def _call(model, method, data):
    return getattr(model, method)(data)


@pytest.mark.parametrize("method", METHODS)
def test_one_dimensional_input_is_rejected(checked_model, method):
    with pytest.raises(ValueError, match="2-D"):
        _call(checked_model, method, np.zeros(10))
    with pytest.raises(ValueError, match="2-D"):
        _call(checked_model, method, [np.zeros(10)])


@pytest.mark.parametrize("method", METHODS)
def test_wrong_channel_count_is_rejected(checked_model, method):
    with pytest.raises(ValueError, match="3 channels, expected 2"):
        _call(checked_model, method, np.zeros((10, 3)))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_rejected(checked_model, method, value):
    data = np.zeros((10, 2))
    data[4, 1] = value
    with pytest.raises(ValueError, match=r"NaN or infinite.*sample 4, channel 1"):
        _call(checked_model, method, data)


@pytest.mark.parametrize("method", METHODS)
def test_too_short_sequences_are_rejected(checked_model, method):
    order = checked_model.order_
    with pytest.raises(ValueError, match=f"has {order} samples"):
        _call(checked_model, method, np.zeros((order, 2)))
    # exactly r + 1 samples is enough for one transition
    _call(checked_model, method, np.zeros((order + 1, 2)))


def test_too_short_message_names_the_order():
    model = make_model(*random_params(np.random.default_rng(91), 2, 2, 2))
    with pytest.raises(ValueError, match=r"VAR\(2\) model needs at least 3"):
        model.log_likelihood(np.zeros((2, 2)))


def test_bad_sequence_in_a_list_is_named(checked_model):
    good = np.zeros((10, 2))
    bad = good.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="sequence 2"):
        checked_model.log_likelihood([good, good, bad])
    with pytest.raises(ValueError, match="sequence 1 has 3 channels"):
        checked_model.score([good, np.zeros((10, 3))])
    with pytest.raises(ValueError, match="no sequences"):
        checked_model.log_likelihood([])
    with pytest.raises(ValueError, match="not numeric"):
        checked_model.log_likelihood([[["a", "b"]]])


@pytest.mark.parametrize("method", ["filtered_probabilities", "predict_proba", "decode",
                                    "predict"])
def test_single_sequence_methods_reject_several(checked_model, method):
    with pytest.raises(ValueError, match="one sequence"):
        _call(checked_model, method, [np.zeros((10, 2)), np.zeros((10, 2))])
    # a list holding one sequence is that sequence
    np.testing.assert_array_equal(np.asarray(_call(checked_model, method,
                                                   [np.ones((10, 2))])[-1]),
                                  np.asarray(_call(checked_model, method,
                                                   np.ones((10, 2)))[-1]))


@pytest.mark.parametrize("model", [HMMBase(), GaussianHMM(n_states=3)],
                         ids=["HMMBase", "GaussianHMM"])
def test_unfitted_models_raise_not_fitted(model):
    data = np.zeros((10, 2))
    for method in METHODS:
        with pytest.raises(NotFittedError):
            _call(model, method, data)
    with pytest.raises(NotFittedError):
        model.online_filter()
    with pytest.raises(NotFittedError):
        FilterBank({"unfitted": model})
    with pytest.raises(NotFittedError):
        model.n_states_


# --- 7. forward filtering, backward sampling -----------------------------------------------
@pytest.mark.parametrize("zero_transition", [False, True], ids=["dense", "with-zero"])
def test_ffbs_draws_paths_from_the_exact_posterior(zero_transition):
    rng = np.random.default_rng(100)
    length, n = 4, 2
    start = np.array([0.55, 0.45])
    trans = np.array([[0.7, 0.3], [0.4, 0.6]])
    if zero_transition:
        start = np.array([0.9, 0.1])
        trans = np.array([[0.7, 0.3], [0.0, 1.0]])
    log_b = rng.normal(0.0, 0.8, (length, n))
    paths, joint = enumerate_paths(log_b, start, trans)
    exact = np.exp(joint - logsumexp(joint))
    assert (exact > 0.05).sum() >= 4  # several paths matter
    alpha = np.empty((length, n))
    total = _kernels.forward(log_b, start, trans, alpha)
    np.testing.assert_allclose(total, logsumexp(joint), rtol=1e-12)
    draws = 5000
    states = np.empty(length, dtype=np.int64)
    counts = np.zeros(len(paths))
    codes = {tuple(p): i for i, p in enumerate(paths)}
    sampler = np.random.default_rng(101)
    for _ in range(draws):
        _kernels.backward_sample(alpha, trans, sampler.random(length), states)
        counts[codes[tuple(states)]] += 1
    freq = counts / draws
    assert np.max(np.abs(freq - exact)) < 0.03
    # impossible paths are never drawn
    assert np.all(counts[exact == 0.0] == 0)
    if zero_transition:
        assert (exact == 0.0).sum() > 0
    # a chi-square-like check on the whole distribution (20 sigma would be a bug)
    possible = exact > 0
    stat = np.sum((counts[possible] - draws * exact[possible]) ** 2
                  / (draws * exact[possible]))
    assert stat < 3 * possible.sum() + 30


def test_ffbs_extreme_uniforms_pick_possible_states():
    """u = 0 and u -> 1 still draw states of positive weight."""
    alpha = np.array([[0.0, 1.0, 0.0], [0.3, 0.0, 0.7]])
    trans = np.array([[0.5, 0.0, 0.5], [0.5, 0.0, 0.5], [0.0, 1.0, 0.0]])
    states = np.empty(2, dtype=np.int64)
    for u in (0.0, 1.0 - 1e-16, 0.5):
        _kernels.backward_sample(alpha, trans, np.full(2, u), states)
        assert alpha[1, states[1]] > 0
        assert alpha[0, states[0]] * trans[states[0], states[1]] > 0


def test_gaussian_hmm_full_covariances_stay_positive_definite_or_fail_clearly(caplog):
    rng = np.random.default_rng(0)
    # states with fewer samples than dimensions: hmmlearn's own scalar prior gave a
    # singular covariance and the next E-step failed; the diagonal prior keeps them PD
    X = [rng.normal(size=(60, 12)) for _ in range(2)]
    X[0][:5] += 40.0                                   # 5 samples of a 12-D cluster
    model = GaussianHMM(n_states=3, random_state=1).fit(X)
    assert np.all(np.linalg.eigvalsh(model.emissions_.covars) > 0)
    # more states than there are clusters: every EM start leaves a state empty
    centres = rng.normal(size=(2, 6)) * 10
    tight = [np.repeat(centres, 40, axis=0) + rng.normal(size=(80, 6)) * 1e-3 for _ in range(3)]
    with pytest.raises(ValueError, match="EM failed from 3 seeds"):
        GaussianHMM(n_states=6, random_state=0).fit(tight)
    assert "trying another" in caplog.text
