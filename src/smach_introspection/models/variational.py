"""Mean-field variational inference for the (sticky) HDP-HMMs, the alternative to Gibbs
sampling (the book's results used bnpy's variational "moVB"; Johnson & Willsky 2014).

    q(z, pi, theta) = q(z) prod_j q(pi_j) prod_k q(theta_k),   beta: a point estimate

- q(z) is the exact HMM posterior under the "expected" model: start and transition
  weights exp E[log pi] and emission densities exp E[log p(y | theta_k)] (one
  forward-backward pass per sequence, ``_kernels.expected_counts``);
- q(theta_k) is MNIW given the responsibility-weighted statistics; q(pi_j) is
  Dirichlet(alpha beta + kappa e_j + expected transition counts);
- beta maximises its terms of the bound, E_q[log p(pi | beta)] + log p(beta), by
  L-BFGS on the simplex (softmax), as bnpy does for its global weights.

Concentrations alpha, kappa and gamma stay fixed (their starting values). Iterates until
log Z of q(z) changes by less than ``tol`` per sample; the estimate kept is the
posterior mean under q.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.special import digamma, gammaln

from . import _kernels
from .emissions import _LOG_2PI, LOG_DENSITY_FLOOR, MNIWPrior, SufficientStats, _posterior


@dataclass
class VariationalResult:
    start: np.ndarray
    trans: np.ndarray
    stats: SufficientStats
    responsibilities: list[np.ndarray]
    log_z_trace: np.ndarray
    converged: bool


def weighted_stats(pairs: list[tuple[np.ndarray, np.ndarray]],
                   responsibilities: list[np.ndarray]) -> SufficientStats:
    """Sufficient statistics with sample t counted r_tk times in state k."""
    y = np.concatenate([p[0] for p in pairs])
    x = np.concatenate([p[1] for p in pairs])
    r = np.concatenate(responsibilities)
    n_states = r.shape[1]
    stats = SufficientStats(r.sum(axis=0), np.empty((n_states, y.shape[1], y.shape[1])),
                            np.empty((n_states, y.shape[1], x.shape[1])),
                            np.empty((n_states, x.shape[1], x.shape[1])))
    for k in range(n_states):
        wy, wx = y * r[:, k, None], x * r[:, k, None]
        stats.yy[k], stats.yx[k], stats.xx[k] = wy.T @ y, wy.T @ x, wx.T @ x
    return stats


class ExpectedEmissions:
    """E_q[log N(y | C_k x, Sigma_k)] for every state under its MNIW factor:
    -d/2 log 2pi - 1/2 E log|Sigma| - 1/2 (y - M x)' E[Sigma^-1] (y - M x) - d/2 x' K^-1 x."""

    def __init__(self, prior: MNIWPrior, stats: SufficientStats, covariance_type: str):
        dim = prior.n_features
        n_states = len(stats.count)
        self.mean = np.empty((n_states, dim, prior.mean.shape[1]))
        self.precision_chol = np.empty((n_states, dim, dim))   # chol of E[Sigma^-1]
        self.const = np.empty(n_states)
        self.precision_inv = np.empty((n_states,) + prior.precision.shape)   # K_n^-1
        for k in range(n_states):
            post = _posterior(prior, stats, k)
            self.mean[k] = post.mean
            eye = np.eye(len(post.chol_precision))
            chol_inv = np.linalg.solve(post.chol_precision, eye)
            self.precision_inv[k] = chol_inv.T @ chol_inv
            if covariance_type == "diag":
                shape = 0.5 * (post.dof - dim + 1)
                rate = 0.5 * np.diag(post.scale)
                expected_inv = np.diag(shape / rate)
                expected_log_det = float(np.sum(np.log(rate) - digamma(shape)))
            else:
                expected_inv = post.dof * np.linalg.inv(post.scale)
                _, log_det = np.linalg.slogdet(post.scale)
                expected_log_det = (log_det - dim * np.log(2.0)
                                    - float(np.sum(digamma(0.5 * (post.dof - np.arange(dim))))))
            self.precision_chol[k] = np.linalg.cholesky(0.5 * (expected_inv + expected_inv.T))
            self.const[k] = -0.5 * dim * _LOG_2PI - 0.5 * expected_log_det
        self.dim = dim

    def log_likelihood_xy(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        resid = y[None] - np.matmul(x[None], self.mean.transpose(0, 2, 1))     # (K, T, d)
        white = np.matmul(resid, self.precision_chol)                         # L' r
        quad = np.square(white).sum(axis=2)
        spread = (np.matmul(x[None], self.precision_inv) * x[None]).sum(axis=2)
        log_b = self.const[:, None] - 0.5 * quad - 0.5 * self.dim * spread
        return np.where(log_b > LOG_DENSITY_FLOOR, log_b, LOG_DENSITY_FLOOR).T


def optimise_beta(expected_log_pi: np.ndarray, expected_log_pi0: np.ndarray, alpha: float,
                  kappa: float, gamma: float, beta: np.ndarray) -> np.ndarray:
    """argmax_beta sum_rows E[log Dir(pi_j | alpha beta + kappa e_j)] + log Dir(beta | gamma/K)."""
    n = len(beta)
    eye = np.eye(n)
    rows = np.vstack([expected_log_pi, expected_log_pi0[None]])
    sticky = np.vstack([kappa * eye, np.zeros((1, n))])

    def negative(u):
        b = np.exp(u - u.max())
        b /= b.sum()
        shape = alpha * b[None] + sticky
        value = (np.sum(-gammaln(shape) + (shape - 1.0) * rows)
                 + (gamma / n - 1.0) * np.sum(np.log(b)))
        grad_b = alpha * np.sum(-digamma(shape) + rows, axis=0) + (gamma / n - 1.0) / b
        grad_u = b * (grad_b - b @ grad_b)
        return -value, -grad_u

    u0 = np.log(np.maximum(beta, 1e-12))
    result = minimize(negative, u0 - u0.max(), jac=True, method="L-BFGS-B",
                      bounds=[(-20.0, 0.0)] * n, options={"maxiter": 50})
    b = np.exp(result.x - result.x.max())
    return b / b.sum()


def fit_variational(pairs, labels: list[np.ndarray], n_states: int, prior: MNIWPrior,
                    covariance_type: str, alpha: float, kappa: float, gamma: float,
                    n_iter: int, tol: float) -> VariationalResult:
    """Coordinate ascent from the hard ``labels`` (the k-means start) over K states."""
    responsibilities = [np.eye(n_states)[z] for z in labels]
    xi = np.zeros((n_states, n_states))
    initial = np.zeros(n_states)
    for z in labels:
        np.add.at(xi, (z[:-1], z[1:]), 1.0)
        initial[z[0]] += 1.0
    beta = np.full(n_states, 1.0 / n_states)
    eye = np.eye(n_states)
    samples = sum(len(p[0]) for p in pairs)
    trace, previous, converged = [], None, False
    for _ in range(n_iter):
        stats = weighted_stats(pairs, responsibilities)
        emissions = ExpectedEmissions(prior, stats, covariance_type)
        w = alpha * beta[None] + kappa * eye + xi
        w0 = alpha * beta + initial
        e_log_pi = digamma(w) - digamma(w.sum(axis=1, keepdims=True))
        e_log_pi0 = digamma(w0) - digamma(w0.sum())
        beta = optimise_beta(e_log_pi, e_log_pi0, alpha, kappa, gamma, beta)
        xi = np.zeros((n_states, n_states))
        initial = np.zeros(n_states)
        log_z = 0.0
        for (y, x), r in zip(pairs, responsibilities):
            log_b = emissions.log_likelihood_xy(y, x)
            log_z += _kernels.expected_counts(log_b, e_log_pi0, e_log_pi, r, xi)
            initial += r[0]
        trace.append(log_z)
        if previous is not None and abs(log_z - previous) < tol * samples:
            converged = True
            break
        previous = log_z
    stats = weighted_stats(pairs, responsibilities)
    w = alpha * beta[None] + kappa * eye + xi
    w0 = alpha * beta + initial
    return VariationalResult(w0 / w0.sum(), w / w.sum(axis=1, keepdims=True), stats,
                             responsibilities, np.array(trace), converged)
