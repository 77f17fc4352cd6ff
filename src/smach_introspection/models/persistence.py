"""Saving and loading fitted models: ``NAME.json`` (what the model is: class, format
version, hyper-parameters, fitted scalars, a checksum of the arrays) beside
``NAME.npz`` (the arrays, loaded without pickle). The arrays are written first and the
JSON last, both atomically, so the JSON is the commit point: a crash mid-save leaves
the previous pair or a detectable mismatch, never a silently mixed model."""
from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from smach_introspection import __version__
from smach_introspection.storage import atomic_write, read_json_object

from .base import HMMBase
from .emissions import EmissionParams
from .gaussian_hmm import GaussianHMM
from .sticky_hdp import StickyHDPHMM, StickyHDPVARHMM

FORMAT = "smach_introspection.model"
VERSION = 1
MODEL_CLASSES: dict[str, type[HMMBase]] = {
    cls.__name__: cls for cls in (HMMBase, GaussianHMM, StickyHDPHMM, StickyHDPVARHMM)}
_ARRAYS = ("startprob", "transmat", "coef", "covars")
_OPTIONAL_ARRAYS = ("loglik_trace_", "score_trace_", "switch_trace_", "concentration_trace_",
                    "state_occupancy_")
_SCALARS = ("alpha_", "kappa_", "gamma_", "train_loglik_", "n_active_states_", "fit_time_")


class ModelFileError(ValueError):
    """A model file that is missing, corrupt, truncated or from an incompatible version."""


def _paths(path: str | Path) -> tuple[Path, Path]:
    base = Path(path)
    if base.suffix in (".json", ".npz"):
        base = base.with_suffix("")
    return base.with_name(base.name + ".json"), base.with_name(base.name + ".npz")


def save_model(model: HMMBase, path: str | Path) -> Path:
    """Write ``model`` to ``path``.json + ``path``.npz (``path`` may end in either);
    returns the JSON path."""
    model._check_fitted()
    json_path, npz_path = _paths(path)
    arrays = {"startprob": model.startprob_, "transmat": model.transmat_,
              "coef": model.emissions_.coef, "covars": model.emissions_.covars}
    for name in _OPTIONAL_ARRAYS:
        if hasattr(model, name):
            arrays[name.rstrip("_")] = np.asarray(getattr(model, name))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    payload = buffer.getvalue()
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "library_version": __version__,
        "class": type(model).__name__,
        "params": _jsonable(model.get_params(deep=False)),
        "n_features": int(model.n_features_in_),
        "order": int(model.order_),
        "n_states": int(model.n_states_),
        "fitted": {name: _jsonable(getattr(model, name)) for name in _SCALARS
                   if hasattr(model, name)},
        "arrays": {"file": npz_path.name, "sha256": hashlib.sha256(payload).hexdigest()},
    }
    atomic_write(npz_path, payload)
    atomic_write(json_path, json.dumps(meta, indent=2) + "\n")
    return json_path


def load_model(path: str | Path) -> HMMBase:
    """Read a model written by :func:`save_model`; ModelFileError says what is wrong."""
    json_path, _ = _paths(path)
    meta = read_json_object(json_path, "model", ModelFileError)
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{json_path}: not a {FORMAT} file")
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= VERSION:
        raise ModelFileError(f"{json_path}: format version {version!r} is not supported by "
                             f"this library (reads 1..{VERSION}); upgrade smach_introspection "
                             f"or retrain the model")
    name = meta.get("class")
    cls = MODEL_CLASSES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ModelFileError(f"{json_path}: unknown model class {name!r} "
                             f"(known: {sorted(MODEL_CLASSES)})")
    arrays_meta = meta.get("arrays")
    params, fitted = meta.get("params"), meta.get("fitted", {})
    sizes = [meta.get(key) for key in ("n_features", "order", "n_states")]
    problems = []
    if not isinstance(arrays_meta, dict) or not isinstance(arrays_meta.get("file"), str):
        problems.append("arrays.file")
    elif (Path(arrays_meta["file"]).name != arrays_meta["file"]
          or arrays_meta["file"] in ("", ".", "..")):
        raise ModelFileError(f"{json_path}: the array file must be beside it, got "
                             f"{arrays_meta['file']!r}")
    if not isinstance(params, dict):
        problems.append("params")
    if not isinstance(fitted, dict):
        problems.append("fitted")
    for key, value in zip(("n_features", "order", "n_states"), sizes):
        least = 0 if key == "order" else 1
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            problems.append(key)
    if problems:
        raise ModelFileError(f"{json_path}: incomplete or invalid model file (bad or missing "
                             f"{', '.join(problems)})")
    n_features, order, n_states = sizes
    npz_path = json_path.with_name(arrays_meta["file"])
    try:
        payload = npz_path.read_bytes()
    except OSError as error:
        raise ModelFileError(f"{npz_path}: cannot read the model's arrays ({error})") from None
    if hashlib.sha256(payload).hexdigest() != arrays_meta.get("sha256"):
        raise ModelFileError(f"{npz_path} does not match {json_path.name} (corrupt, "
                             f"truncated, or from another save)")
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (ValueError, OSError, zipfile.BadZipFile) as error:
        raise ModelFileError(f"{npz_path}: corrupt array file ({error})") from None
    missing = [name for name in _ARRAYS if name not in arrays]
    if missing:
        raise ModelFileError(f"{npz_path}: missing arrays {missing}")
    width = n_features * order + 1
    expected = {"startprob": (n_states,), "transmat": (n_states, n_states),
                "coef": (n_states, n_features, width),
                "covars": (n_states, n_features, n_features)}
    for name, shape in expected.items():
        if arrays[name].shape != tuple(shape):
            raise ModelFileError(f"{npz_path}: array {name} has shape {arrays[name].shape}, "
                                 f"expected {tuple(shape)}")
    try:
        model = cls(**_restore_params(params))
        model._set_fitted(arrays["startprob"], arrays["transmat"],
                          EmissionParams(arrays["coef"], arrays["covars"]))
    except (TypeError, ValueError) as error:
        raise ModelFileError(f"{json_path}: invalid model ({error})") from None
    for name in _OPTIONAL_ARRAYS:
        if name.rstrip("_") in arrays:
            setattr(model, name, arrays[name.rstrip("_")])
    for name, value in fitted.items():
        if name in _SCALARS:
            setattr(model, name, value)
    return model


def _jsonable(value):
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, np.random.Generator):
        return None  # a generator's state is not a reproducible setting
    if isinstance(value, (tuple, list)):
        return {"__tuple__": [_jsonable(v) for v in value]} if isinstance(value, tuple) \
            else [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"cannot store parameter value {value!r} in a model file")


def _restore_params(value):
    if isinstance(value, dict):
        if set(value) == {"__tuple__"}:
            return tuple(_restore_params(v) for v in value["__tuple__"])
        return {k: _restore_params(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_restore_params(v) for v in value]
    return value
