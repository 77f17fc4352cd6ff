"""The configuration of ``smach-introspection experiment``: one YAML file, read once and
checked here, passed down as frozen dataclasses (``config/experiment.yaml`` is the default
and documents every key). ``task`` names the task (``tasks/registry.py``; the CLI's
``--task`` overrides it).

Unknown keys are errors naming the file and the key, so that a typo never silently runs
the default. Each phase of the experiment reads one section; a phase is redone when its
section (or a phase it depends on) changed, and only then (``pipeline/phases.py``).
Each top-level key is a ``...Section`` dataclass (``RecordSection``, ``RecoverySection``,
...), named apart from the classes its phase configures (``pipeline.record.RecordConfig``,
``recovery.manager.RecoveryConfig``); a batch of runs inside one is a ``...Batch``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from smach_introspection.tasks.registry import DEFAULT_TASK, check_task_name, is_reference

CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"
#: the experiment every task runs unless it has its own (``config/<task>.yaml``)
DEFAULT_CONFIG = CONFIG_DIR / "experiment.yaml"
#: the default config of each kind of run that is not the experiment itself
KIND_CONFIGS = {"demo": CONFIG_DIR / "demo.yaml", "quick": CONFIG_DIR / "quick.yaml"}


class ExperimentConfigError(ValueError):
    """A config file that cannot describe an experiment."""


def task_config(task: str | None, kind: str = "") -> Path:
    """The config a command defaults to for ``task`` (None: the default task): the
    task's own (``config/<task>.yaml``, ``kind`` ``demo`` or ``quick``:
    ``config/<task>_<kind>.yaml``) if there is one, else the one every task shares
    (``config/experiment.yaml``, ``config/demo.yaml``, ``config/quick.yaml``), whose
    ``task:`` the command replaces."""
    if kind and kind not in KIND_CONFIGS:
        raise ExperimentConfigError(f"no config kind {kind!r}; kinds: {', '.join(KIND_CONFIGS)}")
    name = task or DEFAULT_TASK
    own = CONFIG_DIR / (f"{name}_{kind}.yaml" if kind else f"{name}.yaml")
    if is_reference(name) or not own.is_file():
        return KIND_CONFIGS[kind] if kind else DEFAULT_CONFIG
    return own


@dataclass(frozen=True)
class SkillsSection:
    """Scripted kinesthetic demonstrations -> one DMP per skill, in a cell of ``seed``."""

    seed: int = 0


@dataclass(frozen=True)
class RecordBatch:
    """Executions of the task in simulation, one cell (seed) per run."""

    runs: int
    seed: int
    anomaly_rate: float = 0.0   # per skill execution; 0: nominal runs
    #: the labels drawn from (with anomaly_rate > 0), as ``record --anomalies`` takes
    #: them (``pipeline.record.parse_anomalies``): random (every label of the task),
    #: accidental or a comma list
    anomalies: str = "random"


@dataclass(frozen=True)
class RecordSection:
    """The recordings: objects per run, and the batches of runs of each kind."""

    objects: int = 4
    nominal: RecordBatch = RecordBatch(16, 3000)
    anomalous: RecordBatch = RecordBatch(48, 4000, 0.35)
    #: runs kept for their anomalous executions only: more windows for the diagnoser and
    #: its evaluation, without piling the first object's nominal executions (a run's
    #: nominal ones come before its first anomaly) into the skill models; runs 0 for none
    diagnosis: RecordBatch = RecordBatch(192, 5000, 0.35)


@dataclass(frozen=True)
class TrainSection:
    """As ``smach-introspection train``; ``set`` are model parameter overrides."""

    model: str = "shdp-var"
    set: dict[str, Any] = field(default_factory=dict)
    window: float = 0.2
    channels: str = "all"
    detectors: tuple[str, ...] = ("gradient", "hidden_state", "loglik")
    diagnoser: str = "features"
    calibration_folds: int = 3
    seed: int = 0
    #: the detectors' target share of nominal executions flagged (None: theirs, 0.01);
    #: the detection evaluation uses it too
    false_alarm: float | None = None


@dataclass(frozen=True)
class EvaluateSection:
    """The offline measurements (book Tables 3.1/4.2, 4.3/4.5, 5.1/5.2)."""

    folds: int = 3
    seed: int = 0
    identification_models: tuple[str, ...] = ("shdp-var",)
    detection_models: tuple[str, ...] = ("shdp-var",)
    #: the detector whose F1 is the headline ``detection_f1``: the live container's
    detection_headline: str = "gradient+level"
    tolerance: float = 1.0
    diagnosis_methods: tuple[str, ...] = ("features", "random_forest", "gaussian_nb")
    diagnosis_folds: int = 5
    diagnosis_window: float = 0.2
    #: shares of each training fold the headline diagnoser is also trained on (a learning
    #: curve: does accuracy still grow with more anomalous recordings?); () for none
    diagnosis_learning_curve: tuple[float, ...] = (0.25, 0.5, 0.75)


@dataclass(frozen=True)
class RecoveryBatch:
    """Runs of one recovery experiment (``evaluate recovery``), one cell (seed) per run."""

    runs: int
    seed: int
    anomaly_rate: float = 0.0


@dataclass(frozen=True)
class RecoverySection:
    """Runs with the recovery manager in charge, learning carried from run to run (the
    manager's own settings are ``recovery.manager.RecoveryConfig``)."""

    objects: int = 4
    accidental: RecoveryBatch = RecoveryBatch(50, 1000, 0.1)
    #: the task's persistent obstacle in every run: the human teaches once, then the
    #: robot passes it alone; no runs for a task without one
    persistent: RecoveryBatch = RecoveryBatch(21, 2000)


@dataclass(frozen=True)
class TimingSection:
    """The online path's cost per sample, replayed on recorded nominal executions."""

    executions: int = 20
    repeats: int = 3
    #: samples of the flatness stream (a skill's executions back to back, as one)
    long_run: int = 20000


@dataclass(frozen=True)
class ExperimentConfig:
    name: str = DEFAULT_TASK
    #: the task: a registered name or ``package.module:attr`` (``tasks/registry.py``)
    task: str = DEFAULT_TASK
    jobs: int = 2
    skills: SkillsSection = SkillsSection()
    record: RecordSection = RecordSection()
    train: TrainSection = TrainSection()
    evaluate: EvaluateSection = EvaluateSection()
    recovery: RecoverySection = RecoverySection()
    timing: TimingSection = TimingSection()
    source: str = ""  # the file it was read from (not part of any phase's fingerprint)

    def __post_init__(self) -> None:
        try:
            check_task_name(self.task)
        except ValueError as error:
            raise ExperimentConfigError(f"task: {error}") from None
        _check(self.jobs >= 1, "jobs must be >= 1")
        r = self.record
        _check(r.objects >= 1, "record.objects must be >= 1")
        for name in ("nominal", "anomalous"):
            batch = getattr(r, name)
            _check(batch.runs >= 1, f"record.{name}.runs must be >= 1")
            _check(0.0 <= batch.anomaly_rate <= 1.0, f"record.{name}.anomaly_rate must be in [0, 1]")
        _check(r.diagnosis.runs >= 0, "record.diagnosis.runs must be >= 0")
        _check(0.0 < r.diagnosis.anomaly_rate <= 1.0, "record.diagnosis.anomaly_rate must be in (0, 1]")
        _check(r.nominal.anomaly_rate == 0.0, "record.nominal.anomaly_rate must be 0")
        _check(r.anomalous.anomaly_rate > 0.0, "record.anomalous.anomaly_rate must be > 0")
        recorded = [(name, getattr(r, name)) for name in ("nominal", "anomalous", "diagnosis")]
        for i, (name, a) in enumerate(recorded):
            for other, b in recorded[i + 1:]:
                _check(a.runs == 0 or b.runs == 0 or a.seed + a.runs <= b.seed
                       or b.seed + b.runs <= a.seed,
                       f"record.{name} and record.{other} share seeds ({a.seed}+{a.runs} and "
                       f"{b.seed}+{b.runs} runs): they would record the same cells twice")
        _check(self.train.window > 0, "train.window must be > 0")
        fa = self.train.false_alarm
        _check(fa is None or (isinstance(fa, (int, float)) and not isinstance(fa, bool)
                              and 0.0 < fa < 1.0), "train.false_alarm must be null or in (0, 1)")
        e = self.evaluate
        _check(e.folds >= 2 and e.diagnosis_folds >= 2, "evaluate folds must be >= 2")
        _check(e.tolerance > 0 and e.diagnosis_window > 0,
               "evaluate.tolerance and diagnosis_window must be > 0")
        _check(all(isinstance(f, (int, float)) and not isinstance(f, bool) and 0.0 < f < 1.0
                   for f in e.diagnosis_learning_curve),
               "evaluate.diagnosis_learning_curve must be shares in (0, 1)")
        _check(bool(e.identification_models) and bool(e.detection_models)
               and bool(e.diagnosis_methods), "evaluate needs models and methods")
        for name in ("accidental", "persistent"):
            batch = getattr(self.recovery, name)
            _check(batch.runs >= 0, f"recovery.{name}.runs must be >= 0")
            _check(0.0 <= batch.anomaly_rate <= 1.0,
                   f"recovery.{name}.anomaly_rate must be in [0, 1]")
        _check(self.recovery.objects >= 1, "recovery.objects must be >= 1")
        _check(self.timing.executions >= 1 and self.timing.repeats >= 1,
               "timing.executions and timing.repeats must be >= 1")
        _check(self.timing.long_run >= 1200, "timing.long_run must be >= 1200 samples")

    def section(self, name: str) -> dict[str, Any]:
        """One section as plain data (a phase's fingerprint is made of these)."""
        return _plain(getattr(self, name))


def _check(ok: bool, message: str) -> None:
    if not ok:
        raise ExperimentConfigError(message)


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def _build(template: Any, raw: Any, where: str) -> Any:
    """A copy of the dataclass ``template`` with the values of the mapping ``raw``,
    recursively; unknown keys and values of the wrong type are errors."""
    if not isinstance(raw, dict):
        raise ExperimentConfigError(f"{where}: expected a mapping, got {type(raw).__name__}")
    known = [f.name for f in fields(template) if f.name != "source"]
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise ExperimentConfigError(f"{where}: unknown key(s) {', '.join(map(str, unknown))} "
                                    f"(known: {', '.join(known)})")
    values = {}
    for name, value in raw.items():
        current, here = getattr(template, name), f"{where}.{name}"
        values[name] = (_build(current, value, here) if dataclasses.is_dataclass(current)
                        else _coerce(value, current, here))
    try:
        return dataclasses.replace(template, **values)
    except TypeError as error:
        raise ExperimentConfigError(f"{where}: {error}") from None


def _coerce(value: Any, default: Any, where: str) -> Any:
    """A scalar, list or mapping as the default's type wants it."""
    if isinstance(default, tuple):
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, list):
            raise ExperimentConfigError(f"{where}: expected a list")
        return tuple(value)
    if isinstance(default, dict):
        if not isinstance(value, dict):
            raise ExperimentConfigError(f"{where}: expected a mapping")
        return dict(value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ExperimentConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(default, (int, float)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ExperimentConfigError(f"{where}: expected a number, got {value!r}")
        if isinstance(default, int) and not isinstance(default, bool) and float(value) != int(value):
            raise ExperimentConfigError(f"{where}: expected a whole number, got {value!r}")
        return type(default)(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ExperimentConfigError(f"{where}: expected a string, got {value!r}")
    return value


def load_experiment_config(path: str | Path | None = None, task: str | None = None) -> ExperimentConfig:
    """Read an experiment YAML (default: ``config/experiment.yaml``); ``task`` (the CLI's
    ``--task``) replaces the file's ``task``."""
    source = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        raw = yaml.safe_load(source.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExperimentConfigError(f"experiment config {source} does not exist") from None
    except yaml.YAMLError as error:
        raise ExperimentConfigError(f"{source}: invalid YAML ({error})") from None
    try:
        raw = raw or {}
        if task is not None and isinstance(raw, dict):
            raw = {**raw, "task": task}
        config = _build(ExperimentConfig(), raw, str(source))
    except ExperimentConfigError as error:
        if str(error).startswith(str(source)):
            raise
        raise ExperimentConfigError(f"{source}: {error}") from None
    return dataclasses.replace(config, source=str(source))
