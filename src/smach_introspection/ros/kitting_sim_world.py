"""The kitting cell's world over ROS, served by the sim node when it simulates the kitting
task (``KittingSimulation.ros_world_services``): what a real cell's perception node
would offer the task (:class:`~smach_introspection.ros.kitting_world.RosKittingWorld` is
their client). They live in the node's physics world, so they run in its loop thread.

Services (under the sim node's namespace, ``/sim/`` in ``launch/sim.launch``):

    ~world/info           smach_introspection/WorldInfo: home pose, slots, objects
    ~world/next_object    smach_introspection/NextObject: never blocks; the first call
                          once the collection area is clear sends the human for the
                          next object (``SimKittingWorld.hand_over``)
    ~world/locate         smach_introspection/LocateObject: where an object is now
    ~world/release_pose   smach_introspection/ReleasePose: where an object goes in a slot

A request that names an object the cell never had, or a slot the box does not have, is
answered (ok false, with why) and logged; a request that fails in the loop is answered
(ok false, or status "error") and logged by the sim node; neither stops the loop.
"""
from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

import rospy

from smach_introspection.robot import SeenObject
from smach_introspection.ros import conversions as conv
from smach_introspection.srv import (
    LocateObject,
    LocateObjectResponse,
    NextObject,
    NextObjectResponse,
    ReleasePose,
    ReleasePoseResponse,
    WorldInfo,
    WorldInfoResponse,
)

if TYPE_CHECKING:
    from smach_introspection.ros.sim_node import SimNode

LOG = logging.getLogger(__name__)


class KittingWorldServices:
    """The kitting world services of ``node`` (a ``SimNode`` of the kitting task)."""

    def __init__(self, node: "SimNode", namespace: str) -> None:
        self.node = node
        ns = namespace

        def service(name: str, cls: type, handler: Any, error: Any) -> rospy.Service:
            return rospy.Service(ns + name, cls, lambda request: node.calls.submit(handler, request, error))

        self._services = [
            service("world/info", WorldInfo, self._info, lambda m: WorldInfoResponse()),
            service("world/next_object", NextObject, self._next_object,
                    lambda m: NextObjectResponse(status="error")),
            service("world/locate", LocateObject, self._locate,
                    lambda m: LocateObjectResponse(ok=False, message=m)),
            service("world/release_pose", ReleasePose, self._release_pose,
                    lambda m: ReleasePoseResponse(ok=False, message=m)),
        ]

    # --- the handlers run in the sim loop's thread (node.calls) -------------------------
    @property
    def world(self) -> Any:
        """The episode's kitting world (``SimKittingWorld``)."""
        return self.node.world

    def _info(self, request: Any) -> WorldInfoResponse:
        world = self.world
        grasp, release = world.demonstration_poses()
        return WorldInfoResponse(
            home=conv.pose_to_msg(world.home_pose), n_slots=world.n_slots,
            objects_left=world.objects_left(), objects_total=len(world.specs),
            taken_back=len(world.taken_back), returned=len(world.returned),
            demo_grasp=conv.pose_to_msg(grasp), demo_release=conv.pose_to_msg(release))

    def _next_object(self, request: Any) -> NextObjectResponse:
        world = self.world
        status, seen = world.hand_over(self.node.robot.now())
        response = NextObjectResponse(status=status, objects_left=world.objects_left())
        if seen is not None:
            response.name, response.grasp_pose = seen.name, conv.pose_to_msg(seen.grasp_pose)
        return response

    def _known(self, name: str) -> bool:
        return name in {spec.name for spec in self.world.specs}

    def _locate(self, request: Any) -> LocateObjectResponse:
        if not self._known(request.name):
            return LocateObjectResponse(ok=False, message=_refused(f"no object {request.name!r} in this cell"))
        world = self.world
        stub = SeenObject(request.name, world.home_pose)  # locate and object_in_box read the name
        seen = world.locate(stub) if request.look else None
        response = LocateObjectResponse(ok=True, found=seen is not None, in_box=world.object_in_box(stub))
        if seen is not None:
            response.grasp_pose = conv.pose_to_msg(seen.grasp_pose)
        return response

    def _release_pose(self, request: Any) -> ReleasePoseResponse:
        world = self.world
        if not self._known(request.name):
            return ReleasePoseResponse(ok=False, message=_refused(f"no object {request.name!r} in this cell"))
        if not 0 <= request.slot < world.n_slots:
            return ReleasePoseResponse(ok=False, message=_refused(
                f"slot {request.slot} is not in 0..{world.n_slots - 1}"))
        pose = world.release_pose(SeenObject(request.name, world.home_pose), int(request.slot))
        return ReleasePoseResponse(ok=True, pose=conv.pose_to_msg(pose))

    def close(self) -> None:
        for service in self._services:
            service.shutdown("sim node closed")


def _refused(message: str) -> str:
    LOG.warning("world: refused: %s", message)
    return message


__all__ = ["KittingWorldServices"]
