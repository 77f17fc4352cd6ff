"""The parametric baseline: a Gaussian HMM with a fixed number of states trained by EM
(Baum-Welch), as the book's baseline, through hmmlearn. Once fitted it is an
:class:`HMMBase` like the others, so scoring, decoding and online filtering use the
same code for every model family."""
from __future__ import annotations

import logging
from contextlib import contextmanager

import numpy as np
from threadpoolctl import threadpool_limits

from .base import HMMBase
from .emissions import COVARIANCE_TYPES, EmissionParams
from .sequences import SequencesLike, as_sequences

LOG = logging.getLogger(__name__)
FIT_ATTEMPTS = 3


class GaussianHMM(HMMBase):
    """Gaussian-emission HMM with ``n_states`` states, fitted by EM (hmmlearn).

    ``min_covar``, relative to the data's mean variance, is added to the covariance
    diagonals (a constant channel cannot make a covariance singular); ``n_iter`` and
    ``tol`` bound EM.
    """

    def __init__(self, n_states: int = 5, covariance_type: str = "full", n_iter: int = 100,
                 tol: float = 1e-3, min_covar: float = 1e-3, random_state=None):
        self.n_states = n_states
        self.covariance_type = covariance_type
        self.n_iter = n_iter
        self.tol = tol
        self.min_covar = min_covar
        self.random_state = random_state

    def _validate(self) -> None:
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(f"covariance_type must be one of {COVARIANCE_TYPES}, "
                             f"got {self.covariance_type!r}")
        if not (isinstance(self.n_states, (int, np.integer)) and self.n_states >= 1):
            raise ValueError(f"n_states must be a positive integer, got {self.n_states!r}")
        if not self.n_iter >= 1 or not self.min_covar >= 0:
            raise ValueError(f"need n_iter >= 1 and min_covar >= 0, got {self.n_iter} and "
                             f"{self.min_covar}")

    def fit(self, sequences: SequencesLike, y=None) -> GaussianHMM:
        from hmmlearn import hmm

        self._validate()
        seqs = as_sequences(sequences)
        seed = self.random_state
        if isinstance(seed, np.random.Generator):
            seed = int(seed.integers(2**31))
        data = np.concatenate(seqs)
        level = max(float(np.mean(np.var(data, axis=0))), 1e-12)
        d = data.shape[1]
        # hmmlearn adds a scalar covars_prior to every entry of a full covariance (a
        # rank-one term, no ridge): a state EM leaves on < d samples then became singular
        # and the next E-step failed ("covars must be symmetric, positive-definite");
        # a prior of min_covar x level on the diagonal keeps every M-step's covariance
        # positive definite
        prior = self.min_covar * level * (np.eye(d) if self.covariance_type == "full"
                                          else 1.0)
        # EM from k-means can still leave a state without samples (its mean becomes NaN
        # and hmmlearn stops): start again from another seed, a few times
        for attempt in range(FIT_ATTEMPTS):
            model = hmm.GaussianHMM(n_components=int(self.n_states),
                                    covariance_type=self.covariance_type, n_iter=self.n_iter,
                                    tol=self.tol, min_covar=self.min_covar * level,
                                    covars_prior=prior,
                                    random_state=None if seed is None else seed + attempt)
            # one BLAS thread: EM's products are small, and a multi-threaded BLAS next to
            # other busy processes (parallel folds, a simulator) spins, measured 12x slower
            try:
                # an emptied state divides 0 by 0 (checked below): no numpy warning for it
                with _quiet_em_log(), threadpool_limits(limits=1, user_api="blas"), \
                        np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                    model.fit(data, lengths=[len(s) for s in seqs])
                if np.all(np.isfinite(model.means_)) and np.all(np.isfinite(model.covars_)):
                    break
                error = ValueError("EM gave non-finite parameters")
            except ValueError as failure:
                error = failure
            LOG.warning("GaussianHMM: EM failed from seed %s (%s); %s", seed, error,
                        "trying another" if attempt + 1 < FIT_ATTEMPTS else "giving up")
        else:
            raise ValueError(f"GaussianHMM: EM failed from {FIT_ATTEMPTS} seeds: {error}")
        # hmmlearn applies min_covar only when it initialises the covariances: a state
        # EM leaves (nearly) empty comes out singular, so floor them here as documented
        covars = model.covars_
        covars = 0.5 * (covars + covars.transpose(0, 2, 1))
        covars = covars + self.min_covar * level * np.eye(data.shape[1])
        self._set_fitted(_probabilities(model.startprob_), _probabilities(model.transmat_),
                         EmissionParams(model.means_[:, :, None], covars))
        self.monitor_ = model.monitor_
        return self

    @classmethod
    def from_hmmlearn(cls, model) -> GaussianHMM:
        """Wrap an already fitted ``hmmlearn.hmm.GaussianHMM``."""
        out = cls(n_states=model.n_components, covariance_type=model.covariance_type)
        out._set_fitted(_probabilities(model.startprob_), _probabilities(model.transmat_),
                        EmissionParams(model.means_[:, :, None], model.covars_))
        return out


@contextmanager
def _quiet_em_log():
    """hmmlearn warns at every EM step whose likelihood went down (numerical noise once
    converged, or min_covar at work); fit results are checked here instead, so those
    warnings are dropped during our fits only."""
    logger = logging.getLogger("hmmlearn.base")

    def drop(record: logging.LogRecord) -> bool:
        return "not converging" not in record.getMessage()

    logger.addFilter(drop)
    try:
        yield
    finally:
        logger.removeFilter(drop)


def _probabilities(values: np.ndarray) -> np.ndarray:
    """A distribution (or rows of them) hmmlearn left all zero, for a state never
    visited, becomes uniform: every row stays a probability vector."""
    values = np.array(values, dtype=np.float64)
    rows = values.reshape(-1, values.shape[-1])
    rows[rows.sum(axis=1) <= 0] = 1.0
    rows /= rows.sum(axis=1, keepdims=True)
    return rows.reshape(values.shape)
