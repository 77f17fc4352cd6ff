"""The online path's cost per sample with a trained bundle, replayed on recordings.

Per raw sample, as the live monitors do it: the bundle's feature pipeline on the
channels it reads, skill identification over every skill model in one ``FilterBank``
step, and the running skill's monitor (its filter, detectors and level watch). The peer,
timed on the same samples in the same run, is the same path written plainly: the
vectorised ``transform`` on one row and one ``OnlineFilter`` per skill model stepped one
after another. Flatness: one monitor follows every recorded execution of a skill back to back, as one
long execution, and the cost of its last blocks of samples is compared with its first
(the cost must not grow with the length of an execution).
"""
from __future__ import annotations

import time
from typing import Any, Mapping, Sequence

import numpy as np

from smach_introspection.introspection.identification import SkillIdentifier

CLOCK = time.perf_counter
BLOCK = 200  # samples per timed block of the flatness stream


def online_step(pipeline: Any, introspectors: Mapping[str, Any], skill: str):
    """One raw sample through the online path as the live monitors run it: returns
    ``step(raw) -> anomalous`` (identification over every skill, ``skill``'s monitor)."""
    identifier = SkillIdentifier({s: i.model_ for s, i in introspectors.items()})
    monitor = introspectors[skill].monitor()
    features = np.empty(pipeline.n_features)

    def step(raw: np.ndarray) -> bool:
        x = pipeline.transform_sample(raw, out=features)
        identifier.step(x)
        return monitor.step(x).anomalous
    return step


def plain_step(pipeline: Any, introspectors: Mapping[str, Any], skill: str):
    """The peer: the same path written plainly (vectorised ``transform`` on one row, one
    ``OnlineFilter`` per skill model stepped one after another)."""
    filters = [i.model_.online_filter() for i in introspectors.values()]
    monitor = introspectors[skill].monitor()

    def step(raw: np.ndarray) -> bool:
        x = pipeline.transform(raw[None])[0]
        max(range(len(filters)), key=lambda k: filters[k].step(x).loglik)
        return monitor.step(x).anomalous
    return step


def _per_sample(make_step, executions: Sequence[tuple[str, np.ndarray]]) -> np.ndarray:
    """Seconds per sample, every sample of every execution (a fresh path each)."""
    costs = []
    for skill, raw in executions:
        step = make_step(skill)
        step(raw[0])  # the first sample of a path: caches, not the steady cost
        for row in raw[1:]:
            t0 = CLOCK()
            step(row)
            costs.append(CLOCK() - t0)
    return np.asarray(costs)


def time_online_path(bundle: Any, executions: Sequence[tuple[str, np.ndarray]],
                     long_run: tuple[str, np.ndarray], repeats: int = 3,
                     period: float = 0.01) -> dict[str, Any]:
    """``executions``: (skill, raw samples of the bundle's input channels) pairs, timed
    sample by sample; ``long_run``: (skill, samples) followed by one monitor as one long
    execution, for the flatness figure (at least ``6 * BLOCK`` samples). Returns the
    figures of the report's timing table, all measured here."""
    if not executions:
        raise ValueError("no executions to replay")
    unknown = sorted({s for s, _ in [*executions, long_run]} - set(bundle.introspectors))
    if unknown:
        raise ValueError(f"skills without a model in the bundle: {unknown}")
    pipeline, intros = bundle.pipeline, bundle.introspectors
    ours = np.median([_per_sample(lambda s: online_step(pipeline, intros, s), executions)
                      for _ in range(repeats)], axis=0)
    peer = np.median([_per_sample(lambda s: plain_step(pipeline, intros, s), executions)
                      for _ in range(max(1, repeats // 2))], axis=0)
    skill, stream = long_run
    if len(stream) < 6 * BLOCK:
        raise ValueError(f"the long run needs >= {6 * BLOCK} samples, got {len(stream)}")
    step = online_step(pipeline, intros, skill)
    step(stream[0])
    blocks = []
    for b in range(1, len(stream) // BLOCK):
        t0 = CLOCK()
        for row in stream[b * BLOCK:(b + 1) * BLOCK]:
            step(row)
        blocks.append((CLOCK() - t0) / BLOCK)
    mean = float(ours.mean())
    edge = max(3, len(blocks) // 10)   # the first and the last tenth of the long run
    return {
        "samples": int(len(ours)),
        "executions": len(executions),
        "skills": len(bundle.introspectors),
        "mean_us": round(mean * 1e6, 2),
        "median_us": round(float(np.median(ours)) * 1e6, 2),
        "p99_us": round(float(np.percentile(ours, 99)) * 1e6, 2),
        "max_us": round(float(ours.max()) * 1e6, 2),
        "peer_mean_us": round(float(peer.mean()) * 1e6, 2),
        "peer_ratio": round(float(peer.mean()) / mean, 2),
        "period_share": round(mean / period, 5),
        "paths_per_period": int(period / mean),  # whole paths that fit in a sensor period
        "flatness": {"skill": skill, "samples": int(len(stream)),
                     "late_over_early": round(float(np.median(blocks[-edge:])
                                                    / np.median(blocks[:edge])), 3)},
    }
