"""Kinesthetic demonstrations as a stream of ``KinestheticDemo`` messages: a demo is
START, any number of SAMPLE, then STOP, all with one ``demo_id``, each with the hand's
pose at its stamp (START and STOP carry poses too: the first and last of the path).

:class:`DemoAssembler` turns that stream into the arrays ``CartesianDMP.fit`` needs. It
is pure (no node, no clock), so the rules are unit-tested: messages of other demos are
ignored (counted); a SAMPLE or STOP before START, a stamp that goes back, a bad pose or
a second START restart nothing silently — they raise :class:`DemoError` saying what
was wrong, and the demo must be given again. :func:`demo_messages` is the other
direction, for a demonstrator (a person's UI, or the test's simulated one).
"""
from __future__ import annotations

from collections.abc import Sequence

import genpy
import numpy as np

from smach_introspection.msg import KinestheticDemo
from smach_introspection.robot.interface import Pose
from smach_introspection.ros import conversions as conv

MIN_SAMPLES = 10  # a DMP needs a path, not a couple of points


class DemoError(ValueError):
    """A demonstration stream that cannot be a demonstration."""


class DemoAssembler:
    """Collects the demo ``demo_id`` from messages fed one by one (:meth:`add`);
    ``done`` once its STOP came; :meth:`arrays` then gives (times from 0 s,
    positions (T, 3), quaternions (T, 4))."""

    def __init__(self, demo_id: str, min_samples: int = MIN_SAMPLES) -> None:
        if not demo_id:
            raise ValueError("a demo_id is needed")
        self.demo_id = demo_id
        self.min_samples = min_samples
        self.started = self.done = False
        self.ignored = 0  # messages of other demos
        self._times: list[float] = []
        self._poses: list[Pose] = []

    def add(self, msg: KinestheticDemo) -> bool:
        """Take one message; returns ``done``."""
        if msg.demo_id != self.demo_id:
            self.ignored += 1
            return self.done
        if self.done:
            raise DemoError(f"demo {self.demo_id}: a message after its STOP")
        if msg.phase == KinestheticDemo.START:
            if self.started:
                raise DemoError(f"demo {self.demo_id}: a second START")
            self.started = True
        elif msg.phase in (KinestheticDemo.SAMPLE, KinestheticDemo.STOP):
            if not self.started:
                raise DemoError(f"demo {self.demo_id}: a {_phase(msg.phase)} before START")
        else:
            raise DemoError(f"demo {self.demo_id}: unknown phase {msg.phase!r} (START=0, "
                            f"SAMPLE=1, STOP=2)")
        t = msg.header.stamp.to_sec()
        if self._times and t <= self._times[-1]:
            raise DemoError(f"demo {self.demo_id}: stamp {t:.3f} s does not follow "
                            f"{self._times[-1]:.3f} s")
        try:
            pose = conv.pose_from_msg(msg.pose)
        except ValueError as error:
            raise DemoError(f"demo {self.demo_id}: {error}") from None
        self._times.append(t)
        self._poses.append(pose)
        if msg.phase == KinestheticDemo.STOP:
            if len(self._poses) < self.min_samples:
                raise DemoError(f"demo {self.demo_id}: {len(self._poses)} poses, at least "
                                f"{self.min_samples} needed")
            self.done = True
        return self.done

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.done:
            raise DemoError(f"demo {self.demo_id} is not complete (no STOP yet)")
        times = np.array(self._times) - self._times[0]
        return (times, np.array([p.position for p in self._poses]),
                np.array([p.orientation for p in self._poses]))


def demo_messages(demo_id: str, times: Sequence[float], positions: np.ndarray,
                  quaternions: np.ndarray, t0: float, frame_id: str = "world",
                  gripper_width: float = 0.0) -> list[KinestheticDemo]:
    """The messages of one demonstration (START, SAMPLE..., STOP) stamped ``t0 + times``."""
    n = len(times)
    if n < 2 or len(positions) != n or len(quaternions) != n:
        raise ValueError("a demonstration needs >= 2 samples, as many poses as times")
    out = []
    for k, (t, p, q) in enumerate(zip(times, positions, quaternions)):
        phase = KinestheticDemo.START if k == 0 else (
            KinestheticDemo.STOP if k == n - 1 else KinestheticDemo.SAMPLE)
        msg = KinestheticDemo(phase=phase, demo_id=demo_id, pose=conv.pose_to_msg(Pose(p, q)),
                              gripper_width=float(gripper_width))
        msg.header.stamp, msg.header.frame_id = genpy.Time.from_sec(t0 + float(t)), frame_id
        out.append(msg)
    return out


def detour_path(start: Pose, goal: Pose, clearance: float, duration: float,
                rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A demonstrator's path from ``start`` to ``goal`` that first rises by
    ``clearance`` m, crosses over, and comes down onto the goal (a minimum-jerk blend
    through the via points, constant orientation: the goal's)."""
    from smach_introspection.tasks.demonstrations import via_point_path

    up = np.array([0.0, 0.0, clearance])
    via = [start.position, start.position + up, goal.position + up, goal.position]
    demo = via_point_path(via, [goal.orientation] * len(via), duration, rate_hz)
    return demo.times, demo.positions, demo.quaternions


def _phase(phase: int) -> str:
    return {KinestheticDemo.START: "START", KinestheticDemo.SAMPLE: "SAMPLE",
            KinestheticDemo.STOP: "STOP"}.get(phase, str(phase))


__all__ = ["DemoAssembler", "DemoError", "MIN_SAMPLES", "demo_messages", "detour_path"]

