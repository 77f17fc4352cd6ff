"""Per-feature scaling fitted on nominal data and saved with the model.

Every scaler is the affine map ``y = (x - offset) / scale + shift`` per feature:

* :class:`Standardizer`: the z-score of the book's eq. 5.6,
  ``xi = (xi_o - mean(xi_o)) / std(xi_o)``, with the mean and the population standard
  deviation of each feature over all samples of all nominal trials pooled.
* :class:`MinMaxScaler`: the standard min-max form
  ``y = (x - min) / (max - min) * (b - a) + a`` onto ``feature_range = (a, b)``
  (default (0, 1)), with min and max over the nominal samples. Data outside the
  nominal range maps outside (a, b) on purpose: an anomaly must stay visible.
* :class:`ConstantScaler`: fixed divisors, no fitting. ``ConstantScaler()`` looks the
  divisors up by feature name in ``BOOK_DIVISORS``, the normalisation constants of the
  book's eq. 4.53 (force and torque components and the force norm / 10, torque norm and
  linear-velocity norm / 0.4, tactile standard deviations / 250, the rest / 1). Eq. 4.53
  is this fixed division, although the text around it calls it "a standardization
  method": it is neither a z-score nor a min-max scaling (those are the two above).

A feature that is constant on the nominal data (zero spread: std or max - min at most
1e-12 times its magnitude) gets scale 1, so it is centred but not blown up; such
features are listed in ``constant_`` and logged.

``to_dict()`` / ``scaler_from_dict()`` and ``save_scaler()`` / ``load_scaler()`` keep a
fitted scaler as versioned JSON (written atomically); a file that is corrupt, from
another version or inconsistent raises :class:`FeatureFileError` naming the problem.
"""
from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import ClassVar, Sequence

import numpy as np

from smach_introspection.storage import atomic_write, read_json_object

LOG = logging.getLogger(__name__)

SCALER_FORMAT = "smach_introspection.scaler"
SCALER_VERSION = 1
_CONSTANT_RTOL = 1e-12

#: Divisors of the book's eq. 4.53, by feature name (features not listed: 1).
BOOK_DIVISORS: dict[str, float] = {
    **{f"wrench.{q}.{a}": 10.0 for q in ("force", "torque") for a in "xyz"},
    "wrench.force.norm": 10.0,
    "wrench.torque.norm": 0.4,
    "twist.linear.norm": 0.4,
    "tactile.left.std": 250.0,
    "tactile.right.std": 250.0,
}


class FeatureFileError(ValueError):
    """A scaler or feature-pipeline file (or dict) that is missing, corrupt or incompatible."""


class NotFittedError(RuntimeError):
    """A scaler used before ``fit``."""


def _as_matrix(data, name: str = "data") -> np.ndarray:
    """One (T, d) matrix from a (T, d) matrix or a list of (T_i, d) sequences (pooled)."""
    if not isinstance(data, np.ndarray) and isinstance(data, (list, tuple)) and data \
            and all(np.ndim(p) == 2 for p in data):
        mats = [np.asarray(p, dtype=float) for p in data]
    else:
        mats = [np.asarray(data, dtype=float)]
        if mats[0].ndim == 1:
            mats[0] = mats[0][:, None]
    if not mats or mats[0].ndim != 2:
        raise ValueError(f"{name}: expected a (T, d) matrix or a list of them, got shape "
                         f"{np.shape(data)}")
    widths = {m.shape[1] for m in mats}
    if len(widths) != 1:
        raise ValueError(f"{name}: sequences have different widths {sorted(widths)}")
    x = np.concatenate(mats) if len(mats) > 1 else mats[0]
    if len(x) == 0:
        raise ValueError(f"{name}: no samples to fit on")
    bad = ~np.isfinite(x)
    if bad.any():
        cols = sorted(set(np.nonzero(bad)[1].tolist()))
        raise ValueError(f"{name}: {int(bad.sum())} NaN or infinite values (columns {cols[:10]}); "
                         f"clean or drop those samples before fitting")
    return x


