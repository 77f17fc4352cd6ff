"""Feature vectors from raw sample vectors.

:class:`FeatureExtractor` computes the book's 18-D multimodal feature vector (eq. 4.50-4.53,
5.3-5.7) from the raw channels (``raw.RAW_CHANNELS``), in the book's order::

    wrench.force.{x,y,z}  wrench.torque.{x,y,z}          f_x .. t_z       (raw)
    wrench.force.norm     wrench.torque.norm              n_f, n_t         (4.50 / 5.3)
    twist.linear.{x,y,z}  twist.angular.{x,y,z}           l_x .. a_z       (raw)
    twist.linear.norm     twist.angular.norm              n_l, n_a         (4.51 / 5.4)
    tactile.left.std      tactile.right.std               s_l, s_r         (4.52 / 5.5)

then, when the input has them, two additions of ours (not in the book)::

    gripper.width                                             w               (include_gripper)
    joint.external_torque.{0..6}  joint.external_torque.norm  tau_1 .. n_tau  (include_external_torque)

the opening of the fingers (a grasp that closes on nothing goes further than any nominal
one) and the external joint torque estimate of a torque-sensing arm and its norm
(Baxter's wrist sensor felt a push on its compliant arm; on a stiff arm a push above the
wrist shows only in the joints), and, if asked (``include_pose``), the pose as it is
(``pose.position.{x,y,z}``, ``pose.orientation.{x,y,z,w}``, a unit quaternion): the
wrench + pose combination of the book's chapter 3. The tactile feature is the
population standard deviation (1/28) of a pad's 28 taxels; eq. 4.52 writes ``l_i`` in
``s_r`` by mistake, eq. 5.5 has the right ``r_i``. Scaling (the constants of eq. 4.53,
or the z-score of eq. 5.6) is not done here: see ``scaling``.

:class:`ColumnSelector` is the identity/selection extractor for datasets whose columns
are already features under other names (e.g. ``birl-kitting-skill4``): it takes named
columns as they are.

Both take input columns by name, so a recording with the raw channels in another order
(or with extra channels) works too. ``transform`` is vectorised numpy over a (T, n)
matrix; ``transform_sample`` is one compiled call per sample for the online path (about
a microsecond, no allocation when ``out`` is given). NaN inputs give NaN features.
"""
from __future__ import annotations

import math
from typing import Sequence, Union

import numpy as np
from numba import njit

from smach_introspection.robot.interface import TACTILE_SHAPE

from .raw import N_JOINTS, RAW_CHANNELS
from .resample import Method, resample

_AXES = ("x", "y", "z")
_TAXELS = TACTILE_SHAPE[0] * TACTILE_SHAPE[1]

COPY, NORM, STD = 0, 1, 2

#: The book's 18 features (eq. 4.53 / 5.7 order).
BOOK_FEATURES: tuple[str, ...] = (
    *(f"wrench.force.{a}" for a in _AXES),
    *(f"wrench.torque.{a}" for a in _AXES),
    "wrench.force.norm", "wrench.torque.norm",
    *(f"twist.linear.{a}" for a in _AXES),
    *(f"twist.angular.{a}" for a in _AXES),
    "twist.linear.norm", "twist.angular.norm",
    "tactile.left.std", "tactile.right.std",
)
GRIPPER_FEATURE = "gripper.width"
EXTERNAL_TORQUE_FEATURES: tuple[str, ...] = (
    *(f"joint.external_torque.{i}" for i in range(N_JOINTS)), "joint.external_torque.norm",
)
POSE_FEATURES: tuple[str, ...] = (
    *(f"pose.position.{a}" for a in _AXES),
    *(f"pose.orientation.{a}" for a in (*_AXES, "w")),
)


class FeatureError(ValueError):
    """Input that does not fit an extractor (missing columns, wrong width)."""


