"""A task's world as named poses, facts and counts: the simplest world a task can ask,
and one that reaches it the same way in simulation and through ROS (the sim node serves
any :class:`PoseWorld` on ``~world/poses``, ``ros/pose_world.py``'s ``RosPoseWorld`` is
its client, and a real cell's perception node can offer the same service).

A task whose states need only where things are, whether something holds and how often
something happened writes its world against this protocol, and needs no service of
its own.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

from smach_introspection.robot import Pose


@dataclass(frozen=True)
class WorldView:
    """What a pose world knows at one time."""

    home: Pose
    poses: Mapping[str, Pose] = field(default_factory=dict)
    facts: frozenset[str] = frozenset()
    counts: Mapping[str, int] = field(default_factory=dict)

    def pose(self, name: str) -> Pose:
        """The pose named ``name``; a clear error naming the known ones otherwise."""
        if name not in self.poses:
            raise KeyError(f"the world knows no pose {name!r}; it knows {sorted(self.poses)}")
        return self.poses[name]


class PoseWorld(Protocol):
    """A world a task asks for named poses, facts and counts."""

    @property
    def home_pose(self) -> Pose: ...

    def view(self, look: bool = False) -> WorldView | None:
        """What the world knows now; with ``look``, after looking again (None: nothing
        seen, e.g. the part a task looks for is gone)."""


__all__ = ["PoseWorld", "WorldView"]
