"""Subcommands of the offline models: ``record`` (datasets from the simulated task),
``evaluate`` (identification, detection, diagnosis, recovery) and ``train``."""
import sys

from .commands import PROG, arg, load_task_or_exit, subcommand, task_arg


@subcommand("record", "run a task in simulation and record every skill execution as a dataset",
            task_arg(),
            arg("--out", required=True, help="dataset folder to create or extend"),
            arg("--runs", type=int, default=1, help="number of runs, one seed each (default: 1)"),
            arg("--seed", type=int, default=0, help="seed of the first run; run i uses seed+i"),
            arg("--anomalies", default="none",
                help="none, random (every label of the task), accidental (its accidental "
                     "labels), or a comma-separated list of its labels (default: none)"),
            arg("--anomaly-rate", type=float, default=0.15,
                help="probability of an anomaly per skill execution (default: 0.15)"),
            arg("--objects", type=int, default=6, help="objects per run (default: 6)"),
            arg("--keep-after-anomaly", action="store_true",
                help="also write the executions that follow an anomaly in a run, as nominal "
                     "(by default they are left out: the cell has changed)"),
            arg("--no-nominal", action="store_true",
                help="write the anomalous executions only: more windows for the diagnoser "
                     "without piling up first-object executions for the skill models"))
def _record(args):
    from pathlib import Path

    from smach_introspection.pipeline.record import RecordConfig, parse_anomalies, record_task

    task = load_task_or_exit(args.task, "%s record" % PROG)
    if task is None:
        return 2
    try:
        kinds = task.simulation().anomalies
        config = RecordConfig(out=Path(args.out), runs=args.runs, seed=args.seed,
                              anomalies=parse_anomalies(args.anomalies, kinds), objects=args.objects,
                              anomaly_rate=args.anomaly_rate,
                              keep_after_anomaly=args.keep_after_anomaly,
                              keep_nominal=not args.no_nominal)
    except ValueError as error:
        print("%s record: %s" % (PROG, error), file=sys.stderr)
        return 2
    summaries = record_task(task, config)
    print("%4s %5s %10s %8s %9s %6s  %s" % ("run", "seed", "outcome", "nominal", "anomalous",
                                            "after", "anomalies"))
    for s in summaries:
        print("%4d %5d %10s %8d %9d %6d  %s" % (
            s.run, s.seed, s.outcome, s.trials.get("nominal", 0), s.trials.get("anomalous", 0),
            s.trials.get("after_anomaly", 0),
            ", ".join("%s@%.2fs" % (a["label"], a["time"]) for a in s.anomalies) or "-"))
    print("dataset: %s" % args.out)
    return 0


def _evaluate_recovery(args) -> int:
    from pathlib import Path

    from smach_introspection.pipeline.record import parse_anomalies
    from smach_introspection.pipeline.recovery_runs import (
        RecoveryRunConfig,
        run_recovery,
        save_summary,
    )

    prog = "%s evaluate recovery" % PROG
    if not args.models:
        print("%s: needs --models DIR (from train)" % prog, file=sys.stderr)
        return 2
    task = load_task_or_exit(args.task, prog)
    if task is None:
        return 2
    store = Path(args.store) if args.store else (
        Path(args.json).with_suffix(".store") if args.json else Path("recovery-store"))
    try:
        kinds = task.simulation().anomalies
        labels = parse_anomalies(args.anomalies, kinds, random=kinds.accidental)
        config = RecoveryRunConfig(Path(args.models), store, args.runs, args.seed, labels,
                                   args.anomaly_rate, args.objects, task=args.task)
    except ValueError as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return 2

    def progress(r):
        placed = " placed %d," % r.end["placed"] if "placed" in r.end else ""
        print("run %3d seed %5d: %-9s%s %2d recoveries, %d human requests" % (
            r.run, r.seed, r.outcome, placed, len(r.recoveries), r.human_requests), flush=True)

    from smach_introspection.introspection.model_store import BundleError
    try:
        summary = run_recovery(config, progress)
    except (BundleError, ValueError) as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return 2
    after = summary.unaided_rate_after_learning
    after_text = ("%.3f over %d runs" % (after, summary.runs_after_learning)
                  if after is not None else "no runs")
    placed = ("" if summary.placed_rate is None
              else " (objects placed %.3f)" % summary.placed_rate)
    print("completion %.3f over %d runs%s; %d human requests; after the last one: %s" % (
        summary.completion_rate, summary.runs, placed, summary.human_requests, after_text))
    if summary.unaided_after_demonstration_rate is not None:
        print("runs after the first demonstration: %d; completed with nobody asked %.3f, "
              "completed without another demonstration %.3f" % (
                  summary.runs_after_demonstration, summary.unaided_after_demonstration_rate,
                  summary.no_demonstration_after_demonstration_rate))
    if summary.obstacle_unaided_after_demonstration_rate is not None:
        print("  completed with no human request after a contact with the persistent obstacle "
              "(%s): %.3f" % (kinds.persistent, summary.obstacle_unaided_after_demonstration_rate))
    for label, counts in summary.recoveries.items():
        print("  %-28s %3d attempted, %3d succeeded" % (label, counts["attempted"], counts["succeeded"]))
    for row in summary.reverse_distribution:
        print("  reverse %-28s in %-10s %s" % (row["label"], row["behaviour"], row["probabilities"]))
    if summary.taught:
        print("  taught: %s" % ", ".join(summary.taught))
    for when, files in summary.graphs.items():
        print("  task graph %s: %s" % (when, files.get("png", files["dot"])))
    if args.json:
        save_summary(summary, args.json)
    print("store: %s" % store)
    return 0