def _book_spec(include_pose: bool, include_external_torque: bool = False,
               include_gripper: bool = False) -> list[tuple[str, int, tuple[str, ...]]]:
    """(feature name, operation, input channel names) for each feature, in order."""
    def vec(prefix):
        return tuple(f"{prefix}.{a}" for a in _AXES)

    spec: list[tuple[str, int, tuple[str, ...]]] = []
    for prefix in ("wrench.force", "wrench.torque"):
        spec += [(name, COPY, (name,)) for name in vec(prefix)]
    spec += [("wrench.force.norm", NORM, vec("wrench.force")),
             ("wrench.torque.norm", NORM, vec("wrench.torque"))]
    for prefix in ("twist.linear", "twist.angular"):
        spec += [(name, COPY, (name,)) for name in vec(prefix)]
    spec += [("twist.linear.norm", NORM, vec("twist.linear")),
             ("twist.angular.norm", NORM, vec("twist.angular"))]
    for side in ("left", "right"):
        spec.append((f"tactile.{side}.std", STD, tuple(f"tactile.{side}.{i}" for i in range(_TAXELS))))
    if include_gripper:
        spec.append((GRIPPER_FEATURE, COPY, (GRIPPER_FEATURE,)))
    if include_external_torque:
        joints = EXTERNAL_TORQUE_FEATURES[:-1]
        spec += [(name, COPY, (name,)) for name in joints]
        spec.append((EXTERNAL_TORQUE_FEATURES[-1], NORM, joints))
    if include_pose:
        spec += [(name, COPY, (name,)) for name in POSE_FEATURES]
    return spec


@njit(cache=True)
def run_plan(x, ops, src, out):
    """Compute the features of one sample: for each row (op, dst, start, n) of ``ops``,
    read ``x[src[start:start + n]]`` and write ``out[dst]`` (COPY writes n values)."""
    for r in range(ops.shape[0]):
        op = ops[r, 0]
        dst = ops[r, 1]
        start = ops[r, 2]
        n = ops[r, 3]
        if op == 0:
            for i in range(n):
                out[dst + i] = x[src[start + i]]
        elif op == 1:
            acc = 0.0
            for i in range(n):
                v = x[src[start + i]]
                acc += v * v
            out[dst] = math.sqrt(acc)
        else:
            mean = 0.0
            for i in range(n):
                mean += x[src[start + i]]
            mean /= n
            acc = 0.0
            for i in range(n):
                d = x[src[start + i]] - mean
                acc += d * d
            out[dst] = math.sqrt(acc / n)
    return out


