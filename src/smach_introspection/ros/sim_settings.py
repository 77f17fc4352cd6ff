"""The sim node's parameters (``ros/sim_node.py`` documents them), read from the
parameter server and checked: a bad value raises ValueError naming the parameter."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from smach_introspection.robot.sim import SimConfig
from smach_introspection.robot.sim.anomalies import ACCIDENTAL
from smach_introspection.ros.params import RosParams


def _as_bool(value: object, name: str) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
        return value.strip().lower() in ("true", "1")
    if isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise ValueError(f"~{name} must be true or false, got {value!r}")


def _as_float(value: object, name: str, minimum: float, strict: bool = False) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not math.isfinite(number) or number < minimum \
            or (strict and number == minimum):
        bound = ">" if strict else ">="
        raise ValueError(f"~{name} must be a number {bound} {minimum}, got {value!r}")
    return number


@dataclass(frozen=True)
class SimNodeSettings(RosParams):
    """The node's parameters, checked (``from_params`` reads them from the server)."""

    rate_factor: float = 1.0  # simulated s per wall s; 0: as fast as possible
    seed: int | None = None  # None: the config file's seed
    config: str = ""  # path of a sim.yaml; "": config/sim.yaml of the checkout
    gui: bool = False
    publish_clock: bool = False
    command_timeout: float = 0.5  # s of simulated time without a pose command -> hold
    lockstep: bool = False  # wait for the clients' StepDone before each period
    lockstep_timeout: float = 0.5  # wall s of a client's silence after which it holds nothing
    frame_id: str = "world"
    ft_frame_id: str = "ft_sensor"
    objects: int | None = None  # objects the human hands over per episode; None: the config's
    anomaly_rate: float = 0.0  # probability of an anomaly per skill execution
    anomaly_labels: str = ",".join(ACCIDENTAL)  # comma-separated: what anomaly_rate draws from
    lid: bool = False  # raise the box's lid as each episode's first pre_place starts (persistent)
    simulated_teacher: bool = False  # the simulated human answers demonstration requests

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "rate_factor", _as_float(self.rate_factor, "rate_factor", 0.0))
        set_(self, "command_timeout", _as_float(self.command_timeout, "command_timeout", 0.0, True))
        for name in ("gui", "publish_clock", "lockstep", "lid", "simulated_teacher"):
            set_(self, name, _as_bool(getattr(self, name), name))
        set_(self, "lockstep_timeout", _as_float(self.lockstep_timeout, "lockstep_timeout", 0.0, True))
        if self.lockstep and not self.publish_clock:
            raise ValueError("~lockstep needs ~publish_clock (and /use_sim_time): in lockstep "
                             "simulated time is not the wall clock")
        if self.seed in ("", None):
            set_(self, "seed", None)
        elif isinstance(self.seed, bool) or not isinstance(self.seed, (int, str)):
            raise ValueError(f"~seed must be an integer, got {self.seed!r}")
        else:
            try:
                set_(self, "seed", int(self.seed))
            except ValueError:
                raise ValueError(f"~seed must be an integer, got {self.seed!r}") from None
        if not isinstance(self.config, str):
            raise ValueError(f"~config must be a path, got {self.config!r}")
        rate = _as_float(self.anomaly_rate, "anomaly_rate", 0.0)
        if rate > 1.0:
            raise ValueError(f"~anomaly_rate must be a probability in [0, 1], got {self.anomaly_rate!r}")
        set_(self, "anomaly_rate", rate)
        if not isinstance(self.anomaly_labels, str):
            raise ValueError(f"~anomaly_labels must be comma-separated labels, got {self.anomaly_labels!r}")
        unknown = [label for label in self.labels() if label not in ACCIDENTAL]
        if unknown:
            raise ValueError(f"~anomaly_labels: {unknown} are not among {', '.join(ACCIDENTAL)} "
                             f"(wall_collision is the persistent one: ~lid)")
        if self.objects in ("", None):
            set_(self, "objects", None)
        elif isinstance(self.objects, bool) or not isinstance(self.objects, int) or self.objects < 1:
            raise ValueError(f"~objects must be an integer >= 1, got {self.objects!r}")

    def labels(self) -> tuple[str, ...]:
        """The labels ``~anomaly_rate`` draws from."""
        return tuple(label.strip() for label in self.anomaly_labels.split(",") if label.strip())

    def sim_config(self) -> SimConfig:
        """The simulator's configuration: the file, with ``seed`` and ``gui`` on top (and
        no pacing of its own: the node paces)."""
        overrides: dict[str, Any] = {"gui": self.gui, "realtime": False}
        if self.seed is not None:
            overrides["seed"] = self.seed
        if self.objects is not None:
            overrides["objects"] = self.objects
        return SimConfig.from_yaml(Path(self.config) if self.config else None, **overrides)
