"""The kitting task as a plug-in (``tasks/plugin.py``): what every command gets when it
is given ``--task kitting``."""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Robot

from ..demonstrations import Demonstration
from ..episode import Episode
from ..plugin import SimulatedTask, TaskPlugin
from .episode import HandOvers, KittingEpisode
from .task import SKILLS, KittingConfig, build_kitting_task, skill_demonstrations


def kitting_config(durations: Mapping[str, float] | None) -> KittingConfig:
    """The task's configuration with ``durations`` (None: the nominal ones)."""
    return KittingConfig() if durations is None else KittingConfig(durations=dict(durations))


class KittingTask(TaskPlugin):
    """A human hands objects one at a time; the robot packs each into the next slot of a
    box (``task.py``). Its world is a ``KittingWorld``."""

    name = "kitting"
    skills = SKILLS
    durations = KittingConfig().durations
    #: the ROS client of the cell's world services, once they answer (``ros/kitting_world.py``)
    ros_world_factory = "smach_introspection.ros.kitting_world:connect"

    def build(self, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
              durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        return build_kitting_task(robot, world, dmps, kitting_config(durations))

    def demonstrations(self, world: Any, durations: Mapping[str, float] | None = None
                       ) -> dict[str, Demonstration]:
        return skill_demonstrations(world, kitting_config(durations))

    def episode(self, world: Any, robot: Robot | None = None,
                durations: Mapping[str, float] | None = None) -> Episode:
        """The world says how the hand-overs went (``world.hand_overs()``) and may be
        re-read at each run's start (``world.refresh()``)."""
        hand_overs = getattr(world, "hand_overs", None)
        if hand_overs is None:
            raise TypeError(f"the kitting episode needs a world with hand_overs(), got {type(world).__name__}")
        return KittingEpisode(world, hand_overs, robot, kitting_config(durations),
                              refresh=getattr(world, "refresh", None))

    def simulation(self) -> SimulatedTask:
        from .sim import KittingSimulation

        return KittingSimulation(self)


__all__ = ["HandOvers", "KittingTask", "kitting_config"]
