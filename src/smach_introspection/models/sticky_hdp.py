"""Sticky HDP-HMM and sticky HDP-VAR(r)-HMM, learned by blocked Gibbs sampling (or by
mean-field variational inference, ``variational.py``).

Each sweep (Fox et al. 2011, Alg. 3 in the weak limit):
1. for every sequence, forward filtering with the current (pi_0, pi, theta), then
   backward sampling of the whole state sequence (FFBS) — the forward pass also gives
   log p(Y | pi, theta) of the current draw;
2. theta_k from its MNIW posterior given the samples assigned to state k;
3. the auxiliary table counts, beta, the concentrations and pi, pi_0 (``hdp.py``).

The estimate kept is the state sequence with the highest collapsed posterior
p(Y, z | beta, alpha, kappa) after burn-in (parameters integrated out, so a state that
only splits a mode is penalised; the draw with the best likelihood kept such splits),
with the posterior-mean parameters given it (draws cannot be averaged across sweeps:
states can swap labels). The weak limit K is an upper bound; the number of states
actually used is learned (``n_active_states_``).
"""
from __future__ import annotations

import logging
import time

import numpy as np
from threadpoolctl import threadpool_limits

from . import _kernels
from .base import HMMBase
from .emissions import (
    COVARIANCE_TYPES,
    EmissionParams,
    SufficientStats,
    log_marginal_likelihood,
    posterior_mean,
    prior_from_data,
    sample_posterior,
)
from .hdp import HDPPrior, HDPState
from .sequences import SequencesLike, as_sequences, regressors

LOG = logging.getLogger(__name__)
INFERENCE = ("gibbs", "variational")


