"""A skill's introspection: its model, and detectors calibrated on executions the model
did not see.

Thresholds computed on the very executions a model was trained on are optimistic: a new
nominal execution scores lower and gets flagged. ``SkillIntrospector.fit`` therefore
splits the nominal executions into folds, fits a model on all but one fold and records
the filter traces of the held-out fold (as the book's Alg. 1 does for model selection),
fits the detectors on those held-out traces, and finally fits the model used at run time
on all executions. The held-out traces keep their fold model's log-likelihoods but take
their hidden states from the final model's filter: another fit numbers its states
otherwise, and the detectors that read states (hidden_state's per-state thresholds,
end_state's end states) run with the final model.

A ``LevelWatch`` adds a second, order-0 model (a sticky HDP-HMM) on a few channels
whose *level* matters: the gripper's opening and the tactile pads. The VAR model
predicts each sample from the last one, so a signal that settles at a level no nominal
execution reached (fingers closed on nothing, a hand emptied by a slip) is as likely to
it as the nominal level; the order-0 model scores levels. Its detectors are named
``level.<name>`` and flag alongside the main model's.
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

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
LEVEL = "level"                                  # prefix of the level watch's detectors
LEVEL_DETECTORS: tuple[str, ...] = ("gradient", "end_state")


@dataclass(frozen=True)
class LevelWatch:
    """The level watch of a skill: ``channels`` are columns of the skill's feature
    vector, ``estimator`` an order-0 model family, ``detectors`` its detectors.

    A skill whose nominal executions keep every watched channel still (standard
    deviation below ``min_spread``, in the units of features standardised over all
    skills, as ``train`` and ``evaluate`` do: the hand open and empty throughout, as in
    the moves to and from the objects) is not watched: there is no level to keep, and standardised sensor
    noise would only raise false alarms."""
    channels: tuple[int, ...]
    estimator: HMMBase
    detectors: tuple[str, ...] = LEVEL_DETECTORS
    min_spread: float = 0.05
    #: keyword arguments of every level detector (e.g. ``{"false_alarm": 0.001}``)
    detector_params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.channels or any(int(c) < 0 for c in self.channels):
            raise ValueError(f"a level watch needs channel indices >= 0, got {self.channels!r}")
        if not self.detectors:
            raise ValueError("a level watch needs at least one detector")
        if not self.min_spread >= 0:
            raise ValueError(f"min_spread must be >= 0, got {self.min_spread!r}")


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
    training traces (the book's way; optimistic). ``level``: a ``LevelWatch`` (fitted as
    ``level_``, an introspector of its own on its channels; None without one).
    """

    def __init__(self, estimator: HMMBase, detectors: dict[str, dict] | None = None,
                 calibration_folds: int = 3, n_jobs: int = 1, random_state: int | None = 0,
                 level: LevelWatch | None = None):
        self.estimator = estimator
        self.detectors = detectors or {"gradient": {}}
        self.calibration_folds = calibration_folds
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.level = level

    @property
    def detector_names(self) -> list[str]:
        """The main model's detectors, then the level watch's (``level.<name>``)."""
        names = list(self.detectors_)
        if self.level_ is not None:
            names += [f"{LEVEL}.{n}" for n in self.level_.detectors_]
        return names

    def fit(self, nominal: SequencesLike, groups=None) -> "SkillIntrospector":
        """``groups``: one label per execution (e.g. the recorded run it comes from);
        the calibration folds then keep each group together, so the thresholds are
        set on executions from conditions (a cell, a tempo) the model never saw."""
        sequences = as_sequences(nominal)
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (len(sequences),):
                raise ValueError(f"groups needs one label per execution ({len(sequences)}), "
                                 f"got shape {groups.shape}")
        self.level_, self.level_channels_ = None, None
        if self.level is not None:
            channels = np.asarray(self.level.channels, dtype=np.intp)
            if channels.max() >= sequences[0].shape[1]:
                raise ValueError(f"level watch channels {channels.tolist()} beyond the "
                                 f"{sequences[0].shape[1]} features")
            spread = np.concatenate([s[:, channels] for s in sequences]).std(axis=0)
            if spread.max() < self.level.min_spread:
                LOG.info("level watch: the nominal executions keep channels %s still "
                         "(spread %.3g < %g): not watched", channels.tolist(), spread.max(),
                         self.level.min_spread)
            else:
                seed = None if self.random_state is None else self.random_state + 1
                self.level_ = SkillIntrospector(
                    self.level.estimator,
                    {d: dict(self.level.detector_params) for d in self.level.detectors},
                    self.calibration_folds, self.n_jobs, seed).fit(
                        [s[:, channels] for s in sequences], groups)
                self.level_channels_ = channels
        folds = min(self.calibration_folds, len(sequences))
        rng = np.random.default_rng(self.random_state)
        if folds >= 2:
            order = rng.permutation(len(sequences))
            parts = _calibration_parts(order, groups, folds, rng)
            jobs = []
            for part in parts:
                held = set(part.tolist())
                jobs.append(([sequences[i] for i in order if i not in held],
                             [sequences[i] for i in part], int(rng.integers(2**31))))
            traces = Parallel(n_jobs=self.n_jobs)(
                delayed(_held_out_traces)(self.estimator, train, test, seed)
                for train, test, seed in jobs)
            self.model_ = _fit(self.estimator, sequences, int(rng.integers(2**31)))
            held_out = [sequences[i] for part in parts for i in part]
            self.calibration_traces_ = [
                Trace(t.loglik, t.increment, Trace.of(self.model_, s).state)
                for t, s in zip((t for fold in traces for t in fold), held_out)]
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
        """A fresh per-execution monitor (online filters + every detector)."""
        level = None
        if self.level_ is not None:
            level = (self.level_channels_, self.level_.monitor())
        return SkillMonitor(self.model_, self.detectors_, level)

    def flags(self, sequence) -> dict[str, np.ndarray]:
        """Offline: every detector's per-sample flags on one execution."""
        sequence = as_sequences(sequence)[0]
        trace = Trace.of(self.model_, sequence)
        out = {name: d.flags(trace) for name, d in self.detectors_.items()}
        return {**out, **self.level_flags(sequence)}

    def level_flags(self, sequence: np.ndarray) -> dict[str, np.ndarray]:
        """Offline: the level watch's flags (``level.<name>``; {} without one)."""
        if self.level_ is None:
            return {}
        flags = self.level_.flags(np.asarray(sequence)[:, self.level_channels_])
        return {f"{LEVEL}.{name}": f for name, f in flags.items()}

    def save(self, path: str | Path) -> Path:
        """``path``.model.json/.npz (the model), ``path``.level.* (the level watch, if
        any) + ``path``.json (detectors; written last)."""
        base = Path(path)
        save_model(self.model_, base.with_name(base.name + ".model"))
        meta = {"format": FORMAT, "version": VERSION, "model": base.name + ".model",
                "detectors": {n: d.to_dict() for n, d in self.detectors_.items()}}
        if self.level_ is not None:
            self.level_.save(base.with_name(base.name + "." + LEVEL))
            meta[LEVEL] = {"introspector": base.name + "." + LEVEL,
                           "channels": self.level_channels_.tolist()}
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
        model = load_model(base.with_name(_file_name(meta.get("model"), meta_path)))
        out = cls(model, {name: {} for name in meta["detectors"]})
        out.model_ = model
        try:
            out.detectors_ = {n: Detector.from_dict(d) for n, d in meta["detectors"].items()}
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{meta_path}: invalid detector ({error})") from None
        out.level_, out.level_channels_ = None, None
        level = meta.get(LEVEL)
        if level is not None:
            channels = level.get("channels") if isinstance(level, dict) else None
            if (not isinstance(channels, list) or not channels
                    or not all(isinstance(c, int) and 0 <= c < model.n_features_in_
                               for c in channels)):
                raise ValueError(f"{meta_path}: the level watch needs channel indices below "
                                 f"{model.n_features_in_}, got {channels!r}")
            out.level_ = cls.load(base.with_name(_file_name(level.get("introspector"), meta_path)))
            if out.level_.model_.n_features_in_ != len(channels):
                raise ValueError(f"{meta_path}: the level model has "
                                 f"{out.level_.model_.n_features_in_} features for "
                                 f"{len(channels)} channels")
            out.level_channels_ = np.asarray(channels, dtype=np.intp)
        return out


