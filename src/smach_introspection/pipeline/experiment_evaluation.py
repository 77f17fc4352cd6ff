"""The measuring phases of a task's experiment: identification, detection and
diagnosis (the protocols of ``smach-introspection evaluate``, folds over recorded runs)
and the online path's timing. Each writes its JSON and figures into its phase folder."""
from __future__ import annotations

import json
import logging
from typing import TYPE_CHECKING, Any

import numpy as np

from smach_introspection.storage import atomic_write

from .experiment_config import ExperimentConfig
from .experiment import datasets
from .phases import PhaseContext

if TYPE_CHECKING:
    from smach_introspection.introspection.evaluation import DetectionRates

LOG = logging.getLogger(__name__)
#: the level watch's model family (as ``train``'s default)
LEVEL_FAMILY = "shdp"
#: how many anomalous executions the signal figure shows
SIGNAL_EXAMPLES = 4


def _estimator(models_config, family: str, overrides: dict[str, Any]):
    """A fresh estimator of ``family`` with the overrides it has a parameter for."""
    params = models_config.make(family).get_params()
    return models_config.make(family, **{k: v for k, v in overrides.items() if k in params})


def _save_json(ctx: PhaseContext, name: str, data: Any) -> None:
    atomic_write(ctx.folder / name, json.dumps(data, indent=1, default=_plain) + "\n")


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def identification(ctx: PhaseContext, config: ExperimentConfig) -> dict[str, Any]:
    from smach_introspection.introspection.evaluation import evaluate_identification, load_skill_data
    from smach_introspection.models.config import load_model_config

    e, t = config.evaluate, config.train
    models = load_model_config()
    data, _ = load_skill_data(datasets(ctx, "nominal", "anomalous"), None, t.channels)
    out = {}
    for family in e.identification_models:
        result = evaluate_identification(data, _estimator(models, family, t.set),
                                         ("loglik", "gradient"), e.folds, e.seed,
                                         n_jobs=config.jobs)
        out[family] = {m: {"executions": r.executions, "accuracy": r.accuracy,
                           "sample_accuracy": r.sample_accuracy,
                           "reaction_percent": r.reaction_percent, "confusion": r.confusion}
                       for m, r in result.items()}
    _save_json(ctx, "identification.json", out)
    return out


def detection(ctx: PhaseContext, config: ExperimentConfig) -> dict[str, Any]:
    from smach_introspection.features.channel_sets import level_channels
    from smach_introspection.introspection import plots
    from smach_introspection.introspection.evaluation import (
        detection_methods,
        evaluate_detection,
        load_skill_data,
    )
    from smach_introspection.introspection.introspector import LevelWatch
    from smach_introspection.models.config import load_model_config

    e, t = config.evaluate, config.train
    models = load_model_config()
    data, names = load_skill_data(datasets(ctx, "nominal", "anomalous"), None, t.channels)
    watched = level_channels("auto", names)
    params = {} if t.false_alarm is None else {"false_alarm": t.false_alarm}
    level = (LevelWatch(watched, _estimator(models, LEVEL_FAMILY, t.set), detector_params=params)
             if watched else None)
    methods = detection_methods(level is not None)
    if e.detection_headline not in methods:
        raise ValueError(f"evaluate.detection_headline {e.detection_headline!r} is not one of "
                         f"{', '.join(methods)}")
    out, traces = {}, []
    for i, family in enumerate(e.detection_models):
        kept = traces if i == 0 else None
        result = evaluate_detection(data, _estimator(models, family, t.set), methods, e.folds,
                                    e.seed, e.tolerance, n_jobs=config.jobs, keep_traces=kept,
                                    level=level, detector_params=params)
        out[family] = result
    _save_json(ctx, "detection.json",
               {f: {m: r.to_dict() for m, r in result.items()} for f, result in out.items()})
    figures = []
    headline = e.detection_headline
    for skill in sorted({trace.skill for trace in traces}):
        figures.append(plots.plot_loglik(traces, "gradient", ctx.folder / f"loglik_{skill}.png",
                                         skill).name)
    figures.append(plots.plot_roc(plots.roc_over_c(traces, e.tolerance),
                                  ctx.folder / "roc_loglik_c.png").name)
    figures.append(plots.plot_signals(traces, headline, names, ctx.folder / "signals.png",
                                      SIGNAL_EXAMPLES).name)
    family = e.detection_models[0]
    best = out[family][headline]
    return {"family": family, "headline": headline, "figures": figures,
            "results": {f: {m: _rates(r) for m, r in result.items()} for f, result in out.items()},
            "per_skill": {s: _rates(r) for s, r in best.per_skill.items()},
            "recall_per_label": best.to_dict()["recall_per_label"]}


