"""Linear-Gaussian emissions with the conjugate matrix-normal inverse-Wishart prior.

One family covers both models of the book: state k emits

    y_t = C_k x_t + e_t,   e_t ~ N(0, Sigma_k),   x_t = [y_{t-1}, ..., y_{t-r}, 1]

With r = 0 the regressor is the constant 1 and C_k is the mean: the Gaussian emission,
whose normal-inverse-Wishart prior is exactly the MNIW prior with a 1 x 1 regressor.
With r >= 1 it is the VAR(r) emission (book eq. 2.45) with an intercept.

Prior (standard form, Fox 2009 app. D). Corrections to the book: eq. 2.15 and 2.17 need
|Sigma|^-(nu+d+1)/2 (resp. -(nu+d+2)/2) and exp(-tr(Delta Sigma^-1)/2 ...), with a minus
sign; eq. 4.28 E[Sigma] = nu Delta / (nu - d - 1) belongs to a scale nu Delta, while eq. 4.55
(used here) takes Delta itself as the scale; eq. 4.30's Cov[A] and eq. 4.31-4.32 (log|A_k|,
tr(A'A A V)) are garbled: the MNIW density is the IW density times
N(vec C; vec M, K^-1 (x) Sigma).

    Sigma_k ~ IW(nu, Delta)              E[Sigma_k] = Delta / (nu - d - 1)
    C_k | Sigma_k ~ MN(M, Sigma_k, K^-1)  i.e. vec(C_k) ~ N(vec(M), K^-1 (x) Sigma_k)

``covariance_type="diag"`` keeps Sigma_k diagonal, each variance inverse-gamma with the
IW's marginal (shape (nu - d + 1) / 2, scale Delta_ii / 2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.special import gammaln, multigammaln

from .sequences import regressors

COVARIANCE_TYPES = ("full", "diag")
_LOG_2PI = float(np.log(2.0 * np.pi))
LOG_DENSITY_FLOOR = -1e300


@dataclass
class MNIWPrior:
    """Hyper-parameters of the MNIW prior for d channels and order r (dx = d*r + 1)."""
    mean: np.ndarray        # M, (d, dx)
    precision: np.ndarray   # K, (dx, dx): weight of the prior, in pseudo-samples
    dof: float              # nu > d - 1
    scale: np.ndarray       # Delta, (d, d)
    min_variance: float = 0.0   # added to every covariance drawn or kept (see below)

    @property
    def n_features(self) -> int:
        return self.mean.shape[0]


def prior_from_data(sequences: list[np.ndarray], order: int, *, dof: float | None = None,
                    scale_factor: float = 1.0, prior_strength: float = 1.0,
                    variance_floor: float = 1e-6, min_covar: float = 0.0) -> MNIWPrior:
    """The book's data-driven defaults (4.6.3, 3.5), made unit-free.

    - nu = d + 2, the smallest integer that keeps E[Sigma] finite.
    - Delta = (nu - d - 1) * s_F * S, so that E[Sigma] = s_F * S, where S is the
      empirical covariance of the data for r = 0 (as the book) and, for r >= 1, the
      covariance of the residuals of one least-squares VAR(r) fit to all the data: the
      book's 0.75 x data covariance is the scale of the signal, not of the VAR noise,
      which is orders of magnitude smaller for smooth signals.
    - M = 0 for the lag coefficients (stable dynamics, book eq. 4.56) and the empirical
      mean for the intercept.
    - K = prior_strength x the regressors' mean second moments: the prior weighs as
      ``prior_strength`` samples whatever the units (the book's K = 10 I and V = I
      presume standardised features).
    - ``variance_floor`` (relative to the mean channel variance) keeps a constant
      channel from making Delta singular.
    - ``min_covar`` (relative to the same) is added to every state covariance drawn or
      kept, as hmmlearn's min_covar: the posterior variance of a channel that is constant
      in training (tactile outside a grasp) shrinks like 1/n, and a sample off by a hair
      at run time then scored -1e35, ruining any threshold calibrated on it.
    """
    data = np.concatenate(sequences)
    dim = data.shape[1]
    nu = float(dim + 2 if dof is None else dof)
    if nu <= dim - 1:
        raise ValueError(f"prior degrees of freedom must exceed d - 1 = {dim - 1}, got {nu}")
    targets, inputs = zip(*(regressors(s, order) for s in sequences))
    y, x = np.concatenate(targets), np.concatenate(inputs)
    if order == 0:
        spread = np.cov(data, rowvar=False, bias=True).reshape(dim, dim)
    else:
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        residual = y - x @ coef
        spread = residual.T @ residual / len(residual)
    spread = 0.5 * (spread + spread.T)
    level = float(np.mean(np.diag(spread)))
    floor = variance_floor * (level if level > 0 else 1.0)
    spread += floor * np.eye(dim)
    dof_term = nu - dim - 1 if nu > dim + 1 else 1.0
    mean = np.zeros((dim, dim * order + 1))
    mean[:, -1] = data.mean(axis=0)
    second_moment = np.mean(x * x, axis=0)
    second_moment[second_moment <= 0] = 1.0
    return MNIWPrior(mean=mean, precision=np.diag(prior_strength * second_moment),
                     dof=nu, scale=dof_term * scale_factor * spread,
                     min_variance=min_covar * (level if level > 0 else 1.0))


@dataclass
class EmissionParams:
    """Per-state parameters, and the cached factors the likelihood needs."""
    coef: np.ndarray     # (K, d, dx)
    covars: np.ndarray   # (K, d, d)

    def __post_init__(self) -> None:
        self.coef = np.ascontiguousarray(self.coef, dtype=np.float64)
        self.covars = np.ascontiguousarray(self.covars, dtype=np.float64)
        n_states, dim, width = self.coef.shape
        if (width - 1) % dim or self.covars.shape != (n_states, dim, dim):
            raise ValueError(f"inconsistent emission shapes: coef {self.coef.shape}, "
                             f"covars {self.covars.shape}")
        if not (np.isfinite(self.coef).all() and np.isfinite(self.covars).all()):
            raise ValueError("emission parameters have NaN or infinite values")
        asymmetry = np.abs(self.covars - self.covars.transpose(0, 2, 1)).max(initial=0.0)
        if asymmetry > 1e-8 * max(np.abs(self.covars).max(initial=0.0), 1e-300):
            raise ValueError("an emission covariance is not symmetric")
        try:
            chol = np.linalg.cholesky(self.covars)
        except np.linalg.LinAlgError:
            raise ValueError("an emission covariance is not positive definite") from None
        eye = np.eye(dim)
        self.chol_inv = np.ascontiguousarray(
            np.stack([solve_triangular(c, eye, lower=True) for c in chol]))
        self.log_norm = -0.5 * dim * _LOG_2PI - np.log(
            np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)

    @property
    def n_states(self) -> int:
        return self.coef.shape[0]

    @property
    def n_features(self) -> int:
        return self.coef.shape[1]

    @property
    def order(self) -> int:
        return (self.coef.shape[2] - 1) // self.coef.shape[1]

    def log_likelihood(self, sequence: np.ndarray) -> np.ndarray:
        """log p(y_t | z_t = k, y_{t-r..t-1}) for t = r..T-1: shape (T - r, K)."""
        y, x = regressors(sequence, self.order)
        return self.log_likelihood_xy(y, x)

    def log_likelihood_xy(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        prediction = np.matmul(x[None], self.coef.transpose(0, 2, 1))      # (K, T, d)
        white = np.matmul(y[None] - prediction, self.chol_inv.transpose(0, 2, 1))
        with np.errstate(over="ignore", invalid="ignore"):
            log_b = self.log_norm[:, None] - 0.5 * np.einsum("ktd,ktd->kt", white, white)
        # a sample so far out that its density underflows everywhere still gets a finite
        # (hopeless) score, so that one absurd sample cannot turn every later one to NaN
        return np.where(log_b > LOG_DENSITY_FLOOR, log_b, LOG_DENSITY_FLOOR).T


@dataclass
class SufficientStats:
    """Per-state sums of y y', y x', x x' and counts."""
    count: np.ndarray  # (K,)
    yy: np.ndarray     # (K, d, d)
    yx: np.ndarray     # (K, d, dx)
    xx: np.ndarray     # (K, dx, dx)

    @classmethod
    def collect(cls, pairs: list[tuple[np.ndarray, np.ndarray]], labels: list[np.ndarray],
                n_states: int) -> SufficientStats:
        dim, width = pairs[0][0].shape[1], pairs[0][1].shape[1]
        stats = cls(np.zeros(n_states), np.zeros((n_states, dim, dim)),
                    np.zeros((n_states, dim, width)), np.zeros((n_states, width, width)))
        y = np.concatenate([p[0] for p in pairs])
        x = np.concatenate([p[1] for p in pairs])
        z = np.concatenate(labels)
        for k in np.unique(z):
            mask = z == k
            yk, xk = y[mask], x[mask]
            stats.count[k] = mask.sum()
            stats.yy[k] = yk.T @ yk
            stats.yx[k] = yk.T @ xk
            stats.xx[k] = xk.T @ xk
        return stats


