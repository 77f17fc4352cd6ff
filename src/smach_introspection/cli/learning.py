"""The ``learn-graph`` subcommand: a task graph learned from whole demonstrations."""
import sys

from .commands import PROG, arg, load_task_or_exit, subcommand, task_arg


LEARN_GRAPH_HELP = """\
Learn a task's graph (--task; default kitting) from whole, untagged demonstrations (book
3.3.1, 6.4, Figs. 6.7-6.8) and compare it with the hand-written task.

Records --demos continuous demonstrations of the whole task in the simulated cell (its
nominal run, TaskPlugin.nominal_run; demonstration i uses seed --seed+i),
segments them jointly with the sticky HDP-VAR-HMM on TCP position, velocity and gripper
width, makes one primitive per hidden state used, counts the transitions between
primitives and fits one Cartesian DMP per primitive. Compares with the true skills:
primitives vs skills, boundary precision/recall/F1 within --tolerance s, the majority
mapping primitive -> skill and its frame accuracy, and whether the mapped transitions
are those of the hand-written task.

Writes to --out: learned_graph.json (primitives with DMPs, sequences, transition
counts, the TaskGraph), learned_graph.dot/.png, <task>_graph.dot/.png (the hand-written
task drawn the same way, from the true labels; kitting_graph.dot for kitting),
comparison.json and the demonstrations (demos.npz, for --load-demos).
"""


@subcommand("learn-graph", "learn a task graph (primitives, transitions, DMPs) from whole "
                           "demonstrations and compare it with the hand-written task",
            task_arg(),
            arg("--out", required=True, metavar="DIR", help="folder for the graph and comparison"),
            arg("--demos", type=int, default=6, help="whole-task demonstrations (default: 6)"),
            arg("--objects", type=int, default=2, help="objects per demonstration, 1-6 (default: 2)"),
            arg("--seed", type=int, default=0,
                help="seed of the first demonstration and of the model (default: 0)"),
            arg("--rate", type=float, default=10.0,
                help="rate in Hz the model sees, downsampled from 100 Hz (default: 10)"),
            arg("--states", type=int, default=12,
                help="weak-limit truncation K of the model (default: 12)"),
            arg("--iterations", type=int, default=150, help="Gibbs sweeps (default: 150)"),
            arg("--kappa", type=float, default=50.0, help="sticky bias (default: 50)"),
            arg("--prior-strength", type=float, default=300.0,
                help="weight in samples of the VAR coefficients' prior mean 0 (default: 300; "
                     "see tasks/task_learning.py)"),
            arg("--min-duration", type=float, default=0.5,
                help="s; shorter runs of a state are merged into a neighbour (default: 0.5)"),
            arg("--tolerance", type=float, default=0.25,
                help="s; a found boundary this close to a true one is a hit (default: 0.25)"),
            arg("--signals", default="position,velocity,gripper",
                help="comma list of position, velocity, gripper, orientation "
                     "(default: position,velocity,gripper)"),
            arg("--config", help="models YAML (default: config/models.yaml)"),
            arg("--load-demos", metavar="FILE",
                help="segment these demonstrations (a demos.npz this command wrote) instead "
                     "of recording new ones; --demos and --objects are then ignored"),
            arg("--no-png", action="store_true", help="do not render PNGs (no Graphviz needed)"),
            description=LEARN_GRAPH_HELP)
