"""The sim node's parameters, declared once (``ros/params.py``): a bad value raises
ValueError naming the parameter."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from smach_introspection.robot.sim import SimConfig
from smach_introspection.ros.params import RosParams, param
from smach_introspection.tasks.plugin import SimulatedTask, TaskError
from smach_introspection.tasks.registry import DEFAULT_TASK, load_task


@dataclass(frozen=True)
class SimNodeSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    task: str = param(DEFAULT_TASK, "the task whose scene the cell builds and whose world it serves (a "
                                    "registered name or package.module:attr)", required=True)
    rate_factor: float = param(1.0, "simulated s per wall s: 1 real time, 2 twice as fast, 0 as "
                                    "fast as possible", low=0.0)
    seed: int | None = param(None, "seed of the run (sensor noise, objects); empty: the config "
                                   "file's")
    config: str = param("", "path of a sim.yaml; empty: config/sim.yaml of the checkout")
    gui: bool = param(False, "open pybullet's window (needs a display)")
    publish_clock: bool = param(False, "publish simulated time on /clock")
    command_timeout: float = param(0.5, "s of simulated time without a pose command before the "
                                        "arm holds", low=0.0, low_open=True)
    lockstep: bool = param(False, "wait for the clients' StepDone before each period (needs "
                                  "~publish_clock)")
    lockstep_timeout: float = param(0.5, "wall s of a client's silence after which lockstep no "
                                         "longer waits for it", low=0.0, low_open=True)
    frame_id: str = param("world", "frame of the poses and twists", required=True)
    ft_frame_id: str = param("ft_sensor", "frame of the wrench", required=True)
    objects: int | None = param(None, "objects the simulated human hands over per episode; "
                                      "empty: the config file's", low=1)
    anomaly_rate: float = param(0.0, "probability of an anomaly per skill execution, drawn from "
                                     "~anomaly_labels", low=0.0, high=1.0)
    anomaly_labels: str = param("", "comma-separated accidental anomalies of the task ~anomaly_rate "
                                    "draws from; empty: all of them")
    persistent: bool = param(False, "put the task's persistent obstacle in place in each episode, "
                                    "where the task plans it")
    simulated_teacher: bool = param(False, "the simulated human answers demonstration requests")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.lockstep and not self.publish_clock:
            raise ValueError("~lockstep needs ~publish_clock (and /use_sim_time): in lockstep "
                             "simulated time is not the wall clock")
        try:
            kinds = self.simulation().anomalies
        except TaskError as error:
            raise ValueError(f"~task: {error}") from None
        unknown = [label for label in self.labels() if label not in kinds.accidental]
        if unknown:
            raise ValueError(f"~anomaly_labels: {unknown} are not among {', '.join(kinds.accidental)} "
                             f"({kinds.persistent or 'no label'} is the persistent one: ~persistent)")

    def simulation(self) -> SimulatedTask:
        """The task's part in the simulated cell."""
        return load_task(self.task).simulation()

    def labels(self) -> tuple[str, ...]:
        """The labels ``~anomaly_rate`` draws from."""
        given = tuple(label.strip() for label in self.anomaly_labels.split(",") if label.strip())
        return given or self.simulation().anomalies.accidental

    def sim_config(self) -> SimConfig:
        """The simulator's configuration: the file, with ``seed`` and ``gui`` on top (and
        no pacing of its own: the node paces)."""
        overrides: dict[str, Any] = {"gui": self.gui, "realtime": False}
        if self.seed is not None:
            overrides["seed"] = self.seed
        if self.objects is not None:
            overrides["objects"] = self.objects
        return SimConfig.from_yaml(Path(self.config) if self.config else None, **overrides)
