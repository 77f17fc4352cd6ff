"""Subcommands that run a task's experiment: ``experiment`` (the offline pipeline, end
to end), ``demo`` (the live demonstration) and ``results`` (the results page of an
experiment's summary)."""
import sys

from .commands import LOG, PROG, arg, subcommand, task_arg


EXPERIMENT_HELP = """\
Run the whole offline pipeline of a task (--task, or the config's task:; default
kitting) from nothing, seeded, into --out:
scripted kinesthetic demonstrations -> DMPs (skills), nominal and anomalous executions
(nominal, anomalous), the introspection models (models: the bundle the live system
loads, --out/models/bundle), identification, detection and diagnosis measured over
folds of recorded runs, the online path's cost (timing), task runs with recovery and
learning (recovery: the task's accidental anomalies; its persistent one taught once),
and the report (--out/report.html, --out/summary.json).

Resumable: a finished phase is kept (--out/phases/<phase>.json) and not redone, unless
its section of the config, or a phase it reads, changed; an interrupted phase runs again
from the start. --until stops after a phase; --redo runs phases again.
"""


@subcommand("experiment", "run a task's experiment end to end: data, models, "
                          "evaluations, recovery runs, report (resumable)",
            task_arg(default=None, suffix="; overrides the config's task:"),
            arg("--out", required=True, metavar="DIR", help="experiment folder (created or resumed)"),
            arg("--config", metavar="YAML",
                help="experiment config (default: config/<task>.yaml, or config/experiment.yaml "
                     "with its task: replaced by --task when the task has none)"),
            arg("--until", metavar="PHASE",
                help="stop after this phase (e.g. models: just what the live demo needs)"),
            arg("--redo", action="append", default=[], metavar="PHASE",
                help="run this phase again even if it finished (repeatable)"),
            arg("--jobs", type=int, help="processes (default: the config's jobs)"),
            description=EXPERIMENT_HELP)
def _experiment(args):
    import dataclasses
    import time
    from pathlib import Path

    from smach_introspection.pipeline.experiment import run_experiment
    from smach_introspection.pipeline.experiment_config import (
        ExperimentConfigError,
        load_experiment_config,
        task_config,
    )
    from smach_introspection.pipeline.phases import PhaseError

    prog = "%s experiment" % PROG
    try:
        config = load_experiment_config(args.config or task_config(args.task), args.task)
        if args.jobs is not None:
            config = dataclasses.replace(config, jobs=args.jobs)
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise ExperimentConfigError("--out %s exists and is not a folder" % out)
    except ExperimentConfigError as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return 2
    started = time.monotonic()

    def say(phase, text):
        print("[%6.0f s] %-15s %s" % (time.monotonic() - started, phase, text), flush=True)

    try:
        run_experiment(config, out, args.until, tuple(args.redo), say)
    except ValueError as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return 2
    except PhaseError as error:
        LOG.debug("phase failed", exc_info=True)
        print("%s: %s (the finished phases are kept; run again to resume)" % (prog, error),
              file=sys.stderr)
        return 1
    summary_path = out / "summary.json"
    if summary_path.is_file() and (args.until in (None, "report")):
        import json
        _print_headline(json.loads(summary_path.read_text()), config.task)
        print("report: %s" % (out / "report.html"))
    return 0


DEMO_HELP = """\
The project in one command (make demo, make demo TASK=NAME): the task's experiment into
--out when it has no models yet (config/demo.yaml, or config/quick.yaml
with --quick; resumable, so a second demo starts the live part at once), then the live
system (roslaunch smach_introspection demo.launch task:=<task>: the simulated cell with
anomalies on a schedule and a simulated human, the introspection nodes, redis, the task
runner with recovery, the web viewer) for --runs task runs, then a table of what
happened.

Each live launch keeps its outcomes, what recovery learned and roslaunch's log in a new
--out/live/NNN. Extra roslaunch arguments go after the options, e.g.
  smach-introspection demo --out runs/demo gui:=true rate_factor:=1 anomaly_rate:=0.3
(see launch/demo.launch for them all). Needs ROS: source tools/env.sh.
"""


@subcommand("demo", "a task's experiment if its models are missing, then the live "
                    "system under roslaunch for a few task runs, then a summary",
            task_arg(default=None, suffix="; overrides the config's task:"),
            arg("--out", metavar="DIR",
                help="experiment folder (default: runs/demo, with --quick runs/demo-quick; "
                     "another task's: runs/<task>-demo, runs/<task>-demo-quick)"),
            arg("--quick", action="store_true",
                help="the small experiment (config/quick.yaml) and one live run"),
            arg("--config", metavar="YAML", help="experiment config (default: config/<task>_demo.yaml if the task has one, else config/demo.yaml)"),
            arg("--runs", type=int, help="live task runs (default: 2; 1 with --quick)"),
            arg("--seed", type=int, default=100, help="run i is a fresh cell of seed+i (default: %(default)s)"),
            arg("--timeout", type=float, default=900.0,
                help="wall s the live part may take (default: %(default)s)"),
            arg("--until", metavar="PHASE",
                help="stop the experiment after this phase (models: all the live part needs; "
                     "no evaluations and no report then)"),
            arg("--no-live", action="store_true", help="stop after the experiment"),
            arg("launch_args", nargs="*", metavar="NAME:=VALUE", help="more demo.launch arguments"),
            description=DEMO_HELP)
