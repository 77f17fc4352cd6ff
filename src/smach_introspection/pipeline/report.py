"""The experiment's report: ``summary.json`` (the headline numbers and every phase's
results) and ``report.html`` (the book's kind of tables, our number beside the book's,
and the figures the phases drew), both in the experiment folder.

Every number comes from the phases' results of this experiment folder; the book's
numbers are the constants of ``BOOK`` (the book's tables, cited per entry), shown beside ours.
"""
from __future__ import annotations

import html
import json
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

from smach_introspection.storage import atomic_write

from smach_introspection.tasks.plugin import TaskPlugin
from smach_introspection.tasks.registry import DEFAULT_TASK

from .experiment_config import ExperimentConfig
from .phases import PhaseContext

#: the book's results we compare with, as fractions
BOOK = {
    "identification_accuracy": (0.984, "Tables 4.2, 4.4: pick-and-place, forward gradient HMM"),
    "identification_reaction_percent": (1.84, "Table 4.4: % of the skill's duration"),
    "detection_f1": (0.80, "Table 4.5: kitting, hidden-state detector (P 0.84, R 0.76, acc 0.910)"),
    "detection_f1_gradient": (0.64, "Table 4.5: kitting, gradient detector (acc 0.861)"),
    "diagnosis_accuracy": (0.971, "Table 5.1: 7 classes, HDPHMM-AR-moVB"),
    "accidental_recovery_rate": (0.93, "4.4.4: reverse execution, 85-93 % (ours: injected "
                                       "anomalies got over with no demonstration before the "
                                       "next one, in a run that completed)"),
    "persistent_recovery_rate": (0.8095, "6.7.2: wall collision after one demonstration"),
}
#: what the issue asks of the default config
TARGETS = {"detection_f1": 0.90, "diagnosis_accuracy": 0.97,
           "accidental_recovery_rate": 0.90, "persistent_recovery_rate": 0.90}


def headline(results: dict[str, Any]) -> dict[str, Any]:
    """The top-level numbers of summary.json (None where a phase gave none)."""
    out: dict[str, Any] = {}
    ident = results.get("identification") or {}
    if ident:
        family = next(iter(ident))
        best = max(ident[family].values(), key=lambda r: r["accuracy"])
        out["identification_accuracy"] = best["accuracy"]
        out["identification_reaction_percent"] = best["reaction_percent"]
    det = results.get("detection") or {}
    if det:
        r = det["results"][det["family"]][det["headline"]]
        out.update(detection_f1=r["f1"], detection_precision=r["precision"],
                   detection_recall=r["recall"], detection_accuracy=r["accuracy"],
                   nominal_flagged_rate=r["nominal_flagged_rate"])
    diag = results.get("diagnosis") or {}
    if diag:
        out["diagnosis_accuracy"] = diag["methods"][diag["headline"]]["accuracy"]
    rec = results.get("recovery") or {}
    if "accidental" in rec:
        attempted = sum(c["attempted"] for c in rec["accidental"]["recoveries"].values())
        succeeded = sum(c["succeeded"] for c in rec["accidental"]["recoveries"].values())
        out["accidental_recovery_rate"] = rec["accidental"]["anomaly_recovery_rate"]
        out["accidental_recovery_rate_strict"] = rec["accidental"].get("anomaly_recovery_rate_strict")
        out["accidental_recovery_attempts_succeeded"] = succeeded / attempted if attempted else None
        out["accidental_completion_rate"] = rec["accidental"]["completion_rate"]
    if "persistent" in rec:
        out["persistent_recovery_rate"] = rec["persistent"]["obstacle_unaided_after_demonstration_rate"]
        out["persistent_completion_rate"] = rec["persistent"]["completion_rate"]
    timing = results.get("timing") or {}
    if timing:
        out["online_us_per_sample"] = timing["mean_us"]
        out["online_peer_ratio"] = timing["peer_ratio"]
    return out


def write_report(ctx: PhaseContext, config: ExperimentConfig, task: TaskPlugin) -> dict[str, Any]:
    """summary.json and report.html of ``task``'s experiment in the experiment folder (the
    report phase's own folder keeps nothing: these two are rewritten atomically every time)."""
    results = ctx.results
    seconds = _phase_seconds(ctx.out)
    summary = {"task": task.name, **headline(results),
               "elapsed_s": round(sum(seconds.values()), 1),
               "phase_seconds": seconds,
               "targets": TARGETS,
               "book": {k: v for k, (v, _) in BOOK.items()},
               "config": {"source": config.source, "task": config.task, **{k: config.section(k) for k in (
                   "skills", "record", "train", "evaluate", "recovery", "timing")},
                   "jobs": config.jobs},
               "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
               "results": results}
    atomic_write(ctx.out / "summary.json", json.dumps(summary, indent=1, default=str) + "\n")
    atomic_write(ctx.out / "report.html", render_html(summary))
    return {k: summary[k] for k in ("elapsed_s",) if k in summary}


