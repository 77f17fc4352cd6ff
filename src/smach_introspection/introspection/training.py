"""``smach-introspection train``: datasets -> one introspection bundle (``model_store``).

From one or more datasets (docs/dataset-format.md, same columns), resampled to one rate:

1. one FeaturePipeline (extractor for the columns, channel set, z-score scaler) fitted on
   the nominal executions of *all* skills, so that every skill model lives in one feature
   space and skill identification can compare their log-likelihoods;
2. per skill with nominal executions, a SkillIntrospector (a model of the configured
   family, detectors calibrated on held-out folds, over recorded runs when the trial
   names say which run they come from; default detectors gradient, hidden_state and
   loglik) with a level watch (``introspector.LevelWatch``: an order-0 model on the
   gripper and tactile channels, if there are any; ``level``);
3. if the anomalous executions give windows of at least two anomaly classes, a
   diagnoser on the +-``window`` s of scaled features around every labelled anomaly
   time (windows too close to an execution's start or end are skipped, with the
   reason): ``diagnoser="features"`` (default) the window-feature ensemble
   (FeatureDiagnoser), the better of the two in ``evaluate diagnosis``
   (``docs/results.md``), or ``"hmm"`` one HMM per class (book Alg. 1);
4. the bundle, written atomically (``model_store.save_bundle``).

``false_positive`` labels count as nominal (docs/dataset-format.md). Everything is seeded.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

LOG = logging.getLogger(__name__)

DEFAULT_DETECTORS: tuple[str, ...] = ("gradient", "hidden_state", "loglik")
MIN_SAMPLES = 5  # an execution shorter than this (after resampling) is skipped
DIAGNOSER_KINDS = ("features", "hmm")


class TrainingError(ValueError):
    """Training input that cannot give a bundle (empty datasets, bad options)."""


@dataclass(frozen=True)
class TrainConfig:
    """What ``train`` does; see the module docstring."""

    datasets: tuple[Path, ...]
    out: Path
    model: str = "shdp-var"
    overrides: dict[str, Any] = field(default_factory=dict)
    model_config: Path | None = None
    rate_hz: float | None = None  # None: the datasets' rate
    #: +- s of the diagnoser's windows: contact events last tenths of a second, and a
    #: window must fit inside one skill execution (a skill may last only a second or two)
    window: float = 0.2
    channels: str = "all"
    skills: tuple[str, ...] | None = None
    detectors: tuple[str, ...] = DEFAULT_DETECTORS
    level: str = "auto"          # channels of the level watch: auto, none or a channel spec
    level_model: str = "shdp"    # its model family
    diagnoser: str = "features"  # features (window-feature ensemble) or hmm (one per class)
    calibration_folds: int = 3
    seed: int = 0
    jobs: int = 1
    #: the detectors' target share of nominal executions flagged (None: theirs, 0.01)
    false_alarm: float | None = None

    def __post_init__(self) -> None:
        if not self.datasets:
            raise TrainingError("give at least one --dataset")
        if not (math.isfinite(self.window) and self.window > 0):
            raise TrainingError(f"--window must be > 0 s, got {self.window!r}")
        if self.rate_hz is not None and not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise TrainingError(f"--rate must be > 0 Hz, got {self.rate_hz!r}")
        if self.calibration_folds < 0 or self.calibration_folds == 1:
            raise TrainingError("--calibration-folds must be 0 (training traces) or >= 2")
        if not self.detectors:
            raise TrainingError("give at least one detector")
        if self.false_alarm is not None and not 0.0 < self.false_alarm < 1.0:
            raise TrainingError(f"--false-alarm must be in (0, 1), got {self.false_alarm!r}")
        if self.diagnoser not in DIAGNOSER_KINDS:
            raise TrainingError(f"--diagnoser must be one of {', '.join(DIAGNOSER_KINDS)}, "
                                f"got {self.diagnoser!r}")
        from .detectors import DETECTORS
        unknown = [d for d in self.detectors if d not in DETECTORS]
        if unknown:
            raise TrainingError(f"unknown detectors {unknown} (known: {sorted(DETECTORS)})")

    def detector_params(self) -> dict[str, Any]:
        """Keyword arguments of every detector, the level watch's included."""
        return {} if self.false_alarm is None else {"false_alarm": self.false_alarm}


@dataclass
class SkillSummary:
    skill: str
    nominal: int
    samples: int
    anomalous: int
    active_states: int | None
    thresholds: dict[str, float]
    fit_seconds: float


