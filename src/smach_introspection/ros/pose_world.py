"""A task's pose world (``tasks/pose_world.py``) over ROS: one service,
``<namespace>/poses`` (``smach_introspection/WorldPoses``).

- :class:`RosPoseWorld` is its client, the world a task gets through the task runner
  (``connect`` is a ``ros_world_factory``);
- :class:`PoseWorldServices` serves the sim node's world (the episode's, which must be
  a ``PoseWorld``) on it (a ``ros_world_services`` factory), as a real cell's
  perception node would.

A service that does not answer within the timeout raises :class:`WorldUnavailable`
(the run fails with that message; the next run may work).
"""
from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import rospy

from smach_introspection.robot import Pose
from smach_introspection.ros import conversions as conv
from smach_introspection.srv import WorldPoses, WorldPosesResponse
from smach_introspection.tasks.pose_world import WorldView

if TYPE_CHECKING:
    from smach_introspection.ros.sim_node import SimNode

LOG = logging.getLogger(__name__)


class WorldUnavailable(RuntimeError):
    """A world service did not answer."""


def view_to_response(view: WorldView | None) -> WorldPosesResponse:
    if view is None:
        return WorldPosesResponse(ok=False, message="nothing seen")
    names = sorted(view.poses)
    counters = sorted(view.counts)
    return WorldPosesResponse(ok=True, home=conv.pose_to_msg(view.home), names=names,
                              poses=[conv.pose_to_msg(view.poses[n]) for n in names],
                              facts=sorted(view.facts), counter_names=counters,
                              counts=[int(view.counts[n]) for n in counters])


def view_from_response(response: Any) -> WorldView:
    if len(response.names) != len(response.poses) or len(response.counter_names) != len(response.counts):
        raise WorldUnavailable(f"a malformed world answer: {len(response.names)} names for "
                               f"{len(response.poses)} poses, {len(response.counter_names)} counters "
                               f"for {len(response.counts)} counts")
    return WorldView(conv.pose_from_msg(response.home),
                     {n: conv.pose_from_msg(p) for n, p in zip(response.names, response.poses)},
                     frozenset(response.facts), dict(zip(response.counter_names, map(int, response.counts))))


class RosPoseWorld:
    """The pose world behind ``<world_ns>/poses``. ``home_pose`` is read once (and again
    by ``refresh()``); ``view()`` asks each time."""

    def __init__(self, world_ns: str = "/sim/world", timeout: float = 10.0) -> None:
        if timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        self.world_ns, self.timeout = world_ns.rstrip("/"), timeout
        self._proxy = rospy.ServiceProxy(f"{self.world_ns}/poses", WorldPoses)
        self._home: Pose | None = None

    def wait_ready(self, timeout: float) -> None:
        try:
            self._proxy.wait_for_service(timeout=timeout)
        except rospy.ROSException:
            raise WorldUnavailable(f"no world service {self._proxy.resolved_name} within {timeout:g} s: "
                                   f"is the sim node (or the cell's perception) running?") from None
        self.refresh()

    def _ask(self, look: bool) -> Any:
        try:
            self._proxy.wait_for_service(timeout=self.timeout)
            return self._proxy(look=look)
        except (rospy.ServiceException, rospy.ROSException) as error:
            raise WorldUnavailable(f"world service {self._proxy.resolved_name}: {error}") from error

    def refresh(self) -> WorldView | None:
        """Ask again (after a reset of the cell): the answer, also for ``home_pose``."""
        response = self._ask(False)
        self._home = conv.pose_from_msg(response.home)
        return view_from_response(response) if response.ok else None

    @property
    def home_pose(self) -> Pose:
        if self._home is None:
            self.refresh()
        assert self._home is not None
        return self._home

    def view(self, look: bool = False) -> WorldView | None:
        response = self._ask(look)
        if not response.ok:
            LOG.info("world: %s", response.message)
            return None
        return view_from_response(response)

    def close(self) -> None:
        self._proxy.close()


def connect(world_ns: str, timeout: float) -> RosPoseWorld:
    """A ``ros_world_factory``: the pose world under ``world_ns``, once it answers
    (within ``timeout`` s)."""
    world = RosPoseWorld(world_ns)
    world.wait_ready(timeout)
    return world


class PoseWorldServices:
    """``<node's namespace>world/poses`` for the sim node's world (a ``PoseWorld``). The
    handler runs in the sim loop's thread (the world lives in its physics)."""

    def __init__(self, node: "SimNode", namespace: str) -> None:
        self.node = node
        self._service = rospy.Service(namespace + "world/poses", WorldPoses, lambda request: node.calls.submit(
            self._poses, request, lambda message: WorldPosesResponse(ok=False, message=message)))

    def _poses(self, request: Any) -> WorldPosesResponse:
        world = self.node.world
        response = view_to_response(world.view(look=bool(request.look)))
        if not response.ok:
            response.home = conv.pose_to_msg(world.home_pose)
        return response

    def close(self) -> None:
        self._service.shutdown("sim node closed")


__all__ = ["PoseWorldServices", "RosPoseWorld", "WorldUnavailable", "connect", "view_from_response",
           "view_to_response"]