EVALUATE_HELP = """\
Measure skill identification or anomaly detection on a dataset in the layout of
docs/dataset-format.md (the book's feature vector when the columns are raw channels,
the columns themselves otherwise).

Folds: when the trial names say which recorded run they come from (record names them
  run<i>_seed<s>_<skill><k>), k-fold over runs: every execution of a run, of any skill,
  nominal or anomalous, is tested in one fold, against models fitted on other runs
  (other seeds) only; otherwise k-fold over executions as below.

identification: k-fold over every skill's nominal executions; the models of all skills
  are fitted on the training folds (one scaler for all skills) and each held-out
  execution is identified sample by sample (cumulative log-likelihood or its gradient).
  Reports accuracy at the end of the execution, per-sample accuracy and the reaction
  time (% of the duration before the identification is right for good).
detection: per skill, k-fold over its nominal and over its anomalous executions. Models,
  scaler and thresholds come from the training nominal executions only (thresholds from
  held-out traces inside them). A held-out nominal execution with any flag is a false
  positive, else a true negative; an anomalous one is a true positive if a flag falls
  within +-tolerance s of a labelled anomaly time, else a false negative (a flag earlier
  than that also counts a false positive). false_positive labels count as nominal.
  Reports per-skill and overall tp, fp, tn, fn, precision, recall, f1, accuracy, mean
  detection delay and the share of nominal executions flagged. A level watch (--level)
  adds an order-0 model on the gripper and tactile channels: its detectors are
  level.gradient and level.end_state ("level" = either), and "all" also reports every
  detector combined with it ("gradient+level").
diagnosis: a window of features from --window s before to --after s after every
  labelled anomaly time (skipped when too close to the start or end of its execution);
  stratified k-fold over the windows; sparse classes augmented by DTW barycentres inside
  the training folds only (--augment N). Methods: hmm (one sticky HDP-VAR-HMM per class,
  argmax likelihood), a window-feature classifier of the book's Table 5.4 (bernoulli_nb,
  gaussian_nb, decision_tree, random_forest, linear_svc, logistic_regression, sgd, ridge,
  knn_dtw) or ensemble (the class-balanced soft vote of a random forest, a logistic
  regression and an RBF SVM; "features" = ensemble). Reports accuracy, macro F1 and the
  confusion matrix.
"""


