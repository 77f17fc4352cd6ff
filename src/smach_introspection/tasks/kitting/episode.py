"""The kitting task's episode (tasks/episode.py): a run starts with nothing placed; an
episode begins at NEXT_OBJECT (each object is one); a re-entry goes through
``kitting_reentry``; a run is completed when it succeeded with every object the human
left in the box (an object the human took away has nothing to be placed; one the robot
dropped on the table the human hands again).

The world answers how the hand-overs went (:class:`HandOvers`): the simulated human
in-process, the world services under ROS.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import smach_introspection.core as smach
from smach_introspection.robot import Robot

from ..episode import Reentry
from .task import REENTRY_KEYS, REENTRY_TARGETS, KittingConfig, kitting_reentry

#: the state whose start begins an episode: each object is one
EPISODE_START = ("NEXT_OBJECT",)


@dataclass(frozen=True)
class HandOvers:
    """The human's side of a run: ``objects`` to hand over, how many of them were
    ``taken_back`` (nothing to place) and how many dropped ones were ``returned``."""

    objects: int
    taken_back: int
    returned: int


@dataclass(frozen=True)
class KittingRun:
    """The end of a kitting run (its fields go into the run's outcome record)."""

    placed: int
    objects: int
    taken_back: int
    returned: int
    completed: bool


class KittingEpisode:
    """``world``: the task's ``KittingWorld``; ``hand_overs()``: the run's hand-overs so
    far; ``robot``: the arm the re-entry hook feels the object with (None: no carrying
    checks); ``refresh()``: called at the start of each run before the userdata is reset
    (e.g. to re-read a cell that was reset)."""

    starts = EPISODE_START

    def __init__(self, world: Any, hand_overs: Callable[[], HandOvers], robot: Robot | None = None,
                 config: KittingConfig | None = None,
                 refresh: Callable[[], Any] | None = None) -> None:
        self.hand_overs = hand_overs
        self.refresh = refresh
        self.reentry = Reentry(kitting_reentry(world, robot, config), REENTRY_KEYS,
                               dict(REENTRY_TARGETS))

    def begin(self, machine: smach.StateMachine) -> None:
        if self.refresh is not None:
            self.refresh()
        ud = machine.userdata
        ud.placed, ud.object, ud.slot, ud.counted = 0, None, 0, None

    def finish(self, machine: smach.StateMachine, outcome: str) -> KittingRun:
        handed = self.hand_overs()
        placed = int(machine.userdata.placed)
        return KittingRun(placed, handed.objects, handed.taken_back, handed.returned,
                          outcome == "succeeded" and placed + handed.taken_back >= handed.objects)


__all__ = ["EPISODE_START", "HandOvers", "KittingEpisode", "KittingRun"]
