"""Segmentation of whole-task demonstrations (step 2 of ``tasks.task_learning``): a
sticky HDP-VAR(1)-HMM fitted jointly on all demonstrations, each demonstration's
decoded path cut into runs of one hidden state, short runs merged into a neighbour."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .recording import SIGNALS, WholeTaskDemo, true_segments


@dataclass(frozen=True)
class SegmentationConfig:
    """The model and the post-processing of the segmentation."""

    signals: tuple[str, ...] = ("position", "velocity", "gripper")
    rate_hz: float = 10.0          # downsampled rate the model sees
    family: str = "shdp-var"       # of config/models.yaml; the keys below override it
    n_states: int = 12             # weak-limit truncation K (more than the 7 skills)
    n_iter: int = 150
    kappa: float = 50.0
    #: weight (in samples) of the MNIW prior's mean M = 0 on the VAR coefficients. With
    #: the book's 10 (K = 10 I) smooth 10-20 Hz data can make a state a near random walk
    #: (A ~ I), blind to where the hand is and how wide the gripper: pick (down) and lift
    #: (up) then share one state (3 of 4 fits on seeds 0-5 lost a skill so). 300 pulls A
    #: towards 0, so a state's intercept (its level) counts too (0 of 8 fits lost one).
    #: Chosen on the demonstrations of seeds 0-5 (2 objects), checked on seeds 100-105
    #: (README).
    prior_strength: float = 300.0
    min_duration: float = 0.5      # s: shorter runs of a state are merged away
    decoder: str = "viterbi"       # or "posterior" (the book's eq. 6.1, per-sample argmax)
    seed: int = 0
    model_config: str | None = None   # path of a models.yaml (None: the package's)

    def __post_init__(self) -> None:
        unknown = [s for s in self.signals if s not in SIGNALS]
        if unknown or not self.signals:
            raise ValueError(f"unknown signals {unknown or list(self.signals)} (known: {sorted(SIGNALS)})")
        if self.rate_hz <= 0 or self.min_duration < 0:
            raise ValueError("rate_hz must be positive and min_duration >= 0")
        if self.n_states < 2 or self.n_iter < 1:
            raise ValueError(f"need n_states >= 2 and n_iter >= 1, got {self.n_states}, {self.n_iter}")
        if self.decoder not in ("viterbi", "posterior"):
            raise ValueError(f"decoder must be viterbi or posterior, got {self.decoder!r}")


@dataclass(frozen=True)
class Segment:
    """Samples ``start`` .. ``end`` (exclusive, at the demonstration's rate) of
    demonstration ``demo``, in hidden state ``state``."""

    demo: int
    state: int
    start: int
    end: int

    @property
    def length(self) -> int:
        return self.end - self.start


def standardise(sequences: Sequence[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """z-scores with one mean and scale over all sequences (a constant column keeps
    scale 1), so that every demonstration is in the same units."""
    stacked = np.concatenate(sequences)
    mean, scale = stacked.mean(axis=0), stacked.std(axis=0)
    scale[scale < 1e-12] = 1.0
    return [(s - mean) / scale for s in sequences], mean, scale


def merge_short_runs(labels: np.ndarray, min_length: int) -> np.ndarray:
    """Relabel every run shorter than ``min_length`` samples as its longer neighbour
    (the shortest run first, until none is left), so that a state visited for a few
    samples at a transition does not make a segment of its own."""
    labels = np.asarray(labels).copy()
    while True:
        runs = true_segments(labels)
        if len(runs) < 2:
            return labels
        i = min(range(len(runs)), key=lambda r: runs[r][2] - runs[r][1])
        label, start, end = runs[i]
        if end - start >= min_length:
            return labels
        before = runs[i - 1] if i > 0 else None
        after = runs[i + 1] if i + 1 < len(runs) else None
        neighbour = max((r for r in (before, after) if r is not None), key=lambda r: r[2] - r[1])
        labels[start:end] = neighbour[0]


def segments_from_labels(labels: Sequence[np.ndarray], min_length: int = 1) -> list[Segment]:
    """The runs of every demonstration's state path, short ones merged."""
    out = []
    for d, z in enumerate(labels):
        for state, start, end in true_segments(merge_short_runs(np.asarray(z), min_length)):
            out.append(Segment(d, int(state), start, end))
    return out


def segment_demos(demos: Sequence[WholeTaskDemo], config: SegmentationConfig | None = None
                  ) -> tuple[list[np.ndarray], Any]:
    """Fit the sticky HDP-VAR-HMM on all demonstrations together; return each
    demonstration's state path at its own rate (the downsampled path held) and the
    fitted model."""
    from smach_introspection.models.config import load_model_config

    config = config or SegmentationConfig()
    if not demos:
        raise ValueError("no demonstrations to segment")
    step = max(1, int(round(1.0 / (config.rate_hz * float(np.median(np.diff(demos[0].times)))))))
    raw = [d.signals(config.signals)[::step] for d in demos]
    sequences, _, _ = standardise(raw)
    model = load_model_config(config.model_config).make(
        config.family, n_states=config.n_states, n_iter=config.n_iter, kappa=config.kappa,
        prior_strength=config.prior_strength, random_state=config.seed)
    model.fit(sequences)
    paths = []
    for demo, seq in zip(demos, sequences):
        z = model.predict(seq) if config.decoder == "viterbi" else model.predict_proba(seq).argmax(axis=1)
        paths.append(np.repeat(z, step)[:len(demo)])
    return paths, model
