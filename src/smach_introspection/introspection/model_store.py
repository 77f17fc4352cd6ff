"""A trained introspection bundle on disk: everything the online nodes load (the bundle
itself, and its diagnosis, is ``bundle.py``'s).

    bundle = IntrospectionBundle(pipeline, {"reach": introspector, ...}, diagnoser, window=1.0)
    save_bundle(bundle, "models/my_task")
    bundle = load_bundle("models/my_task")

Layout of the bundle directory (JSON, ``.npz`` and, for a window-feature diagnoser, one
skops file; nothing is pickled or evaluated)::

    bundle.json                 the manifest, written last: format, version, rate, window,
                                feature names, which file is what, a SHA-256 of every file,
                                the diagnoser's input ("features": unscaled, physical
                                units; "model_input": the scaled samples)
    features.json               the FeaturePipeline (extractor, channels, fitted scaler)
    skills/<name>.json          one SkillIntrospector per skill (its detectors) ...
    skills/<name>.model.json    ... and its model (models.persistence: .json + .npz)
    diagnoser/diagnoser.json    the diagnoser's kind ("hmm" or "features") and classes;
                                hmm: temperature, standardisation, constructor
                                parameters, one model file per class
    diagnoser/class_<i>.json    hmm: the model of class i (models.persistence: .json + .npz)
    diagnoser/diagnoser.skops   features: the fitted FeatureDiagnoser in skops.io's format,
                                which rebuilds objects from a schema, not by unpickling,
                                and only of the types in ``SKOPS_TRUSTED`` (plus the
                                scikit-learn and numpy types skops trusts itself)

Saving is atomic as a whole: the bundle is written into a fresh staging directory beside
the target, which then replaces the target by renames (a crash leaves the old bundle or
the new one, plus a hidden staging directory, never a mix). Loading checks every file
against the manifest's checksums, so a bundle edited or damaged by hand is refused with
:class:`BundleError` naming the file, instead of loading a mismatched model.

All skills share one FeaturePipeline (one scaler): skill identification compares the
skills' log-likelihoods, which only makes sense in one feature space.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from smach_introspection import __version__
from smach_introspection.features.feature_pipeline import FeaturePipeline
from smach_introspection.features.scaling import FeatureFileError
from smach_introspection.models.persistence import MODEL_CLASSES, ModelFileError, load_model, save_model
from smach_introspection.storage import atomic_write, read_json_object

from .bundle import BundleError, IntrospectionBundle, diagnoser_channels
from .classifiers import FeatureDiagnoser, HMMDiagnoser
from .introspector import SkillIntrospector

FORMAT = "smach_introspection.introspection_bundle"
VERSION = 1
MANIFEST = "bundle.json"
FEATURES_FILE = "features.json"
#: what the diagnoser reads: the unscaled features (the manifest says so)
DIAGNOSER_INPUT = "features"
SKILLS_DIR = "skills"
DIAGNOSER_DIR = "diagnoser"
DIAGNOSER_FORMAT = "smach_introspection.hmm_diagnoser"
DIAGNOSER_VERSION = 1
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$")
# HMMDiagnoser constructor parameters kept in diagnoser.json (``estimator`` separately)
_DIAGNOSER_PARAMS = ("n_states", "n_iter", "order", "selection", "standardize", "calibration",
                     "calibration_folds", "random_state")


FEATURE_DIAGNOSER_FILE = "diagnoser.skops"
#: The types a saved FeatureDiagnoser is made of, beyond what skops trusts by default.
SKOPS_TRUSTED = (
    "smach_introspection.introspection.classifiers.FeatureDiagnoser",
    "smach_introspection.introspection.window_features.RelevanceSelector",
    "smach_introspection.introspection.window_features.WindowFeatures",
    "sklearn.calibration._CalibratedClassifier",
    "sklearn.calibration._TemperatureScaling",
    "sklearn.model_selection._split.StratifiedKFold",
    "sklearn.tree._tree.Tree",
    "sklearn.utils._bunch.Bunch",
)


# --- the diagnoser ---------------------------------------------------------------------------
def _plain(value: Any, where: str) -> Any:
    """``value`` as JSON (tuples tagged as {"__tuple__": [...]}, like models.persistence)."""
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, np.random.Generator):
        return None  # a generator's state is not a reproducible setting
    if isinstance(value, tuple):
        return {"__tuple__": [_plain(v, where) for v in value]}
    if isinstance(value, list):
        return [_plain(v, where) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v, where) for k, v in value.items()}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise BundleError(f"{where}: cannot store {type(value).__name__} value {value!r} as JSON")


def _unplain(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__tuple__"}:
            return tuple(_unplain(v) for v in value["__tuple__"])
        return {k: _unplain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unplain(v) for v in value]
    return value


def save_diagnoser(diagnoser: HMMDiagnoser | FeatureDiagnoser, directory: str | Path) -> Path:
    """Write a fitted diagnoser into ``directory``: an HMMDiagnoser as one model per
    class (``class_<i>.json/.npz``), a FeatureDiagnoser as ``diagnoser.skops``; then
    ``diagnoser.json`` (last). Returns its path."""
    channels = diagnoser_channels(diagnoser)
    directory = Path(directory)
    if isinstance(diagnoser, FeatureDiagnoser):
        import skops.io

        atomic_write(directory / FEATURE_DIAGNOSER_FILE, skops.io.dumps(diagnoser))
        meta = {"format": DIAGNOSER_FORMAT, "version": DIAGNOSER_VERSION,
                "library_version": __version__, "kind": "features",
                "classes": [str(c) for c in diagnoser.classes_], "channels": channels,
                "file": FEATURE_DIAGNOSER_FILE}
        return atomic_write(directory / "diagnoser.json", json.dumps(meta, indent=1) + "\n")
    classes = [str(c) for c in diagnoser.classes_]
    models = {}
    for i, label in enumerate(diagnoser.classes_):
        base = f"class_{i}"
        save_model(diagnoser.models_[label], directory / base)
        models[str(label)] = base
    estimator = diagnoser.estimator
    meta = {
        "format": DIAGNOSER_FORMAT, "version": DIAGNOSER_VERSION, "library_version": __version__,
        "kind": "hmm", "classes": classes, "models": models,
        "temperature": float(diagnoser.temperature_), "calibrated": bool(diagnoser.calibrated_),
        "mean": np.asarray(diagnoser.mean_, dtype=float).tolist(),
        "scale": np.asarray(diagnoser.scale_, dtype=float).tolist(),
        "params": {name: _plain(getattr(diagnoser, name), f"HMMDiagnoser.{name}")
                   for name in _DIAGNOSER_PARAMS},
        "estimator": None if estimator is None else {
            "class": type(estimator).__name__,
            "params": _plain(estimator.get_params(deep=False), "HMMDiagnoser.estimator")},
    }
    return atomic_write(directory / "diagnoser.json", json.dumps(meta, indent=1) + "\n")


def load_diagnoser(path: str | Path) -> HMMDiagnoser | FeatureDiagnoser:
    """Read a diagnoser written by :func:`save_diagnoser` (``path``: its directory or its
    ``diagnoser.json``); BundleError says what is wrong."""
    path = Path(path)
    meta_path = path / "diagnoser.json" if path.is_dir() else path
    meta = _read_json(meta_path, "diagnoser")
    if meta.get("format") != DIAGNOSER_FORMAT:
        raise BundleError(f"{meta_path}: not a {DIAGNOSER_FORMAT} file")
    if meta.get("version") != DIAGNOSER_VERSION:
        raise BundleError(f"{meta_path}: version {meta.get('version')!r} is not supported "
                          f"(reads {DIAGNOSER_VERSION}); retrain or upgrade")
    classes = meta.get("classes")
    if not (isinstance(classes, list) and classes and all(isinstance(c, str) for c in classes)
            and len(set(classes)) == len(classes)):
        raise BundleError(f"{meta_path}: classes must be a non-empty list of distinct labels")
    kind = meta.get("kind", "hmm")      # files written before "kind" hold an HMMDiagnoser
    if kind == "features":
        return _load_feature_diagnoser(meta_path, meta, classes)
    if kind != "hmm":
        raise BundleError(f"{meta_path}: unknown diagnoser kind {kind!r} (hmm, features)")
    models = meta.get("models")
    if not isinstance(models, dict) or set(models) != set(classes):
        raise BundleError(f"{meta_path}: models must name one model file per class")
    try:
        temperature = float(meta["temperature"])
        mean = np.asarray(meta["mean"], dtype=float)
        scale = np.asarray(meta["scale"], dtype=float)
    except (KeyError, TypeError, ValueError) as error:
        raise BundleError(f"{meta_path}: bad temperature, mean or scale ({error})") from None
    if not (math.isfinite(temperature) and temperature > 0):
        raise BundleError(f"{meta_path}: temperature must be > 0, got {temperature!r}")
    if mean.ndim != 1 or mean.shape != scale.shape or not mean.size \
            or not np.all(np.isfinite(mean)) or not np.all(np.isfinite(scale) & (scale > 0)):
        raise BundleError(f"{meta_path}: mean and scale must be finite vectors of one length "
                          f"(scale > 0)")
    params = meta.get("params")
    if not isinstance(params, dict) or set(params) - set(_DIAGNOSER_PARAMS):
        raise BundleError(f"{meta_path}: params must be a mapping of {list(_DIAGNOSER_PARAMS)}")
    estimator = None
    description = meta.get("estimator")
    if description is not None:
        cls = MODEL_CLASSES.get(description.get("class")) if isinstance(description, dict) else None
        if cls is None or not isinstance(description.get("params"), dict):
            raise BundleError(f"{meta_path}: unknown estimator {description!r}")
        try:
            estimator = cls(**_unplain(description["params"]))
        except (TypeError, ValueError) as error:
            raise BundleError(f"{meta_path}: invalid estimator parameters ({error})") from None
    try:
        diagnoser = HMMDiagnoser(estimator=estimator, **_unplain(params))
    except TypeError as error:
        raise BundleError(f"{meta_path}: invalid parameters ({error})") from None
    fitted = {}
    for label in classes:
        name = models[label]
        if not isinstance(name, str) or not _SAFE_NAME.match(name):
            raise BundleError(f"{meta_path}: model file {name!r} of class {label!r} must be a "
                              f"plain name beside it")
        try:
            model = load_model(meta_path.with_name(name))
        except ModelFileError as error:
            raise BundleError(f"{meta_path}: class {label!r}: {error}") from None
        if model.n_features_in_ != mean.size:
            raise BundleError(f"{meta_path}: the model of class {label!r} has "
                              f"{model.n_features_in_} channels, the diagnoser {mean.size}")
        fitted[label] = model
    diagnoser.classes_ = np.asarray(classes, dtype=str)
    diagnoser.models_ = {label: fitted[str(label)] for label in diagnoser.classes_}
    diagnoser.temperature_ = temperature
    diagnoser.calibrated_ = bool(meta.get("calibrated", False))
    diagnoser.mean_, diagnoser.scale_ = mean, scale
    return diagnoser


def _load_feature_diagnoser(meta_path: Path, meta: dict, classes: list[str]) -> FeatureDiagnoser:
    import skops.io

    name = meta.get("file")
    if not isinstance(name, str) or not _SAFE_NAME.match(name):
        raise BundleError(f"{meta_path}: the diagnoser file {name!r} must be a plain name beside it")
    try:
        diagnoser = skops.io.load(meta_path.with_name(name), trusted=list(SKOPS_TRUSTED))
    except OSError as error:
        raise BundleError(f"{meta_path}: cannot read {name} ({error})") from None
    except Exception as error:  # skops: untrusted types, a damaged archive, ...
        raise BundleError(f"{meta_path}: {name} cannot be loaded "
                          f"({type(error).__name__}: {error})") from None
    if not isinstance(diagnoser, FeatureDiagnoser) or not hasattr(diagnoser, "model_"):
        raise BundleError(f"{meta_path}: {name} holds no fitted FeatureDiagnoser")
    if [str(c) for c in diagnoser.classes_] != classes:
        raise BundleError(f"{meta_path}: {name} has classes {list(diagnoser.classes_)}, "
                          f"the file says {classes}")
    if meta.get("channels") != diagnoser_channels(diagnoser):
        raise BundleError(f"{meta_path}: {name} reads {diagnoser_channels(diagnoser)} channels, "
                          f"the file says {meta.get('channels')!r}")
    return diagnoser


# --- the bundle ------------------------------------------------------------------------------
def _skill_base(skill: str, used: set[str]) -> str:
    """A file name for ``skill``: the name itself when it is a plain one, else skill_<n>."""
    base = skill if _SAFE_NAME.match(skill) and not skill.startswith("class_") else ""
    n = 0
    while not base or base.lower() in used:
        base, n = f"skill_{n}", n + 1
    used.add(base.lower())
    return base


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def is_bundle(path: str | Path) -> bool:
    """Whether ``path`` is a directory holding a bundle manifest."""
    return (Path(path) / MANIFEST).is_file()


def save_bundle(bundle: IntrospectionBundle, path: str | Path) -> Path:
    """Write ``bundle`` to the directory ``path`` (created, or replaced if it holds a
    bundle already; any other non-empty directory is refused). Returns the manifest path."""
    target = Path(path)
    if target.exists():
        if not target.is_dir():
            raise BundleError(f"{target} exists and is not a directory")
        if any(target.iterdir()) and not is_bundle(target):
            raise BundleError(f"{target} is a non-empty directory without {MANIFEST}: refusing "
                              f"to replace what is not a model bundle (choose another --out)")
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.staging-", dir=target.parent))
    try:
        bundle.pipeline.save(staging / FEATURES_FILE)
        used: set[str] = set()
        skills = {}
        for skill, intro in bundle.introspectors.items():
            base = _skill_base(skill, used)
            intro.save(staging / SKILLS_DIR / base)
            skills[skill] = f"{SKILLS_DIR}/{base}.json"
        diagnoser = None
        if bundle.diagnoser is not None:
            diagnoser = save_diagnoser(bundle.diagnoser, staging / DIAGNOSER_DIR) \
                .relative_to(staging).as_posix()
        files = {p.relative_to(staging).as_posix(): _sha256(p)
                 for p in sorted(staging.rglob("*")) if p.is_file()}
        manifest = {
            "format": FORMAT, "version": VERSION, "library_version": __version__,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "rate_hz": bundle.pipeline.rate_hz, "window": bundle.window,
            "feature_names": list(bundle.pipeline.feature_names),
            "features": FEATURES_FILE, "skills": skills, "diagnoser": diagnoser,
            "diagnoser_input": DIAGNOSER_INPUT,
            "classes": bundle.classes,
            "metadata": _plain(bundle.metadata, "bundle metadata"),
            "files": files,
        }
        atomic_write(staging / MANIFEST, json.dumps(manifest, indent=1) + "\n")
        os.chmod(staging, 0o755)  # mkdtemp makes it 0700
        _swap(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return target / MANIFEST


def _swap(staging: Path, target: Path) -> None:
    """Put ``staging`` where ``target`` is, by renames; the old target is removed."""
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.rmdir(old)
        os.replace(target, old)
    try:
        os.replace(staging, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    _fsync_dir(target.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _read_json(path: Path, what: str) -> dict:
    return read_json_object(path, what, BundleError)


def _member(root: Path, relative: Any, what: str) -> Path:
    """A file inside the bundle named by the manifest (no absolute paths, no '..')."""
    if not isinstance(relative, str) or not relative or relative.startswith("/") \
            or any(part in ("", ".", "..") for part in relative.split("/")):
        raise BundleError(f"{root / MANIFEST}: {what} must be a relative path inside the bundle, "
                          f"got {relative!r}")
    return root / relative


def load_bundle(path: str | Path) -> IntrospectionBundle:
    """Read a bundle written by :func:`save_bundle`; BundleError says what is wrong."""
    root = Path(path)
    if not root.is_dir():
        raise BundleError(f"{root}: no such models directory (train one with "
                          f"`smach-introspection train --dataset DIR --out {root}`)")
    manifest_path = root / MANIFEST
    if not manifest_path.is_file():
        raise BundleError(f"{root}: not a model bundle (no {MANIFEST}); train one with "
                          f"`smach-introspection train`")
    meta = _read_json(manifest_path, "bundle manifest")
    if meta.get("format") != FORMAT:
        raise BundleError(f"{manifest_path}: not a {FORMAT} file")
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= VERSION:
        raise BundleError(f"{manifest_path}: format version {version!r} is not supported "
                          f"(reads 1..{VERSION}); retrain or upgrade smach_introspection")
    files = meta.get("files")
    if not isinstance(files, dict) or not files:
        raise BundleError(f"{manifest_path}: no file checksums")
    for relative, digest in files.items():
        member = _member(root, relative, "a checksummed file")
        if not member.is_file():
            raise BundleError(f"{member}: missing from the bundle")
        if _sha256(member) != digest:
            raise BundleError(f"{member}: does not match the manifest's checksum (changed "
                              f"or damaged since the bundle was saved); retrain")
    try:
        pipeline = FeaturePipeline.load(_member(root, meta.get("features"), "features"))
    except FeatureFileError as error:
        raise BundleError(str(error)) from None
    if list(pipeline.feature_names) != meta.get("feature_names"):
        raise BundleError(f"{manifest_path}: feature_names differ from {FEATURES_FILE}'s")
    skills = meta.get("skills")
    if not isinstance(skills, dict) or not skills:
        raise BundleError(f"{manifest_path}: skills must map each skill to its file")
    introspectors = {}
    for skill, relative in skills.items():
        try:
            introspectors[skill] = SkillIntrospector.load(_member(root, relative, f"skill {skill!r}"))
        except (ValueError, KeyError, TypeError) as error:
            raise BundleError(f"skill {skill!r}: {error}") from None
    diagnoser = None
    if meta.get("diagnoser") is not None:
        diagnoser = load_diagnoser(_member(root, meta["diagnoser"], "diagnoser"))
    window = meta.get("window")
    metadata = meta.get("metadata") or {}
    if meta.get("diagnoser_input") != DIAGNOSER_INPUT:
        raise BundleError(f"{manifest_path}: diagnoser_input must be {DIAGNOSER_INPUT!r}, got "
                          f"{meta.get('diagnoser_input')!r} (a bundle of another version of "
                          f"train: train it again)")
    try:
        return IntrospectionBundle(pipeline, introspectors, diagnoser,
                                   None if window is None else float(window),
                                   _unplain(metadata) if isinstance(metadata, dict) else {})
    except (TypeError, ValueError) as error:
        raise BundleError(f"{manifest_path}: {error}") from None


__all__ = ["BundleError", "IntrospectionBundle", "is_bundle", "load_bundle", "load_diagnoser",
           "save_bundle", "save_diagnoser"]
