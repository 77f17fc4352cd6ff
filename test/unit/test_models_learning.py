"""What the sticky HDP models learn from data with a known answer (issue #4, done-when)."""
import logging

import numpy as np
import pytest

from smach_introspection.models import StickyHDPHMM, StickyHDPVARHMM
from smach_introspection.models.gaussian_hmm import GaussianHMM
from smach_introspection.models.metrics import matched_accuracy, switch_rate
from smach_introspection.models.selection import ModelSelection
from smach_introspection.models.synthetic import SwitchingVAR


def _data(modes, seed, noise=0.3, n_sequences=8, dim=4):
    process = SwitchingVAR.random(n_modes=modes, n_features=dim, seed=seed, noise_scale=noise)
    train, truth = process.sample_many(n_sequences, (250, 400), seed=seed + 10)
    test, _ = process.sample_many(4, 300, seed=seed + 20)
    return train, truth, test


@pytest.mark.parametrize("modes", [3, 4])
def test_one_sticky_var_fit_finds_the_modes_and_labels_the_samples(modes):
    train, truth, _ = _data(modes, seed=modes)
    model = StickyHDPVARHMM(n_states=10, n_iter=200, random_state=0).fit(train)
    assert model.n_active_states_ == modes
    assert matched_accuracy(truth, model.labels_) >= 0.95
    viterbi = [model.predict(s) for s in train]
    assert matched_accuracy(truth, viterbi) >= 0.95


@pytest.mark.parametrize("modes", [3, 4, 5])
def test_model_selection_over_restarts_finds_the_modes(modes):
    """A single chain can keep a mode split in two (seen for 5 modes: a 5 % state,
    with the higher training likelihood); the book's Alg. 1, best held-out
    likelihood over folds and restarts, drops it."""
    train, truth, test = _data(modes, seed=modes)
    selection = ModelSelection(StickyHDPVARHMM(n_states=10, n_iter=200), n_folds=2,
                               n_restarts=2, random_state=0).fit(train)
    model = selection.best_estimator_
    assert model.n_active_states_ == modes
    assert matched_accuracy(truth, [model.predict(s) for s in train]) >= 0.9


def test_without_the_sticky_bias_the_posterior_switches_much_faster():
    """Fox et al.'s point, on the same data: the plain HDP-HMM's posterior puts its mass
    on state sequences that switch far more often than the truth (redundant states
    alternating); the sticky one's stays at the true rate. (The kept estimate, the
    best collapsed-posterior sequence, is clean for both on these well-separated
    modes: the difference is in the posterior the sampler explores.) Both with a weak
    emission prior (0.1 samples): a stronger one (1 or 10) also damps the switching of
    the plain model on these data."""
    sticky_rates, plain_rates = [], []
    for seed in range(3):
        train, truth, _ = _data(3, seed=seed)
        true_rate = switch_rate(truth)
        common = dict(n_states=10, n_iter=200, prior_strength=0.1, random_state=0)
        sticky = StickyHDPVARHMM(**common).fit(train)
        plain = StickyHDPVARHMM(kappa=0.0, **common).fit(train)
        sticky_rates.append(sticky.switch_trace_[50:].mean() / true_rate)
        plain_rates.append(plain.switch_trace_[50:].mean() / true_rate)
        assert plain.kappa_ == 0.0 and sticky.kappa_ == 50.0
        assert switch_rate(sticky.labels_) < 1.2 * true_rate
    assert max(sticky_rates) < 1.3
    assert np.mean(plain_rates) > 2 * np.mean(sticky_rates)   # seen: 2.8x
    assert all(p > s for p, s in zip(plain_rates, sticky_rates))


