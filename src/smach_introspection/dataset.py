"""Read and write per-skill multimodal time series in the dataset layout of
``docs/dataset-format.md``::

    <dataset>/dataset.json                        name, robot, rate_hz, features, source
    <dataset>/skills/<skill>/nominal/<trial>.csv  time + feature columns
    <dataset>/skills/<skill>/anomalous/<trial>.csv (+ <trial>.json with the anomalies)

Reading is strict about structure (a wrong header or a missing label file is an error
naming the file) and tolerant of bad samples: rows with missing or non-finite values
are dropped, counted in ``Trial.dropped_rows`` and logged. Writing is atomic per file.
"""
from __future__ import annotations

import io
import json
import logging
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Literal

import numpy as np

from smach_introspection.storage import atomic_write, read_json_object

LOG = logging.getLogger(__name__)

Kind = Literal["nominal", "anomalous"]
KINDS: tuple[Kind, ...] = ("nominal", "anomalous")
#: A flag raised on a nominal execution; docs/dataset-format.md says to score it as nominal.
FALSE_POSITIVE = "false_positive"


class DatasetError(ValueError):
    """A dataset file is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class Anomaly:
    label: str
    time: float


@dataclass(frozen=True)
class DatasetInfo:
    name: str
    rate_hz: float
    features: tuple[str, ...]
    robot: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        if not self.features or len(set(self.features)) != len(self.features):
            raise DatasetError(f"features must be non-empty and unique, got {list(self.features)}")
        if "time" in self.features:
            raise DatasetError("'time' is the first column of every CSV, not a feature")
        if not (isinstance(self.rate_hz, (int, float)) and self.rate_hz > 0):
            raise DatasetError(f"rate_hz must be positive, got {self.rate_hz!r}")

    def to_json(self) -> str:
        return json.dumps(
            {"name": self.name, "robot": self.robot, "rate_hz": self.rate_hz,
             "features": list(self.features), "source": self.source},
            indent=1,
        )


_RECORDED_RUN = re.compile(r"^(run\d+_seed\d+)_")


def recorded_run(trial_name: str) -> str:
    """The run a trial was recorded in, from the name ``record`` gives it
    (``run<i>_seed<s>_<skill><k>`` -> ``run<i>_seed<s>``); "" for other names."""
    match = _RECORDED_RUN.match(trial_name)
    return match.group(1) if match else ""


@dataclass(frozen=True)
class Trial:
    """One execution of one skill: ``values[i]`` was sampled at ``times[i]``."""

    skill: str
    name: str
    kind: Kind
    times: np.ndarray
    values: np.ndarray
    anomalies: tuple[Anomaly, ...] = ()
    dropped_rows: int = 0

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0

    @property
    def is_anomalous(self) -> bool:
        """True if it holds a real anomaly (a ``false_positive`` flag does not count)."""
        return any(a.label != FALSE_POSITIVE for a in self.anomalies)


@dataclass
class Dataset:
    """A dataset folder; trials are read when asked for."""

    root: Path
    info: DatasetInfo
    _skills: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, root: str | Path) -> "Dataset":
        root = Path(root)
        meta = root / "dataset.json"
        if not meta.is_file():
            raise DatasetError(f"{root} is not a dataset: no dataset.json "
                               "(see docs/dataset-format.md)")
        data = _read_json(meta, "dataset")
        try:
            info = DatasetInfo(
                name=str(data["name"]), rate_hz=float(data["rate_hz"]),
                features=tuple(str(f) for f in data["features"]),
                robot=str(data.get("robot", "")), source=str(data.get("source", "")),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise DatasetError(f"{meta}: {error}") from None
        skills_dir = root / "skills"
        skills = sorted(p.name for p in skills_dir.iterdir() if p.is_dir()) if skills_dir.is_dir() else []
        return cls(root, info, skills)

    def skills(self) -> list[str]:
        return list(self._skills)

    def trial_names(self, skill: str, kind: Kind) -> list[str]:
        folder = self._folder(skill, kind)
        return sorted(p.stem for p in folder.glob("*.csv")) if folder.is_dir() else []

    def trials(self, skill: str, kind: Kind | None = None) -> Iterator[Trial]:
        for k in (kind,) if kind else KINDS:
            for name in self.trial_names(skill, k):
                yield self.read_trial(skill, k, name)

    def read_trial(self, skill: str, kind: Kind, name: str) -> Trial:
        csv_path = self._folder(skill, kind) / f"{name}.csv"
        times, values, dropped = _read_csv(csv_path, self.info.features)
        anomalies: tuple[Anomaly, ...] = ()
        label_path = csv_path.with_suffix(".json")
        if kind == "anomalous":
            if not label_path.is_file():
                raise DatasetError(f"{csv_path}: anomalous trial without its label file {label_path.name}")
            anomalies = _read_anomalies(label_path)
        if dropped:
            LOG.warning("%s: dropped %d rows with missing or non-finite values", csv_path, dropped)
        return Trial(skill, name, kind, times, values, anomalies, dropped)

    def _folder(self, skill: str, kind: Kind) -> Path:
        if kind not in KINDS:
            raise DatasetError(f"kind must be one of {KINDS}, got {kind!r}")
        if skill not in self._skills:
            raise DatasetError(f"{self.root}: no skill {skill!r} (skills: {self._skills})")
        return self.root / "skills" / skill / kind


class DatasetWriter:
    """Create (or extend) a dataset folder, one atomic file at a time."""

    def __init__(self, root: str | Path, info: DatasetInfo) -> None:
        self.root = Path(root)
        self.info = info
        meta = self.root / "dataset.json"
        if meta.is_file():
            existing = Dataset.open(self.root).info
            if existing.features != info.features or existing.rate_hz != info.rate_hz:
                raise DatasetError(f"{meta} exists with other features or rate; choose another folder")
        atomic_write(meta, info.to_json())

    def write(self, skill: str, kind: Kind, name: str, times: np.ndarray, values: np.ndarray,
              anomalies: tuple[Anomaly, ...] | list[Anomaly] = ()) -> Path:
        if kind not in KINDS:
            raise DatasetError(f"kind must be one of {KINDS}, got {kind!r}")
        for part in (skill, name):
            if not part or "/" in part or part.startswith("."):
                raise DatasetError(f"skill and trial names must be plain names, got {part!r}")
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float)
        if values.ndim != 2 or values.shape != (len(times), len(self.info.features)):
            raise DatasetError(
                f"values must have shape ({len(times)}, {len(self.info.features)}), got {values.shape}")
        if kind == "anomalous" and not anomalies:
            raise DatasetError("an anomalous trial needs at least one anomaly (label, time)")
        folder = self.root / "skills" / skill / kind
        buffer = io.StringIO()
        buffer.write(",".join(("time",) + self.info.features) + "\n")
        np.savetxt(buffer, np.column_stack([times, values]), delimiter=",", fmt="%.9g")
        csv_path = atomic_write(folder / f"{name}.csv", buffer.getvalue())
        if kind == "anomalous":
            labels = {"anomalies": [{"label": a.label, "time": float(a.time)} for a in anomalies]}
            atomic_write(folder / f"{name}.json", json.dumps(labels, indent=1))
        return csv_path


def _read_json(path: Path, what: str) -> dict:
    return read_json_object(path, what, DatasetError)


def _read_anomalies(path: Path) -> tuple[Anomaly, ...]:
    data = _read_json(path, "label")
    try:
        anomalies = tuple(Anomaly(str(a["label"]), float(a["time"])) for a in data["anomalies"])
    except (KeyError, TypeError, ValueError) as error:
        raise DatasetError(f"{path}: expected {{'anomalies': [{{'label', 'time'}}, ...]}} ({error})") from None
    if not anomalies or not all(math.isfinite(a.time) for a in anomalies):
        raise DatasetError(f"{path}: needs at least one anomaly with a finite time")
    return anomalies


def _read_csv(path: Path, features: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, int]:
    expected = ["time", *features]
    try:
        with path.open() as handle:
            header = handle.readline().strip().split(",")
            if header != expected:
                missing = [c for c in expected if c not in header]
                raise DatasetError(f"{path}: header does not match dataset.json (missing or "
                                   f"out of order: {missing or 'order differs'})")
            try:  # empty cells become NaN; a row with the wrong column count raises
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # "empty input": handled below
                    table = np.genfromtxt(handle, delimiter=",", dtype=float, ndmin=2, invalid_raise=True)
            except ValueError as error:
                raise DatasetError(f"{path}: {error}") from None
    except OSError as error:
        raise DatasetError(f"{path}: {error}") from None
    if table.size == 0:
        raise DatasetError(f"{path}: no samples")
    if table.shape[1] != len(expected):
        raise DatasetError(f"{path}: rows have {table.shape[1]} columns, expected {len(expected)}")
    good = np.all(np.isfinite(table), axis=1)
    table = table[good]
    if len(table) == 0:
        raise DatasetError(f"{path}: no row without missing values")
    if np.any(np.diff(table[:, 0]) <= 0):
        raise DatasetError(f"{path}: times must increase strictly")
    return table[:, 0], table[:, 1:], int(np.count_nonzero(~good))
