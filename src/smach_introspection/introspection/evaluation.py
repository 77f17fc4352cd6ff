"""Offline evaluation of identification and detection on a dataset in the layout of
docs/dataset-format.md, with the protocol the ``evaluate`` command states in its help.

The data arrive as ``SkillData``: per skill, the feature matrices of its nominal and
anomalous executions (see ``load_skill_data``). Every split is over executions; models,
scalers and thresholds only ever see the training nominal executions of a fold. When the
trial names tell which recorded run an execution comes from (``record`` names them
``run<i>_seed<s>_<skill><k>``), the folds are over runs instead: every execution of a run,
nominal or anomalous, of any skill, is in the same fold, so a test execution comes from a
seed (a cell, objects, noise, tempo) no model of its fold was trained on.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field, fields
from typing import Any, Callable, Iterable, Mapping

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone
from sklearn.model_selection import KFold

from smach_introspection.models.base import HMMBase
from smach_introspection.dataset import recorded_run

from .identification import (IdentificationResult, SkillIdentifier, score_identification,
                             summarise)
from .introspector import LEVEL, LevelWatch, SkillIntrospector
from .scoring import DetectionOutcome, score_execution, tally

LOG = logging.getLogger(__name__)


@dataclass
class Execution:
    times: np.ndarray
    features: np.ndarray
    anomaly_times: tuple[float, ...] = ()
    labels: tuple[str, ...] = ()
    name: str = ""

    @property
    def run(self) -> str:
        """The recorded run this execution belongs to ("" if its name does not say)."""
        return recorded_run(self.name)


@dataclass
class SkillData:
    skill: str
    nominal: list[Execution] = field(default_factory=list)
    anomalous: list[Execution] = field(default_factory=list)


def _folds(n: int, k: int, seed: int) -> list[np.ndarray]:
    """Test indices of each of min(k, n) folds (all in one fold if n < 2)."""
    if n < 2:
        return [np.arange(n)] * max(1, k)
    return [test for _, test in KFold(min(k, n), shuffle=True, random_state=seed).split(
        np.arange(n))]


def _run_folds(data: dict[str, "SkillData"], k: int, seed: int) -> dict[str, int] | None:
    """Fold of each recorded run (shuffled, then dealt round robin into k folds), or None
    unless every execution names its run and there are at least k runs."""
    executions = [e for item in data.values() for e in (*item.nominal, *item.anomalous)]
    runs = sorted({e.run for e in executions})
    if not executions or "" in runs or len(runs) < max(k, 2):
        return None
    order = np.random.default_rng(seed).permutation(len(runs))
    return {runs[i]: position % k for position, i in enumerate(order)}


def _split(executions: list["Execution"], fold_of_run: dict[str, int], k: int
           ) -> list[np.ndarray]:
    return [np.array([i for i, e in enumerate(executions) if fold_of_run[e.run] == f],
                     dtype=int) for f in range(k)]


@dataclass(frozen=True)
class DetectionRates:
    """One detection method's counts and rates over a set of held-out executions (the
    protocol of :mod:`.scoring`)."""
    tp: int
    fp: int
    tn: int
    fn: int
    precision: float
    recall: float
    f1: float
    accuracy: float
    mean_detection_delay: float | None   # s from an anomaly to the first flag in tolerance
    nominal_executions: int
    anomalous_executions: int
    nominal_flagged_rate: float          # share of the nominal executions with any flag

    @classmethod
    def from_summary(cls, summary: Mapping[str, Any]) -> "DetectionRates":
        """The rates of a :meth:`.scoring.DetectionTally.summary`."""
        return cls(**{f.name: summary[f.name] for f in fields(DetectionRates)})

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(DetectionRates)}


@dataclass(frozen=True)
class LabelRecall:
    """How many anomalous executions had a label, and the share of them detected."""
    executions: int
    recall: float


@dataclass(frozen=True)
class DetectionScores(DetectionRates):
    """One detection method over every skill, with the rates per skill and the recall
    per anomaly label; :meth:`to_dict` is its entry in the ``evaluate`` JSON."""
    per_skill: dict[str, DetectionRates]
    recall_per_label: dict[str, LabelRecall]

    @classmethod
    def of(cls, outcomes: Iterable[DetectionOutcome]) -> "DetectionScores":
        """The scores of the outcomes of every held-out execution (by :func:`.scoring.tally`)."""
        summary = tally(outcomes)
        return cls(**DetectionRates.from_summary(summary).to_dict(),
                   per_skill={s: DetectionRates.from_summary(r)
                              for s, r in summary["per_skill"].items()},
                   recall_per_label={label: LabelRecall(**r)
                                     for label, r in summary["recall_per_label"].items()})

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(),
                "per_skill": {s: r.to_dict() for s, r in self.per_skill.items()},
                "recall_per_label": {label: {"executions": r.executions, "recall": r.recall}
                                     for label, r in self.recall_per_label.items()}}


def detection_methods(level: bool) -> list[str]:
    """Every detector, and with a level watch ``level`` and each detector combined with
    it (``"gradient+level"``): what ``--method all`` measures."""
    from .detectors import DETECTORS

    methods = sorted(DETECTORS)
    return methods + ([LEVEL] + [f"{m}+{LEVEL}" for m in methods] if level else [])


def evaluate_detection(data: dict[str, SkillData], estimator: HMMBase,
                       methods: list[str], folds: int = 3, seed: int = 0,
                       tolerance: float = 1.0, calibration_folds: int = 3,
                       scaler_factory: Callable | None = None, n_jobs: int = 1,
                       keep_traces: list | None = None, level: LevelWatch | None = None,
                       detector_params: dict | None = None) -> dict[str, DetectionScores]:
    """Per skill, k-fold over its nominal and its anomalous executions; one result per
    detection method (all methods share the fitted models of a fold). A method
    ``"a+b"`` flags a sample when detector a or b does (each calibrated on its own).
    With a ``level`` watch, ``level.<name>`` names one of its detectors and ``level``
    all of them (``"gradient+level"``: the main gradient or any level detector).
    ``keep_traces`` (a list) receives a ``HeldOutTrace`` per held-out execution;
    ``detector_params`` are keyword arguments of every main detector (the level
    watch's are its own ``detector_params``).

    Folds over runs share one scaler per fold, fitted on the training runs' nominal
    executions of every skill, as ``train`` fits one for all skills: a channel that a
    skill keeps constant (an open, empty hand) is then not blown up to unit variance.
    Folds over executions differ per skill, and so does their scaler."""
    if level is None and any(_is_level(p) for m in methods for p in m.split("+")):
        raise ValueError("level detectors asked for without a level watch")
    jobs = []
    by_run = _run_folds(data, folds, seed)
    shared = {}
    if by_run is not None:
        for f in range(folds):
            training = [e.features for item in data.values() for e in item.nominal
                        if by_run[e.run] != f]
            if training:
                shared[f] = _fit_scaler(scaler_factory, training)
    for skill, item in data.items():
        if len(item.nominal) < 2:
            LOG.warning("skill %s: %d nominal executions, skipped (need 2)", skill,
                        len(item.nominal))
            continue
        if by_run is not None:
            nominal_folds = _split(item.nominal, by_run, folds)
            anomalous_folds = _split(item.anomalous, by_run, folds)
        else:
            nominal_folds = _folds(len(item.nominal), folds, seed)
            anomalous_folds = _folds(len(item.anomalous), len(nominal_folds), seed)
        for f, test in enumerate(nominal_folds):
            train = [e for i, e in enumerate(item.nominal) if i not in set(test.tolist())]
            if len(train) < 2:
                LOG.warning("skill %s, fold %d: %d training executions, fold skipped", skill, f,
                            len(train))
                continue
            held = [item.nominal[i] for i in test]
            anomalous = ([item.anomalous[i] for i in anomalous_folds[f]]
                         if f < len(anomalous_folds) else [])
            scaler = shared.get(f) or _fit_scaler(scaler_factory, [e.features for e in train])
            jobs.append((skill, train, held, anomalous, seed * 1000 + f, scaler))
    results = Parallel(n_jobs=n_jobs)(
        delayed(_detect_fold)(skill, train, held, anomalous, estimator, methods, tolerance,
                              calibration_folds, scaler, fold_seed, level, detector_params)
        for skill, train, held, anomalous, fold_seed, scaler in jobs)
    out = {method: DetectionScores.of(o for fold, _ in results for o in fold[method])
           for method in methods}
    if keep_traces is not None:
        keep_traces.extend(t for _, traces in results for t in traces)
    return out


@dataclass
class HeldOutTrace:
    """What a fold's monitor did on one held-out execution (for plots and ROC)."""
    skill: str
    execution: Execution
    loglik: np.ndarray
    zscore: np.ndarray          # (mu(t) - L_t) / sigma(t) of the loglik detector
    flags: dict[str, np.ndarray]
    thresholds: dict[str, np.ndarray]


def _is_level(component: str) -> bool:
    return component == LEVEL or component.startswith(LEVEL + ".")


def _detect_fold(skill, train, held, anomalous, estimator, methods, tolerance,
                 calibration_folds, scaler, seed, level=None, detector_params=None):
    from .detectors import LogLikelihoodThreshold, Trace

    components = list(dict.fromkeys(part for m in methods for part in m.split("+")))
    main = [c for c in components if not _is_level(c)] or ["gradient"]
    intro = SkillIntrospector(estimator, {m: dict(detector_params or {}) for m in main},
                              calibration_folds=calibration_folds, random_state=seed,
                              level=level)
    runs = [e.run for e in train]
    intro.fit([scaler(e.features) for e in train], groups=runs if all(runs) else None)
    reference = LogLikelihoodThreshold(c=0.0).fit(intro.calibration_traces_)
    outcomes, traces = {m: [] for m in methods}, []
    for execution in held + anomalous:
        features = scaler(execution.features)
        trace = Trace.of(intro.model_, features)
        flags = {m: d.flags(trace) for m, d in intro.detectors_.items()}
        if level is not None:   # a skill the watch does not follow: it never flags
            level_flags = intro.level_flags(features) or {
                f"{LEVEL}.{d}": np.zeros(len(features), dtype=bool) for d in level.detectors}
            flags.update(level_flags)
            flags[LEVEL] = np.logical_or.reduce(list(level_flags.values()))
        for m in methods:
            if m not in flags:
                flags[m] = np.logical_or.reduce([flags[part] for part in m.split("+")])
        index = np.arange(len(trace.loglik))
        mean = np.array([reference.threshold_at(i) for i in index])     # c = 0: mu(t)
        sigma = np.concatenate([reference.std_, np.full(max(0, len(index) - len(reference.std_)),
                                                         reference.std_[-1])])[:len(index)]
        thresholds = {}
        for m, detector in intro.detectors_.items():
            run = detector.start()
            thresholds[m] = np.array([
                run.update(trace.loglik[t], trace.increment[t], int(trace.state[t]),
                           trace.state[t] >= 0)[2] for t in index])
        traces.append(HeldOutTrace(skill, execution, trace.loglik, (mean - trace.loglik) / sigma,
                                   flags, thresholds))
        for m in methods:
            outcomes[m].append(score_execution(skill, execution.times, flags[m],
                                               execution.anomaly_times, tolerance,
                                               execution.labels))
    return outcomes, traces


@dataclass(frozen=True)
class IdentificationRates:
    """One identification method over a set of held-out executions: the share identified
    right at their end and per sample, and the mean reaction time."""
    executions: int
    accuracy: float
    sample_accuracy: float
    reaction_percent: float   # % of an execution's duration before it is right for good

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(IdentificationRates)}