@subcommand("evaluate", "measure skill identification, anomaly detection, diagnosis or recovery",
            arg("kind", choices=["identification", "detection", "diagnosis", "recovery"]),
            task_arg("recovery: "),
            arg("--dataset", action="append", metavar="DIR",
                help="dataset folder; repeat to pool folders of the same robot (all kinds "
                     "but recovery)"),
            arg("--models", metavar="DIR", help="recovery: the model bundle of train"),
            arg("--runs", type=int, default=50, help="recovery: task runs (default: 50)"),
            arg("--anomalies", default="accidental",
                help="recovery: accidental or random (the task's labels that pass by "
                     "themselves), or a comma list of its labels; its persistent one puts "
                     "its obstacle in every run (default: accidental)"),
            arg("--anomaly-rate", type=float, default=0.3,
                help="recovery: probability of an anomaly per skill execution (default: 0.3)"),
            arg("--objects", type=int, default=4, help="recovery: objects per run (default: 4)"),
            arg("--store", metavar="DIR",
                help="recovery: where the learned recoveries are kept and carried from run "
                     "to run (default: a fresh folder beside --json, or ./recovery-store)"),
            arg("--method", default="all",
                help="identification: loglik, gradient; detection: loglik, "
                     "loglik_derivative, gradient, hidden_state, or a+b (flags when a or b "
                     "does); comma list or all (default: all); diagnosis: one of hmm, "
                     "features or a classifier name (default: features)"),
            arg("--model", default="shdp-var",
                help="model family of the config: hmm, shdp, shdp-var, a comma list of them "
                     "or all, for a side-by-side table (default: shdp-var)"),
            arg("--config", help="models YAML (default: config/models.yaml)"),
            arg("--set", action="append", default=[], metavar="KEY=VALUE",
                help="override a model parameter, e.g. --set n_iter=100 (repeatable; "
                     "applied to every family that has the parameter)"),
            arg("--folds", type=int, default=3, help="k of the k-fold (default: 3)"),
            arg("--seed", type=int, default=0, help="seed of folds and fits (default: 0)"),
            arg("--tolerance", type=float, default=1.0,
                help="detection: seconds around an anomaly time (default: 1.0)"),
            arg("--smoothing", type=float, default=0.0,
                help="identification by gradient: exponential smoothing factor in [0, 1) "
                     "of the increments (default: 0, the book's raw gradient)"),
            arg("--window", type=float, default=0.2,
                help="diagnosis: seconds before (and, without --after, after) the anomaly "
                     "time (default: 0.2)"),
            arg("--after", type=float,
                help="diagnosis: seconds after the anomaly time (default: --window)"),
            arg("--augment", type=int, metavar="N",
                help="diagnosis: augment classes with fewer than N training windows"),
            arg("--train-fraction", type=float, default=1.0, metavar="SHARE",
                help="diagnosis: train each fold on this share of its training windows "
                     "(per class, at least one of each) and test on the whole fold: a "
                     "point of a learning curve (default: 1)"),
            arg("--partial", choices=("skip", "pad"), default="skip",
                help="diagnosis: a window that overruns the execution's start or end is "
                     "skipped (the book's protocol; default) or padded with the edge "
                     "sample, as the live diagnosis node does"),
            arg("--no-contact", action="store_true",
                help="diagnosis, features: the book's 31 features per channel only, without "
                     "the contact features (peak force, lever arm; ours)"),
            arg("--rate", type=float, help="resample to this rate in Hz first"),
            arg("--channels", default="all", help="channel set, e.g. wrench+twist (default: all)"),
            arg("--level", default="auto", metavar="CHANNELS",
                help="detection: channels of the level watch, none, or auto (gripper and "
                     "tactile channels, if there are any; default)"),
            arg("--level-model", default="shdp",
                help="detection: model family of the level watch (default: shdp)"),
            arg("--skills", help="comma list of skills (default: every skill)"),
            arg("--jobs", type=int, default=1, help="parallel folds (default: 1)"),
            arg("--false-alarm", type=float, metavar="P",
                help="detection: the detectors' target share of nominal executions flagged "
                     "(default: theirs, 0.01)"),
            arg("--json", metavar="OUT", help="also write the results to this file"),
            arg("--plots", metavar="DIR",
                help="write PNGs: detection: log-likelihood curves with thresholds and "
                     "flags per skill, ROC over c; diagnosis: confusion matrix"),
            description=EVALUATE_HELP)
