"""``docs/results.md``: the headline tables of measured experiments (one, or one per
task), written from their ``summary.json`` so that the page never says what a run did
not measure.

The page is generated, never edited by hand (``smach-introspection results``). It is
dated by the summary's ``written`` time and names the commit and the command that
produced it. The book's numbers and the targets are ``report.BOOK`` and
``report.TARGETS``, the same the HTML report shows.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path
from typing import Any, Iterable, Sequence

from smach_introspection.storage import atomic_write, read_json_object
from smach_introspection.tasks.registry import DEFAULT_TASK

from .report import BOOK, TARGETS

#: summary.json's headline keys, in the order and with the words of the page
HEADLINE = (
    ("identification_accuracy", "skill identification accuracy"),
    ("detection_f1", "anomaly detection F1 (the live detectors)"),
    ("diagnosis_accuracy", "diagnosis accuracy"),
    ("accidental_recovery_rate", "accidental anomalies recovered from, per anomaly"),
    ("accidental_recovery_rate_strict", "... counting every anomaly of a run with a demonstration as not recovered"),
    ("persistent_recovery_rate", "persistent obstacle passed with nobody asked, after one demonstration"),
)


class ResultsPageError(ValueError):
    """A summary that cannot make a results page."""


def _cell(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub Markdown table; the first column is left-aligned, the others right."""
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |",
             "|" + "|".join([":---"] + ["---:"] * (len(header) - 1)) + "|"]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _headline(summary: dict[str, Any]) -> str:
    rows = []
    for key, label in HEADLINE:
        if key not in summary:
            continue
        book = BOOK.get(key, (None, ""))[0]
        rows.append([label, summary[key], book, TARGETS.get(key)])
    if summary.get("online_us_per_sample") is not None:
        ratio = summary.get("online_peer_ratio")
        rows.append(["online path, µs per sample", f"{summary['online_us_per_sample']:.1f}"
                     + (f" ({ratio:.1f}x faster than a plain peer)" if ratio else ""), None, None])
    if not rows:
        raise ResultsPageError("summary.json has none of the headline numbers")
    return "## Headline\n\n" + markdown_table(["", "ours", "book", "target"], rows)


def _recorded(results: dict[str, Any]) -> str:
    rows = []
    for kind, title in (("nominal", "nominal"), ("anomalous", "anomalous"),
                        ("diagnosis_runs", "diagnosis runs (anomalous executions only)")):
        rec = results.get(kind)
        if rec and rec.get("runs"):
            trials = rec.get("trials", {})
            rows.append([title, rec["runs"], rec.get("succeeded"), trials.get("nominal", 0),
                         trials.get("anomalous", 0), sum(rec.get("anomalies", {}).values())])
    if not rows:
        return ""
    return ("## Recorded executions\n\n" + markdown_table(
        ["recording", "runs", "succeeded", "nominal executions", "anomalous executions",
         "injected anomalies"], rows))


def _detection(det: dict[str, Any] | None) -> str:
    if not det:
        return ""
    family, headline = det["family"], det["headline"]
    methods = det["results"][family]
    rows = [[f"**{name}**" if name == headline else name, m["precision"], m["recall"], m["f1"],
             m["accuracy"], m["nominal_flagged_rate"]] for name, m in methods.items()]
    out = [f"## Anomaly detection ({family}, folds over recorded runs)\n",
           f"The headline is **{headline}**, the detectors the live container uses.\n",
           markdown_table(["detector", "precision", "recall", "F1", "accuracy",
                           "nominal executions flagged"], rows)]
    labels = det.get("recall_per_label") or {}
    if labels:
        out += ["", markdown_table(["anomaly", "executions", f"recall ({headline})"],
                                   [[k, v["executions"], v["recall"]] for k, v in labels.items()])]
    return "\n".join(out)


def _diagnosis(diag: dict[str, Any] | None) -> str:
    if not diag:
        return ""
    rows = [[name, m["windows"], m["accuracy"], m["macro_f1"]] for name, m in diag["methods"].items()]
    out = ["## Diagnosis\n", markdown_table(["method", "windows", "accuracy", "macro F1"], rows)]
    curve = diag.get("learning_curve") or []
    if len(curve) > 1:
        out += ["", f"Learning curve of `{diag['headline']}` (the same test windows in every row):", "",
                markdown_table(["share of each training fold", "training windows", "accuracy", "macro F1"],
                               [[p["train_fraction"], round(p["trained_per_fold"]), p["accuracy"],
                                 p["macro_f1"]] for p in curve])]
    return "\n".join(out)


