"""Checking and shaping the sequences the models learn from: a list of (T_n, d) float
arrays of different lengths. Every model goes through :func:`as_sequences`, so bad
input fails here with a message naming the sequence, sample and channel, instead of
deep inside a sampler as a NaN."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

SequencesLike = ArrayLike | Sequence[ArrayLike]


def as_sequences(sequences: SequencesLike, *, n_features: int | None = None,
                 min_length: int = 1, order: int = 0) -> list[np.ndarray]:
    """``sequences`` as a list of C-contiguous float64 (T_n, d) arrays.

    A single 2-D array is one sequence. Raises ValueError for: no sequences, a sequence
    that is not 2-D, NaN or inf, a channel count different from ``n_features`` (or from
    the first sequence), and a sequence shorter than ``min_length`` (``order`` only
    words the message: a VAR(r) model needs r + 1 samples for one transition).
    """
    if isinstance(sequences, np.ndarray):
        items = [sequences] if sequences.ndim == 2 else None
        if items is None:
            raise ValueError(
                f"expected a 2-D array (samples x channels) or a list of them, got an array "
                f"of shape {sequences.shape}; for one channel use x[:, None]")
    else:
        items = list(sequences)
    if not items:
        raise ValueError("no sequences given")
    out = []
    for index, item in enumerate(items):
        try:
            array = np.ascontiguousarray(item, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"sequence {index} is not numeric: {error}") from None
        if array.ndim != 2:
            raise ValueError(f"sequence {index} must be 2-D (samples x channels), "
                             f"got shape {array.shape}")
        if n_features is None:
            n_features = array.shape[1]
        if array.shape[1] != n_features:
            raise ValueError(f"sequence {index} has {array.shape[1]} channels, "
                             f"expected {n_features}")
        if array.shape[0] < min_length:
            need = (f"a VAR({order}) model needs at least {min_length}" if order
                    else f"at least {min_length} needed")
            raise ValueError(f"sequence {index} has {array.shape[0]} samples; {need}")
        bad = ~np.isfinite(array)
        if bad.any():
            sample, channel = np.argwhere(bad)[0]
            raise ValueError(f"sequence {index} has {int(bad.sum())} NaN or infinite "
                             f"values (first at sample {sample}, channel {channel})")
        out.append(array)
    return out


def regressors(sequence: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """The targets y_t and regressors x_t = [y_{t-1}, ..., y_{t-r}, 1] of one sequence,
    for t = r .. T-1: pairs never cross a sequence boundary, and the first r samples
    are conditioned on (they have no full lag vector)."""
    length, dim = sequence.shape
    count = length - order
    x = np.empty((count, dim * order + 1))
    for lag in range(1, order + 1):
        x[:, (lag - 1) * dim:lag * dim] = sequence[order - lag:length - lag]
    x[:, -1] = 1.0
    return sequence[order:], x