def _rates(r: DetectionRates) -> dict[str, Any]:
    """The rates the report shows (without the execution counts)."""
    return {"tp": r.tp, "fp": r.fp, "tn": r.tn, "fn": r.fn, "precision": r.precision,
            "recall": r.recall, "f1": r.f1, "accuracy": r.accuracy,
            "mean_detection_delay": r.mean_detection_delay,
            "nominal_flagged_rate": r.nominal_flagged_rate}


def diagnosis(ctx: PhaseContext, config: ExperimentConfig) -> dict[str, Any]:
    from smach_introspection.introspection import plots
    from smach_introspection.introspection.evaluation import (
        evaluate_diagnosis_windows,
        load_skill_data,
    )
    from smach_introspection.models.config import load_model_config

    e, t = config.evaluate, config.train
    data, names = load_skill_data(datasets(ctx, "anomalous", "diagnosis_runs"), None, t.channels)
    out, figures = {}, []
    for name in e.diagnosis_methods:
        method = "ensemble" if name == "features" else name
        params = ({"estimator": _estimator(load_model_config(), t.model, t.set)} if method == "hmm"
                  else None if method == "knn_dtw" else {"contact": True})
        result = evaluate_diagnosis_windows(data, method, e.diagnosis_window, e.diagnosis_folds,
                                            e.seed, None, params, channel_names=names)
        out[name] = result
        if name == e.diagnosis_methods[0]:
            points = [evaluate_diagnosis_windows(data, method, e.diagnosis_window,
                                                 e.diagnosis_folds, e.seed, None, params,
                                                 channel_names=names, train_fraction=f)
                      for f in e.diagnosis_learning_curve]
            curve = [{"train_fraction": f, "trained_per_fold": float(np.mean(r.trained_per_fold)),
                      "accuracy": r.accuracy, "macro_f1": r.macro_f1}
                     for f, r in zip((*e.diagnosis_learning_curve, 1.0), (*points, result))]
        figures.append(plots.plot_confusion(
            result.confusion, result.classes, ctx.folder / f"confusion_{name}.png",
            f"{name}: accuracy {result.accuracy:.3f}").name)
    saved = {m: r.to_dict() for m, r in out.items()}
    _save_json(ctx, "diagnosis.json", saved)
    return {"methods": {m: {k: r[k] for k in ("method", "windows", "accuracy", "macro_f1",
                                              "classes", "confusion", "class_counts")}
                        for m, r in saved.items()},
            "skipped": len(next(iter(out.values())).skipped) if out else 0,
            "headline": e.diagnosis_methods[0], "learning_curve": curve, "figures": figures}


def timing(ctx: PhaseContext, config: ExperimentConfig) -> dict[str, Any]:
    """Replay nominal executions (the bundle's input channels) through the online path."""
    from smach_introspection.introspection.model_store import load_bundle

    from smach_introspection.dataset import Dataset
    from .online_timing import time_online_path

    bundle = load_bundle(ctx.input("models") / "bundle")
    dataset = Dataset.open(datasets(ctx, "nominal")[0])
    columns = [dataset.info.features.index(c) for c in bundle.pipeline.input_channels]
    executions = []
    for skill in sorted(set(dataset.skills()) & set(bundle.introspectors)):
        for trial in dataset.trials(skill, "nominal"):
            executions.append((skill, trial.values[:, columns]))
    rng = np.random.default_rng(0)
    chosen = sorted(rng.choice(len(executions), min(config.timing.executions, len(executions)),
                               replace=False))
    skill = max({s for s, _ in executions}, key=lambda s: sum(len(r) for k, r in executions if k == s))
    long_run = np.concatenate([r for s, r in executions if s == skill])
    while len(long_run) < config.timing.long_run:   # replayed again, back to back
        long_run = np.concatenate([long_run, long_run])
    result = time_online_path(bundle, [executions[i] for i in chosen],
                              (skill, long_run[:config.timing.long_run]), config.timing.repeats)
    _save_json(ctx, "timing.json", result)
    return result