def test_on_autoregressive_data_var_beats_gaussian_models_held_out():
    train, _, test = _data(3, seed=4)
    var = StickyHDPVARHMM(n_states=10, n_iter=150, random_state=0).fit(train)
    gauss = StickyHDPHMM(n_states=10, n_iter=150, random_state=0).fit(train)
    baseline = GaussianHMM(n_states=5, random_state=0).fit(train)
    assert var.score_per_sample(test) > gauss.score_per_sample(test) + 0.5
    assert var.score_per_sample(test) > baseline.score_per_sample(test) + 0.5


def test_second_order_model_fits_second_order_data_better_than_first_order():
    process = SwitchingVAR.random(n_modes=2, n_features=3, order=2, seed=3, noise_scale=0.2)
    process.coefs[:, 1] = -0.4 * np.eye(3)  # a clear second-order term
    train, _ = process.sample_many(6, 300, seed=1)
    test, _ = process.sample_many(3, 300, seed=2)
    first = StickyHDPVARHMM(order=1, n_iter=100, random_state=0).fit(train)
    second = StickyHDPVARHMM(order=2, n_iter=100, random_state=0).fit(train)
    assert second.order_ == 2 and second.emissions_.coef.shape[2] == 3 * 2 + 1
    assert second.score_per_sample(test) > first.score_per_sample(test) + 0.1


def test_fitting_is_reproducible_under_a_seed_and_differs_across_seeds():
    train, _, _ = _data(3, seed=5, n_sequences=4)
    a = StickyHDPVARHMM(n_iter=60, random_state=7).fit(train)
    b = StickyHDPVARHMM(n_iter=60, random_state=7).fit(train)
    c = StickyHDPVARHMM(n_iter=60, random_state=8).fit(train)
    np.testing.assert_array_equal(a.loglik_trace_, b.loglik_trace_)
    np.testing.assert_array_equal(a.transmat_, b.transmat_)
    np.testing.assert_array_equal(a.emissions_.coef, b.emissions_.coef)
    assert not np.array_equal(a.loglik_trace_, c.loglik_trace_)


def test_learned_kappa_and_concentrations_are_sampled():
    train, _, _ = _data(3, seed=6, n_sequences=4)
    model = StickyHDPVARHMM(n_iter=40, kappa=None, random_state=0).fit(train)
    assert model.kappa_ > 0 and model.kappa_ != 50.0 and model.alpha_ != 1.0
    fixed = StickyHDPVARHMM(n_iter=40, resample_concentrations=False, random_state=0).fit(train)
    assert (fixed.alpha_, fixed.kappa_, fixed.gamma_) == (1.0, 50.0, 1.0)


def test_sequences_of_different_lengths_and_the_first_samples_of_each():
    process = SwitchingVAR.random(n_modes=2, n_features=2, seed=0)
    train, _ = process.sample_many(5, (3, 200), seed=0)  # some very short ones
    model = StickyHDPVARHMM(order=2, n_iter=20, random_state=0).fit(train)
    for sequence, labels in zip(train, model.labels_):
        assert len(labels) == len(sequence)
        assert labels[0] == labels[1] == labels[2]  # the 2 conditioned-on samples copy the 3rd
    assert len(model.predict(train[0])) == len(train[0])


def test_a_constant_channel_does_not_break_the_fit(caplog):
    train, _, test = _data(3, seed=7, n_sequences=4)
    train = [np.column_stack([s, np.full(len(s), 2.5)]) for s in train]
    test = [np.column_stack([s, np.full(len(s), 2.5)]) for s in test]
    with caplog.at_level(logging.INFO):
        for cls in (StickyHDPHMM, StickyHDPVARHMM):
            model = cls(n_iter=30, random_state=0).fit(train)
            assert np.isfinite(model.score(test))
        baseline = GaussianHMM(n_states=3, random_state=0).fit(train)
        assert np.isfinite(baseline.score(test))
    assert "channels [4] are constant" in caplog.text


