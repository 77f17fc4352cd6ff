"""The simulated cell's world and its simulated human over ROS, as part of the sim node
(they live in its physics world, so they run in its loop thread).

Services (under the sim node's namespace, ``/sim/`` in ``launch/sim.launch``) — what a
real cell's perception node would offer the kitting task
(:class:`~smach_introspection.ros.kitting_world.RosKittingWorld` is their client):

    ~world/info           smach_introspection/WorldInfo: home pose, slots, objects
    ~world/next_object    smach_introspection/NextObject: never blocks; the first call
                          once the collection area is clear sends the human for the
                          next object (``SimKittingWorld.hand_over``)
    ~world/locate         smach_introspection/LocateObject: where an object is now
    ~world/release_pose   smach_introspection/ReleasePose: where an object goes in a slot
    ~human/choose_reentry smach_introspection/ChooseReentry: the human's re-entry choice
                          (``SimulatedHuman.choose_reentry``)

With ``~simulated_teacher`` the human also answers demonstration requests
(``/introspection/demonstration_request``): it guides the arm from the request's start
to its goal (over the task's obstacle, if any, as ``SimulatedHuman.demonstrate`` does) and
sends the demonstration on ``/introspection/kinesthetic_demo``, one message per sample
at the sample's simulated time, as a person's kinesthetic teaching arrives.

A request that names an object the cell never had, or a slot the box does not have, is
answered (ok false, with why) and logged; a request that fails in the loop is answered
(ok false, or status "error") and logged by the sim node; neither stops the loop.
"""
from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any

import rospy

from smach_introspection.msg import DemonstrationRequest, KinestheticDemo
from smach_introspection.robot import SeenObject
from smach_introspection.ros import conversions as conv
from smach_introspection.srv import (
    ChooseReentry,
    ChooseReentryResponse,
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
REQUEST_TOPIC = "/introspection/demonstration_request"
DEMO_TOPIC = "/introspection/kinesthetic_demo"


class SimWorldServices:
    """The world and human services of ``node`` (a ``SimNode``); ``teach``: answer
    demonstration requests as the simulated human."""

    def __init__(self, node: "SimNode", namespace: str, teach: bool = False,
                 request_topic: str = REQUEST_TOPIC, demo_topic: str = DEMO_TOPIC) -> None:
        self.node = node
        self.demonstrations = 0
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
            service("human/choose_reentry", ChooseReentry, self._choose_reentry,
                    lambda m: ChooseReentryResponse(target="")),
        ]
        self._demo_pub = self._request_sub = None
        self._threads: list[threading.Thread] = []
        if teach:
            self._demo_pub = rospy.Publisher(demo_topic, KinestheticDemo, queue_size=1000)
            self._request_sub = rospy.Subscriber(request_topic, DemonstrationRequest, self._on_request,
                                                 queue_size=10)

    # --- the handlers run in the sim loop's thread (node.calls) -------------------------
    @property
    def human(self) -> Any:
        """The episode's kitting world (the simulated human's hand-overs)."""
        return self.node.world

    def _info(self, request: Any) -> WorldInfoResponse:
        human = self.human
        grasp, release = human.demonstration_poses()
        return WorldInfoResponse(
            home=conv.pose_to_msg(human.home_pose), n_slots=human.n_slots,
            objects_left=human.objects_left(), objects_total=len(human.specs),
            taken_back=len(human.taken_back), returned=len(human.returned),
            demo_grasp=conv.pose_to_msg(grasp), demo_release=conv.pose_to_msg(release))

    def _next_object(self, request: Any) -> NextObjectResponse:
        human = self.human
        status, seen = human.hand_over(self.node.robot.now())
        response = NextObjectResponse(status=status, objects_left=human.objects_left())
        if seen is not None:
            response.name, response.grasp_pose = seen.name, conv.pose_to_msg(seen.grasp_pose)
        return response

    def _known(self, name: str) -> bool:
        return name in {spec.name for spec in self.human.specs}

    def _locate(self, request: Any) -> LocateObjectResponse:
        if not self._known(request.name):
            return LocateObjectResponse(ok=False, message=_refused(f"no object {request.name!r} in this cell"))
        human = self.human
        stub = SeenObject(request.name, human.home_pose)  # locate and object_in_box read the name
        seen = human.locate(stub) if request.look else None
        response = LocateObjectResponse(ok=True, found=seen is not None, in_box=human.object_in_box(stub))
        if seen is not None:
            response.grasp_pose = conv.pose_to_msg(seen.grasp_pose)
        return response

    def _release_pose(self, request: Any) -> ReleasePoseResponse:
        human = self.human
        if not self._known(request.name):
            return ReleasePoseResponse(ok=False, message=_refused(f"no object {request.name!r} in this cell"))
        if not 0 <= request.slot < human.n_slots:
            return ReleasePoseResponse(ok=False, message=_refused(
                f"slot {request.slot} is not in 0..{human.n_slots - 1}"))
        pose = human.release_pose(SeenObject(request.name, human.home_pose), int(request.slot))
        return ReleasePoseResponse(ok=True, pose=conv.pose_to_msg(pose))

    def _choose_reentry(self, request: Any) -> ChooseReentryResponse:
        candidates = [str(c) for c in request.candidates]
        if not candidates:
            return ChooseReentryResponse(target="")
        return ChooseReentryResponse(target=self.human.human.choose_reentry(request.label, request.behaviour,
                                                                            candidates))

    # --- kinesthetic demonstrations -------------------------------------------------------
    def _on_request(self, request: DemonstrationRequest) -> None:
        """A rospy thread: plan the demonstration in the loop, send it from a thread of
        its own (the callback must not block the subscriber)."""
        thread = threading.Thread(target=self._teach, args=(request,), daemon=True,
                                  name=f"demonstrate-{request.demo_id}")
        self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        thread.start()

    def _plan(self, request: DemonstrationRequest) -> tuple[float, list[Any]]:
        human = self.human
        start, goal = conv.pose_from_msg(request.start), conv.pose_from_msg(request.goal)
        avoid = self.node.injector.obstacle
        return self.node.sim_time(), list(human.human.demonstrate(start, goal, avoid=avoid))

    def _teach(self, request: DemonstrationRequest) -> None:
        from smach_introspection.robot.sim.demonstration import demo_arrays
        from smach_introspection.ros.demonstration import demo_messages

        planned = self.node.calls.submit(self._plan, request, lambda m: m)
        if isinstance(planned, str):
            LOG.error("simulated human: no demonstration %s (%s)", request.demo_id, planned)
            return
        t0, samples = planned
        times, positions, quaternions = demo_arrays(samples)
        messages = demo_messages(request.demo_id, times - times[0], positions, quaternions, t0,
                                 frame_id=request.header.frame_id or "world")
        LOG.info("simulated human: demonstrating %s (%s after %s), %d samples over %.1f s",
                 request.demo_id, request.behaviour, request.label, len(messages), times[-1] - times[0])
        for message in messages:  # at each sample's simulated time, as the hand moves
            due = message.header.stamp.to_sec()
            while self.node.sim_time() < due and not rospy.is_shutdown():
                time.sleep(0.002)
            if rospy.is_shutdown():
                return
            self._demo_pub.publish(message)
        self.demonstrations += 1

    def close(self) -> None:
        for service in self._services:
            service.shutdown("sim node closed")
        if self._request_sub is not None:
            self._request_sub.unregister()
            self._demo_pub.unregister()


def _refused(message: str) -> str:
    LOG.warning("world: refused: %s", message)
    return message