def _phase_seconds(out: Path) -> dict[str, float]:
    seconds = {}
    for path in sorted((out / "phases").glob("*.json")):
        if path.stem == "report":
            continue
        try:
            seconds[path.stem] = float(json.loads(path.read_text()).get("seconds", 0.0))
        except (OSError, ValueError):
            continue
    return seconds


# --- HTML --------------------------------------------------------------------------------

STYLE = """
body { font-family: sans-serif; max-width: 72em; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
td.text, th:first-child { text-align: left; }
th { background: #f0f0f0; }
td.bad { background: #fdd; } td.good { background: #dfd; }
.figures { display: grid; grid-template-columns: repeat(auto-fill, minmax(30em, 1fr)); gap: 0.8em; }
figure { margin: 0; } img { max-width: 100%; border: 1px solid #eee; }
.note { color: #666; font-size: 0.9em; }
"""


def _e(value: Any) -> str:
    return html.escape(str(value))


def _num(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return _e(value)


def table(header: Sequence[str], rows: Iterable[Sequence[Any]], classes: Iterable | None = None) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = []
    for i, row in enumerate(rows):
        cells = []
        for j, value in enumerate(row):
            marks = classes[i] if classes is not None and i < len(classes) else {}
            kinds = [marks[j]] if j in marks else []
            if isinstance(value, str) and not isinstance(value, _Raw):
                kinds.append("text")
            cls = f' class="{" ".join(kinds)}"' if kinds else ""
            cells.append(f"<td{cls}>{value if isinstance(value, _Raw) else _num(value)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


class _Raw(str):
    """HTML that a table cell shows as is."""


def _figure(path: str, caption: str) -> str:
    return f'<figure><img src="{_e(path)}" alt="{_e(caption)}"><figcaption class="note">{_e(caption)}</figcaption></figure>'


def _figures(items: Iterable[tuple[str, str]]) -> str:
    shown = [_figure(path, caption) for path, caption in items]
    return f'<div class="figures">{"".join(shown)}</div>' if shown else ""


def render_html(summary: dict[str, Any]) -> str:
    r = summary["results"]
    # a summary written before the task was a setting is the default task's
    title = f"{str(summary.get('task', DEFAULT_TASK)).capitalize()} experiment"
    parts = [f"<h1>{_e(title)}</h1><p class='note'>written {_e(summary['written'])} "
             f"from {_e(summary['config']['source'])}; the phases took "
             f"{summary['elapsed_s']:.0f} s in all (on {summary['config']['jobs']} processes). "
             "Every number below was measured in this experiment; the book's are beside ours.</p>"]
    parts.append(_headline_section(summary))
    parts += [_skills_section(r.get("skills")), _record_section(r), _models_section(r.get("models")),
              _identification_section(r.get("identification")),
              _detection_section(r.get("detection")), _diagnosis_section(r.get("diagnosis")),
              _recovery_section(r.get("recovery")), _timing_section(r.get("timing")),
              _seconds_section(summary["phase_seconds"])]
    return ("<!doctype html><html><head><meta charset='utf-8'><title>smach_introspection: "
            f"{_e(title.lower())}</title><style>{STYLE}</style></head><body>"
            + "\n".join(p for p in parts if p) + "</body></html>\n")


def _headline_section(summary: dict[str, Any]) -> str:
    rows, marks = [], []
    for key, label in (("identification_accuracy", "skill identification accuracy"),
                       ("detection_f1", "anomaly detection F1"),
                       ("diagnosis_accuracy", "diagnosis accuracy"),
                       ("accidental_recovery_rate", "recovery of accidental anomalies"),
                       ("persistent_recovery_rate", "persistent anomaly passed after one demonstration")):
        ours, target = summary.get(key), TARGETS.get(key)
        book, where = BOOK.get(key, (None, ""))
        rows.append([label, ours, book, target, _Raw(f"<span class='note'>{_e(where)}</span>")])
        marks.append({} if ours is None or target is None else
                     {1: "good" if ours >= target else "bad"})
    return "<h2>Headline</h2>" + table(["", "ours", "book", "target", "book's setting"], rows, marks)


def _skills_section(skills: dict | None) -> str:
    if not skills:
        return ""
    rows = [[name, s["duration_s"], s["samples"], s["path_length_m"], s["reproduction_rmse_mm"]]
            for name, s in skills["skills"].items()]
    return ("<h2>Skills: one DMP per scripted kinesthetic demonstration</h2>"
            + table(["skill", "duration s", "samples", "path m", "DMP reproduction RMSE mm"], rows))


def _record_section(r: dict[str, Any]) -> str:
    rows = []
    for kind, title in (("nominal", "nominal"), ("anomalous", "anomalous"),
                        ("diagnosis_runs", "diagnosis (anomalous executions only)")):
        rec = r.get(kind)
        if rec and rec["runs"]:
            left_out = rec["trials"].get("after_anomaly", 0) + rec["trials"].get("nominal_not_kept", 0)
            rows.append([title, rec["runs"], rec["succeeded"], rec["trials"].get("nominal", 0),
                         rec["trials"].get("anomalous", 0), left_out,
                         ", ".join(f"{k} {v}" for k, v in rec["anomalies"].items()) or "-",
                         rec["sim_time_s"]])
    if not rows:
        return ""
    return ("<h2>Recorded executions</h2>" + table(
        ["recording", "runs", "succeeded", "nominal executions", "anomalous executions",
         "left out (after an anomaly; nominal ones of diagnosis runs)", "injected anomalies",
         "simulated s"], rows))


def _models_section(models: dict | None) -> str:
    if not models:
        return ""
    rows = [[s["skill"], s["nominal"], s["samples"], s["anomalous"], s["active_states"],
             s["fit_seconds"], ", ".join(f"{k} {v:.3g}" for k, v in s["thresholds"].items())]
            for s in models["skills"]]
    classes = ", ".join(f"{k} {v}" for k, v in models["diagnoser_classes"].items())
    return ("<h2>Introspection models</h2>"
            f"<p>{models['features']} features at {models['rate_hz']:g} Hz; level watch on "
            f"{_e(', '.join(models['level']) or 'nothing')}; diagnoser windows: {_e(classes)}; "
            f"trained in {models['seconds']:.0f} s.</p>"
            + table(["skill", "nominal", "samples", "anomalous", "states", "fit s", "thresholds"], rows))


def _identification_section(ident: dict | None) -> str:
    if not ident:
        return ""
    rows = [[family, method, m["executions"], m["accuracy"], m["sample_accuracy"],
             m["reaction_percent"]] for family, methods in ident.items() for method, m in methods.items()]
    book = BOOK["identification_accuracy"][0], BOOK["identification_reaction_percent"][0]
    return ("<h2>Skill identification (book Tables 3.1, 4.2)</h2>"
            + table(["model", "method", "executions", "accuracy", "per-sample accuracy",
                     "reaction % of duration"], rows)
            + f"<p class='note'>Book: accuracy {book[0]:.3f}, reaction {book[1]} %.</p>")


def _detection_section(det: dict | None) -> str:
    if not det:
        return ""
    keys = ("tp", "fp", "tn", "fn", "precision", "recall", "f1", "accuracy",
            "mean_detection_delay", "nominal_flagged_rate")
    rows = [[family, method, *[m[k] for k in keys]]
            for family, methods in det["results"].items() for method, m in methods.items()]
    marks = [{0: "good"} if (row[0], row[1]) == (det["family"], det["headline"]) else {} for row in rows]
    per_skill = [[s, *[m[k] for k in keys]] for s, m in det["per_skill"].items()]
    labels = [[label, v["executions"], v["recall"]] for label, v in det["recall_per_label"].items()]
    figures = _figures((f"detection/{f}", f) for f in det["figures"])
    header = ["tp", "fp", "tn", "fn", "precision", "recall", "F1", "accuracy", "delay s",
              "nominal flagged"]
    return (f"<h2>Anomaly detection (book Tables 4.3, 4.5)</h2>"
            f"<p>Headline: <b>{_e(det['headline'])}</b> of {_e(det['family'])} (the live "
            "container's detectors). Folds over recorded runs: every held-out execution comes "
            "from a cell its models never saw.</p>"
            + table(["model", "detector", *header], rows, marks)
            + f"<h3>Per skill ({_e(det['headline'])})</h3>" + table(["skill", *header], per_skill)
            + "<h3>Recall per anomaly label</h3>" + table(["label", "executions", "recall"], labels)
            + "<p class='note'>Book (kitting): hidden-state P 0.84, R 0.76, F1 0.80, accuracy "
              "0.910; gradient F1 0.64, accuracy 0.861.</p>" + figures)


def _diagnosis_section(diag: dict | None) -> str:
    if not diag:
        return ""
    rows = [[name, m["windows"], m["accuracy"], m["macro_f1"]] for name, m in diag["methods"].items()]
    out = ["<h2>Diagnosis (book Tables 5.1, 5.2)</h2>",
           table(["method", "windows", "accuracy", "macro F1"], rows),
           f"<p class='note'>{diag['skipped']} windows skipped (too close to an execution's start "
           f"or end). Book: 0.971 (HDPHMM-AR-moVB, 7 classes).</p>"]
    curve = diag.get("learning_curve") or []
    if len(curve) > 1:
        rows = [[p["train_fraction"], round(p["trained_per_fold"]), p["accuracy"], p["macro_f1"]]
                for p in curve]
        out.append(f"<h3>Learning curve: {_e(diag['headline'])}</h3>"
                   + table(["share of each training fold", "training windows", "accuracy",
                            "macro F1"], rows)
                   + "<p class='note'>Every fold's test windows are the same as above; only "
                     "its training set is cut (per class, at least one of each). Accuracy "
                     "still rising at the full share says more anomalous recordings "
                     "would pay.</p>")
    for name, m in diag["methods"].items():
        classes = m["classes"]
        confusion = [[c, *row] for c, row in zip(classes, m["confusion"])]
        out.append(f"<h3>Confusion matrix: {_e(name)} (rows true, columns diagnosed)</h3>"
                   + table(["", *classes], confusion))
    out.append(_figures((f"diagnosis/{f}", f) for f in diag["figures"]))
    return "".join(out)


def _recovery_section(rec: dict | None) -> str:
    if not rec:
        return ""
    out = ["<h2>Recovery (book Tables 4.1, 6.1)</h2>"]
    for kind, s in rec.items():
        rows = [[label, c["attempted"], c["succeeded"],
                 c["succeeded"] / c["attempted"] if c["attempted"] else None]
                for label, c in s["recoveries"].items()]
        out.append(f"<h3>{_e(kind)}: {s['runs']} runs</h3>")
        placed = [] if s.get("placed_rate") is None else [["objects placed", s["placed_rate"]]]
        out.append(table(["", "value"], [
            ["runs completed", s["completion_rate"]], *placed,
            ["anomalies injected", s["anomalies_injected"]],
            ["... recovered from (run completed, no demonstration before the next one)",
             s["anomaly_recovery_rate"]],
            ["... in runs with no demonstration at all", s.get("anomaly_recovery_rate_strict")],
            ["demonstrations before a run's first anomaly", s.get("unattributed_demonstrations")],
            ["human requests", s["human_requests"]],
            ["completed after the last request", s["unaided_rate_after_learning"]],
            ["runs after the first demonstration", s["runs_after_demonstration"]],
            ["... completed with nobody asked", s["unaided_after_demonstration_rate"]],
            ["... completed without another demonstration", s["no_demonstration_after_demonstration_rate"]],
            ["... no request after a contact with the obstacle", s["obstacle_unaided_after_demonstration_rate"]],
            ["taught behaviours", ", ".join(s["taught"]) or "-"]]))
        out.append(table(["anomaly", "recoveries", "succeeded", "rate"], rows))
        if s["reverse_distribution"]:
            dist = [[d["label"], d["behaviour"], ", ".join(f"{k} {v:.2f}" for k, v in
                                                           d["probabilities"].items())]
                    for d in s["reverse_distribution"]]
            out.append("<h4>Learned reverse distribution (Table 6.1)</h4>"
                       + table(["anomaly", "in behaviour", "re-enter: probability"], dist))
        out.append(_figures((f"recovery/{files['png']}", f"{kind}: task graph {when}")
                            for when, files in s.get("graphs", {}).items() if "png" in files))
    out.append("<p class='note'>Book: reverse execution 85-93 % (4.4.4); wall collision after one "
               "demonstration 80.95 % (6.7.2).</p>")
    return "".join(out)


def _timing_section(t: dict | None) -> str:
    if not t:
        return ""
    f = t["flatness"]
    rows = [["mean per sample", f"{t['mean_us']:.1f} µs"], ["median", f"{t['median_us']:.1f} µs"],
            ["99th percentile", f"{t['p99_us']:.1f} µs"], ["max", f"{t['max_us']:.1f} µs"],
            ["plain peer, mean", f"{t['peer_mean_us']:.1f} µs ({t['peer_ratio']:.1f}x ours)"],
            ["share of a 10 ms sensor period", f"{t['period_share']:.4f}"],
            ["whole paths per sensor period", t["paths_per_period"]],
            ["cost late / early in one long execution",
             f"{f['late_over_early']} ({f['samples']} samples of {f['skill']})"]]
    return (f"<h2>Online path timing</h2><p>Features, identification over {t['skills']} skill "
            f"models and the running skill's monitor, replayed on {t['executions']} recorded "
            f"executions ({t['samples']} samples), one core.</p>" + table(["", ""], rows))


def _seconds_section(seconds: dict[str, float]) -> str:
    return "<h2>Phases</h2>" + table(["phase", "seconds"], [[k, v] for k, v in seconds.items()])