@dataclass(frozen=True)
class IdentificationScores(IdentificationRates):
    """One identification method over every skill, with the rates per skill and the
    confusion (true skill -> identified, ``"None"``: no model ready -> count);
    :meth:`to_dict` is its entry in the ``evaluate`` JSON."""
    per_skill: dict[str, IdentificationRates]
    confusion: dict[str, dict[str, int]]

    @classmethod
    def of(cls, results: list[IdentificationResult]) -> "IdentificationScores":
        """The scores of the held-out executions' results (by :func:`.identification.summarise`)."""
        summary = summarise(results)
        rates = [f.name for f in fields(IdentificationRates)]
        return cls(**{k: summary[k] for k in rates},
                   per_skill={s: IdentificationRates(**{k: r[k] for k in rates})
                              for s, r in summary["per_skill"].items()},
                   confusion=summary["confusion"])

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(),
                "per_skill": {s: r.to_dict() for s, r in self.per_skill.items()},
                "confusion": {s: dict(row) for s, row in self.confusion.items()}}


def evaluate_identification(data: dict[str, SkillData], estimator: HMMBase,
                            methods: tuple[str, ...] = ("loglik", "gradient"), folds: int = 3,
                            seed: int = 0, scaler_factory: Callable | None = None,
                            n_jobs: int = 1, smoothing: float = 0.0
                            ) -> dict[str, IdentificationScores]:
    """k-fold over every skill's nominal executions: fit all skill models on the training
    folds (one scaler for all skills), identify each held-out execution."""
    skills = [s for s, item in data.items() if len(item.nominal) >= 2]
    by_run = _run_folds({s: data[s] for s in skills}, folds, seed)
    if by_run is not None:
        split = {s: _split(data[s].nominal, by_run, folds) for s in skills}
    else:
        split = {s: _folds(len(data[s].nominal), folds, seed) for s in skills}
    n_folds = min(len(v) for v in split.values())
    results = Parallel(n_jobs=n_jobs)(
        delayed(_identify_fold)(data, skills, split, f, estimator, methods, scaler_factory,
                                seed * 1000 + f, smoothing)
        for f in range(n_folds))
    return {m: IdentificationScores.of([r for fold in results for r in fold[m]])
            for m in methods}