def _file_name(name, meta_path: Path) -> str:
    """A member file named in ``meta_path``: a plain name beside it, nothing else."""
    if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
        raise ValueError(f"{meta_path}: {name!r} is not a file name beside it")
    return name


class SkillMonitor:
    """Follows one execution: ``step(sample)`` -> MonitorStep, O(1) per sample;
    ``finish()`` when it has ended (the detectors that judge a whole execution).
    ``level``: (channels, the level watch's SkillMonitor) or None."""

    def __init__(self, model: HMMBase, detectors: dict[str, Detector],
                 level: tuple[np.ndarray, "SkillMonitor"] | None = None):
        self._filter = model.online_filter()
        self._detectors = {n: d.start() for n, d in detectors.items()}
        self._level = level

    def reset(self) -> None:
        self._filter.reset()
        for detector in self._detectors.values():
            detector.reset()
        if self._level is not None:
            self._level[1].reset()

    def step(self, sample) -> MonitorStep:
        step = self._filter.step(sample)
        flags, signals, thresholds = {}, {}, {}
        for name, detector in self._detectors.items():
            flags[name], signals[name], thresholds[name] = detector.update(
                step.loglik, step.increment, step.state, step.ready)
        if self._level is not None:
            channels, monitor = self._level
            inner = monitor.step(np.asarray(sample, dtype=float)[channels])
            for name in inner.flags:
                key = f"{LEVEL}.{name}"
                flags[key], signals[key] = inner.flags[name], inner.signals[name]
                thresholds[key] = inner.thresholds[name]
        return MonitorStep(step.loglik, step.increment, step.state, step.ready, flags,
                           signals, thresholds)

    def finish(self) -> dict[str, tuple[bool, float, float]]:
        """(flag, signal, threshold) per detector once the execution has ended."""
        out = {name: d.finish() for name, d in self._detectors.items()}
        if self._level is not None:
            out.update({f"{LEVEL}.{n}": v for n, v in self._level[1].finish().items()})
        return out


def _calibration_parts(order: np.ndarray, groups: np.ndarray | None, folds: int,
                       rng: np.random.Generator) -> list[np.ndarray]:
    """The held-out folds: executions in ``order``, or whole groups when there are
    enough of them (fewer groups than folds: executions, with a warning)."""
    if groups is not None:
        unique = np.unique(groups)
        if len(unique) >= folds:
            chosen = np.array_split(rng.permutation(unique), folds)
            return [order[np.isin(groups[order], part)] for part in chosen]
        LOG.warning("%d groups for %d calibration folds: folds over executions",
                    len(unique), folds)
    return np.array_split(order, folds)


def _fit(estimator: HMMBase, sequences: list[np.ndarray], seed: int) -> HMMBase:
    model = clone(estimator)
    if "random_state" in model.get_params():
        model.set_params(random_state=seed)
    return model.fit(sequences)


def _held_out_traces(estimator, train, test, seed) -> list[Trace]:
    model = _fit(estimator, train, seed)
    return [Trace.of(model, s) for s in test]