class Scaler:
    """Base: ``y = (x - offset_) / scale_ + shift_`` per feature, fitted on nominal data."""

    kind: ClassVar[str] = "Scaler"

    def __init__(self) -> None:
        self.offset_: np.ndarray | None = None
        self.scale_: np.ndarray | None = None
        self.shift_: float = 0.0
        self.feature_names_: tuple[str, ...] | None = None
        self.n_samples_: int = 0
        self.constant_: tuple[int, ...] = ()
        self._buffer = np.empty(0)

    # -- fitting ----------------------------------------------------------------------

    def _spread(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def fit(self, data, feature_names: Sequence[str] | None = None) -> "Scaler":
        """Fit on nominal ``data``: a (T, d) matrix or a list of (T_i, d) sequences
        (pooled). ``feature_names`` (optional) are kept to check later use."""
        x = _as_matrix(data, type(self).__name__ + ".fit")
        names = None if feature_names is None else tuple(str(n) for n in feature_names)
        if names is not None and len(names) != x.shape[1]:
            raise ValueError(f"{len(names)} feature names for {x.shape[1]} columns")
        offset, spread = self._spread(x)
        magnitude = np.maximum(1.0, np.max(np.abs(x), axis=0))
        constant = spread <= _CONSTANT_RTOL * magnitude
        scale = np.where(constant, 1.0, spread)
        self._set(offset, scale, names, len(x), tuple(np.flatnonzero(constant).tolist()))
        if self.constant_:
            shown = [names[i] if names else i for i in self.constant_]
            LOG.warning("%s: %d feature(s) constant on the nominal data, scale 1: %s",
                        type(self).__name__, len(self.constant_), shown)
        return self

    def _set(self, offset, scale, names, n_samples: int, constant: tuple[int, ...]) -> None:
        self.offset_ = np.asarray(offset, dtype=float).copy()
        self.scale_ = np.asarray(scale, dtype=float).copy()
        self.feature_names_ = names
        self.n_samples_ = int(n_samples)
        self.constant_ = tuple(int(i) for i in constant)
        self._buffer = np.empty(len(self.offset_))

    # -- use --------------------------------------------------------------------------

    @property
    def is_fitted(self) -> bool:
        return self.offset_ is not None

    @property
    def n_features(self) -> int:
        self._check_fitted()
        return len(self.offset_)

    def _check_fitted(self) -> None:
        if self.offset_ is None:
            raise NotFittedError(f"{type(self).__name__} is not fitted; call fit() on nominal data")

    def _check_width(self, width: int) -> None:
        if width != len(self.offset_):
            raise ValueError(f"{type(self).__name__} was fitted on {len(self.offset_)} features, "
                             f"got {width}")

    def transform(self, data) -> np.ndarray:
        """(T, d) or (d,) -> the scaled values, same shape."""
        self._check_fitted()
        x = np.asarray(data, dtype=float)
        self._check_width(x.shape[-1] if x.ndim else 0)
        y = (x - self.offset_) / self.scale_
        if self.shift_:
            y += self.shift_
        return y

    def transform_sample(self, x, out: np.ndarray | None = None) -> np.ndarray:
        """One (d,) vector, scaled into ``out`` (may be ``x`` itself) without allocating."""
        self._check_fitted()
        if out is None:
            out = np.empty(len(self.offset_))
        if np.shape(x) != out.shape or out.shape != self.offset_.shape:
            raise ValueError(f"{type(self).__name__}: expected vectors of {len(self.offset_)}, got "
                             f"{np.shape(x)} into {out.shape}")
        np.subtract(x, self.offset_, out=out)
        np.divide(out, self.scale_, out=out)
        if self.shift_:
            out += self.shift_
        return out

    def inverse_transform(self, data) -> np.ndarray:
        self._check_fitted()
        y = np.asarray(data, dtype=float)
        self._check_width(y.shape[-1] if y.ndim else 0)
        return (y - self.shift_) * self.scale_ + self.offset_

    # -- storage ----------------------------------------------------------------------

    def _params(self) -> dict:
        return {}

    def to_dict(self) -> dict:
        self._check_fitted()
        return {
            "format": SCALER_FORMAT, "version": SCALER_VERSION, "class": self.kind,
            "params": self._params(),
            "feature_names": None if self.feature_names_ is None else list(self.feature_names_),
            "offset": self.offset_.tolist(), "scale": self.scale_.tolist(), "shift": self.shift_,
            "n_samples": self.n_samples_, "constant": list(self.constant_),
        }

    def __repr__(self) -> str:
        state = f"{len(self.offset_)} features" if self.is_fitted else "not fitted"
        return f"{type(self).__name__}({state})"


class Standardizer(Scaler):
    """z-score per feature (book eq. 5.6): mean 0 and standard deviation 1 on the nominal data."""

    kind = "Standardizer"

    def _spread(self, x):
        return x.mean(axis=0), x.std(axis=0)

    @property
    def mean_(self) -> np.ndarray:
        self._check_fitted()
        return self.offset_

    @property
    def std_(self) -> np.ndarray:
        self._check_fitted()
        return self.scale_


class MinMaxScaler(Scaler):
    """``(x - min) / (max - min) * (b - a) + a`` onto ``feature_range = (a, b)``."""

    kind = "MinMaxScaler"

    def __init__(self, feature_range: tuple[float, float] = (0.0, 1.0)) -> None:
        super().__init__()
        try:
            a, b = (float(v) for v in feature_range)
        except (TypeError, ValueError):
            raise ValueError(f"feature_range must be two numbers (a, b), got {feature_range!r}") from None
        if not (math.isfinite(a) and math.isfinite(b) and a < b):
            raise ValueError(f"feature_range must be finite with a < b, got {feature_range!r}")
        self.feature_range = (a, b)
        self.shift_ = a

    def _spread(self, x):
        lo, hi = x.min(axis=0), x.max(axis=0)
        return lo, (hi - lo) / (self.feature_range[1] - self.feature_range[0])

    def _params(self) -> dict:
        return {"feature_range": list(self.feature_range)}


class ConstantScaler(Scaler):
    """Fixed divisors (``offset`` 0): ``divisors`` by feature name (a dict; names not in
    it: 1) or a sequence, one per feature. The default is the book's eq. 4.53
    (``BOOK_DIVISORS``). ``fit`` only needs the feature names (or width)."""

    kind = "ConstantScaler"

    def __init__(self, divisors: dict[str, float] | Sequence[float] | None = None) -> None:
        super().__init__()
        self.divisors = dict(BOOK_DIVISORS) if divisors is None else (
            {str(k): float(v) for k, v in divisors.items()} if isinstance(divisors, dict)
            else [float(v) for v in divisors])
        values = self.divisors.values() if isinstance(self.divisors, dict) else self.divisors
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError(f"divisors must be positive and finite, got {divisors!r}")
        if isinstance(self.divisors, list):
            n = len(self.divisors)
            self._set(np.zeros(n), np.array(self.divisors), None, 0, ())

    def fit(self, data=None, feature_names: Sequence[str] | None = None) -> "ConstantScaler":
        names = None if feature_names is None else tuple(str(n) for n in feature_names)
        if isinstance(self.divisors, dict):
            if names is None:
                raise ValueError("ConstantScaler with divisors by name needs feature_names to fit")
            scale = np.array([self.divisors.get(n, 1.0) for n in names])
        else:
            scale = np.array(self.divisors)
            if names is not None and len(names) != len(scale):
                raise ValueError(f"{len(names)} feature names for {len(scale)} divisors")
        n_samples = 0
        if data is not None:
            x = _as_matrix(data, "ConstantScaler.fit")
            if x.shape[1] != len(scale):
                raise ValueError(f"ConstantScaler: {len(scale)} divisors for {x.shape[1]} columns")
            n_samples = len(x)
        self._set(np.zeros(len(scale)), scale, names, n_samples, ())
        return self

    def _params(self) -> dict:
        return {"divisors": self.divisors}


SCALER_CLASSES: dict[str, type[Scaler]] = {
    cls.kind: cls for cls in (Standardizer, MinMaxScaler, ConstantScaler)}


def _float_list(value, name: str, where: str) -> np.ndarray:
    if not isinstance(value, list) or not value or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        raise FeatureFileError(f"{where}: {name} must be a non-empty list of numbers")
    array = np.array(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise FeatureFileError(f"{where}: {name} has non-finite values")
    return array


def scaler_from_dict(data, where: str = "scaler") -> Scaler:
    """Rebuild a fitted scaler from ``to_dict()``; FeatureFileError says what is wrong."""
    if not isinstance(data, dict) or data.get("format") != SCALER_FORMAT:
        raise FeatureFileError(f"{where}: not a {SCALER_FORMAT} description")
    version = data.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= SCALER_VERSION:
        raise FeatureFileError(f"{where}: scaler format version {version!r} is not supported "
                               f"(this library reads 1..{SCALER_VERSION}); refit the scaler or "
                               f"upgrade smach_introspection")
    cls = SCALER_CLASSES.get(data.get("class"))  # type: ignore[arg-type]
    if cls is None:
        raise FeatureFileError(f"{where}: unknown scaler class {data.get('class')!r} "
                               f"(known: {sorted(SCALER_CLASSES)})")
    offset = _float_list(data.get("offset"), "offset", where)
    scale = _float_list(data.get("scale"), "scale", where)
    if len(scale) != len(offset):
        raise FeatureFileError(f"{where}: offset has {len(offset)} values, scale {len(scale)}")
    if not np.all(scale > 0):
        raise FeatureFileError(f"{where}: scale values must be positive")
    names = data.get("feature_names")
    if names is not None and (not isinstance(names, list) or len(names) != len(offset)
                              or not all(isinstance(n, str) for n in names)):
        raise FeatureFileError(f"{where}: feature_names must be null or {len(offset)} names")
    params = data.get("params", {})
    constant = data.get("constant", [])
    n_samples = data.get("n_samples", 0)
    shift = data.get("shift", 0.0)
    if not isinstance(params, dict) or not isinstance(constant, list) \
            or not all(isinstance(i, int) and 0 <= i < len(offset) for i in constant) \
            or isinstance(n_samples, bool) or not isinstance(n_samples, int) \
            or isinstance(shift, bool) or not isinstance(shift, (int, float)) or not math.isfinite(shift):
        raise FeatureFileError(f"{where}: bad params, constant, n_samples or shift")
    try:
        scaler = cls(**params)
    except (TypeError, ValueError) as error:
        raise FeatureFileError(f"{where}: invalid {cls.kind} parameters ({error})") from None
    if float(shift) != scaler.shift_:
        raise FeatureFileError(f"{where}: shift {shift!r} does not match the parameters")
    scaler._set(offset, scale, None if names is None else tuple(names), n_samples, tuple(constant))
    return scaler


def save_scaler(scaler: Scaler, path: str | Path) -> Path:
    """Write a fitted scaler as JSON (atomically); returns the path."""
    return atomic_write(path, json.dumps(scaler.to_dict(), indent=1) + "\n")


def read_json(path: str | Path, what: str) -> dict:
    return read_json_object(path, what, FeatureFileError)


def load_scaler(path: str | Path) -> Scaler:
    """Read a scaler written by :func:`save_scaler`."""
    return scaler_from_dict(read_json(path, "scaler"), str(path))