class _PlanExtractor:
    """Features as a list of operations over named input columns."""

    def __init__(self, input_channels: Sequence[str], spec: list[tuple[str, int, tuple[str, ...]]]) -> None:
        self.input_channels: tuple[str, ...] = tuple(str(c) for c in input_channels)
        if len(set(self.input_channels)) != len(self.input_channels):
            raise FeatureError("input channel names must be unique")
        position = {name: i for i, name in enumerate(self.input_channels)}
        needed = [c for _, _, cols in spec for c in cols if c not in position]
        if needed:
            shown = ", ".join(needed[:8]) + (f", ... ({len(needed)} in all)" if len(needed) > 8 else "")
            raise FeatureError(f"{type(self).__name__}: the input has no column {shown}")
        if not spec:
            raise FeatureError(f"{type(self).__name__}: no features to compute")
        self.feature_names: tuple[str, ...] = tuple(name for name, _, _ in spec)
        if len(set(self.feature_names)) != len(self.feature_names):
            raise FeatureError("feature names must be unique")
        # Merge consecutive copies into one row of the plan.
        rows: list[list[int]] = []
        src: list[int] = []
        for dst, (_, op, cols) in enumerate(spec):
            idx = [position[c] for c in cols]
            if op == COPY and rows and rows[-1][0] == COPY and rows[-1][1] + rows[-1][3] == dst:
                rows[-1][3] += 1
            else:
                rows.append([op, dst, len(src), len(idx)])
            src += idx
        self._ops = np.array(rows, dtype=np.int64)
        self._src = np.array(src, dtype=np.int64)
        self._groups = [(op, dst, self._src[start:start + n]) for op, dst, start, n in rows]

    @property
    def n_inputs(self) -> int:
        return len(self.input_channels)

    @property
    def n_features(self) -> int:
        return len(self.feature_names)

    def transform(self, raw) -> np.ndarray:
        """(T, n_inputs) raw samples -> (T, n_features) features (vectorised)."""
        x = np.asarray(raw, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_inputs:
            raise FeatureError(f"{type(self).__name__}: expected a (T, {self.n_inputs}) matrix of "
                               f"input columns, got shape {x.shape}")
        out = np.empty((len(x), self.n_features))
        for op, dst, idx in self._groups:
            block = x[:, idx]
            if op == COPY:
                out[:, dst:dst + len(idx)] = block
            elif op == NORM:
                out[:, dst] = np.sqrt(np.einsum("ij,ij->i", block, block))
            else:
                out[:, dst] = block.std(axis=1)
        return out

    def transform_sample(self, raw, out: np.ndarray | None = None) -> np.ndarray:
        """One raw vector -> its features (into ``out`` if given, a float64 vector)."""
        x = raw
        if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.ndim == 1
                and x.flags.c_contiguous):
            x = np.ascontiguousarray(raw, dtype=float).reshape(-1)
        if x.shape[0] != self.n_inputs:
            raise FeatureError(f"{type(self).__name__}: expected {self.n_inputs} input values, "
                               f"got {x.shape[0]}")
        if out is None:
            out = np.empty(self.n_features)
        elif out.shape != (self.n_features,) or out.dtype != np.float64:
            raise FeatureError(f"out must be a float64 vector of {self.n_features}, got "
                               f"{out.dtype} {out.shape}")
        return run_plan(x, self._ops, self._src, out)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.n_inputs} inputs -> {self.n_features} features)"

    def __eq__(self, other) -> bool:
        return type(other) is type(self) and other.to_dict() == self.to_dict()

    def to_dict(self) -> dict:  # pragma: no cover - overridden
        raise NotImplementedError


class FeatureExtractor(_PlanExtractor):
    """The book's feature vector (see the module docstring) from raw channels.

    ``input_channels`` names the columns of the raw vectors it is given (default
    ``RAW_CHANNELS``); it needs the wrench, twist and tactile channels (and the pose
    ones with ``include_pose``, the gripper width with ``include_gripper``, the external
    joint torques with ``include_external_torque``), in any order.
    """

    def __init__(self, input_channels: Sequence[str] = RAW_CHANNELS, include_pose: bool = False,
                 include_external_torque: bool = True, include_gripper: bool = True) -> None:
        self.include_pose = bool(include_pose)
        self.include_external_torque = bool(include_external_torque)
        self.include_gripper = bool(include_gripper)
        super().__init__(input_channels, _book_spec(self.include_pose, self.include_external_torque,
                                                    self.include_gripper))

    def to_dict(self) -> dict:
        return {"class": "FeatureExtractor", "input_channels": list(self.input_channels),
                "include_pose": self.include_pose,
                "include_external_torque": self.include_external_torque,
                "include_gripper": self.include_gripper}


