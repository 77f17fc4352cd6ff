"""One simulated peg-in-hole run, measured: what ``bench/bench_assembly.py`` prints and
the unit tests check. The seed's scene, its skills learned from the scripted
demonstrations, then the task with the planned anomalies (the task's injector, the
generic ``AnomalyInjector`` with the task's profile); per skill execution the wrist
force magnitude and the tactile sum (both pads), and whether the peg ended in the hole.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smach_introspection.robot import Robot, RobotWrapper, SensorFrame
from smach_introspection.robot.sim.anomalies import AnomalyInjector, InjectedAnomaly, Planned
from smach_introspection.robot.sim.robot import SimRobot

from .plugin import AssemblyTask
from .scene import AssemblyLayout, SimAssemblyWorld
from .sim import AssemblySimulation


@dataclass(frozen=True)
class SkillSignals:
    """One skill execution's signals per frame: wrist force magnitude (N), tactile sum
    (N, both pads), the external joint torque estimate's magnitude (N m), at ``times`` (s)."""

    skill: str
    times: np.ndarray
    force: np.ndarray
    tactile: np.ndarray
    external_torque: np.ndarray

    @property
    def peak_force(self) -> float:
        return float(self.force.max()) if len(self.force) else 0.0

    @property
    def mean_force(self) -> float:
        return float(self.force.mean()) if len(self.force) else 0.0


@dataclass
class RunResult:
    """A measured run: the machine's ``outcome``, whether the peg ended ``inserted``,
    the skill executions in order, what the anomalies did, sim and wall time (s)."""

    seed: int
    outcome: str
    inserted: bool
    executions: list[SkillSignals]
    anomalies: list[InjectedAnomaly] = field(default_factory=list)
    skipped: list[tuple[Planned, str]] = field(default_factory=list)
    sim_time: float = 0.0
    wall_time: float = 0.0
    learn_wall_time: float = 0.0

    def skill(self, name: str, execution: int = 0) -> SkillSignals:
        found = [e for e in self.executions if e.skill == name]
        if execution >= len(found):
            raise KeyError(f"skill {name!r} ran {len(found)} times; have {sorted({e.skill for e in self.executions})}")
        return found[execution]


class SignalLog(RobotWrapper):
    """A ``Robot`` that keeps every frame's skill tag and ``SkillSignals`` values."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot)
        self.rows: list[tuple[str, float, float, float, float]] = []

    def step(self) -> SensorFrame:
        frame = self.inner.step()
        self.rows.append((frame.skill, frame.time, float(np.linalg.norm(frame.wrench.force)),
                          float(frame.tactile_left.sum() + frame.tactile_right.sum()),
                          float(np.linalg.norm(frame.external_torques))))
        return frame

    def executions(self) -> list[SkillSignals]:
        """Maximal runs of frames with the same non-empty tag, in time order."""
        found: list[SkillSignals] = []
        start = 0
        rows = self.rows
        for i in range(1, len(rows) + 1):
            if i == len(rows) or rows[i][0] != rows[start][0]:
                if rows[start][0]:
                    block = np.array([r[1:] for r in rows[start:i]])
                    found.append(SkillSignals(rows[start][0], *block.T))
                start = i
        return found


def run_assembly(seed: int, plan: Callable[[], Sequence[Planned]] | None = None,
                 layout: AssemblyLayout | None = None,
                 teach: Callable[[SimRobot, SimAssemblyWorld, dict], Any] | None = None,
                 setup: Callable[[AnomalyInjector], Any] | None = None, **sim: Any) -> RunResult:
    """Run the task once in the cell of ``seed``: ``plan()`` makes the anomalies the
    task's injector injects (after the skills were learned, so they never see them);
    ``setup(injector)`` may act on it before the run (lay the cable:
    ``injector.raise_obstacle()``); ``teach(robot, world, dmps)`` may replace skills
    before the run (a taught recovery); ``sim``: further ``SimConfig`` fields."""
    started = time.perf_counter()
    task = AssemblyTask()
    simulation = AssemblySimulation(task, layout)
    robot, world = simulation.make(seed, **sim)
    try:
        dmps = task.learn_skills(robot, world)
        if teach is not None:
            teach(robot, world, dmps)
        learned = time.perf_counter()
        injector = AnomalyInjector(robot, world.human, plan() if plan is not None else (),
                                   task=simulation.profile())
        if setup is not None:
            setup(injector)
        log = SignalLog(robot)
        machine = task.build(log, world, dmps)
        begin = robot.now()
        outcome = machine.execute()
        sim_time = robot.now() - begin
        return RunResult(seed, outcome, world.scene.peg_inserted(), log.executions(), list(injector.log),
                         list(injector.skipped), sim_time, time.perf_counter() - learned, learned - started)
    finally:
        robot.close()
