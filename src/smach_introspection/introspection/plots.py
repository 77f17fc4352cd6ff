"""Figures of an evaluation, as PNG files (matplotlib's Agg backend: no display needed):
log-likelihood curves with their thresholds and flags (book Fig. 4.13-4.14), the ROC of
the mu - c sigma detector over c, signals with injected and flagged anomalies, and
diagnosis confusion matrices."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .evaluation import HeldOutTrace


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def roc_over_c(traces: Sequence[HeldOutTrace], tolerance: float,
               constants: np.ndarray | None = None) -> dict:
    """False-positive rate (nominal executions flagged) and recall (anomalous ones
    flagged within +-tolerance of an anomaly) of F1 = mu - c sigma for every c, from one
    pass: an execution is flagged at c exactly when c < max_t z_t over the samples that
    count."""
    nominal, near, early = [], [], []
    for trace in traces:
        z, times = trace.zscore, trace.execution.times
        valid = ~np.isnan(z)
        if not trace.execution.anomaly_times:
            nominal.append(np.max(z[valid]) if valid.any() else -np.inf)
            continue
        onset = min(trace.execution.anomaly_times)
        close = valid & np.any([np.abs(times - t) <= tolerance
                                for t in trace.execution.anomaly_times], axis=0)
        before = valid & (times < onset - tolerance)
        near.append(np.max(z[close]) if close.any() else -np.inf)
        early.append(np.max(z[before]) if before.any() else -np.inf)
    nominal, near, early = map(np.asarray, (nominal, near, early))
    finite = np.concatenate([v[np.isfinite(v)] for v in (nominal, near, early)] or [[0.0]])
    if constants is None:
        constants = np.unique(np.concatenate([[0.0], np.clip(finite, 0, None)]))
    fpr = np.array([np.mean(nominal > c) if nominal.size else 0.0 for c in constants])
    recall = np.array([np.mean(near > c) if near.size else 0.0 for c in constants])
    return {"c": constants, "false_positive_rate": fpr, "recall": recall}


def plot_loglik(traces: Sequence[HeldOutTrace], method: str, path: Path, skill: str) -> Path:
    """Held-out nominal log-likelihood curves (grey), one anomalous execution with its
    flags, and that detector's threshold, for one skill."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    shown = [t for t in traces if t.skill == skill]
    anomalous = [t for t in shown if t.execution.anomaly_times]
    for trace in shown:
        if not trace.execution.anomaly_times:
            ax.plot(_relative(trace), trace.loglik, color="0.7", lw=0.8)
    if anomalous:
        trace = anomalous[0]
        times = _relative(trace)
        ax.plot(times, trace.loglik, color="C0", lw=1.4, label="anomalous execution")
        if method in ("loglik",):
            ax.plot(times, trace.thresholds[method], color="C3", lw=1.2, label="threshold")
        flags = trace.flags[method]
        ax.plot(times[flags], trace.loglik[flags], "x", color="C3", label=f"{method} flags")
        for when in trace.execution.anomaly_times:
            ax.axvline(when - trace.execution.times[0], color="k", ls="--", lw=1,
                       label="labelled anomaly")
    ax.set(xlabel="time in the skill [s]", ylabel="cumulative log-likelihood L_t",
           title=f"{skill}: held-out nominal (grey) and anomalous executions")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower left", fontsize=8)
    return _save(fig, path)


def plot_roc(roc: dict, path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.plot(roc["false_positive_rate"], roc["recall"], "-o", ms=2)
    ax.plot([0, 1], [0, 1], color="0.8", lw=0.8)
    ax.set(xlabel="nominal executions flagged", ylabel="recall", xlim=(0, 1), ylim=(0, 1),
           title="ROC of mu - c sigma over c")
    return _save(fig, path)


def plot_confusion(confusion: Sequence[Sequence[int]], classes: Sequence[str],
                   path: Path, title: str) -> Path:
    plt = _pyplot()
    matrix = np.asarray(confusion)
    fig, ax = plt.subplots(figsize=(1.2 + 0.8 * len(classes), 1.0 + 0.8 * len(classes)))
    ax.imshow(matrix, cmap="Blues")
    for (i, j), value in np.ndenumerate(matrix):
        ax.text(j, i, str(value), ha="center", va="center",
                color="white" if value > matrix.max() / 2 else "black")
    ax.set_xticks(range(len(classes)), classes, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(classes)), classes, fontsize=8)
    ax.set(xlabel="diagnosed", ylabel="true", title=title)
    return _save(fig, path)


def plot_signals(traces: Sequence[HeldOutTrace], method: str, names: Sequence[str], path: Path,
                 examples: int = 4) -> Path:
    """Force norm of a few anomalous held-out executions, with the labelled onset and
    the samples ``method`` flagged (the book's Fig. 4.13 kind of picture)."""
    plt = _pyplot()
    column = names.index("wrench.force.norm") if "wrench.force.norm" in names else 0
    anomalous = [t for t in traces if t.execution.anomaly_times]
    by_label: dict[str, HeldOutTrace] = {}
    for trace in anomalous:   # one example per label first, in a fixed order
        label = trace.execution.labels[0] if trace.execution.labels else "anomaly"
        by_label.setdefault(label, trace)
    shown = list(by_label.values())[:examples] or anomalous[:examples]
    fig, axes = plt.subplots(max(1, len(shown)), 1, figsize=(8, 2.2 * max(1, len(shown))),
                             squeeze=False)
    for ax, trace in zip(axes[:, 0], shown):
        times = trace.execution.times - trace.execution.times[0]
        signal = trace.execution.features[:, column]
        ax.plot(times, signal, color="C0", lw=1.2, label=names[column] if names else "signal")
        for when in trace.execution.anomaly_times:
            ax.axvline(when - trace.execution.times[0], color="k", ls="--", lw=1,
                       label="injected")
        flags = np.asarray(trace.flags.get(method, np.zeros(len(times), bool)), bool)
        if flags.any():
            ax.plot(times[flags], signal[flags], "x", color="C3", ms=5, label=f"{method} flags")
        label = ", ".join(trace.execution.labels) or "anomaly"
        ax.set(ylabel="N", title=f"{trace.skill}: {label}")
        ax.legend(loc="upper left", fontsize=7)
    axes[-1, 0].set_xlabel("time in the skill [s]")
    return _save(fig, path)


def _relative(trace: HeldOutTrace) -> np.ndarray:
    return trace.execution.times - trace.execution.times[0]


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(path)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
