"""From sensor frames to the vectors the models see.

``raw`` (the recorded channels), ``resample`` (fixed-rate grids, offline and online),
``extract`` (the book's feature vector; the identity for ready-made feature columns),
``channel_sets`` (modality combinations), ``scaling`` (fitted on nominal data) and
``feature_pipeline`` (all of it, saved beside a model). The names below are imported
on first use, so ``import smach_introspection.features.raw`` stays light. (The
``resample`` function is not among them: the package attribute of that name is its
module; use ``from smach_introspection.features.resample import resample``.)
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "RAW_CHANNELS": "raw", "frame_vector": "raw", "channel_slice": "raw",
    "synchronise": "resample", "StreamSynchronizer": "resample",
    "Resampled": "resample", "Synchronised": "resample", "StaleEvent": "resample",
    "ResampleError": "resample",
    "BOOK_FEATURES": "extract", "POSE_FEATURES": "extract", "FeatureExtractor": "extract",
    "ColumnSelector": "extract", "FeatureError": "extract", "extractor_for": "extract",
    "extractor_from_dict": "extract", "trial_features": "extract",
    "CHANNEL_SETS": "channel_sets", "COMPARISON_SETS": "channel_sets",
    "ChannelSetError": "channel_sets", "resolve_channels": "channel_sets",
    "channel_names": "channel_sets", "available_sets": "channel_sets",
    "Standardizer": "scaling", "MinMaxScaler": "scaling", "ConstantScaler": "scaling",
    "BOOK_DIVISORS": "scaling", "FeatureFileError": "scaling", "NotFittedError": "scaling",
    "save_scaler": "scaling", "load_scaler": "scaling", "scaler_from_dict": "scaling",
    "FeaturePipeline": "feature_pipeline", "save_pipeline": "feature_pipeline",
    "load_pipeline": "feature_pipeline",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
