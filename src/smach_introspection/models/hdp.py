"""The weak-limit sticky HDP prior on an HMM's transitions, and its Gibbs updates
(Fox, Sudderth, Jordan, Willsky 2011, "A sticky HDP-HMM with application to speaker
diarization", sec. 4 and appendix; book eq. 2.44, 4.33-4.34).

    beta ~ Dir(gamma/K, ..., gamma/K)                  global state weights
    pi_j ~ Dir(alpha beta + kappa e_j)                 transition rows (sticky)
    pi_0 ~ Dir(alpha beta)                             initial distribution
    alpha + kappa ~ Gamma(a, b),  rho = kappa / (alpha + kappa) ~ Beta(c, d),
    gamma ~ Gamma(a_gamma, b_gamma)                    (rates, not scales)

Given the state sequences, the auxiliary table counts m, the override variables w and
the "informative" tables m-bar make beta, pi and the concentrations conjugate.

Corrections to the book: the left-hand sides of eq. 4.33-4.34 are the transition rows
pi_j (not beta), and eq. 2.44's delta_i is delta_j (the row's own state).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import gammaln

_FLOOR = 1e-100  # Dirichlet draws with tiny shapes underflow to 0; keep every path possible


@dataclass
class HDPPrior:
    """Hyper-priors and starting values.

    ``kappa`` fixed (book 4.6.3: kappa = 50) is the default: learning it through rho
    (``kappa=None``, Fox's full scheme, book 3.5: a = 1, b = 0.01, c = 10, d = 1) lets
    redundant states with fast switching between them feed back into a small rho on
    noisy data. ``kappa=0`` is the plain (non-sticky) HDP-HMM.
    """
    alpha_kappa_shape: float = 1.0   # Gamma(shape, rate) on alpha (+ kappa if learned)
    alpha_kappa_rate: float = 0.01
    gamma_shape: float = 1.0
    gamma_rate: float = 0.01
    rho_a: float = 10.0              # Beta(a, b) on rho, when kappa is learned
    rho_b: float = 1.0
    alpha: float = 1.0               # starting values (the fixed ones if not resampled)
    gamma: float = 1.0
    kappa: float | None = 50.0
    resample_concentrations: bool = True

    def __post_init__(self) -> None:
        for name in ("alpha_kappa_shape", "alpha_kappa_rate", "gamma_shape", "gamma_rate",
                     "rho_a", "rho_b", "alpha", "gamma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"HDPPrior.{name} must be > 0, got {getattr(self, name)}")
        if self.kappa is not None and not self.kappa >= 0:
            raise ValueError(f"HDPPrior.kappa must be >= 0 or None, got {self.kappa}")

    @property
    def learn_kappa(self) -> bool:
        return self.kappa is None


@dataclass
class HDPState:
    """The current draw of the transition part of the model."""
    beta: np.ndarray
    trans: np.ndarray
    start: np.ndarray
    alpha: float
    gamma: float
    kappa: float
    history: list = field(default_factory=list)

    @classmethod
    def initial(cls, prior: HDPPrior, n_states: int, rng: np.random.Generator) -> HDPState:
        kappa = prior.alpha if prior.kappa is None else prior.kappa
        beta = np.full(n_states, 1.0 / n_states)
        state = cls(beta, np.empty((n_states, n_states)), beta.copy(),
                    prior.alpha, prior.gamma, kappa)
        state.sample_transitions(np.zeros((n_states, n_states)), np.zeros(n_states), rng)
        return state

    def sample_transitions(self, counts: np.ndarray, initial: np.ndarray,
                           rng: np.random.Generator) -> None:
        n = len(self.beta)
        shape = self.alpha * self.beta[None, :] + self.kappa * np.eye(n) + counts
        self.trans = _dirichlet_rows(shape, rng)
        self.start = _dirichlet_rows((self.alpha * self.beta + initial)[None], rng)[0]

    def update(self, counts: np.ndarray, initial: np.ndarray, prior: HDPPrior,
               rng: np.random.Generator, concentration_sweeps: int = 3) -> None:
        """One Gibbs sweep of (m, w, beta, concentrations, pi, pi_0) given the
        transition counts ``counts[j, k]`` and initial-state counts."""
        n = len(self.beta)
        rows = np.vstack([counts, initial[None]])                    # the pi_0 restaurant
        sticky_rows = np.arange(n + 1) < n
        for _ in range(concentration_sweeps if prior.resample_concentrations else 1):
            tables = self._sample_tables(rows, rng)
            override = np.zeros(n)
            if self.kappa > 0:
                rho = self.kappa / (self.alpha + self.kappa)
                diagonal = tables[np.arange(n), np.arange(n)]
                p = rho / (rho + self.beta * (1.0 - rho))
                override = rng.binomial(diagonal.astype(np.int64), p).astype(float)
            informative = tables.copy()
            informative[np.arange(n), np.arange(n)] -= override
            if prior.resample_concentrations:
                if prior.learn_kappa:
                    self._sample_alpha_kappa(rows, tables, override, sticky_rows, prior, rng)
                else:
                    self._sample_alpha(rows, informative, sticky_rows, prior, rng)
                self._sample_gamma(informative, prior, rng)
        self.beta = _dirichlet_rows((self.gamma / n + informative.sum(axis=0))[None], rng)[0]
        self.sample_transitions(counts, initial, rng)
        self.history.append((self.alpha, self.kappa, self.gamma))

    def log_marginal(self, counts: np.ndarray, initial: np.ndarray) -> float:
        """log p(z | beta, alpha, kappa) with pi and pi_0 integrated out (a
        Dirichlet-multinomial per row): with the emission marginal, the collapsed score
        of a state sequence, which penalises states that only split a mode."""
        n = len(self.beta)
        shape = np.vstack([self.alpha * self.beta[None, :] + self.kappa * np.eye(n),
                           self.alpha * self.beta[None, :]])
        rows = np.vstack([counts, initial[None]])
        totals = shape.sum(axis=1)
        return float(np.sum(gammaln(totals) - gammaln(totals + rows.sum(axis=1)))
                     + np.sum(gammaln(shape + rows) - gammaln(shape)))

    def posterior_mean(self, counts: np.ndarray, initial: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """E[pi_0], E[pi] given the counts: the transition estimate kept after sampling."""
        n = len(self.beta)
        trans = self.alpha * self.beta[None, :] + self.kappa * np.eye(n) + counts
        start = self.alpha * self.beta + initial
        return start / start.sum(), trans / trans.sum(axis=1, keepdims=True)

    def _sample_tables(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """m_jk: tables serving dish k in restaurant j (Chinese restaurant franchise):
        customer i (0-based) sits at a new table with prob. c / (i + c),
        c = alpha beta_k + kappa [j = k] (no kappa for the initial restaurant)."""
        n = len(self.beta)
        conc = self.alpha * np.broadcast_to(self.beta, rows.shape).copy()
        conc[np.arange(n), np.arange(n)] += self.kappa
        flat_counts = rows.astype(np.int64).ravel()
        total = int(flat_counts.sum())
        if total == 0:
            return np.zeros_like(rows, dtype=float)
        owner = np.repeat(np.arange(flat_counts.size), flat_counts)
        offsets = np.repeat(np.cumsum(flat_counts) - flat_counts, flat_counts)
        customer = np.arange(total) - offsets
        c = conc.ravel()[owner]
        new_table = rng.random(total) < c / (customer + c)
        return np.bincount(owner, weights=new_table, minlength=flat_counts.size
                           ).reshape(rows.shape)

    def _sample_alpha_kappa(self, rows, tables, override, sticky_rows, prior: HDPPrior,
                            rng: np.random.Generator) -> None:
        """alpha + kappa (Escobar & West's auxiliary variables, one per restaurant) and
        rho (Beta, from the override tables) (Fox et al. 2011, appendix)."""
        per_row = rows[sticky_rows].sum(axis=1)
        tables_total = tables[sticky_rows].sum()
        used = per_row > 0
        total = self.alpha + self.kappa
        r = rng.beta(total + 1.0, np.maximum(per_row[used], 1e-12))
        s = rng.random(used.sum()) < per_row[used] / (per_row[used] + total)
        shape = prior.alpha_kappa_shape + tables_total - s.sum()
        rate = prior.alpha_kappa_rate - np.log(r).sum()
        total = rng.gamma(max(shape, 1e-6), 1.0 / rate)
        rho = rng.beta(prior.rho_a + override.sum(),
                       prior.rho_b + max(tables_total - override.sum(), 0.0))
        self.alpha, self.kappa = max((1.0 - rho) * total, 1e-6), rho * total

    def _sample_alpha(self, rows, informative, sticky_rows, prior: HDPPrior,
                      rng: np.random.Generator) -> None:
        """alpha with kappa fixed, by slice sampling log alpha. Given the tables, its
        likelihood is prod_j alpha^mbar_j. Gamma(alpha + kappa_j) / Gamma(alpha + kappa_j + n_j.)
        (kappa_j = kappa for the transition rows, 0 for the initial row)."""
        per_row = rows.sum(axis=1)
        used = per_row > 0
        kappas = np.where(sticky_rows, self.kappa, 0.0)[used]
        counts, tables_bar = per_row[used], informative[used].sum()

        def log_density(log_alpha: float) -> float:
            alpha = np.exp(log_alpha)
            return ((prior.alpha_kappa_shape + tables_bar) * log_alpha
                    - prior.alpha_kappa_rate * alpha
                    + np.sum(gammaln(alpha + kappas) - gammaln(alpha + kappas + counts)))

        self.alpha = float(np.exp(_slice_sample(log_density, np.log(self.alpha), rng)))

    def _sample_gamma(self, informative, prior: HDPPrior, rng: np.random.Generator) -> None:
        """gamma (Escobar & West 1995: one group of mbar tables over K-bar dishes)."""
        tables_bar = informative.sum()
        if tables_bar <= 0:
            return
        dishes = float((informative.sum(axis=0) > 0).sum())
        eta = rng.beta(self.gamma + 1.0, tables_bar)
        rate = prior.gamma_rate - np.log(eta)
        odds = (prior.gamma_shape + dishes - 1.0) / (tables_bar * rate)
        shape = prior.gamma_shape + dishes - (0.0 if rng.random() < odds / (1 + odds) else 1.0)
        self.gamma = rng.gamma(max(shape, 1e-6), 1.0 / rate)


def _slice_sample(log_density, x0: float, rng: np.random.Generator, width: float = 1.0,
                  max_steps: int = 32) -> float:
    """One univariate slice-sampling move (Neal 2003, stepping out then shrinking)."""
    level = log_density(x0) + np.log(rng.random())
    left = x0 - width * rng.random()
    right = left + width
    for _ in range(max_steps):
        if log_density(left) < level:
            break
        left -= width
    for _ in range(max_steps):
        if log_density(right) < level:
            break
        right += width
    for _ in range(100):
        x = rng.uniform(left, right)
        if log_density(x) >= level:
            return x
        if x < x0:
            left = x
        else:
            right = x
    return x0


def _dirichlet_rows(shape: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    draws = rng.standard_gamma(np.maximum(shape, 1e-12))
    draws = np.maximum(draws, _FLOOR)
    return draws / draws.sum(axis=1, keepdims=True)