def _identify_fold(data, skills, split, fold, estimator, methods, scaler_factory, seed,
                   smoothing=0.0):
    held = {s: set(split[s][fold].tolist()) for s in skills}
    train = {s: [e for i, e in enumerate(data[s].nominal) if i not in held[s]] for s in skills}
    scaler = _fit_scaler(scaler_factory, [e.features for s in skills for e in train[s]])
    models = {}
    for s in skills:
        model = clone(estimator)
        if "random_state" in model.get_params():
            model.set_params(random_state=seed)
        models[s] = model.fit([scaler(e.features) for e in train[s]])
    out = {}
    for method in methods:
        identifier = SkillIdentifier(models, method, smoothing if method == "gradient" else 0.0)
        out[method] = [
            score_identification(s, identifier.identify(scaler(data[s].nominal[i].features)))
            for s in skills for i in split[s][fold]]
    return out


def _fit_scaler(factory: Callable | None, sequences: list[np.ndarray]):
    """A fitted ``transform`` function (z-score over the sequences by default)."""
    if factory is not None:
        return factory(sequences)
    data = np.concatenate(sequences)
    mean, std = data.mean(axis=0), data.std(axis=0)
    std[std == 0] = 1.0
    return lambda x: (x - mean) / std


def load_skill_data(roots, rate_hz: float | None = None, channels: str = "all",
                    skills: list[str] | None = None) -> tuple[dict[str, SkillData], list[str]]:
    """Every trial of the datasets ``roots`` (docs/dataset-format.md; several folders of the
    same robot and columns add up) as features: the book's vector when the columns are
    the raw channels, the columns themselves otherwise; resampled to ``rate_hz`` if
    given; restricted to the channel set ``channels``. ``false_positive`` labels count
    as nominal. Returns the data and the feature names."""
    from smach_introspection.features.channel_sets import resolve_channels
    from smach_introspection.features.extract import extractor_for, trial_features
    from smach_introspection.dataset import Dataset

    data: dict[str, SkillData] = {}
    columns, names = None, None
    for root in ([roots] if isinstance(roots, (str, bytes)) or hasattr(roots, "is_dir")
                 else roots):
        dataset = Dataset.open(root)
        if columns is None:
            columns = tuple(dataset.info.features)
            extractor = extractor_for(columns)
            selected = resolve_channels(channels, extractor.feature_names)
            names = [extractor.feature_names[i] for i in selected]
        elif tuple(dataset.info.features) != columns:
            raise ValueError(f"{root}: its columns differ from the first dataset's")
        for skill in dataset.skills():
            if skills and skill not in skills:
                continue
            item = data.setdefault(skill, SkillData(skill))
            for trial in dataset.trials(skill):
                times, features = trial_features(trial, dataset.info, extractor, rate_hz)
                real = [a for a in trial.anomalies if a.label != "false_positive"]
                execution = Execution(times, features[:, selected], tuple(a.time for a in real),
                                      tuple(a.label for a in real), trial.name)
                (item.anomalous if real else item.nominal).append(execution)
    if skills:
        missing = sorted(set(skills) - set(data))
        if missing:
            raise ValueError(f"no trials of skills {missing} (found: {sorted(data)})")
    return data, names or []


