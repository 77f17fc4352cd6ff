"""A skill's introspection: its model, and detectors calibrated on executions the model
did not see.

Thresholds computed on the very executions a model was trained on are optimistic: a new
nominal execution scores lower and gets flagged. ``SkillIntrospector.fit`` therefore
splits the nominal executions into folds, fits a model on all but one fold and records
the filter traces of the held-out fold (as the book's Alg. 1 does for model selection),
fits the detectors on those held-out traces, and finally fits the model used at run time
on all executions.
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone

from smach_introspection.models.base import HMMBase
from smach_introspection.models.persistence import load_model, save_model
from smach_introspection.models.sequences import SequencesLike, as_sequences
from smach_introspection.storage import atomic_write

from .detectors import Detector, Trace, make_detector

LOG = logging.getLogger(__name__)
FORMAT = "smach_introspection.introspector"
VERSION = 1


@dataclass(frozen=True)
class MonitorStep:
    """One sample's verdict: the filter's outputs and every detector's flag."""
    loglik: float
    increment: float
    state: int
    ready: bool
    flags: dict[str, bool]
    signals: dict[str, float]
    thresholds: dict[str, float]

    @property
    def anomalous(self) -> bool:
        return any(self.flags.values())


class SkillIntrospector:
    """``SkillIntrospector(estimator, detectors={"gradient": {}, ...}).fit(nominal)``.

    ``calibration_folds`` >= 2 calibrates the thresholds on held-out traces; 0 uses the
    training traces (the book's way; optimistic).
    """

    def __init__(self, estimator: HMMBase, detectors: dict[str, dict] | None = None,
                 calibration_folds: int = 3, n_jobs: int = 1, random_state: int | None = 0):
        self.estimator = estimator
        self.detectors = detectors or {"gradient": {}}
        self.calibration_folds = calibration_folds
        self.n_jobs = n_jobs
        self.random_state = random_state

    def fit(self, nominal: SequencesLike) -> "SkillIntrospector":
        sequences = as_sequences(nominal)
        folds = min(self.calibration_folds, len(sequences))
        rng = np.random.default_rng(self.random_state)
        if folds >= 2:
            order = rng.permutation(len(sequences))
            parts = np.array_split(order, folds)
            jobs = []
            for part in parts:
                held = set(part.tolist())
                jobs.append(([sequences[i] for i in order if i not in held],
                             [sequences[i] for i in part], int(rng.integers(2**31))))
            traces = Parallel(n_jobs=self.n_jobs)(
                delayed(_held_out_traces)(self.estimator, train, test, seed)
                for train, test, seed in jobs)
            self.calibration_traces_ = [t for fold in traces for t in fold]
            self.model_ = _fit(self.estimator, sequences, int(rng.integers(2**31)))
        else:
            if self.calibration_folds not in (0, 1):
                LOG.warning("only %d nominal executions: thresholds from training traces",
                            len(sequences))
            self.model_ = _fit(self.estimator, sequences, int(rng.integers(2**31)))
            self.calibration_traces_ = [Trace.of(self.model_, s) for s in sequences]
        self.detectors_ = {name: make_detector(name, **params).fit(self.calibration_traces_)
                           for name, params in self.detectors.items()}
        return self

    def monitor(self) -> "SkillMonitor":
        """A fresh per-execution monitor (online filter + every detector)."""
        return SkillMonitor(self.model_, self.detectors_)

    def flags(self, sequence) -> dict[str, np.ndarray]:
        """Offline: every detector's per-sample flags on one execution."""
        trace = Trace.of(self.model_, as_sequences(sequence)[0])
        return {name: d.flags(trace) for name, d in self.detectors_.items()}

    def save(self, path: str | Path) -> Path:
        """``path``.model.json/.npz (the model) + ``path``.json (detectors; written last)."""
        base = Path(path)
        save_model(self.model_, base.with_name(base.name + ".model"))
        meta = {"format": FORMAT, "version": VERSION, "model": base.name + ".model",
                "detectors": {n: d.to_dict() for n, d in self.detectors_.items()}}
        return atomic_write(base.with_name(base.name + ".json"), json.dumps(meta) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "SkillIntrospector":
        base = Path(path)
        if base.suffix == ".json":
            base = base.with_suffix("")
        meta_path = base.with_name(base.name + ".json")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"{meta_path}: cannot read introspector ({error})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ValueError(f"{meta_path}: not a {FORMAT} file")
        if meta.get("version") != VERSION:
            raise ValueError(f"{meta_path}: version {meta.get('version')!r} not supported")
        model = load_model(base.with_name(str(meta["model"])))
        out = cls(model, {name: {} for name in meta["detectors"]})
        out.model_ = model
        try:
            out.detectors_ = {n: Detector.from_dict(d) for n, d in meta["detectors"].items()}
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{meta_path}: invalid detector ({error})") from None
        return out


class SkillMonitor:
    """Follows one execution: ``step(sample)`` -> MonitorStep, O(1) per sample."""

    def __init__(self, model: HMMBase, detectors: dict[str, Detector]):
        self._filter = model.online_filter()
        self._detectors = {n: Detector.from_dict(d.to_dict()) for n, d in detectors.items()}

    def reset(self) -> None:
        self._filter.reset()
        for detector in self._detectors.values():
            detector.reset()

    def step(self, sample) -> MonitorStep:
        step = self._filter.step(sample)
        flags, signals, thresholds = {}, {}, {}
        for name, detector in self._detectors.items():
            flags[name], signals[name], thresholds[name] = detector.update(
                step.loglik, step.increment, step.state, step.ready)
        return MonitorStep(step.loglik, step.increment, step.state, step.ready, flags,
                           signals, thresholds)


def _fit(estimator: HMMBase, sequences: list[np.ndarray], seed: int) -> HMMBase:
    model = clone(estimator)
    if "random_state" in model.get_params():
        model.set_params(random_state=seed)
    return model.fit(sequences)


def _held_out_traces(estimator, train, test, seed) -> list[Trace]:
    model = _fit(estimator, train, seed)
    return [Trace.of(model, s) for s in test]