class StickyHDPHMM(HMMBase):
    """Sticky HDP-HMM with Gaussian emissions (normal-inverse-Wishart prior).

    Parameters
    ----------
    n_states : weak-limit truncation K (an upper bound on the states used).
    covariance_type : "full" or "diag".
    n_iter, burn_in : Gibbs sweeps, and how many of them cannot be the kept estimate
        (default: a quarter); with ``inference="variational"``, the most iterations.
    inference : "gibbs" (blocked Gibbs sampling, learns the concentrations) or
        "variational" (mean-field, ``variational.py``: concentrations fixed, stops when
        log Z changes by less than ``tol`` per sample).
    kappa : the sticky self-transition bias, fixed (book 4.6.3: 50); 0 gives the plain
        HDP-HMM; None learns it through rho = kappa / (alpha + kappa) ~ Beta(rho_prior)
        with alpha + kappa ~ Gamma(alpha_kappa_prior) (Fox's scheme, book 3.5).
    alpha, gamma : starting values of the concentrations, resampled under the Gamma
        (shape, rate) priors ``alpha_kappa_prior`` and ``gamma_prior`` unless
        ``resample_concentrations`` is False.
    dof, scale_factor, prior_strength, variance_floor, min_covar : the emission prior
        from the data and the covariance floor, see
        :func:`~smach_introspection.models.emissions.prior_from_data`.
        ``prior_strength`` is the prior's weight in samples (1: the book's NIW kappa_0;
        the book's K = 10 I for VAR on standardised features is 10, which on 6 real
        40-sample Baxter executions scored 13 nats per sample better held out, but split
        one of nine synthetic 4-mode cases into 5-6 states).
    min_occupancy : fraction of the training samples a state needs to count as active.
    random_state : int seed or numpy Generator; a fit is reproducible under a seed.
    """
    _order = 0

    def __init__(self, n_states: int = 10, covariance_type: str = "full", n_iter: int = 300,
                 burn_in: int | None = None, inference: str = "gibbs", tol: float = 1e-6,
                 kappa: float | None = 50.0,
                 alpha: float = 1.0, gamma: float = 1.0, resample_concentrations: bool = True,
                 alpha_kappa_prior: tuple[float, float] = (1.0, 0.01),
                 gamma_prior: tuple[float, float] = (1.0, 0.01),
                 rho_prior: tuple[float, float] = (10.0, 1.0), dof: float | None = None,
                 scale_factor: float = 1.0, prior_strength: float = 1.0,
                 variance_floor: float = 1e-6, min_covar: float = 1e-3,
                 min_occupancy: float = 0.01, random_state=None, verbose: bool = False):
        self.n_states = n_states
        self.covariance_type = covariance_type
        self.n_iter = n_iter
        self.burn_in = burn_in
        self.inference = inference
        self.tol = tol
        self.kappa = kappa
        self.alpha = alpha
        self.gamma = gamma
        self.resample_concentrations = resample_concentrations
        self.alpha_kappa_prior = alpha_kappa_prior
        self.gamma_prior = gamma_prior
        self.rho_prior = rho_prior
        self.dof = dof
        self.scale_factor = scale_factor
        self.prior_strength = prior_strength
        self.variance_floor = variance_floor
        self.min_covar = min_covar
        self.min_occupancy = min_occupancy
        self.random_state = random_state
        self.verbose = verbose

    def _ar_order(self) -> int:
        return self._order

    def _hdp_prior(self) -> HDPPrior:
        return HDPPrior(alpha_kappa_shape=self.alpha_kappa_prior[0],
                        alpha_kappa_rate=self.alpha_kappa_prior[1],
                        gamma_shape=self.gamma_prior[0], gamma_rate=self.gamma_prior[1],
                        rho_a=self.rho_prior[0], rho_b=self.rho_prior[1], alpha=self.alpha,
                        gamma=self.gamma, kappa=self.kappa,
                        resample_concentrations=self.resample_concentrations)

    def _validate(self) -> None:
        if not (isinstance(self.n_states, (int, np.integer)) and self.n_states >= 1):
            raise ValueError(f"n_states must be a positive integer, got {self.n_states!r}")
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(f"covariance_type must be one of {COVARIANCE_TYPES}, "
                             f"got {self.covariance_type!r}")
        if not self.n_iter >= 1:
            raise ValueError(f"n_iter must be >= 1, got {self.n_iter}")
        if self.burn_in is not None and not 0 <= self.burn_in < self.n_iter:
            raise ValueError(f"burn_in must be in [0, n_iter), got {self.burn_in}")
        if self.inference not in INFERENCE:
            raise ValueError(f"inference must be one of {INFERENCE}, got {self.inference!r}")
        if self.inference == "variational" and self.kappa is None:
            raise ValueError("variational inference keeps kappa fixed: give a value "
                             "(e.g. kappa=50.0), not None")

    def fit(self, sequences: SequencesLike, y=None) -> StickyHDPHMM:
        """Learn from one or more sequences (a 2-D array or a list of them)."""
        # the matrices are small (d x d·r): threaded BLAS only adds contention here;
        # parallelism comes from fitting several models at once (selection.py)
        with threadpool_limits(limits=1, user_api="blas"):
            return self._fit(sequences)

    def _fit(self, sequences: SequencesLike) -> StickyHDPHMM:
        self._validate()
        order = self._ar_order()
        seqs = as_sequences(sequences, min_length=order + 1, order=order)
        # Learn on centred data (the prior's mean, zero dynamics around the data mean,
        # is then also the least informative); shift the intercepts back at the end.
        offset = np.concatenate(seqs).mean(axis=0)
        seqs = [s - offset for s in seqs]
        rng = np.random.default_rng(self.random_state)
        prior = prior_from_data(seqs, order, dof=self.dof, scale_factor=self.scale_factor,
                                prior_strength=self.prior_strength,
                                variance_floor=self.variance_floor, min_covar=self.min_covar)
        _warn_constant_channels(seqs)
        pairs = [regressors(s, order) for s in seqs]
        n_states = int(self.n_states)
        labels = _initial_labels(pairs, n_states, rng)
        started = time.perf_counter()
        if self.inference == "gibbs":
            start, trans, stats, occupancy, labels = self._gibbs(pairs, labels, prior, rng)
        else:
            start, trans, stats, occupancy, labels = self._variational(pairs, labels, prior)
        self._set_fitted(start, trans, _uncentre(
            posterior_mean(prior, stats, self.covariance_type), offset))
        self.prior_ = prior
        self.train_loglik_ = float(self.score([s + offset for s in seqs]))
        self.state_occupancy_ = occupancy / occupancy.sum()
        self.n_active_states_ = int((self.state_occupancy_ >= self.min_occupancy).sum())
        self.labels_ = [self._pad(z) for z in labels]
        self.fit_time_ = time.perf_counter() - started
        return self

    def _gibbs(self, pairs, labels, prior, rng: np.random.Generator):
        n_states = int(self.n_states)
        hdp_prior = self._hdp_prior()
        emissions = sample_posterior(prior, SufficientStats.collect(pairs, labels, n_states),
                                     self.covariance_type, rng)
        hdp = HDPState.initial(hdp_prior, n_states, rng)
        hdp.update(*_transition_counts(labels, n_states), hdp_prior, rng)
        burn_in = self.n_iter // 4 if self.burn_in is None else self.burn_in
        alphas = [np.empty((len(y_), n_states)) for y_, _ in pairs]
        trace = np.empty(self.n_iter)
        score_trace = np.empty(self.n_iter)
        switch_trace = np.empty(self.n_iter)
        best_score, best = -np.inf, None
        for sweep in range(self.n_iter):
            total = 0.0
            for (y_, x_), alpha, z in zip(pairs, alphas, labels):
                log_b = emissions.log_likelihood_xy(y_, x_)
                total += _kernels.forward(log_b, hdp.start, hdp.trans, alpha)
                _kernels.backward_sample(alpha, hdp.trans, rng.random(len(y_)), z)
            trace[sweep] = total
            stats = SufficientStats.collect(pairs, labels, n_states)
            counts, initial = _transition_counts(labels, n_states)
            switch_trace[sweep] = 1.0 - np.trace(counts) / max(counts.sum(), 1.0)
            score_trace[sweep] = score = (
                log_marginal_likelihood(prior, stats, self.covariance_type)
                + hdp.log_marginal(counts, initial))
            if sweep >= burn_in and score > best_score:
                best_score = score
                best = ([z.copy() for z in labels], stats,
                        hdp.posterior_mean(counts, initial), (hdp.alpha, hdp.kappa, hdp.gamma))
            emissions = sample_posterior(prior, stats, self.covariance_type, rng)
            hdp.update(counts, initial, hdp_prior, rng)
            if self.verbose and (sweep + 1) % max(1, self.n_iter // 10) == 0:
                LOG.info("sweep %d/%d: log-likelihood %.1f, %d states used", sweep + 1,
                         self.n_iter, total, len(np.unique(np.concatenate(labels))))
        best_labels, stats, (start, trans), concentrations = best
        self.loglik_trace_ = trace
        self.score_trace_ = score_trace
        self.switch_trace_ = switch_trace
        self.concentration_trace_ = np.array(hdp.history)  # (alpha, kappa, gamma) per sweep
        self.alpha_, self.kappa_, self.gamma_ = map(float, concentrations)
        occupancy = np.bincount(np.concatenate(best_labels), minlength=n_states).astype(float)
        return start, trans, stats, occupancy, best_labels

    def _variational(self, pairs, labels, prior):
        from .variational import fit_variational

        result = fit_variational(pairs, labels, int(self.n_states), prior, self.covariance_type,
                                 alpha=self.alpha, kappa=self.kappa, gamma=self.gamma,
                                 n_iter=self.n_iter, tol=self.tol)
        if not result.converged:
            LOG.warning("variational inference did not converge in %d iterations (log Z "
                        "still changing by more than %g per sample)", self.n_iter, self.tol)
        self.loglik_trace_ = result.log_z_trace
        self.converged_ = result.converged
        self.alpha_, self.kappa_, self.gamma_ = map(float, (self.alpha, self.kappa, self.gamma))
        responsibilities = np.concatenate(result.responsibilities)
        labels = [r.argmax(axis=1) for r in result.responsibilities]
        return result.start, result.trans, result.stats, responsibilities.sum(axis=0), labels


class StickyHDPVARHMM(StickyHDPHMM):
    """Sticky HDP-HMM whose states are VAR(r) processes with an intercept,
    y_t = A_1 y_{t-1} + ... + A_r y_{t-r} + b + e_t (book eq. 2.45, MNIW prior).
    Takes ``order`` (r >= 1) and all the parameters of :class:`StickyHDPHMM`."""

    def __init__(self, n_states: int = 10, order: int = 1, covariance_type: str = "full",
                 n_iter: int = 300, burn_in: int | None = None, inference: str = "gibbs",
                 tol: float = 1e-6,
                 kappa: float | None = 50.0, alpha: float = 1.0, gamma: float = 1.0,
                 resample_concentrations: bool = True,
                 alpha_kappa_prior: tuple[float, float] = (1.0, 0.01),
                 gamma_prior: tuple[float, float] = (1.0, 0.01),
                 rho_prior: tuple[float, float] = (10.0, 1.0), dof: float | None = None,
                 scale_factor: float = 1.0, prior_strength: float = 1.0,
                 variance_floor: float = 1e-6, min_covar: float = 1e-3,
                 min_occupancy: float = 0.01, random_state=None, verbose: bool = False):
        super().__init__(
            n_states=n_states, covariance_type=covariance_type, n_iter=n_iter,
            burn_in=burn_in, inference=inference, tol=tol, kappa=kappa, alpha=alpha,
            gamma=gamma, resample_concentrations=resample_concentrations,
            alpha_kappa_prior=alpha_kappa_prior, gamma_prior=gamma_prior,
            rho_prior=rho_prior, dof=dof, scale_factor=scale_factor,
            prior_strength=prior_strength, variance_floor=variance_floor,
            min_covar=min_covar, min_occupancy=min_occupancy, random_state=random_state,
            verbose=verbose)
        self.order = order

    def _ar_order(self) -> int:
        if isinstance(self.order, bool) or not (
                isinstance(self.order, (int, np.integer)) and self.order >= 1):
            raise ValueError(f"order must be an integer >= 1, got {self.order!r}")
        return int(self.order)

    def _validate(self) -> None:
        super()._validate()
        self._ar_order()


def _initial_labels(pairs, n_states: int, rng: np.random.Generator) -> list[np.ndarray]:
    """k-means of the samples into K groups: every state starts on a distinct region of
    the data, so the sampler merges surplus states instead of having to split a state
    that covers two modes (which single-site Gibbs moves rarely do)."""
    from sklearn.cluster import KMeans
    y = np.concatenate([p[0] for p in pairs])
    scale = y.std(axis=0)
    scale[scale == 0] = 1.0
    k = min(n_states, len(y))
    km = KMeans(n_clusters=k, n_init=1, random_state=int(rng.integers(2**31)))
    flat = km.fit_predict(y / scale).astype(np.int64)
    return np.split(flat, np.cumsum([len(p[0]) for p in pairs])[:-1])


def _uncentre(emissions: EmissionParams, offset: np.ndarray) -> EmissionParams:
    """Emissions of y from those of y - offset: b = b' + (I - sum_i A_i) offset."""
    dim = len(offset)
    coef = emissions.coef.copy()
    lag_sum = coef[:, :, :-1].reshape(len(coef), dim, -1, dim).sum(axis=2)
    coef[:, :, -1] += offset - lag_sum @ offset
    return EmissionParams(coef, emissions.covars)


def _transition_counts(labels: list[np.ndarray], n_states: int) -> tuple[np.ndarray, np.ndarray]:
    counts = np.zeros(n_states * n_states)
    initial = np.zeros(n_states)
    for z in labels:
        initial[z[0]] += 1
        counts += np.bincount(z[:-1] * n_states + z[1:], minlength=n_states * n_states)
    return counts.reshape(n_states, n_states), initial


def _warn_constant_channels(sequences: list[np.ndarray]) -> None:
    data = np.concatenate(sequences)
    constant = np.flatnonzero(np.ptp(data, axis=0) == 0)
    if constant.size:
        LOG.info("channels %s are constant in the training data; their variance is "
                    "floored, so any change in them at run time is very unlikely",
                    constant.tolist())
