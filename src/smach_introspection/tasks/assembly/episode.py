"""The assembly task's episode (tasks/episode.py): a run is one peg, and its episode
begins at LOCATE (where the peg is to be grasped); a re-entry goes through
``assembly_reentry``; a run is completed when it succeeded with the peg seated in the
hole, or with no peg to insert (the human took it away).

The world answers how the run went (``world.PoseAssemblyWorld``: the facts and counts
of the task's pose world, the simulated cell's in process or over ROS).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import smach_introspection.core as smach
from smach_introspection.robot import Robot

from ..episode import Reentry
from .world import PoseAssemblyWorld

#: the state whose start begins an episode: each peg is one
EPISODE_START = ("LOCATE",)
#: the userdata the re-entry hook reads and writes, and the states beyond the skills it
#: may send the robot to, each with the skill whose start the arm goes back to first
REENTRY_KEYS = ("peg",)
REENTRY_TARGETS = {"LOCATE": "PRE_GRASP"}
#: N on each tactile pad above which the fingers hold the peg: a 40 N grasp presses
#: both pads with tens of N each; a tool or a hand that bumps into the fingers mostly
#: presses one
CARRY_TACTILE = 2.0
#: where the hand holding the peg goes on: a skill before the transfer would lose it
#: (the fingers open on the way to the holder), or push it back into the holder
BEFORE_TRANSFER = ("HOME", "LOCATE", "PRE_GRASP", "GRASP", "EXTRACT")
#: the skills with the peg in the hand
CARRYING = ("EXTRACT", "TRANSFER", "ALIGN", "INSERT")


def assembly_reentry(world: Any, robot: Robot | None = None) -> Any:
    """What the recovery manager calls before re-entering a state of the assembly task.

    - Carrying the peg (both pads feel it), going back before the transfer would lose
      it: the robot re-enters EXTRACT while the peg is still in the holder (it pulls it
      out again), else TRANSFER, and carries it on from there.
    - Not carrying it, with the peg already seated in the hole (released before the
      anomaly was flagged, or the anomaly came in RETRACT), whatever was chosen that
      would carry it, RETRACT: the robot finishes.
    - Not carrying it otherwise, EXTRACT, TRANSFER, ALIGN and INSERT have nothing to
      do: it lost the peg, and fetches it again from LOCATE (the arm goes back to where
      PRE_GRASP starts); the world puts a dropped peg back into the holder, or says
      there is none (taken away): the run ends then.
    - Before PRE_GRASP or GRASP it looks for the peg again (``world.locate``): when there
      is none, LOCATE, which ends the run.

    Without ``robot`` the carrying checks are left out; without ``world.peg_inserted``
    and ``world.peg_in_holder`` the seated and in-holder checks."""
    inserted = getattr(world, "peg_inserted", None)
    in_holder = getattr(world, "peg_in_holder", None)

    def reentry(ud: Any, target: str) -> str:
        if robot is not None:
            frame = robot.read()
            carrying = min(float(frame.tactile_left.sum()), float(frame.tactile_right.sum())) > CARRY_TACTILE
            if carrying:
                if target in BEFORE_TRANSFER:
                    return "EXTRACT" if in_holder is not None and in_holder() else "TRANSFER"
                return target
            if target in CARRYING:
                if inserted is not None and inserted():
                    return "RETRACT"
                return "LOCATE"
        if target in ("PRE_GRASP", "GRASP"):
            ud.peg = world.locate()
            if ud.peg is None:
                return "LOCATE"
        return target

    return reentry


@dataclass(frozen=True)
class AssemblyRun:
    """The end of an assembly run (its fields go into the run's outcome record): the
    peg ``inserted``, ``taken_away`` by the human (nothing to insert), how many pegs the
    robot dropped were ``returned`` to the holder."""

    inserted: bool
    taken_away: int
    returned: int
    completed: bool


class AssemblyEpisode:
    """``world``: the task's world (``PoseAssemblyWorld``: ``state()``, ``refresh()``
    at each run's start, for a world that caches what it read of a cell that was reset);
    ``robot``: the arm the re-entry hook feels the peg with (None: no carrying checks)."""

    starts = EPISODE_START

    def __init__(self, world: PoseAssemblyWorld, robot: Robot | None = None) -> None:
        self.world = world
        self.reentry = Reentry(assembly_reentry(world, robot), REENTRY_KEYS, dict(REENTRY_TARGETS))

    def begin(self, machine: smach.StateMachine) -> None:
        self.world.refresh()
        machine.userdata.peg = None

    def finish(self, machine: smach.StateMachine, outcome: str) -> AssemblyRun:
        state = self.world.state()
        return AssemblyRun(state.inserted, state.taken_away, state.returned,
                           outcome == "succeeded" and (state.inserted or state.taken_away > 0))


__all__ = ["BEFORE_TRANSFER", "CARRYING", "CARRY_TACTILE", "EPISODE_START", "REENTRY_KEYS", "REENTRY_TARGETS",
           "AssemblyEpisode", "AssemblyRun", "assembly_reentry"]
