"""The simulator's settings: frozen dataclasses, read from ``config/sim.yaml`` at the edge.

Everything random in a simulated run (sensor noise, object specs) is drawn from
generators spawned from the one ``seed``, so a seed names a run.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np

#: The repository's default settings file (``config/sim.yaml``), when run from a checkout.
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[4] / "config" / "sim.yaml"


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise levels (standard deviations unless said otherwise; 0 turns one off).

    Defaults are in the ballpark of a Robotiq FT 300 wrist sensor (100 Hz, signal noise
    0.1 N and 0.005 N m), Franka joint encoders and torque sensors, and capacitive
    tactile pads (a few tens of mN noise floor per taxel).
    """

    # wrist force/torque: white noise, start-up offset (removed by taring), bias drift
    force: float = 0.1  # N
    torque: float = 0.005  # N m
    force_offset: float = 2.0  # N, random start-up offset per axis (the tare removes it)
    torque_offset: float = 0.1  # N m
    force_drift: float = 0.005  # N / sqrt(s), random-walk bias drift after the tare
    torque_drift: float = 0.0002  # N m / sqrt(s)
    ft_lowpass_hz: float = 0.0  # first-order low-pass on the F/T output; 0 = off
    # end-effector pose and twist (from joint encoders through kinematics)
    position: float = 1e-4  # m
    orientation: float = 1e-3  # rad, a random small rotation
    linear_velocity: float = 1e-3  # m/s
    angular_velocity: float = 5e-3  # rad/s
    # joints and gripper
    joint_position: float = 1e-4  # rad
    joint_velocity: float = 1e-3  # rad/s
    joint_effort: float = 0.05  # N m
    external_torque: float = 0.05  # N m, of the external torque estimate
    gripper_width: float = 1e-4  # m
    # tactile pads (per taxel, N)
    tactile: float = 0.01  # white noise
    tactile_gain_spread: float = 0.05  # fixed per-taxel sensitivity spread (relative)
    tactile_threshold: float = 0.04  # dead band: readings below are reported as 0
    tactile_saturation: float = 25.0  # per-taxel full scale
    tactile_lowpass_hz: float = 0.0  # first-order low-pass; 0 = off

    def scaled(self, factor: float) -> "NoiseConfig":
        """All noise levels times ``factor`` (0 gives noise-free sensors). Thresholds,
        saturation and filter settings are kept."""
        keep = {"tactile_threshold", "tactile_saturation", "ft_lowpass_hz", "tactile_lowpass_hz"}
        return dataclasses.replace(self, **{f.name: getattr(self, f.name) * factor
                                            for f in fields(self) if f.name not in keep})


@dataclass(frozen=True)
class SimConfig:
    """Settings of one simulated cell. ``SimConfig.from_yaml()`` reads ``config/sim.yaml``."""

    seed: int = 0
    gui: bool = False  # open pybullet's GUI (needs a display); DIRECT otherwise
    realtime: bool = False  # with the GUI: sleep so that sim time follows wall time
    # rates (see robot/sim/__init__.py for why these)
    physics_dt: float = 1.0 / 200.0  # s, fixed physics time step
    control_period: float = 1.0 / 100.0  # s, sensor frames and commands (100 Hz)
    solver_iterations: int = 50
    gravity: float = 9.81  # m/s^2, along -z
    # arm control (joint position servo behind a Cartesian IK)
    servo_time_constant: float = 0.02  # s, joint servo position-error time constant
    max_linear_speed: float = 1.0  # m/s, set-points further per period are clamped
    max_angular_speed: float = 2.0  # rad/s
    # gripper (Franka Hand: 70 N continuous grasp force, ~0.05 m/s per finger)
    gripper_max_force: float = 70.0  # N per finger (= squeeze force)
    gripper_speed: float = 0.05  # m/s per finger
    finger_friction: float = 1.0  # lateral friction of the finger pads (rubber)
    # settling and taring at start-up
    settle_time: float = 0.3  # s at home before taring
    tare_frames: int = 20  # frames averaged by a tare
    # the cell
    table_friction: float = 0.5
    #: how many objects a scene that draws its objects from the seed makes (kitting's
    #: hand-overs); a scene with a fixed set of objects ignores it
    objects: int = 6
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def __post_init__(self) -> None:
        if isinstance(self.noise, Mapping):
            object.__setattr__(self, "noise", _build(NoiseConfig, self.noise, "noise"))
        for name in ("physics_dt", "control_period", "gravity", "servo_time_constant",
                     "max_linear_speed", "max_angular_speed", "gripper_max_force", "gripper_speed"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SimConfig.{name} must be a positive number, got {value!r}")
        ratio = self.control_period / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"control_period ({self.control_period}) must be a whole multiple "
                             f"of physics_dt ({self.physics_dt})")
        if self.control_period > 0.01 + 1e-12:
            raise ValueError(f"control_period {self.control_period} s gives sensors below 100 Hz")
        if self.solver_iterations < 1 or self.tare_frames < 1 or self.objects < 1:
            raise ValueError("solver_iterations, tare_frames and objects must be >= 1")
        if self.settle_time < 0:
            raise ValueError("settle_time must be >= 0")

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.control_period / self.physics_dt))

    def seed_sequence(self, stream: str) -> np.random.SeedSequence:
        """The seed of one named random stream ("ft", "tactile", "objects", ...): the same
        seed and name always give the same stream, different names independent ones."""
        key = [int(b) for b in stream.encode()]
        return np.random.SeedSequence(entropy=self.seed, spawn_key=tuple(key))

    def rng(self, stream: str) -> np.random.Generator:
        return np.random.default_rng(self.seed_sequence(stream))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "SimConfig":
        """Build from a mapping (unknown keys are errors, naming the key)."""
        return _build(cls, values, "sim")

    @classmethod
    def from_yaml(cls, path: str | Path | None = None, **overrides: Any) -> "SimConfig":
        """Read a YAML file (``config/sim.yaml`` by default); ``overrides`` win."""
        import yaml

        path = Path(path) if path is not None else DEFAULT_CONFIG_PATH
        with open(path, encoding="utf-8") as stream:
            values = yaml.safe_load(stream) or {}
        if not isinstance(values, Mapping):
            raise ValueError(f"{path}: expected a mapping at the top level")
        values = dict(values)
        noise_overrides = overrides.pop("noise", None)
        values.update(overrides)
        if isinstance(noise_overrides, Mapping):
            values["noise"] = {**(values.get("noise") or {}), **noise_overrides}
        elif noise_overrides is not None:
            values["noise"] = noise_overrides
        return cls.from_dict(values)


def _build(cls: type, values: Mapping[str, Any], where: str) -> Any:
    if isinstance(values, cls):
        return values
    if not isinstance(values, Mapping):
        raise ValueError(f"{where}: expected a mapping, got {type(values).__name__}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"{where}: unknown setting(s) {unknown}; known: {sorted(known)}")
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        default = getattr(cls(), name) if name != "noise" else None
        if name == "noise":
            kwargs[name] = _build(NoiseConfig, value or {}, f"{where}.noise")
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f"{where}.{name}: expected true/false, got {value!r}")
            kwargs[name] = value
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{where}.{name}: expected an integer, got {value!r}")
            kwargs[name] = value
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{where}.{name}: expected a number, got {value!r}")
            kwargs[name] = float(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)