@dataclass
class TrainReport:
    """What was trained, for the printed summary and the bundle's metadata."""

    out: Path
    rate_hz: float
    feature_names: tuple[str, ...]
    skills: list[SkillSummary] = field(default_factory=list)
    skipped_skills: list[tuple[str, str]] = field(default_factory=list)  # (skill, why)
    skipped_trials: list[tuple[str, str]] = field(default_factory=list)  # (trial, why)
    diagnoser_classes: dict[str, int] = field(default_factory=dict)  # label -> windows
    diagnoser_note: str = ""
    skipped_windows: list[tuple[str, str, float, str]] = field(default_factory=list)
    temperature: float | None = None
    seconds: float = 0.0
    level: list[str] = field(default_factory=list)  # the level watch's channels
    diagnoser_kind: str = ""  # as TrainConfig.diagnoser, once one is trained

    def format(self) -> str:
        lines = [f"features: {len(self.feature_names)} at {self.rate_hz:g} Hz "
                 f"({', '.join(self.feature_names[:4])}{', ...' if len(self.feature_names) > 4 else ''})",
                 "%-16s %7s %8s %9s %7s %8s  %s" % ("skill", "nominal", "samples", "anomalous",
                                                   "states", "fit s", "thresholds")]
        for s in self.skills:
            shown = ", ".join(f"{k} {v:.3g}" for k, v in s.thresholds.items())
            lines.append("%-16s %7d %8d %9d %7s %8.1f  %s" % (
                s.skill, s.nominal, s.samples, s.anomalous,
                "-" if s.active_states is None else s.active_states, s.fit_seconds, shown))
        lines.append(f"level watch: {', '.join(self.level)}" if self.level
                     else "level watch: none")
        for skill, why in self.skipped_skills:
            lines.append(f"skipped skill {skill}: {why}")
        if self.skipped_trials:
            lines.append(f"skipped {len(self.skipped_trials)} executions: "
                         + "; ".join(f"{t} ({w})" for t, w in self.skipped_trials[:5])
                         + (" ..." if len(self.skipped_trials) > 5 else ""))
        if self.diagnoser_classes:
            counts = ", ".join(f"{c} {n}" for c, n in self.diagnoser_classes.items())
            kind = {"hmm": "HMM per class", "features": "window-feature ensemble"}.get(
                self.diagnoser_kind)
            lines.append((f"diagnoser: {kind} on +-window windows: " if kind
                          else "diagnoser windows: ") + counts
                         + (f"; temperature {self.temperature:.3g}" if self.temperature else ""))
        if self.diagnoser_note:
            lines.append(f"diagnoser: {self.diagnoser_note}")
        if self.skipped_windows:
            lines.append(f"skipped {len(self.skipped_windows)} anomaly windows (too close to an "
                         f"execution's start or end)")
        lines.append(f"models: {self.out} ({self.seconds:.1f} s)")
        return "\n".join(lines)


@dataclass
class _Execution:
    skill: str
    name: str
    raw: np.ndarray  # resampled raw columns (T, n_columns)
    times: np.ndarray
    anomalies: tuple[tuple[str, float], ...]  # real ones (not false_positive)
    run: str = ""  # the recorded run (dataset.recorded_run), "" if unknown


def _load(config: TrainConfig) -> tuple[dict[str, list[_Execution]], tuple[str, ...], float,
                                        list[tuple[str, str]]]:
    """Every execution of every dataset, resampled; (by skill, columns, rate, skipped)."""
    from smach_introspection.features.resample import ResampleError, resample
    from smach_introspection.dataset import (
        FALSE_POSITIVE, Dataset, DatasetError, recorded_run)

    opened = []
    for root in config.datasets:
        try:
            opened.append(Dataset.open(root))
        except (DatasetError, OSError) as error:
            raise TrainingError(str(error)) from None
    columns = tuple(opened[0].info.features)
    for dataset in opened[1:]:
        if tuple(dataset.info.features) != columns:
            raise TrainingError(f"{dataset.root}: its columns differ from those of "
                                f"{opened[0].root}; train datasets of one robot together")
    rates = {float(d.info.rate_hz) for d in opened}
    if config.rate_hz is None and len(rates) > 1:
        raise TrainingError(f"the datasets have different rates {sorted(rates)} Hz: give --rate")
    rate = float(config.rate_hz) if config.rate_hz is not None else rates.pop()
    by_skill: dict[str, list[_Execution]] = {}
    skipped: list[tuple[str, str]] = []
    for dataset in opened:
        for skill in dataset.skills():
            if config.skills is not None and skill not in config.skills:
                continue
            for trial in dataset.trials(skill):
                name = f"{dataset.root.name}/{skill}/{trial.name}"
                try:
                    grid = resample(trial.times, trial.values, rate)
                except ResampleError as error:
                    skipped.append((name, str(error)))
                    continue
                if len(grid.times) < MIN_SAMPLES:
                    skipped.append((name, f"{len(grid.times)} samples at {rate:g} Hz"))
                    continue
                real = tuple((a.label, a.time) for a in trial.anomalies if a.label != FALSE_POSITIVE)
                by_skill.setdefault(skill, []).append(
                    _Execution(skill, name, grid.values, grid.times, real,
                               recorded_run(trial.name)))
    if config.skills is not None:
        missing = sorted(set(config.skills) - set(by_skill))
        if missing:
            raise TrainingError(f"no executions of skills {missing} in the datasets")
    if not by_skill:
        raise TrainingError("the datasets hold no executions: "
                            + ", ".join(str(d.root) for d in opened))
    return by_skill, columns, rate, skipped


