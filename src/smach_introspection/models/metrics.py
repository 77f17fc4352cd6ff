"""Comparing learned state sequences with known ones."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment


def matched_accuracy(true: Sequence[np.ndarray], learned: Sequence[np.ndarray]) -> float:
    """Fraction of samples labelled correctly after the best one-to-one matching of
    learned states to true ones (Hungarian algorithm); extra learned states count as
    errors."""
    t = np.concatenate(true).astype(np.int64)
    z = np.concatenate(learned).astype(np.int64)
    if t.shape != z.shape:
        raise ValueError(f"label sequences differ in length: {t.shape} vs {z.shape}")
    table = np.zeros((t.max() + 1, z.max() + 1))
    np.add.at(table, (t, z), 1)
    rows, cols = linear_sum_assignment(-table)
    return float(table[rows, cols].sum() / len(t))


def switch_rate(labels: Sequence[np.ndarray]) -> float:
    """State changes per sample."""
    changes = sum(int(np.count_nonzero(np.diff(z))) for z in labels)
    return changes / max(sum(len(z) - 1 for z in labels), 1)