def diagnosis_windows(data: dict[str, SkillData], window: float, length: int | None = None,
                      after: float | None = None, partial: str = "skip"
                      ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, list[tuple]]:
    """One window of features, ``window`` s before and ``after`` (default: ``window``) s
    after every labelled anomaly time of every anomalous execution. Too close to the
    start or the end of the execution, ``partial="skip"`` skips the window, with the
    reason (book 5.4), ``"pad"`` repeats the edge sample (as the live diagnosis node
    does: it must answer every flag). Returns (windows, labels, execution ids, skipped)."""
    after = window if after is None else after
    from .windows import WindowSpec, cut_window

    X, y, groups, skipped = [], [], [], []
    for skill, item in data.items():
        for execution in item.anomalous:
            rate = (len(execution.times) - 1) / max(execution.times[-1] - execution.times[0],
                                                    1e-9)
            spec = WindowSpec(window, after, rate)
            size = length or spec.length
            for when, label in zip(execution.anomaly_times, execution.labels):
                cut = cut_window(execution.times, execution.features, when, window, after,
                                 length=size, partial=partial)
                if cut.skipped:
                    skipped.append((skill, execution.name, label, when, cut.reason))
                    continue
                X.append(cut.values)
                y.append(label)
                groups.append(f"{skill}/{execution.name}")
    return X, np.asarray(y, dtype=str), np.asarray(groups, dtype=str), skipped