def train(config: TrainConfig) -> tuple[Any, TrainReport]:
    """Fit and save the bundle; returns (IntrospectionBundle, TrainReport)."""
    from smach_introspection.features.channel_sets import ChannelSetError, level_channels
    from smach_introspection.features.extract import FeatureError, extractor_for
    from smach_introspection.features.feature_pipeline import FeaturePipeline
    from smach_introspection.features.scaling import Standardizer
    from smach_introspection.models.config import load_model_config

    from .classifiers import FeatureDiagnoser, HMMDiagnoser
    from .introspector import LevelWatch, SkillIntrospector
    from .model_store import IntrospectionBundle, save_bundle
    from .windows import WindowSpec

    started = time.monotonic()
    try:
        family = load_model_config(config.model_config)
        estimator = family.make(config.model, **config.overrides)
        level_estimator = family.make(config.level_model)
        level_estimator.set_params(**{k: v for k, v in config.overrides.items()
                                      if k in level_estimator.get_params()})
    except ValueError as error:
        raise TrainingError(str(error)) from None
    except KeyError as error:
        raise TrainingError(str(error.args[0]) if error.args else str(error)) from None
    except TypeError as error:
        raise TrainingError(f"--set: {error}") from None
    validate = getattr(estimator, "_validate", None)
    if validate is not None:
        try:
            validate()
        except (ValueError, TypeError) as error:
            raise TrainingError(f"model {config.model!r}: invalid parameters ({error}); check "
                                f"--set {config.overrides}") from None
    by_skill, columns, rate, skipped = _load(config)
    nominal = {s: [e for e in items if not e.anomalies] for s, items in by_skill.items()}
    all_nominal = [e.raw for items in nominal.values() for e in items]
    if not all_nominal:
        raise TrainingError("no nominal executions in the datasets: the models and the scaler "
                            "are fitted on nominal data only")
    try:
        pipeline = FeaturePipeline(extractor_for(columns), config.channels, Standardizer(), rate)
        pipeline.fit(all_nominal)
    except (ChannelSetError, FeatureError) as error:
        raise TrainingError(str(error)) from None
    try:
        watched = level_channels(config.level, pipeline.feature_names)
    except ChannelSetError as error:
        raise TrainingError(f"--level: {error}") from None
    params = config.detector_params()
    level = LevelWatch(watched, level_estimator, detector_params=params) if watched else None
    report = TrainReport(Path(config.out), rate, pipeline.feature_names, skipped_trials=skipped,
                         level=[pipeline.feature_names[i] for i in watched])
    introspectors = {}
    for index, (skill, items) in enumerate(sorted(by_skill.items())):
        anomalous = len(items) - len(nominal[skill])
        if not nominal[skill]:
            report.skipped_skills.append((skill, f"no nominal executions ({anomalous} anomalous)"))
            continue
        sequences = [pipeline.transform(e.raw) for e in nominal[skill]]
        if len(sequences) < 2 and config.calibration_folds >= 2:
            LOG.warning("skill %s: one nominal execution, thresholds from its training trace",
                        skill)
        t0 = time.monotonic()
        intro = SkillIntrospector(estimator, {d: dict(params) for d in config.detectors},
                                  calibration_folds=config.calibration_folds, n_jobs=config.jobs,
                                  random_state=config.seed * 1000 + index, level=level)
        runs = [e.run for e in nominal[skill]]
        try:
            intro.fit(sequences, groups=runs if all(runs) else None)
        except (ValueError, TypeError) as error:
            hint = f" (check the --set values {config.overrides})" if config.overrides else ""
            raise TrainingError(f"skill {skill}: the model cannot be fitted: {error}{hint}") from None
        introspectors[skill] = intro
        report.skills.append(SkillSummary(
            skill, len(sequences), int(sum(len(s) for s in sequences)), anomalous,
            getattr(intro.model_, "n_active_states_", None),
            _thresholds(intro), time.monotonic() - t0))
        LOG.info("skill %s: fitted on %d executions in %.1f s", skill, len(sequences),
                 time.monotonic() - t0)
    if not introspectors:
        raise TrainingError("no skill has nominal executions")
    diagnoser, spec = None, WindowSpec.symmetric(config.window, rate)  # the bundle's window_spec
    windows, labels = [], []
    for skill, items in sorted(by_skill.items()):
        for e in items:
            if not e.anomalies:
                continue
            features = pipeline.features(e.raw)  # unscaled: see IntrospectionBundle.diagnosis_window
            for label, when in e.anomalies:
                cut = spec.cut(e.times, features, when)
                if cut.skipped:
                    report.skipped_windows.append((e.name, label, when, cut.reason))
                    continue
                windows.append(cut.values)
                labels.append(label)
    classes = sorted(set(labels))
    report.diagnoser_classes = {c: labels.count(c) for c in classes}
    if len(classes) >= 2:
        diagnoser = (HMMDiagnoser(estimator=estimator, random_state=config.seed)
                     if config.diagnoser == "hmm" else
                     FeatureDiagnoser("ensemble", channel_names=list(pipeline.feature_names),
                                      random_state=config.seed))
        try:
            diagnoser.fit(windows, np.asarray(labels, dtype=str))
        except (ValueError, TypeError) as error:
            raise TrainingError(f"diagnoser: {error}") from None
        report.diagnoser_kind = config.diagnoser
        if config.diagnoser == "hmm":
            report.temperature = float(diagnoser.temperature_)
    else:
        report.diagnoser_note = (f"not trained: it needs windows of at least 2 anomaly classes, "
                                 f"found {classes or 'none'}"
                                 + (f" ({len(report.skipped_windows)} skipped)"
                                    if report.skipped_windows else ""))
    metadata = {
        "datasets": [str(Path(d).resolve()) for d in config.datasets], "model": config.model,
        "overrides": dict(config.overrides), "channels": config.channels,
        "detectors": list(config.detectors), "calibration_folds": config.calibration_folds,
        "level": ({"channels": report.level, "model": config.level_model}
                  if level is not None else None),
        "seed": config.seed,
        "skills": {s.skill: {"nominal": s.nominal, "samples": s.samples,
                             "anomalous": s.anomalous} for s in report.skills},
        "diagnoser": config.diagnoser if diagnoser is not None else None,
        "diagnoser_windows": report.diagnoser_classes,
    }
    bundle = IntrospectionBundle(pipeline, introspectors, diagnoser,
                                 config.window if diagnoser is not None else None, metadata)
    save_bundle(bundle, config.out)
    report.seconds = time.monotonic() - started
    return bundle, report