class ColumnSelector(_PlanExtractor):
    """Identity/selection: the named ``columns`` of the input, as they are (default:
    all of them, in input order). For datasets whose columns already are features."""

    def __init__(self, input_channels: Sequence[str], columns: Sequence[str] | None = None) -> None:
        inputs = tuple(str(c) for c in input_channels)
        chosen = inputs if columns is None else tuple(str(c) for c in columns)
        super().__init__(inputs, [(name, COPY, (name,)) for name in chosen])
        self._index = self._src.copy()

    def transform(self, raw) -> np.ndarray:
        x = np.asarray(raw, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_inputs:
            raise FeatureError(f"ColumnSelector: expected a (T, {self.n_inputs}) matrix of "
                               f"input columns, got shape {x.shape}")
        return x[:, self._index]

    def to_dict(self) -> dict:
        return {"class": "ColumnSelector", "input_channels": list(self.input_channels),
                "columns": list(self.feature_names)}


Extractor = Union[FeatureExtractor, ColumnSelector]


def extractor_from_dict(data: dict) -> Extractor:
    """Rebuild an extractor from its ``to_dict()``; FeatureError if it is not one."""
    if not isinstance(data, dict):
        raise FeatureError(f"an extractor description must be a JSON object, got {type(data).__name__}")
    kind = data.get("class")
    inputs = data.get("input_channels")
    if not isinstance(inputs, list) or not all(isinstance(c, str) for c in inputs):
        raise FeatureError("extractor: input_channels must be a list of names")
    if kind == "FeatureExtractor":
        pose = data.get("include_pose", False)
        torque = data.get("include_external_torque", False)  # absent: saved before they existed
        gripper = data.get("include_gripper", False)
        if not all(isinstance(v, bool) for v in (pose, torque, gripper)):
            raise FeatureError("extractor: include_pose, include_external_torque and "
                               "include_gripper must be true or false")
        return FeatureExtractor(inputs, include_pose=pose, include_external_torque=torque,
                                include_gripper=gripper)
    if kind == "ColumnSelector":
        columns = data.get("columns")
        if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
            raise FeatureError("extractor: columns must be a list of names")
        return ColumnSelector(inputs, columns)
    raise FeatureError(f"unknown extractor class {kind!r} (known: FeatureExtractor, ColumnSelector)")


def extractor_for(columns: Sequence[str], include_pose: bool = False) -> Extractor:
    """The book's extractor if ``columns`` hold the raw channels it needs (with the
    gripper width and the external joint torques if they are there too), else the
    identity over ``columns`` (a dataset whose columns are already features)."""
    names = set(columns)
    torque = all(c in names for c in EXTERNAL_TORQUE_FEATURES[:-1])
    try:
        return FeatureExtractor(columns, include_pose=include_pose, include_external_torque=torque,
                                include_gripper=GRIPPER_FEATURE in names)
    except FeatureError:
        return ColumnSelector(columns)


def check_columns(extractor: Extractor, info) -> None:
    """FeatureError unless ``extractor`` was built for the columns of dataset ``info``."""
    columns = tuple(info.features)
    if tuple(extractor.input_channels) != columns:
        missing = [c for c in extractor.input_channels if c not in columns]
        raise FeatureError(
            f"the extractor was built for other columns than dataset {info.name!r} has "
            + (f"(missing: {missing[:5]})" if missing else "(same names, other order or extra ones)")
            + "; build it with the dataset's features, e.g. extractor_for(info.features)")


def trial_features(trial, info, extractor: Extractor, rate_hz: float | None = None, *,
                   method: Method = "linear", max_gap: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(times, features) of a dataset ``Trial`` described by ``info`` (its
    ``DatasetInfo``). With ``rate_hz`` the raw columns are first resampled onto a
    uniform grid from the trial's first sample (see ``resample``), then the features
    are computed, as the online path does (synchronise, then extract)."""
    check_columns(extractor, info)
    times, values = trial.times, trial.values
    if rate_hz is not None:
        result = resample(times, values, rate_hz, method=method, max_gap=max_gap)
        times, values = result.times, result.values
    return np.asarray(times, dtype=float), extractor.transform(values)


__all__ = [
    "BOOK_FEATURES", "EXTERNAL_TORQUE_FEATURES", "GRIPPER_FEATURE", "POSE_FEATURES",
    "ColumnSelector", "Extractor", "FeatureError", "check_columns",
    "FeatureExtractor", "extractor_for", "extractor_from_dict", "trial_features", "RAW_CHANNELS",
]
