"""What every fitted HMM of this package can do, whatever trained it: likelihoods,
posteriors, Viterbi paths and online filters, all from (startprob_, transmat_,
emissions_). Estimators follow scikit-learn's conventions: ``fit(sequences)`` returns
the estimator, fitted attributes end in ``_``, ``score`` is higher-is-better."""
from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.exceptions import NotFittedError

from . import _kernels
from .emissions import EmissionParams
from .sequences import SequencesLike, as_sequences


class HMMBase(BaseEstimator):
    """Inference on a fitted HMM with linear-Gaussian emissions of order ``order_``.

    Log-likelihoods of a VAR(r) model are conditional on each sequence's first r
    samples; state outputs for those samples repeat the first modelled one.
    """
    startprob_: np.ndarray
    transmat_: np.ndarray
    emissions_: EmissionParams

    # --- fitted state -------------------------------------------------------------
    def _set_fitted(self, startprob: np.ndarray, transmat: np.ndarray,
                    emissions: EmissionParams) -> None:
        n_states = emissions.n_states
        startprob = np.asarray(startprob, dtype=np.float64)
        transmat = np.asarray(transmat, dtype=np.float64)
        if startprob.shape != (n_states,) or transmat.shape != (n_states, n_states):
            raise ValueError(f"startprob {startprob.shape} / transmat {transmat.shape} do "
                             f"not match {n_states} states")
        if (not (np.isfinite(startprob).all() and np.isfinite(transmat).all())
                or np.any(startprob < 0) or np.any(transmat < 0)
                or not np.allclose(startprob.sum(), 1) or not np.allclose(transmat.sum(1), 1)):
            raise ValueError("startprob and the rows of transmat must be probability vectors")
        # renormalise only what is visibly off: a reloaded model must keep its exact bits
        if abs(startprob.sum() - 1.0) > 1e-12:
            startprob = startprob / startprob.sum()
        rows = transmat.sum(axis=1, keepdims=True)
        if np.abs(rows - 1.0).max() > 1e-12:
            transmat = transmat / rows
        self.startprob_ = np.ascontiguousarray(startprob)
        self.transmat_ = np.ascontiguousarray(transmat)
        self.emissions_ = emissions
        self.n_features_in_ = emissions.n_features
        self.order_ = emissions.order

    def _check_fitted(self) -> None:
        if not hasattr(self, "emissions_"):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet; call fit()")

    @property
    def n_states_(self) -> int:
        self._check_fitted()
        return self.emissions_.n_states

    def _sequences(self, sequences: SequencesLike) -> list[np.ndarray]:
        self._check_fitted()
        return as_sequences(sequences, n_features=self.n_features_in_,
                            min_length=self.order_ + 1, order=self.order_)

    def _one_sequence(self, sequence) -> np.ndarray:
        sequences = self._sequences(sequence)
        if len(sequences) != 1:
            raise ValueError(f"expected one sequence (a 2-D array), got {len(sequences)}")
        return sequences[0]

    # --- inference ------------------------------------------------------------------
    def log_likelihood(self, sequences: SequencesLike) -> np.ndarray:
        """log p(sequence) for each sequence (forward algorithm)."""
        out = []
        for sequence in self._sequences(sequences):
            log_b = self.emissions_.log_likelihood(sequence)
            alpha = np.empty_like(log_b)
            out.append(_kernels.forward(log_b, self.startprob_, self.transmat_, alpha))
        return np.array(out)

    def score(self, sequences: SequencesLike, y=None) -> float:
        """Total log-likelihood of the sequences."""
        return float(self.log_likelihood(sequences).sum())

    def score_per_sample(self, sequences: SequencesLike) -> float:
        """Log-likelihood per modelled sample: comparable across data sets and orders."""
        sequences = self._sequences(sequences)
        samples = sum(len(s) - self.order_ for s in sequences)
        return self.score(sequences) / samples

    def filtered_probabilities(self, sequence) -> np.ndarray:
        """p(z_t | y_1..t), shape (T, K)."""
        sequence = self._one_sequence(sequence)
        log_b = self.emissions_.log_likelihood(sequence)
        alpha = np.empty_like(log_b)
        _kernels.forward(log_b, self.startprob_, self.transmat_, alpha)
        return self._pad(alpha)

    def predict_proba(self, sequence) -> np.ndarray:
        """p(z_t | y_1..T) by forward-backward, shape (T, K)."""
        sequence = self._one_sequence(sequence)
        log_b = self.emissions_.log_likelihood(sequence)
        gamma = np.empty_like(log_b)
        _kernels.posteriors(log_b, self.startprob_, self.transmat_, gamma)
        return self._pad(gamma)

    def decode(self, sequence) -> tuple[float, np.ndarray]:
        """(joint log-probability, state path) of the Viterbi path."""
        sequence = self._one_sequence(sequence)
        log_b = self.emissions_.log_likelihood(sequence)
        path = np.empty(len(log_b), dtype=np.int64)
        logprob = _kernels.viterbi(log_b, self.startprob_, self.transmat_, path)
        return float(logprob), self._pad(path)

    def predict(self, sequence) -> np.ndarray:
        """The Viterbi state path, one label per sample."""
        return self.decode(sequence)[1]

    def online_filter(self):
        """A fresh :class:`~smach_introspection.models.online.OnlineFilter`."""
        from .online import OnlineFilter
        return OnlineFilter(self)

    def _pad(self, values: np.ndarray) -> np.ndarray:
        if self.order_ == 0:
            return values
        head = np.repeat(values[:1], self.order_, axis=0)
        return np.concatenate([head, values])