def _evaluate(args):
    if args.kind == "recovery":
        return _evaluate_recovery(args)
    if not args.dataset:
        print("%s evaluate: %s needs --dataset DIR" % (PROG, args.kind), file=sys.stderr)
        return 2
    import json

    import yaml

    from smach_introspection.introspection import evaluation
    from smach_introspection.introspection.detectors import DETECTORS
    from smach_introspection.introspection.identification import METHODS
    from smach_introspection.models.config import load_model_config
    from smach_introspection.storage import atomic_write

    from smach_introspection.introspection.classifiers import DIAGNOSERS

    known = {"identification": list(METHODS), "detection": sorted(DETECTORS),
             "diagnosis": ["features", *DIAGNOSERS]}[args.kind]
    try:
        overrides = {}
        for item in args.set:
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise ValueError("--set needs KEY=VALUE, got %r" % item)
            overrides[key.strip()] = yaml.safe_load(value)
        config = load_model_config(args.config)
        families = _families(args.model, config)
        if len(families) > 1 and args.kind == "diagnosis":
            raise ValueError("diagnosis takes one --model (the HMM diagnoser's family)")
        level_families = _families(args.level_model, config) if args.kind == "detection" else []
        per_family = _overrides_per_family(config, list(dict.fromkeys(families + level_families)),
                                           overrides)
        estimators = {f: config.make(f, **per_family[f]) for f in families}
        skills = [s.strip() for s in args.skills.split(",")] if args.skills else None
        data, names = evaluation.load_skill_data(args.dataset, args.rate, args.channels, skills)
        level = None
        if args.kind == "detection":
            from smach_introspection.features.channel_sets import level_channels
            from smach_introspection.introspection.introspector import LevelWatch
            watched = level_channels(args.level, names)
            if args.false_alarm is not None and not 0.0 < args.false_alarm < 1.0:
                raise ValueError("--false-alarm must be in (0, 1), got %r" % args.false_alarm)
            params = {} if args.false_alarm is None else {"false_alarm": args.false_alarm}
            if watched:
                level = LevelWatch(watched, config.make(args.level_model,
                                                        **per_family[args.level_model]),
                                   detector_params=params)
        methods = _methods(args, known, level is not None)
        by_family, traces = {}, None
        for family, estimator in estimators.items():
            if args.kind == "identification":
                result = evaluation.evaluate_identification(
                    data, estimator, tuple(methods), args.folds, args.seed, n_jobs=args.jobs,
                    smoothing=args.smoothing)
            elif args.kind == "diagnosis":
                method = "ensemble" if methods[0] == "features" else methods[0]
                params = ({"estimator": estimator} if method == "hmm" else
                          None if method == "knn_dtw" else {"contact": not args.no_contact})
                result = evaluation.evaluate_diagnosis_windows(
                    data, method, args.window, args.folds, args.seed, args.augment, params,
                    after=args.after, channel_names=names, partial=args.partial,
                    train_fraction=args.train_fraction)
            else:
                kept = [] if args.plots and traces is None else None  # plots: the first family
                result = evaluation.evaluate_detection(
                    data, estimator, methods, args.folds, args.seed, args.tolerance,
                    n_jobs=args.jobs, keep_traces=kept, level=level,
                    detector_params=params)
                traces = kept if kept is not None else traces
            by_family[family] = result
    except (ValueError, KeyError, TypeError, FileNotFoundError) as error:
        print("%s evaluate: %s" % (PROG, error), file=sys.stderr)
        return 2
    result = by_family[families[0]]
    report = {"kind": args.kind, "datasets": args.dataset, "model": families[0],
              "overrides": overrides, "folds": args.folds, "seed": args.seed,
              "rate_hz": args.rate, "channels": names, "results": _result_json(result)}
    if len(families) > 1:
        report["models"] = families
        report["results_by_model"] = {f: _result_json(r) for f, r in by_family.items()}
    if args.kind == "detection":
        report["tolerance"] = args.tolerance
        report["level"] = None if level is None else {
            "channels": [names[i] for i in level.channels], "model": args.level_model,
            "detectors": list(level.detectors)}
    if args.kind == "diagnosis":
        report["window"] = args.window
        report["after"] = args.window if args.after is None else args.after
        report["augment"] = args.augment
        report["partial"] = args.partial
        report["contact"] = not args.no_contact
        report["train_fraction"] = args.train_fraction
    for family in families:
        if len(families) > 1:
            print("== %s" % family)
        _print_evaluation(args.kind, by_family[family])
    if len(families) > 1 and args.kind != "diagnosis":
        _print_comparison(args.kind, by_family)
    if args.plots:
        written = _write_plots(args, result, traces if args.kind == "detection" else None)
        report["plots"] = [str(p) for p in written]
        print("plots: %s (%d files)" % (args.plots, len(written)))
    if args.json:
        atomic_write(args.json, json.dumps(report, indent=2) + "\n")
    return 0