def _thresholds(intro: Any) -> dict[str, float]:
    """One number per detector for the summary (the loglik one: at the last sample)."""
    out = {}
    for name, detector in intro.detectors_.items():
        if hasattr(detector, "threshold_"):
            out[name] = float(detector.threshold_)
        elif hasattr(detector, "default_"):
            out[name] = float(detector.default_)
        elif hasattr(detector, "mean_"):
            out[name] = float(detector.threshold_at(len(detector.mean_) - 1))
    if getattr(intro, "level_", None) is not None:
        out.update({f"level.{k}": v for k, v in _thresholds(intro.level_).items()})
    return out


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["n_iter=50", "kappa=10"]`` -> {"n_iter": 50, "kappa": 10.0} (values as YAML)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise TrainingError(f"--set needs KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as error:
            raise TrainingError(f"--set {item!r}: not a value ({error})") from None
    return out


def run_cli(args: Any) -> int:
    """The ``train`` subcommand (arguments as cli/models.py declares them)."""
    import sys

    from smach_introspection.features.scaling import FeatureFileError

    from .model_store import BundleError

    prog = "smach-introspection train"
    try:
        config = TrainConfig(
            datasets=tuple(Path(d) for d in args.dataset), out=Path(args.out), model=args.model,
            overrides=parse_overrides(args.set), model_config=Path(args.config) if args.config else None,
            rate_hz=args.rate, window=args.window, channels=args.channels,
            skills=tuple(s.strip() for s in args.skills.split(",") if s.strip()) if args.skills else None,
            detectors=tuple(d.strip() for d in args.detectors.split(",") if d.strip()),
            level=args.level, level_model=args.level_model, diagnoser=args.diagnoser,
            calibration_folds=args.calibration_folds, seed=args.seed, jobs=args.jobs,
            false_alarm=args.false_alarm)
        _, report = train(config)
    except (TrainingError, BundleError, FeatureFileError, FileNotFoundError) as error:
        print(f"{prog}: {error}", file=sys.stderr)
        return 2
    print(report.format())
    return 0
