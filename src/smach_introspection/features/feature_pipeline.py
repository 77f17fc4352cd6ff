"""What a skill model is saved with: extractor + channel set + scaler, as one JSON.

    pipeline = FeaturePipeline(FeatureExtractor(), channels="wrench+twist", scaler=Standardizer())
    pipeline.fit([trial.values for trial in nominal_trials])   # raw (T_i, 76) sequences
    X = pipeline.transform(raw_matrix)                          # (T, d) model input
    y = pipeline.transform_sample(raw_vector, out=y)           # online, one sample
    save_pipeline(pipeline, model_dir / "features.json")

The scaler is fitted on the selected features of nominal data only. ``rate_hz`` records
the grid the model was trained on, so the online side synchronises at the same rate.
``transform_sample`` is one compiled call (extract, select, scale) writing into ``out``;
it reuses an internal buffer, so one pipeline serves one thread.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from numba import njit

from smach_introspection import __version__
from smach_introspection.storage import atomic_write

from .channel_sets import ChannelSetError, resolve_channels
from .extract import Extractor, FeatureError, check_columns, extractor_from_dict, run_plan
from .resample import resample
from .scaling import FeatureFileError, Scaler, Standardizer, read_json, scaler_from_dict

PIPELINE_FORMAT = "smach_introspection.feature_pipeline"
PIPELINE_VERSION = 1


@njit(cache=True)
def _pipeline_sample(x, ops, src, full, index, offset, scale, shift, out):
    run_plan(x, ops, src, full)
    for j in range(index.shape[0]):
        out[j] = (full[index[j]] - offset[j]) / scale[j] + shift
    return out


@dataclass
class FeaturePipeline:
    """Raw vectors -> scaled model input: ``extractor``, then the ``channels`` spec (see
    ``channel_sets``), then ``scaler`` (None: no scaling)."""

    extractor: Extractor
    channels: str = "all"
    scaler: Scaler | None = field(default_factory=Standardizer)
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.channels, str):  # a list of items: one spec string
            self.channels = ",".join(str(c) for c in self.channels)
        if self.rate_hz is not None and not (
                isinstance(self.rate_hz, (int, float)) and not isinstance(self.rate_hz, bool)
                and math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be positive or None, got {self.rate_hz!r}")
        self._index = np.array(resolve_channels(self.channels, self.extractor.feature_names), dtype=np.int64)
        self._full = np.empty(self.extractor.n_features)
        self._sync_scaler()

    # -- description ------------------------------------------------------------------

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The names of the model's input columns."""
        names = self.extractor.feature_names
        return tuple(names[i] for i in self._index)

    @property
    def input_channels(self) -> tuple[str, ...]:
        return self.extractor.input_channels

    @property
    def n_features(self) -> int:
        return len(self._index)

    @property
    def is_fitted(self) -> bool:
        return self.scaler is None or self.scaler.is_fitted

    # -- fitting and use --------------------------------------------------------------

    def features(self, raw) -> np.ndarray:
        """The selected, unscaled features of a (T, n_inputs) raw matrix."""
        return self.extractor.transform(raw)[:, self._index]

    def fit(self, sequences: Sequence) -> "FeaturePipeline":
        """Fit the scaler on nominal raw sequences (a list of (T_i, n_inputs) matrices,
        or one matrix)."""
        if isinstance(sequences, np.ndarray):
            sequences = [sequences]
        sequences = list(sequences)
        if not sequences:
            raise ValueError("FeaturePipeline.fit: no nominal sequences")
        if self.scaler is not None:
            self.scaler.fit([self.features(s) for s in sequences], self.feature_names)
        self._sync_scaler()
        return self

    def fit_trials(self, trials, info) -> "FeaturePipeline":
        """Fit on nominal dataset trials (resampled to ``rate_hz`` if it is set)."""
        trials = list(trials)
        anomalous = [t.name for t in trials if getattr(t, "is_anomalous", False)]
        if anomalous:
            raise ValueError(f"fit the features on nominal trials only; anomalous: {anomalous}")
        check_columns(self.extractor, info)
        return self.fit([_trial_raw(trial, self.rate_hz) for trial in trials])

    def _sync_scaler(self) -> None:
        n = self.n_features
        if self.scaler is None:
            self._offset, self._scale, self._shift = np.zeros(n), np.ones(n), 0.0
            return
        if not self.scaler.is_fitted:
            self._offset = None
            return
        if self.scaler.n_features != n:
            raise FeatureFileError(f"the scaler has {self.scaler.n_features} features, the channel "
                                   f"set {self.channels!r} selects {n}")
        if self.scaler.feature_names_ is not None and self.scaler.feature_names_ != self.feature_names:
            raise FeatureFileError(f"the scaler was fitted on features {list(self.scaler.feature_names_)}, "
                                   f"the pipeline selects {list(self.feature_names)}")
        self._offset = np.ascontiguousarray(self.scaler.offset_, dtype=float)
        self._scale = np.ascontiguousarray(self.scaler.scale_, dtype=float)
        self._shift = float(self.scaler.shift_)

    def _check_ready(self) -> None:
        if self._offset is None:
            raise RuntimeError("FeaturePipeline: the scaler is not fitted; call fit() on nominal data")

    def transform(self, raw) -> np.ndarray:
        """(T, n_inputs) raw -> (T, n_features) scaled model input (vectorised)."""
        self._check_ready()
        selected = self.features(raw)
        return selected if self.scaler is None else self.scaler.transform(selected)

    def transform_sample(self, raw, out: np.ndarray | None = None) -> np.ndarray:
        """One raw vector -> its scaled model input (into ``out``, float64, if given)."""
        self._check_ready()
        x = raw
        if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 1
                and x.flags.c_contiguous):
            x = np.ascontiguousarray(raw, dtype=float).reshape(-1)
        if x.shape[0] != self.extractor.n_inputs:
            raise FeatureError(f"expected {self.extractor.n_inputs} input values, got {x.shape[0]}")
        if out is None:
            out = np.empty(len(self._index))
        elif out.shape != (len(self._index),) or out.dtype != np.float64:
            raise FeatureError(f"out must be a float64 vector of {len(self._index)}, got "
                               f"{out.dtype} {out.shape}")
        ext = self.extractor
        return _pipeline_sample(x, ext._ops, ext._src, self._full, self._index,
                                self._offset, self._scale, self._shift, out)

    # -- storage ----------------------------------------------------------------------

    def to_dict(self) -> dict:
        self._check_ready()
        return {
            "format": PIPELINE_FORMAT, "version": PIPELINE_VERSION, "library_version": __version__,
            "extractor": self.extractor.to_dict(), "channels": self.channels,
            "feature_names": list(self.feature_names),
            "scaler": None if self.scaler is None else self.scaler.to_dict(),
            "rate_hz": self.rate_hz,
        }

    @classmethod
    def from_dict(cls, data, where: str = "feature pipeline") -> "FeaturePipeline":
        if not isinstance(data, dict) or data.get("format") != PIPELINE_FORMAT:
            raise FeatureFileError(f"{where}: not a {PIPELINE_FORMAT} file")
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= PIPELINE_VERSION:
            raise FeatureFileError(f"{where}: format version {version!r} is not supported (this "
                                   f"library reads 1..{PIPELINE_VERSION}); refit or upgrade")
        channels, names, rate = data.get("channels"), data.get("feature_names"), data.get("rate_hz")
        if not isinstance(channels, str) or not isinstance(names, list):
            raise FeatureFileError(f"{where}: channels must be a string and feature_names a list")
        try:
            extractor = extractor_from_dict(data.get("extractor"))
        except FeatureError as error:
            raise FeatureFileError(f"{where}: {error}") from None
        raw_scaler = data.get("scaler")
        scaler = None if raw_scaler is None else scaler_from_dict(raw_scaler, f"{where}: scaler")
        try:
            pipeline = cls(extractor, channels, scaler, rate)
        except (ChannelSetError, ValueError) as error:
            raise FeatureFileError(f"{where}: {error}") from None
        if list(pipeline.feature_names) != names:
            raise FeatureFileError(f"{where}: channels {channels!r} now select "
                                   f"{list(pipeline.feature_names)}, the file was saved with {names}")
        return pipeline

    def save(self, path: str | Path) -> Path:
        return save_pipeline(self, path)

    @classmethod
    def load(cls, path: str | Path) -> "FeaturePipeline":
        return load_pipeline(path)


def _trial_raw(trial, rate_hz: float | None) -> np.ndarray:
    if rate_hz is None:
        return trial.values
    return resample(trial.times, trial.values, rate_hz).values


def save_pipeline(pipeline: FeaturePipeline, path: str | Path) -> Path:
    """Write ``pipeline`` (fitted) as one JSON file, atomically; returns the path."""
    return atomic_write(path, json.dumps(pipeline.to_dict(), indent=1) + "\n")


def load_pipeline(path: str | Path) -> FeaturePipeline:
    """Read a pipeline written by :func:`save_pipeline`; FeatureFileError if it is
    missing, corrupt, from another version or inconsistent."""
    return FeaturePipeline.from_dict(read_json(path, "feature pipeline"), str(path))
