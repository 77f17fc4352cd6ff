"""The assembly task as a plug-in (``tasks/plugin.py``): what every command gets when it
is given ``--task assembly``."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Robot

from ..demonstrations import Demonstration
from ..plugin import SimulatedTask, TaskPlugin
from .episode import AssemblyEpisode
from .task import SKILLS, AssemblyConfig, build_assembly_task, skill_demonstrations


def assembly_config(durations: Mapping[str, float] | None) -> AssemblyConfig:
    """The task's configuration with ``durations`` (None: the nominal ones)."""
    return AssemblyConfig() if durations is None else AssemblyConfig(durations=dict(durations))


class AssemblyTask(TaskPlugin):
    """Peg-in-hole: the robot pulls a peg out of its holder and presses it into a
    fixture's hole (``task.py``). Its world is an ``AssemblyWorld``; a run is one peg
    (``episode.py``)."""

    name = "assembly"
    skills = SKILLS
    durations = AssemblyConfig().durations

    def build(self, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
              durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        return build_assembly_task(robot, world, dmps, assembly_config(self.timed(durations)))

    def demonstrations(self, world: Any, durations: Mapping[str, float] | None = None
                       ) -> dict[str, Demonstration]:
        return skill_demonstrations(world, assembly_config(self.timed(durations)))

    def episode(self, world: Any, robot: Robot | None = None,
                durations: Mapping[str, float] | None = None) -> AssemblyEpisode:
        """One peg per run, with the re-entry hook (``world`` must say how the run went:
        ``peg_inserted()``, ``taken_away``, ``returned``)."""
        return AssemblyEpisode(world, robot)

    def simulation(self) -> SimulatedTask:
        from .sim import AssemblySimulation

        return AssemblySimulation()


__all__ = ["AssemblyTask", "assembly_config"]