@dataclass
class _StatePosterior:
    mean: np.ndarray            # M_n (d, dx)
    scale: np.ndarray           # Delta_n (d, d)
    dof: float                  # nu_n
    chol_precision: np.ndarray  # chol(K_n), lower


def _posterior(prior: MNIWPrior, stats: SufficientStats, k: int) -> _StatePosterior:
    precision = prior.precision + stats.xx[k]
    yx = stats.yx[k] + prior.mean @ prior.precision
    chol_precision = np.linalg.cholesky(precision)
    mean = cho_solve((chol_precision, True), yx.T).T
    scale = (prior.scale + stats.yy[k] + prior.mean @ prior.precision @ prior.mean.T
             - mean @ yx.T)
    return _StatePosterior(mean, 0.5 * (scale + scale.T), prior.dof + stats.count[k],
                           chol_precision)


def sample_posterior(prior: MNIWPrior, stats: SufficientStats, covariance_type: str,
                     rng: np.random.Generator) -> EmissionParams:
    """One draw of every state's (C_k, Sigma_k) from its MNIW posterior (a state with
    no data draws from the prior)."""
    n_states = len(stats.count)
    dim, width = prior.mean.shape
    coef = np.empty((n_states, dim, width))
    covars = np.empty((n_states, dim, dim))
    for k in range(n_states):
        post = _posterior(prior, stats, k)
        covars[k] = (_sample_covariance(post.scale, post.dof, covariance_type, rng)
                     + prior.min_variance * np.eye(dim))
        # C = M_n + L_Sigma Z L^T with L L^T = K_n^-1, i.e. L^T = chol(K_n)^-1
        noise = rng.standard_normal((dim, width))
        right = solve_triangular(post.chol_precision, noise.T, lower=True, trans="T").T
        coef[k] = post.mean + np.linalg.cholesky(covars[k]) @ right
    return EmissionParams(coef, covars)