def _demo(args):
    import time
    from pathlib import Path

    from smach_introspection.pipeline.experiment import run_experiment
    from smach_introspection.pipeline.experiment_config import (
        ExperimentConfigError,
        load_experiment_config,
        task_config,
    )
    from smach_introspection.pipeline.live_demo import (
        DemoError, LiveDemoConfig, default_demo_folder, format_live, next_live_folder, run_live,
        save_live_summary, summarise_live)
    from smach_introspection.pipeline.phases import PhaseError
    from smach_introspection.tasks.registry import check_task_name, load_task

    prog = "%s demo" % PROG
    started = time.monotonic()
    try:
        if args.task is not None:
            check_task_name(args.task)
        source = args.config or task_config(args.task, "quick" if args.quick else "demo")
        config = load_experiment_config(source, args.task)
        task = load_task(config.task)
        task.simulation()           # a task with no simulated scene has no demo
        out = Path(args.out or default_demo_folder(task.name, args.quick))
        live = LiveDemoConfig(out, runs=args.runs or (1 if args.quick else 2),
                              objects=config.record.objects, seed=args.seed, timeout=args.timeout,
                              launch_args=tuple(args.launch_args), task=config.task)
        if out.exists() and not out.is_dir():
            raise ExperimentConfigError("--out %s exists and is not a folder" % out)
    except (ExperimentConfigError, ValueError) as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return 2

    def say(phase, text):
        print("[%6.0f s] %-15s %s" % (time.monotonic() - started, phase, text), flush=True)

    try:
        run_experiment(config, out, args.until, (), say)
    except (ValueError, PhaseError) as error:
        print("%s: %s (the finished phases are kept; run again to resume)" % (prog, error), file=sys.stderr)
        return 1
    if (out / "summary.json").is_file():
        import json
        _print_headline(json.loads((out / "summary.json").read_text()), config.task)
        print("report: %s" % (out / "report.html"))
    if args.no_live:
        return 0
    folder = next_live_folder(out)
    try:
        results = run_live(live, folder, lambda text: say("live", text))
    except DemoError as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return 1
    summary = summarise_live(results)
    save_live_summary(summary, folder)
    print(format_live(summary))
    print("live runs: %s; demo %.0f s" % (folder, time.monotonic() - started))
    return 0


@subcommand("results", "write the results page (Markdown) of experiments' summary.json files",
            arg("--summary", required=True, action="append", metavar="JSON",
                help="an experiment's summary.json, e.g. runs/kitting/summary.json; repeat for "
                     "more tasks (a section each)"),
            arg("--out", required=True, metavar="MD", help="the page to write, e.g. docs/results.md"),
            arg("--commit", metavar="HASH",
                help="the commit that measured them (default: this checkout's HEAD)"),
            arg("--command", action="append", dest="commands", metavar="CMD",
                help="the command that measured them (default: make experiment TASK=<its task>); "
                     "once for all, or once per --summary"))
def _results(args):
    from smach_introspection.pipeline.results_page import (
        ResultsPageError, current_commit, write_results_page)

    commit = args.commit or current_commit()
    try:
        if not commit:
            raise ResultsPageError("no --commit given and no git checkout here to take HEAD from")
        command = args.commands or [_default_command(path) for path in args.summary]
        print("wrote %s" % write_results_page(args.summary, args.out, commit,
                                              command[0] if len(command) == 1 else command))
    except ResultsPageError as error:
        print("%s results: %s" % (PROG, error), file=sys.stderr)
        return 2
    return 0


def _default_command(summary_path):
    """``make experiment TASK=<the summary's task>`` (the task read from the file)."""
    import json

    try:
        task = json.loads(open(summary_path, encoding="utf-8").read()).get("task")
    except (OSError, ValueError, AttributeError):
        task = None
    return "make experiment" + (" TASK=%s" % task if task else "")


def _print_headline(summary, task):
    from smach_introspection.pipeline.report import BOOK, TARGETS

    print("%-34s %8s %8s %8s" % (summary.get("task", task), "ours", "book", "target"))
    for key in ("identification_accuracy", "detection_f1", "diagnosis_accuracy",
                "accidental_recovery_rate", "persistent_recovery_rate"):
        ours = summary.get(key)
        book = BOOK.get(key, (None,))[0]
        target = TARGETS.get(key)
        print("%-34s %8s %8s %8s" % (key, "-" if ours is None else "%.3f" % ours,
                                     "-" if book is None else "%.3f" % book,
                                     "-" if target is None else "%.2f" % target))
    if summary.get("online_us_per_sample") is not None:
        print("%-34s %8.1f us per sample (plain peer %.1fx slower)" % (
            "online path", summary["online_us_per_sample"], summary["online_peer_ratio"]))
    print("%-34s %8.0f s" % ("elapsed (all phases)", summary["elapsed_s"]))
