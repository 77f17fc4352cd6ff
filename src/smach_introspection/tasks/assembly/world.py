"""The assembly task's world as a pose world (``tasks/pose_world.py``): what the task's
states and its episode ask (``AssemblyWorld``: where the peg is to be grasped, the hole,
how the run went), read from any ``PoseWorld``'s named poses, facts and counts. The
simulated cell (``scene.SimAssemblyWorld``) in process and its view served over ROS
(``ros/pose_world.py``'s ``RosPoseWorld``, the sim node's ``~world/poses``) are read by
the same code, and a real cell's perception node offering the same names runs the task
as they do.

The names a pose world of the task offers:

- poses ``grasp``, ``extracted``, ``mouth`` and ``seat`` (``AssemblyPoses``, top-down
  TCP poses at the peg in its holder and at the fixture's hole);
- facts ``peg_inserted`` (the peg seated in the hole) and ``peg_in_holder``;
- counts ``taken_away`` (pegs the human took away) and ``returned`` (dropped pegs put
  back into the holder).

``view(look=True)`` looks for the peg to grasp: None when there is none (taken away,
seated, still against the fingers); ``view()`` is what the world knows, without looking.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from smach_introspection.robot import Pose

from ..plugin import TaskError
from ..pose_world import PoseWorld, WorldView
from .task import AssemblyPoses

#: the poses of ``AssemblyPoses``, by their field names
POSE_NAMES: tuple[str, ...] = tuple(f.name for f in fields(AssemblyPoses))
PEG_INSERTED, PEG_IN_HOLDER = "peg_inserted", "peg_in_holder"
TAKEN_AWAY, RETURNED = "taken_away", "returned"


@dataclass(frozen=True)
class AssemblyState:
    """How the run stands: the peg ``inserted`` or ``in_holder``, how many pegs were
    ``taken_away`` and ``returned``."""

    inserted: bool
    in_holder: bool
    taken_away: int
    returned: int


def assembly_view(home: Pose, poses: AssemblyPoses, state: AssemblyState) -> WorldView:
    """The pose world's view of ``poses`` and ``state`` (what a world of the task offers)."""
    facts = {name for name, holds in ((PEG_INSERTED, state.inserted), (PEG_IN_HOLDER, state.in_holder)) if holds}
    return WorldView(home, {name: getattr(poses, name) for name in POSE_NAMES}, frozenset(facts),
                     {TAKEN_AWAY: int(state.taken_away), RETURNED: int(state.returned)})


def assembly_poses(view: WorldView) -> AssemblyPoses:
    """The task's poses in ``view`` (a missing one: a KeyError naming those it has)."""
    return AssemblyPoses(**{name: view.pose(name) for name in POSE_NAMES})


def assembly_state(view: WorldView) -> AssemblyState:
    """How the run stands by ``view``'s facts and counts (a count it lacks: none)."""
    return AssemblyState(PEG_INSERTED in view.facts, PEG_IN_HOLDER in view.facts,
                         int(view.counts.get(TAKEN_AWAY, 0)), int(view.counts.get(RETURNED, 0)))


class PoseAssemblyWorld:
    """The ``AssemblyWorld`` of a pose world ``world`` (and what the episode asks of it:
    ``state()``, ``peg_inserted()``, ``peg_in_holder()``, ``refresh()``)."""

    def __init__(self, world: PoseWorld) -> None:
        self.world = world

    @property
    def home_pose(self) -> Pose:
        return self.world.home_pose

    def locate(self) -> AssemblyPoses | None:
        """Where the peg is to be grasped now, after looking for it (None: there is none)."""
        view = self.world.view(look=True)
        return None if view is None else assembly_poses(view)

    def demonstration_poses(self) -> AssemblyPoses:
        """The poses the world knows, to demonstrate the skills on."""
        return assembly_poses(self._known())

    def state(self) -> AssemblyState:
        return assembly_state(self._known())

    def peg_inserted(self) -> bool:
        return self.state().inserted

    def peg_in_holder(self) -> bool:
        return self.state().in_holder

    def refresh(self) -> None:
        """Re-read the world after its cell was reset (a world that caches what it read,
        as ``RosPoseWorld`` its home pose; others need nothing)."""
        refresh = getattr(self.world, "refresh", None)
        if refresh is not None:
            refresh()

    def _known(self) -> WorldView:
        view = self.world.view()
        if view is None:
            raise TaskError("the assembly world knows nothing now (its view is empty): it must know "
                            f"the poses {list(POSE_NAMES)} without looking")
        return view


def assembly_world(world: Any) -> PoseAssemblyWorld:
    """``world`` as the assembly task asks it: a pose world adapted (one already adapted
    as it is)."""
    if isinstance(world, PoseAssemblyWorld):
        return world
    if not callable(getattr(world, "view", None)) or not hasattr(world, "home_pose"):
        raise TypeError(f"the assembly task's world must be a pose world (home_pose, view(look); "
                        f"tasks/pose_world.py), got {type(world).__name__}")
    return PoseAssemblyWorld(world)


__all__ = ["PEG_INSERTED", "PEG_IN_HOLDER", "POSE_NAMES", "RETURNED", "TAKEN_AWAY", "AssemblyState",
           "PoseAssemblyWorld", "assembly_poses", "assembly_state", "assembly_view", "assembly_world"]
