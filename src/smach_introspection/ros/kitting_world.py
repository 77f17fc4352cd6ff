"""The kitting task's world (``tasks.kitting.KittingWorld``) when the cell is reached
through ROS: the services of ros/kitting_sim_world.py under ``world_ns`` (``/sim/world``),
or the same services of a real cell's perception node. :func:`connect` is what the
kitting plug-in's ``ros_world_factory`` names.

:meth:`RosKittingWorld.next_object` keeps the arm going (``robot.step()``) between its
questions, so the arm holds and its monitors keep their frames while the human brings
the object. A service that does not answer within ``timeout`` s raises
:class:`WorldUnavailable` (the run fails with that message; the next run may work).
"""
from __future__ import annotations

import logging
from typing import Any

import rospy

from smach_introspection.robot import Pose, Robot, SeenObject
from smach_introspection.ros import conversions as conv
from smach_introspection.ros.pose_world import WorldUnavailable
from smach_introspection.srv import LocateObject, NextObject, ReleasePose, WorldInfo
from smach_introspection.tasks.kitting.episode import HandOvers

LOG = logging.getLogger(__name__)
#: s of robot time between two ``next_object`` questions
POLL = 0.05


class RosKittingWorld:
    """The cell behind the services ``world_ns``/{info, next_object, locate,
    release_pose}. ``refresh()`` re-reads the home pose and the slots (after a reset of
    the cell); the release poses are asked once per (object, slot)."""

    def __init__(self, world_ns: str = "/sim/world", timeout: float = 10.0) -> None:
        if timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        self.world_ns, self.timeout = world_ns.rstrip("/"), timeout
        self._proxies = {name: rospy.ServiceProxy(f"{self.world_ns}/{name}", cls)
                         for name, cls in (("info", WorldInfo), ("next_object", NextObject),
                                           ("locate", LocateObject), ("release_pose", ReleasePose))}
        self._info: Any = None
        self._release: dict[tuple[str, int], Pose] = {}

    def _call(self, service: str, **request: Any) -> Any:
        proxy = self._proxies[service]
        try:
            proxy.wait_for_service(timeout=self.timeout)
            return proxy(**request)
        except (rospy.ServiceException, rospy.ROSException) as error:
            raise WorldUnavailable(f"world service {proxy.resolved_name}: {error}") from error

    def wait_ready(self, timeout: float) -> None:
        for proxy in self._proxies.values():
            try:
                proxy.wait_for_service(timeout=timeout)
            except rospy.ROSException:
                raise WorldUnavailable(f"no world service {proxy.resolved_name} within {timeout:g} s: "
                                       f"is the sim node (or the cell's perception) running?") from None
        self.refresh()

    def refresh(self) -> Any:
        """Ask the cell what it has now (home, slots, objects); the answer."""
        self._info = self._call("info")
        self._release.clear()
        return self._info

    @property
    def info(self) -> Any:
        return self._info if self._info is not None else self.refresh()

    # --- KittingWorld -----------------------------------------------------------------
    @property
    def home_pose(self) -> Pose:
        return conv.pose_from_msg(self.info.home)

    @property
    def n_slots(self) -> int:
        return int(self.info.n_slots)

    def objects_left(self) -> int:
        return int(self.refresh().objects_left)

    def next_object(self, robot: Robot, timeout: float) -> SeenObject | None:
        deadline = robot.now() + timeout
        every = max(1, int(round(POLL / robot.control_period)))
        while True:
            answer = self._call("next_object")
            if answer.status == "ready":
                return SeenObject(answer.name, conv.pose_from_msg(answer.grasp_pose))
            if answer.status == "none":
                return None
            if answer.status != "waiting":
                raise WorldUnavailable(f"{self.world_ns}/next_object answered {answer.status!r}")
            if robot.now() > deadline:
                LOG.warning("world: no object within %.1f s", timeout)
                return None
            robot.hold()  # a set-point now and then: the arm's driver holds on a silent stream too, but warns
            for _ in range(every):
                robot.step()

    def release_pose(self, obj: SeenObject, slot: int) -> Pose:
        key = (obj.name, int(slot))
        if key not in self._release:
            answer = self._call("release_pose", name=obj.name, slot=int(slot))
            if not answer.ok:
                raise WorldUnavailable(f"{self.world_ns}/release_pose: {answer.message}")
            self._release[key] = conv.pose_from_msg(answer.pose)
        return self._release[key]

    def demonstration_poses(self) -> tuple[Pose, Pose]:
        info = self.info
        return conv.pose_from_msg(info.demo_grasp), conv.pose_from_msg(info.demo_release)

    def locate(self, obj: SeenObject) -> SeenObject | None:
        answer = self._located(obj, look=True)
        return SeenObject(obj.name, conv.pose_from_msg(answer.grasp_pose)) if answer.found else None

    def object_in_box(self, obj: SeenObject) -> bool:
        return bool(self._located(obj, look=False).in_box)

    def _located(self, obj: SeenObject, look: bool) -> Any:
        answer = self._call("locate", name=obj.name, look=look)
        if not answer.ok:
            raise WorldUnavailable(f"{self.world_ns}/locate: {answer.message}")
        return answer

    def hand_overs(self) -> HandOvers:
        """How the run's hand-overs went so far, as the cell answers now (the kitting
        episode's end reads it)."""
        info = self.refresh()
        return HandOvers(int(info.objects_total), int(info.taken_back), int(info.returned))

    def close(self) -> None:
        for proxy in self._proxies.values():
            proxy.close()


def connect(world_ns: str, timeout: float) -> RosKittingWorld:
    """The kitting task's ``ros_world_factory``: the world under ``world_ns``, once its
    services answer (within ``timeout`` s)."""
    world = RosKittingWorld(world_ns)
    world.wait_ready(timeout)
    return world


__all__ = ["POLL", "RosKittingWorld", "WorldUnavailable", "connect"]
