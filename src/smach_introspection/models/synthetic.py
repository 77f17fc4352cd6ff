"""Known switching processes to check the learners against (tests, benchmarks)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SwitchingVAR:
    """A switching VAR(r) process with known modes: y_t = sum_i A_i^(z) y_{t-i} + b^(z) + e."""
    coefs: np.ndarray      # (K, r, d, d)
    biases: np.ndarray     # (K, d)
    noise: np.ndarray      # (K, d, d) covariances
    transmat: np.ndarray   # (K, K)

    @property
    def n_modes(self) -> int:
        return self.coefs.shape[0]

    @classmethod
    def random(cls, n_modes: int = 3, n_features: int = 4, order: int = 1,
               mean_dwell: float = 60.0, noise_scale: float = 0.1, bias_scale: float = 1.0,
               seed: int | None = 0) -> SwitchingVAR:
        """Stable modes with distinct dynamics and levels (intercepts ~ N(0, bias_scale^2));
        a mode lasts ``mean_dwell`` samples on average and switches to any other one
        uniformly."""
        rng = np.random.default_rng(seed)
        coefs = np.zeros((n_modes, order, n_features, n_features))
        for k in range(n_modes):
            q, _ = np.linalg.qr(rng.standard_normal((n_features, n_features)))
            radii = rng.uniform(0.3, 0.9, n_features)
            if order:
                coefs[k, 0] = q @ np.diag(radii) @ q.T
            for lag in range(1, order):
                coefs[k, lag] = 0.1 * rng.standard_normal((n_features, n_features)) / n_features
        biases = rng.normal(0.0, bias_scale, (n_modes, n_features))
        noise = np.stack([noise_scale ** 2 * np.eye(n_features) for _ in range(n_modes)])
        stay = 1.0 - 1.0 / mean_dwell
        transmat = np.full((n_modes, n_modes), (1.0 - stay) / max(n_modes - 1, 1))
        np.fill_diagonal(transmat, stay if n_modes > 1 else 1.0)
        return cls(coefs, biases, noise, transmat)

    def sample(self, length: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One sequence and its true modes."""
        n_modes, order, dim, _ = self.coefs.shape
        chol = np.linalg.cholesky(self.noise)
        y = np.zeros((length + order, dim))
        z = np.empty(length + order, dtype=np.int64)
        z[:order + 1] = rng.integers(n_modes)
        level = np.linalg.solve(np.eye(dim) - self.coefs[z[0]].sum(axis=0), self.biases[z[0]])
        y[:order] = level  # start at the first mode's stationary level
        for t in range(order, length + order):
            if t > order:
                z[t] = rng.choice(n_modes, p=self.transmat[z[t - 1]])
            k = z[t]
            mean = self.biases[k] + sum(self.coefs[k, i] @ y[t - 1 - i] for i in range(order))
            y[t] = mean + chol[k] @ rng.standard_normal(dim)
        return y[order:], z[order:]

    def sample_many(self, n_sequences: int, length: int | tuple[int, int],
                    seed: int | None = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """``n_sequences`` sequences, of lengths drawn from the range ``length``."""
        rng = np.random.default_rng(seed)
        low, high = (length, length) if isinstance(length, int) else length
        pairs = [self.sample(int(rng.integers(low, high + 1)), rng) for _ in range(n_sequences)]
        return [p[0] for p in pairs], [p[1] for p in pairs]