@subcommand("train", "fit the introspection models (features, skill models, detectors, diagnoser)",
            arg("--dataset", action="append", required=True, metavar="DIR",
                help="dataset folder (docs/dataset-format.md); repeat to pool folders of the "
                     "same robot"),
            arg("--out", required=True, metavar="MODELS_DIR",
                help="bundle directory to write (replaced if it holds a bundle)"),
            arg("--model", default="shdp-var",
                help="model family of the config: hmm, shdp, shdp-var (default: shdp-var)"),
            arg("--config", help="models YAML (default: config/models.yaml)"),
            arg("--set", action="append", default=[], metavar="KEY=VALUE",
                help="override a model parameter, e.g. --set n_iter=100 (repeatable)"),
            arg("--rate", type=float, help="resample to this rate in Hz (default: the datasets')"),
            arg("--smoothing", type=float, default=0.0,
                help="identification by gradient: exponential smoothing factor in [0, 1) "
                     "of the increments (default: 0, the book's raw gradient)"),
            arg("--window", type=float, default=0.2,
                help="diagnoser windows: seconds before and after each anomaly (default: 0.2; "
                     "a window must fit inside a skill execution)"),
            arg("--channels", default="all", help="channel set, e.g. wrench+twist (default: all)"),
            arg("--skills", help="comma list of skills (default: every skill)"),
            arg("--detectors", default="gradient,hidden_state,loglik",
                help="comma list of detectors (default: gradient,hidden_state,loglik)"),
            arg("--level", default="auto", metavar="CHANNELS",
                help="channels of the level watch (an order-0 model whose gradient and "
                     "end_state detectors flag too), none, or auto (the gripper and tactile "
                     "channels, if there are any; default)"),
            arg("--level-model", default="shdp",
                help="model family of the level watch (default: shdp)"),
            arg("--diagnoser", default="features", choices=["features", "hmm"],
                help="features: the window-feature ensemble (default); hmm: one HMM per "
                     "anomaly class (book Alg. 1)"),
            arg("--calibration-folds", type=int, default=3,
                help="held-out folds for the thresholds; 0: training traces (default: 3)"),
            arg("--seed", type=int, default=0, help="seed of every fit (default: 0)"),
            arg("--jobs", type=int, default=1, help="parallel calibration folds (default: 1)"),
            arg("--false-alarm", type=float, metavar="P",
                help="the detectors' target share of nominal executions flagged, the level "
                     "watch's too (default: theirs, 0.01)"),
            description="Fit one feature pipeline (one scaler) on the nominal executions of all "
                        "skills, one model with calibrated detectors per skill and, when the "
                        "anomalous executions give windows of at least two classes, a "
                        "diagnoser on +-window s around the labelled anomalies; write them as "
                        "one bundle (introspection/model_store.py) for the ROS nodes.")
def _train(args):
    from smach_introspection.introspection.training import run_cli
    return run_cli(args)


def _result_json(result):
    """The JSON of an evaluation's result: scores by method, or a ``DiagnosisResult``."""
    if isinstance(result, dict):
        return {method: scores.to_dict() for method, scores in result.items()}
    return result.to_dict()


def _write_plots(args, result, traces):
    from pathlib import Path

    from smach_introspection.introspection import plots

    out = Path(args.plots)
    if args.kind == "diagnosis":
        return [plots.plot_confusion(result.confusion, result.classes,
                                     out / "diagnosis_confusion.png",
                                     "%s: accuracy %.3f" % (result.method, result.accuracy))]
    if args.kind != "detection" or not traces:
        return []
    written = []
    for skill in sorted({t.skill for t in traces}):
        for method in result:
            written.append(plots.plot_loglik(traces, method, out / ("%s_%s.png" % (skill, method)),
                                             skill))
    roc = plots.roc_over_c(traces, args.tolerance)
    written.append(plots.plot_roc(roc, out / "roc_loglik_c.png"))
    return written