def _learn_graph(args):
    import json
    import time
    from pathlib import Path

    from smach_introspection.recovery.graph import TaskGraphError, render_png
    from smach_introspection.storage import atomic_write
    from smach_introspection.tasks.plugin import TaskError
    from smach_introspection.tasks.task_learning import (
        DemoConfig,
        SegmentationConfig,
        learn_from_demonstrations,
        load_demos,
        save_demos,
    )

    task = load_task_or_exit(args.task, "%s learn-graph" % PROG)
    if task is None:
        return 2
    try:
        if args.tolerance <= 0:
            raise ValueError("--tolerance must be positive, got %g" % args.tolerance)
        demo_config = DemoConfig(n_demos=args.demos, n_objects=args.objects, seed=args.seed)
        segmentation = SegmentationConfig(
            signals=tuple(s.strip() for s in args.signals.split(",") if s.strip()),
            rate_hz=args.rate, n_states=args.states, n_iter=args.iterations, kappa=args.kappa,
            prior_strength=args.prior_strength, min_duration=args.min_duration, seed=args.seed,
            model_config=args.config)
        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise ValueError("--out %s exists and is not a folder" % args.out)
        if args.config:
            from smach_introspection.models.config import load_model_config
            load_model_config(args.config).make(segmentation.family)
        demos = load_demos(args.load_demos) if args.load_demos else None
    except (ValueError, KeyError, FileNotFoundError) as error:
        print("%s learn-graph: %s" % (PROG, error), file=sys.stderr)
        return 2
    out = Path(args.out)
    started = time.perf_counter()
    try:
        result = learn_from_demonstrations(task, demo_config, segmentation, args.tolerance,
                                           demos=demos, progress=lambda text: print(text, flush=True))
    except TaskError as error:
        print("%s learn-graph: %s" % (PROG, error), file=sys.stderr)
        return 2
    learned, comparison = result.learned, result.comparison
    comparison["seconds"] = {**{k: round(v, 2) for k, v in result.seconds.items()},
                             "total": round(time.perf_counter() - started, 2)}
    learned.save(out / "learned_graph.json")
    atomic_write(out / "comparison.json", json.dumps(comparison, indent=1) + "\n")
    written = ["learned_graph.json", "comparison.json"]
    if not args.load_demos:
        save_demos(result.demos, out / "demos.npz")
        written.append("demos.npz")
    for name, graph in (("learned_graph", learned.graph), (task.name + "_graph", result.task_graph)):
        dot = graph.to_dot(name)
        atomic_write(out / (name + ".dot"), dot)
        written.append(name + ".dot")
        if not args.no_png:
            try:
                render_png(dot, out / (name + ".png"))
                written.append(name + ".png")
            except TaskGraphError as error:
                print("%s learn-graph: no PNG: %s" % (PROG, error), file=sys.stderr)
    b, t = comparison["boundaries"], comparison["transitions"]
    print("primitives %d for %d skills; boundaries within %.2f s: precision %.3f, recall %.3f, "
          "F1 %.3f (%d true, %d found, mean offset %s s)" % (
              comparison["n_primitives"], comparison["n_skills"], args.tolerance, b["precision"],
              b["recall"], b["f1"], b["true"], b["found"],
              "-" if b["mean_offset_s"] is None else "%.3f" % b["mean_offset_s"]))
    print("frame accuracy under the majority mapping %.3f; skill sequences equal in %d of %d "
          "demonstrations (mean edit distance %.3f)" % (
              comparison["frame_accuracy"], comparison["sequences_equal"], comparison["n_demos"],
              comparison["mean_edit_distance"]))
    def edges(key, text):
        return "; %s %s" % (text, ", ".join("%s->%s" % e for e in t[key])) if t[key] else ""

    print("transitions vs the hand-written task: precision %.3f, recall %.3f; structure %s%s%s%s"
          % (t["precision"], t["recall"], "matches" if comparison["structure_matches"] else
             "differs", edges("missing", "missing"), edges("extra", "extra"),
             edges("not_demonstrated", "never demonstrated")))
    print("%-5s %-10s %9s %10s %12s %12s" % ("prim", "skill", "instances", "duration s",
                                            "DMP rmse mm", "others mm"))
    for name, p in learned.primitives.items():
        d = p.to_dict(learned.dt)
        print("%-5s %-10s %9d %10.2f %12.2f %12s" % (
            name, comparison["mapping"].get(name, "-"), d["instances"], d["mean_duration"],
            1000 * p.reproduction_rmse,
            "-" if p.instance_rmse != p.instance_rmse else "%.2f" % (1000 * p.instance_rmse)))
    print("seconds: %s" % ", ".join("%s %.1f" % kv for kv in comparison["seconds"].items()))
    print("wrote %s: %s" % (out, ", ".join(written)))
    return 0
