"""Model selection as the book's Alg. 1 (5.5): k-fold over sequences, several restarts
per fold, keep the fitted model with the best held-out log-likelihood per sample.

Candidates (model families or hyper-parameter settings) compete on their mean held-out
score over all folds and restarts; the model returned is the best single fit of the
winning candidate. Every (candidate, fold, restart) fit is independent and runs in
parallel with joblib.
"""
from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone
from sklearn.model_selection import KFold

from .base import HMMBase
from .sequences import SequencesLike, as_sequences

LOG = logging.getLogger(__name__)


@dataclass
class FitResult:
    candidate: str
    fold: int
    restart: int
    seed: int
    heldout_per_sample: float   # -inf when the fit failed
    train_seconds: float
    error: str | None = None


class ModelSelection:
    """``ModelSelection(candidates, n_folds, n_restarts, n_jobs, random_state).fit(seqs)``
    sets ``best_estimator_``, ``best_candidate_``, ``results_`` (one FitResult per fit)
    and ``scores_`` (mean held-out log-likelihood per sample of each candidate).

    ``candidates`` is one unfitted estimator or a mapping name -> estimator.
    """

    def __init__(self, candidates: HMMBase | Mapping[str, HMMBase], n_folds: int = 3,
                 n_restarts: int = 3, n_jobs: int = 1, random_state=None):
        self.candidates = candidates
        self.n_folds = n_folds
        self.n_restarts = n_restarts
        self.n_jobs = n_jobs
        self.random_state = random_state

    def fit(self, sequences: SequencesLike) -> ModelSelection:
        candidates = (dict(self.candidates) if isinstance(self.candidates, Mapping)
                      else {type(self.candidates).__name__: self.candidates})
        if not candidates:
            raise ValueError("no candidate models to select from")
        seqs = as_sequences(sequences)
        if len(seqs) < 2:
            raise ValueError(f"k-fold model selection needs at least 2 sequences, got "
                             f"{len(seqs)}")
        n_folds = min(self.n_folds, len(seqs))
        if n_folds < 2 or self.n_restarts < 1:
            raise ValueError(f"need n_folds >= 2 and n_restarts >= 1, got {self.n_folds} "
                             f"and {self.n_restarts}")
        root = np.random.SeedSequence(
            self.random_state if not isinstance(self.random_state, np.random.Generator)
            else int(self.random_state.integers(2**63)))
        split_seed, *job_seeds = root.generate_state(1 + len(candidates) * n_folds
                                                     * self.n_restarts)
        folds = list(KFold(n_folds, shuffle=True, random_state=int(split_seed) % 2**32)
                     .split(np.arange(len(seqs))))
        jobs = []
        for c, name in enumerate(candidates):
            for f, (train, test) in enumerate(folds):
                for r in range(self.n_restarts):
                    seed = int(job_seeds[(c * n_folds + f) * self.n_restarts + r]) % 2**31
                    jobs.append((name, f, r, seed, train, test))
        LOG.info("model selection: %d candidates x %d folds x %d restarts = %d fits",
                 len(candidates), n_folds, self.n_restarts, len(jobs))
        outputs = Parallel(n_jobs=self.n_jobs)(
            delayed(_fit_one)(candidates[name], [seqs[i] for i in train],
                              [seqs[i] for i in test], name, f, r, seed)
            for name, f, r, seed, train, test in jobs)
        self.results_ = [result for result, _ in outputs]
        failures = [r for r in self.results_ if r.error]
        for failure in failures:
            LOG.warning("fit of %s (fold %d, restart %d) failed: %s", failure.candidate,
                        failure.fold, failure.restart, failure.error)
        if len(failures) == len(outputs):
            raise RuntimeError(f"every fit failed; first error: {failures[0].error}")
        self.scores_ = {}
        for name in candidates:
            scores = [r.heldout_per_sample for r in self.results_
                      if r.candidate == name and not r.error]
            self.scores_[name] = float(np.mean(scores)) if scores else -np.inf
        self.best_candidate_ = max(self.scores_, key=self.scores_.get)
        best = max((i for i, r in enumerate(self.results_)
                    if r.candidate == self.best_candidate_ and not r.error),
                   key=lambda i: self.results_[i].heldout_per_sample)
        self.best_result_ = self.results_[best]
        self.best_estimator_ = outputs[best][1]
        return self


def _fit_one(estimator: HMMBase, train, test, name: str, fold: int, restart: int,
             seed: int) -> tuple[FitResult, HMMBase | None]:
    model = clone(estimator)
    if "random_state" in model.get_params():
        model.set_params(random_state=seed)
    started = time.perf_counter()
    try:
        model.fit(train)
        score = model.score_per_sample(test)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError) as error:
        return FitResult(name, fold, restart, seed, -np.inf,
                         time.perf_counter() - started, f"{type(error).__name__}: {error}"), None
    return FitResult(name, fold, restart, seed, float(score),
                     time.perf_counter() - started), model