def _methods(args, known, level):
    """The --method list; detection: a+b combines detectors, and with a level watch
    ``level`` / ``level.<name>`` name its detectors and "all" adds each combined with it."""
    if args.kind == "diagnosis":
        return ["features" if args.method == "all" else args.method.strip()]
    if args.method == "all":
        from smach_introspection.introspection.evaluation import detection_methods
        return detection_methods(level) if args.kind == "detection" else list(known)
    methods = [m.strip() for m in args.method.split(",")]
    parts = set(known)
    if args.kind == "detection" and level:
        parts |= {"level"} | {"level." + m for m in known}
    bad = [m for m in methods
           if not all(p in parts for p in (m.split("+") if args.kind == "detection" else [m]))]
    if bad:
        raise ValueError("unknown method(s) %s for %s (known: %s)"
                         % (bad, args.kind, ", ".join(sorted(parts))))
    return methods


def _families(spec, config):
    """The model families a --model value names (a comma list, or all)."""
    known = list(config.families)
    names = known if spec.strip() == "all" else [f.strip() for f in spec.split(",") if f.strip()]
    unknown = [f for f in names if f not in known]
    if unknown or not names:
        raise ValueError("unknown model family %s (known: %s)" % (unknown or [spec],
                                                                  ", ".join(known)))
    return list(dict.fromkeys(names))


def _overrides_per_family(config, families, overrides):
    """The --set overrides each family's estimator takes: all of them for one family (a
    typo is the estimator's error); with several, each takes the ones it has, and a key
    none of them has is an error."""
    if len(families) == 1:
        return {families[0]: overrides}
    params = {f: config.make(f).get_params() for f in families}
    unknown = [k for k in overrides if not any(k in p for p in params.values())]
    if unknown:
        raise ValueError("--set %s: no family of %s has it" % (", ".join(unknown),
                                                               ", ".join(families)))
    return {f: {k: v for k, v in overrides.items() if k in params[f]} for f in families}


def _print_comparison(kind, by_family):
    """Detectors x model families (the book's Tables 4.3 / 4.5) or identification
    methods x families, side by side."""
    if kind == "identification":
        print("%-10s %-10s %9s %12s" % ("model", "method", "accuracy", "reaction %"))
        for family, result in by_family.items():
            for method, r in result.items():
                print("%-10s %-10s %9.3f %12.2f" % (family, method, r.accuracy,
                                                   r.reaction_percent))
        return
    print("%-10s %-24s %9s %7s %6s %8s %9s" % ("model", "method", "precision", "recall", "f1",
                                               "accuracy", "nom.flag"))
    for family, result in by_family.items():
        for method, r in result.items():
            print("%-10s %-24s %9.3f %7.3f %6.3f %8.3f %9.3f" % (
                family, method, r.precision, r.recall, r.f1, r.accuracy,
                r.nominal_flagged_rate))


def _print_evaluation(kind, result):
    if kind == "diagnosis":
        print("%s: %d windows, accuracy %.3f, macro F1 %.3f (%d skipped; %.0f training "
              "windows per fold)" % (
                  result.method, result.windows, result.accuracy, result.macro_f1,
                  len(result.skipped), sum(result.trained_per_fold)
                  / max(1, len(result.trained_per_fold))))
        width = max(len(c) for c in result.classes)
        for label, row in zip(result.classes, result.confusion):
            print("  %-*s %s" % (width, label, " ".join("%3d" % v for v in row)))
        return
    if kind == "identification":
        print("%-10s %10s %9s %8s %12s" % ("method", "executions", "accuracy", "samples",
                                           "reaction %"))
        for method, r in result.items():
            print("%-10s %10d %9.3f %8.3f %12.2f" % (method, r.executions, r.accuracy,
                                                    r.sample_accuracy, r.reaction_percent))
        for method, r in result.items():
            wrong = ["%s as %s %d" % (skill, found, n) for skill, row in r.confusion.items()
                     for found, n in row.items() if found != skill]
            print("%s: misidentified: %s" % (method, ", ".join(wrong) or "none"))
        return
    print("%-24s %4s %4s %4s %4s %9s %7s %6s %8s %9s %9s" % (
        "method", "tp", "fp", "tn", "fn", "precision", "recall", "f1", "accuracy",
        "delay s", "nom.flag"))
    for method, r in result.items():
        delay = r.mean_detection_delay
        print("%-24s %4d %4d %4d %4d %9.3f %7.3f %6.3f %8.3f %9s %9.3f" % (
            method, r.tp, r.fp, r.tn, r.fn, r.precision, r.recall, r.f1,
            r.accuracy, "-" if delay is None else "%.3f" % delay, r.nominal_flagged_rate))
