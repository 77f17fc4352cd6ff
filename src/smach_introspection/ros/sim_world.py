"""The simulated human over ROS, as part of the sim node (it lives in the node's physics
world, so it runs in its loop thread), for any task: it is the task's simulated teacher
(``SimulatedTask.teacher``, with the episode's world and injector).

Services (under the sim node's namespace, ``/sim/`` in ``launch/sim.launch``):

    ~human/choose_reentry smach_introspection/ChooseReentry: the human's re-entry choice
                          (``SimulatedHuman.choose_reentry``, by the task's preferences)

With ``~simulated_teacher`` the human also answers demonstration requests
(``/introspection/demonstration_request``): it guides the arm from the request's start
to its goal (over the task's obstacle, if one stands, as ``SimulatedHuman.demonstrate``
does) and sends the demonstration on ``/introspection/kinesthetic_demo``, one message per
sample at the sample's simulated time, as a person's kinesthetic teaching arrives.

The task's own world services (kitting's: ``ros/kitting_sim_world.py``) come from the
task (``SimulatedTask.ros_world_services``).
"""
from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any

import rospy

from smach_introspection.msg import DemonstrationRequest, KinestheticDemo
from smach_introspection.ros import conversions as conv
from smach_introspection.srv import ChooseReentry, ChooseReentryResponse

if TYPE_CHECKING:
    from smach_introspection.ros.sim_node import SimNode

LOG = logging.getLogger(__name__)
REQUEST_TOPIC = "/introspection/demonstration_request"
DEMO_TOPIC = "/introspection/kinesthetic_demo"


class SimHumanServices:
    """The human services of ``node`` (a ``SimNode``); ``teach``: answer demonstration
    requests as the simulated human."""

    def __init__(self, node: "SimNode", namespace: str, teach: bool = False,
                 request_topic: str = REQUEST_TOPIC, demo_topic: str = DEMO_TOPIC) -> None:
        self.node = node
        self.demonstrations = 0
        self._services = [
            rospy.Service(namespace + "human/choose_reentry", ChooseReentry,
                          lambda request: node.calls.submit(self._choose_reentry, request,
                                                            lambda m: ChooseReentryResponse(target=""))),
        ]
        self._demo_pub = self._request_sub = None
        self._threads: list[threading.Thread] = []
        if teach:
            self._demo_pub = rospy.Publisher(demo_topic, KinestheticDemo, queue_size=1000)
            self._request_sub = rospy.Subscriber(request_topic, DemonstrationRequest, self._on_request,
                                                 queue_size=10)

    # --- the handlers run in the sim loop's thread (node.calls) -------------------------
    def _choose_reentry(self, request: Any) -> ChooseReentryResponse:
        candidates = [str(c) for c in request.candidates]
        if not candidates:
            return ChooseReentryResponse(target="")
        return ChooseReentryResponse(target=self.node.teacher().choose_reentry(
            request.label, request.behaviour, candidates))

    # --- kinesthetic demonstrations -------------------------------------------------------
    def _on_request(self, request: DemonstrationRequest) -> None:
        """A rospy thread: plan the demonstration in the loop, send it from a thread of
        its own (the callback must not block the subscriber)."""
        thread = threading.Thread(target=self._teach, args=(request,), daemon=True,
                                  name=f"demonstrate-{request.demo_id}")
        self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        thread.start()

    def _plan(self, request: DemonstrationRequest) -> tuple[float, Any]:
        start, goal = conv.pose_from_msg(request.start), conv.pose_from_msg(request.goal)
        return self.node.sim_time(), self.node.teacher().demonstrate(request.behaviour, request.label,
                                                                     start, goal)

    def _teach(self, request: DemonstrationRequest) -> None:
        from smach_introspection.ros.demonstration import demo_messages

        planned = self.node.calls.submit(self._plan, request, lambda m: m)
        if isinstance(planned, str):
            LOG.error("simulated human: no demonstration %s (%s)", request.demo_id, planned)
            return
        t0, (times, positions, quaternions) = planned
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