@dataclass(frozen=True)
class DiagnosisResult:
    """A cross-validated diagnoser on the anomaly windows of a dataset; ``confusion[i][j]``
    counts windows of ``classes[i]`` diagnosed as ``classes[j]``. :meth:`to_dict` is the
    ``results`` of ``evaluate diagnosis``'s JSON."""
    method: str
    windows: int
    #: the windows left out: (skill, execution, label, anomaly time, reason)
    skipped: tuple[tuple[str, str, str, float, str], ...]
    accuracy: float
    macro_f1: float
    log_loss: float
    classes: tuple[str, ...]
    confusion: tuple[tuple[int, ...], ...]
    trained_per_fold: tuple[int, ...]   # real training windows of each fold
    class_counts: dict[str, int]        # windows per class

    def to_dict(self) -> dict[str, Any]:
        return {"method": self.method, "windows": self.windows,
                "skipped": [list(s) for s in self.skipped],
                "accuracy": self.accuracy, "macro_f1": self.macro_f1,
                "log_loss": self.log_loss, "classes": list(self.classes),
                "confusion": [list(row) for row in self.confusion],
                "trained_per_fold": list(self.trained_per_fold),
                "class_counts": dict(self.class_counts)}


def evaluate_diagnosis_windows(data: dict[str, SkillData], method: str, window: float = 0.2,
                               folds: int = 5, seed: int = 0,
                               augment_min_count: int | None = None,
                               method_params: dict | None = None,
                               after: float | None = None,
                               channel_names: list[str] | None = None,
                               partial: str = "skip", train_fraction: float = 1.0
                               ) -> DiagnosisResult:
    """Stratified k-fold over the anomaly windows (augmentation inside training folds).
    ``channel_names`` (the features' names) go to a window-feature diagnoser, which
    needs them for its contact features; ``train_fraction`` as in
    :func:`cross_validation.cross_validate_diagnosis`."""
    from .cross_validation import cross_validate_diagnosis

    if channel_names is not None and method not in ("hmm", "knn_dtw"):
        method_params = {"channel_names": list(channel_names), **dict(method_params or {})}
    X, y, groups, skipped = diagnosis_windows(data, window, after=after, partial=partial)
    if len(set(y)) < 2:
        raise ValueError(f"diagnosis needs windows of at least 2 anomaly classes, found "
                         f"{sorted(set(y))} ({len(skipped)} skipped)")
    report = cross_validate_diagnosis(X, y, method, folds, seed,
                                      augment_min_count=augment_min_count,
                                      method_params=method_params, train_fraction=train_fraction)
    return DiagnosisResult(
        method=method, windows=len(X), skipped=tuple(tuple(s) for s in skipped),
        accuracy=report.accuracy, macro_f1=report.macro_f1, log_loss=report.log_loss,
        classes=tuple(report.classes.tolist()),
        confusion=tuple(tuple(row) for row in report.confusion.tolist()),
        trained_per_fold=tuple(report.trained_per_fold),
        class_counts={c: int((y == c).sum()) for c in report.classes})