def posterior_mean(prior: MNIWPrior, stats: SufficientStats,
                   covariance_type: str) -> EmissionParams:
    """E[C_k], E[Sigma_k] under every state's posterior: the point estimate kept after
    sampling (a single draw carries the posterior's noise into every later score)."""
    n_states = len(stats.count)
    dim, width = prior.mean.shape
    coef = np.empty((n_states, dim, width))
    covars = np.empty((n_states, dim, dim))
    for k in range(n_states):
        post = _posterior(prior, stats, k)
        coef[k] = post.mean
        divisor = max(post.dof - dim - 1, 1.0)
        covars[k] = ((np.diag(np.diag(post.scale)) if covariance_type == "diag"
                      else post.scale) / divisor + prior.min_variance * np.eye(dim))
    return EmissionParams(coef, covars)


def log_marginal_likelihood(prior: MNIWPrior, stats: SufficientStats,
                            covariance_type: str) -> float:
    """sum_k log p(Y_k | X_k) with (C_k, Sigma_k) integrated out (states with data)."""
    dim = prior.n_features
    _, log_det_k = np.linalg.slogdet(prior.precision)
    total = 0.0
    for k in np.flatnonzero(stats.count > 0):
        post = _posterior(prior, stats, k)
        n = stats.count[k]
        log_det_kn = 2.0 * np.log(np.diag(post.chol_precision)).sum()
        if covariance_type == "diag":
            a0, an = 0.5 * (prior.dof - dim + 1), 0.5 * (post.dof - dim + 1)
            b0, bn = 0.5 * np.diag(prior.scale), 0.5 * np.diag(post.scale)
            total += float(np.sum(-0.5 * n * _LOG_2PI + 0.5 * (log_det_k - log_det_kn)
                                  + a0 * np.log(b0) - an * np.log(bn)
                                  + gammaln(an) - gammaln(a0)))
        else:
            _, log_det_d0 = np.linalg.slogdet(prior.scale)
            _, log_det_dn = np.linalg.slogdet(post.scale)
            total += float(-0.5 * n * dim * np.log(np.pi)
                           + 0.5 * dim * (log_det_k - log_det_kn)
                           + 0.5 * prior.dof * log_det_d0 - 0.5 * post.dof * log_det_dn
                           + multigammaln(0.5 * post.dof, dim)
                           - multigammaln(0.5 * prior.dof, dim))
    return total


def _sample_covariance(scale: np.ndarray, dof: float, covariance_type: str,
                       rng: np.random.Generator) -> np.ndarray:
    dim = scale.shape[0]
    if covariance_type == "diag":
        shape = 0.5 * (dof - dim + 1)
        variances = 0.5 * np.diag(scale) / rng.gamma(shape, 1.0, size=dim)
        return np.diag(variances)
    # Sigma = C W^-1 C' with W ~ Wishart(dof, I) = A A' (Bartlett), Delta = C C'
    lower = np.linalg.cholesky(scale + 1e-12 * np.trace(scale) / dim * np.eye(dim))
    bartlett = np.tril(rng.standard_normal((dim, dim)), -1)
    bartlett[np.diag_indices(dim)] = np.sqrt(rng.chisquare(dof - np.arange(dim)))
    factor = solve_triangular(bartlett, lower.T, lower=True)          # A^-1 C'
    covariance = factor.T @ factor
    return 0.5 * (covariance + covariance.T)
