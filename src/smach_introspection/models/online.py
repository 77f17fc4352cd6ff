"""Filtering one sample at a time, in constant time and memory per sample.

For each model the filter keeps only the normalised log filtered distribution
log p(z_t | y_1..t), the last r samples and the running log-likelihood L_t; each
sample costs one O(K^2 + K d^2) step, however long the execution. A
:class:`FilterBank` steps any number of models (Gaussian, VAR(r), mixed orders) on
the same sample in one compiled call: skill identification compares every skill
model at every sample.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from . import _kernels
from .base import HMMBase


@dataclass(frozen=True)
class FilterStep:
    """One model's state after a sample."""
    loglik: float         # L_t, cumulative log-likelihood
    increment: float      # grad L_t = L_t - L_{t-1}
    state: int            # argmax of the filtered distribution
    probs: np.ndarray     # p(z_t | y_1..t)
    ready: bool           # False while a VAR(r) model waits for its first r samples


class FilterBank:
    """Several fitted models filtered together on one stream of samples."""

    def __init__(self, models: Sequence[HMMBase] | Mapping[str, HMMBase]):
        if isinstance(models, Mapping):
            self.names = list(models)
            models = list(models.values())
        else:
            models = list(models)
            self.names = [str(i) for i in range(len(models))]
        if not models:
            raise ValueError("a filter bank needs at least one model")
        for model in models:
            model._check_fitted()
        dims = {m.n_features_in_ for m in models}
        if len(dims) != 1:
            raise ValueError(f"models of a bank must share their channels, got dimensions "
                             f"{sorted(dims)}")
        self.n_features = dims.pop()
        d = self.n_features
        self.orders = np.array([m.order_ for m in models], dtype=np.int64)
        self.n_states = np.array([m.n_states_ for m in models], dtype=np.int64)
        n_models, k_max, r_max = len(models), int(self.n_states.max()), int(self.orders.max())
        width = d * r_max + 1
        self._coef = np.zeros((n_models, k_max, d, width))
        self._chol_inv = np.zeros((n_models, k_max, d, d))
        self._log_norm = np.zeros((n_models, k_max))
        self._log_start = np.full((n_models, k_max), -np.inf)
        self._log_trans = np.full((n_models, k_max, k_max), -np.inf)
        with np.errstate(divide="ignore"):
            for m, model in enumerate(models):
                em, n, r = model.emissions_, model.n_states_, model.order_
                self._coef[m, :n, :, :d * r] = em.coef[:, :, :-1]
                self._coef[m, :n, :, -1] = em.coef[:, :, -1]
                self._chol_inv[m, :n] = em.chol_inv
                self._log_norm[m, :n] = em.log_norm
                self._log_start[m, :n] = np.log(model.startprob_)
                self._log_trans[m, :n, :n] = np.log(model.transmat_)
        self._lags = np.zeros((max(r_max, 0), d))
        self._log_alpha = np.zeros((n_models, k_max))
        self._log_b = np.zeros((n_models, k_max))
        self._started = np.zeros(n_models, dtype=np.bool_)
        self.loglik = np.zeros(n_models)
        self.increment = np.zeros(n_models)
        self._n_lags = 0
        self.n_samples = 0

    def __len__(self) -> int:
        return len(self.names)

    def reset(self) -> None:
        """Forget the stream: the next sample is the first of a new execution."""
        self._lags[:] = 0.0
        self._started[:] = False
        self._log_alpha[:] = 0.0
        self.loglik[:] = 0.0
        self.increment[:] = 0.0
        self._n_lags = 0
        self.n_samples = 0

    def step(self, sample) -> np.ndarray:
        """Take one sample (d,); return the increments grad L_t of every model
        (also in ``self.increment``; L_t in ``self.loglik``). Raises ValueError for a
        sample of the wrong size or with NaN/inf, leaving the filters unchanged."""
        y = np.asarray(sample, dtype=np.float64)
        if y.shape != (self.n_features,):
            y = y.reshape(-1)
            if y.shape != (self.n_features,):
                raise ValueError(f"expected a sample of {self.n_features} values, got "
                                 f"shape {np.shape(sample)}")
        if not np.isfinite(y).all():
            raise ValueError(f"sample {self.n_samples} has NaN or infinite values")
        self._n_lags = _kernels.bank_step(
            y, self._lags, self._n_lags, self._coef, self._chol_inv, self._log_norm,
            self._log_start, self._log_trans, self.orders, self.n_states, self._log_alpha,
            self._started, self.loglik, self.increment, self._log_b)
        self.n_samples += 1
        return self.increment

    @property
    def ready(self) -> np.ndarray:
        return self._started.copy()

    def probs(self, model: int | str) -> np.ndarray:
        """Filtered distribution p(z_t | y_1..t) of one model (its start distribution
        before it is ready)."""
        m = self.names.index(model) if isinstance(model, str) else model
        n = self.n_states[m]
        log_p = self._log_alpha[m, :n] if self._started[m] else self._log_start[m, :n]
        return np.exp(log_p)

    def states(self) -> np.ndarray:
        """argmax of every model's filtered distribution."""
        masked = np.where(np.arange(self._log_alpha.shape[1])[None] < self.n_states[:, None],
                          np.where(self._started[:, None], self._log_alpha, self._log_start),
                          -np.inf)
        return masked.argmax(axis=1)


class OnlineFilter:
    """The online filter of one model: ``step(sample)`` returns a :class:`FilterStep`."""

    def __init__(self, model: HMMBase):
        self._bank = FilterBank([model])

    def reset(self) -> None:
        self._bank.reset()

    @property
    def n_samples(self) -> int:
        return self._bank.n_samples

    @property
    def loglik(self) -> float:
        return float(self._bank.loglik[0])

    def step(self, sample) -> FilterStep:
        self._bank.step(sample)
        probs = self._bank.probs(0)
        return FilterStep(loglik=float(self._bank.loglik[0]),
                          increment=float(self._bank.increment[0]),
                          state=int(probs.argmax()), probs=probs,
                          ready=bool(self._bank._started[0]))