@pytest.mark.parametrize("bad, message", [
    ([np.array([[0.0, np.nan], [1.0, 2.0], [0.0, 1.0]])], "NaN or infinite"),
    ([np.array([[0.0, np.inf], [1.0, 2.0], [0.0, 1.0]])], "NaN or infinite"),
    ([np.zeros((10, 2)), np.zeros((10, 3))], "has 3 channels, expected 2"),
    ([np.zeros((1, 2))], "needs at least 2"),
    ([np.zeros(10)], "2-D"),
    ([], "no sequences"),
    ([[["a", "b"]]], "not numeric"),
])
def test_bad_training_data_gets_a_clear_error(bad, message):
    with pytest.raises(ValueError, match=message):
        StickyHDPVARHMM(n_iter=2).fit(bad)


@pytest.mark.parametrize("params, message", [
    (dict(n_states=0), "n_states"), (dict(covariance_type="tied"), "covariance_type"),
    (dict(n_iter=0), "n_iter"), (dict(burn_in=5, n_iter=5), "burn_in"), (dict(order=0), "order"),
    (dict(kappa=-1.0), "kappa"), (dict(inference="em"), "inference"),
])
def test_bad_hyper_parameters_get_a_clear_error(params, message):
    with pytest.raises(ValueError, match=message):
        StickyHDPVARHMM(**params).fit([np.random.default_rng(0).normal(size=(50, 2))])


def test_diagonal_covariances_stay_diagonal():
    train, truth, _ = _data(3, seed=8, n_sequences=4)
    model = StickyHDPVARHMM(covariance_type="diag", n_iter=100, random_state=0).fit(train)
    covars = model.emissions_.covars
    off_diagonal = covars - np.einsum("kii->ki", covars)[:, :, None] * np.eye(covars.shape[1])
    assert np.all(off_diagonal == 0)
    assert matched_accuracy(truth, model.labels_) > 0.9


def test_variational_inference_converges_and_finds_well_separated_modes():
    train, truth, test = _data(3, seed=1)
    vb = StickyHDPVARHMM(n_states=10, inference="variational", random_state=0).fit(train)
    gibbs = StickyHDPVARHMM(n_states=10, random_state=0).fit(train)
    assert vb.converged_ and len(vb.loglik_trace_) < vb.n_iter
    assert np.all(np.diff(vb.loglik_trace_[1:]) > -1e-6 * abs(vb.loglik_trace_[-1]))
    assert vb.n_active_states_ == 3
    assert matched_accuracy(truth, vb.labels_) >= 0.95
    assert abs(vb.score_per_sample(test) - gibbs.score_per_sample(test)) < 0.05
    assert (vb.alpha_, vb.kappa_, vb.gamma_) == (1.0, 50.0, 1.0)  # fixed under VB


def test_variational_inference_needs_a_fixed_kappa():
    train, _, _ = _data(3, seed=1, n_sequences=2)
    with pytest.raises(ValueError, match="keeps kappa fixed"):
        StickyHDPVARHMM(inference="variational", kappa=None).fit(train)


def test_a_channel_constant_in_training_costs_little_when_it_moves_a_hair():
    """min_covar: without a floor the kept variance of a constant channel shrinks like
    1/n; here a wobble of 1e-3 then costs ~50 nats per sample (on a standardised tactile
    channel in the ROS test it scored about -1e35 and ruined every threshold)."""
    train, _, test = _data(3, seed=9, n_sequences=4)
    train = [np.column_stack([s, np.zeros(len(s))]) for s in train]
    wobble = [np.column_stack([s, 1e-3 * np.sin(np.arange(len(s)))]) for s in test]
    still = [np.column_stack([s, np.zeros(len(s))]) for s in test]
    model = StickyHDPVARHMM(n_iter=60, random_state=0).fit(train)
    gap = model.score_per_sample(still) - model.score_per_sample(wobble)
    assert 0.0 <= gap < 1.0
    unfloored = StickyHDPVARHMM(n_iter=60, min_covar=0.0, random_state=0).fit(train)
    assert unfloored.score_per_sample(still) - unfloored.score_per_sample(wobble) > 10.0