def _recovery(rec: dict[str, Any] | None) -> str:
    if not rec:
        return ""
    keys = (("runs", "runs"), ("completion_rate", "runs completed"),
            ("anomalies_injected", "anomalies injected"),
            ("anomaly_recovery_rate", "anomalies recovered from"),
            ("anomaly_recovery_rate_strict", "... in runs with no demonstration"),
            ("human_requests", "human requests"),
            ("obstacle_unaided_after_demonstration_rate",
             "persistent obstacle passed with nobody asked, after the first demonstration"))
    kinds = list(rec)
    rows = [[label, *[rec[k].get(key) for k in kinds]] for key, label in keys]
    rows.append(["taught behaviours", *[", ".join(rec[k].get("taught", [])) or "-" for k in kinds]])
    return "## Recovery\n\n" + markdown_table(["", *kinds], rows)


def _timing(t: dict[str, Any] | None) -> str:
    if not t:
        return ""
    rows = [["mean per sample", f"{t['mean_us']:.1f} µs"],
            ["99th percentile", f"{t['p99_us']:.1f} µs"],
            ["plain peer, mean", f"{t['peer_mean_us']:.1f} µs"],
            ["share of a 10 ms sensor period", f"{t['period_share']:.4f}"]]
    return (f"## Online path\n\nFeatures, identification over {t['skills']} skill models and the "
            f"running skill's monitor, replayed on {t['executions']} recorded executions, one core.\n\n"
            + markdown_table(["", ""], rows))


def _task_parts(summary: dict[str, Any], commit: str, command: str) -> list[str]:
    """The sentence that says what measured ``summary``, and its sections."""
    config = summary.get("config") or {}
    written = str(summary.get("written", "")).partition("T")[0] or "an unknown date"
    details = ([f"config `{config['source']}`"] if config.get("source") else []) + (
        [f"{config['jobs']} processes"] if config.get("jobs") else [])
    where = f" ({', '.join(details)})" if details else ""
    elapsed = summary.get("elapsed_s")
    results = summary.get("results") or {}
    return [
        f"The latest measured run of the {summary.get('task', DEFAULT_TASK)} experiment: `{command}` "
        f"at commit `{commit}`{where}, "
        f"written {written}" + (f"; its phases took {elapsed:.0f} s." if elapsed is not None else ".")
        + " How the numbers are measured: [the experiment](experiment.md).",
        _headline(summary), _recorded(results), _detection(results.get("detection")),
        _diagnosis(results.get("diagnosis")), _recovery(results.get("recovery")),
        _timing(results.get("timing")),
    ]


def results_markdown(summaries: dict[str, Any] | Sequence[dict[str, Any]], commit: str,
                     command: str | Sequence[str]) -> str:
    """The results page of one or more experiments' ``summary.json`` (as loaded), each
    measured by its ``command`` (one for all, or one per summary). With several, each
    task gets a section of its own."""
    if not commit or not command:
        raise ResultsPageError("the page needs the commit and the command that measured it")
    summaries = [summaries] if isinstance(summaries, dict) else list(summaries)
    commands = [command] * len(summaries) if isinstance(command, str) else list(command)
    if not summaries or len(commands) != len(summaries):
        raise ResultsPageError(f"{len(summaries)} summaries need one command or one each, "
                               f"got {len(commands)}")
    parts = ["# Results",
             "<!-- Generated by `smach-introspection results` from summary.json; do not edit by hand. -->"]
    if len(summaries) == 1:
        parts += _task_parts(summaries[0], commit, commands[0])
    else:
        tasks = [str(s.get("task", DEFAULT_TASK)) for s in summaries]
        parts.append("The latest measured experiments of the tasks " + ", ".join(f"[{t}](#{t})" for t in tasks)
                     + ", each with its default config.")
        for task, summary, cmd in zip(tasks, summaries, commands):
            parts.append(f"## {task}")
            parts += [re.sub(r"^## ", "### ", part, flags=re.M)
                      for part in _task_parts(summary, commit, cmd) if part]
    return "\n\n".join(p for p in parts if p) + "\n"


def current_commit(directory: str | Path = ".") -> str:
    """The short hash of HEAD in ``directory``'s git checkout ("" outside one)."""
    try:
        done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=directory,
                              capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def write_results_page(summary_paths: str | Path | Sequence[str | Path], out: str | Path, commit: str,
                       command: str | Sequence[str]) -> Path:
    """Read the summaries and write their page to ``out`` atomically."""
    paths = [Path(summary_paths)] if isinstance(summary_paths, (str, Path)) else [Path(p) for p in summary_paths]
    summaries = [read_json_object(path, "summary", ResultsPageError) for path in paths]
    try:
        text = results_markdown(summaries, commit, command)
    except (KeyError, TypeError) as error:
        raise ResultsPageError(f"{', '.join(map(str, paths))}: not summary.json files of experiments "
                               f"({error!r})") from None
    return atomic_write(out, text)
