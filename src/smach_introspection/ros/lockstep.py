"""Lockstep of the simulator with its clients (sim_node's ``~lockstep``).

Over ROS the task, the feature pipeline and the monitors run in other processes than the
physics. Paced by the wall clock, a loaded machine makes them late: a set-point comes
after the period it was for (the arm jolts on the continuation), a monitor follows the
arm seconds behind. In lockstep the simulator instead waits, before each control period,
until every client that is stepping has said it is done with the newest frame
(``StepDone``), and has its announced set-points in hand. Simulated time then slows down
with the slowest client, as in-process, where a skill's thinking takes no simulated time
at all, and where the models' training data come from.

A client is stepping while its last ``StepDone`` is less than ``timeout`` s of wall time
old: a task that stops stepping (it waits for a diagnosis, a person, a model's training)
holds the simulator at most that long, and then the arm goes on without it (counted as
``released``). Clients are told apart by their ROS caller id: the node that publishes
the set-points and the ``StepDone`` messages is one client.

No rospy in here: :class:`LockstepGate` is fed by the node's callbacks and waited on by
its loop thread.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable


@dataclass
class _Client:
    frame: float = -float("inf")  # stamp of the newest frame it is done with
    interval: float = 0.0  # s between the frames it follows (0: every frame)
    poses_announced: int = 0  # set-points it says it has published
    poses_received: int = 0  # set-points that arrived from it
    heard: float = -float("inf")  # wall time of its last StepDone
    released: bool = False  # given up on since its last StepDone


class LockstepGate:
    """Whether the clients are done with a frame. ``clock``: the wall clock (monotonic)."""

    def __init__(self, timeout: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not timeout > 0:
            raise ValueError(f"the lockstep timeout must be > 0 s, got {timeout!r}")
        self.timeout = timeout
        self._clock = clock
        self._cond = threading.Condition()
        self._clients: dict[str, _Client] = {}
        self.waits = 0  # periods that had to wait for a client
        self.released = 0  # clients given up on after a silence of ``timeout``

    def done(self, client: str, frame: float, pose_commands: int = 0, interval: float = 0.0) -> bool:
        """``client`` is done with the frame stamped ``frame``, has published
        ``pose_commands`` set-points so far, and follows frames ``interval`` s apart
        (0: every one). True the first time this client is heard from."""
        with self._cond:
            c = self._clients.setdefault(client, _Client())
            first = c.heard == -float("inf")
            if frame >= c.frame:
                c.frame, c.interval = frame, max(0.0, interval)
            c.poses_announced = max(c.poses_announced, int(pose_commands))
            c.heard, c.released = self._clock(), False
            self._cond.notify_all()
            return first

    def pose_received(self, client: str) -> None:
        """A set-point from ``client`` arrived."""
        with self._cond:
            self._clients.setdefault(client, _Client()).poses_received += 1
            self._cond.notify_all()

    @property
    def clients(self) -> list[str]:
        with self._cond:
            return sorted(n for n, c in self._clients.items() if c.heard > -float("inf"))

    def _waiting_for(self, frame: float, tolerance: float, now: float) -> tuple[list[str], float]:
        """The stepping clients not done with ``frame``, and the wall time at which the
        first of them will be given up on."""
        late, release_at = [], float("inf")
        for name, c in self._clients.items():
            if c.released or c.heard == -float("inf"):
                continue
            # a client of a resampled stream (interval > 0) may be one of its samples behind:
            # its grid need not fall on the frames, and the sample between the newest frame
            # and the next one can only be made once the next one is there
            seen = c.frame >= frame - tolerance - c.interval
            ready = seen and c.poses_received >= c.poses_announced
            if ready:
                continue
            if now - c.heard >= self.timeout:
                c.released = True
                self.released += 1
                # set-points lost on the way (a full subscriber queue) never come: count
                # them as come, or every period would wait for them again
                c.poses_received = max(c.poses_received, c.poses_announced)
                continue
            late.append(name)
            release_at = min(release_at, c.heard + self.timeout)
        return late, release_at

    def wake(self) -> None:
        """Make a ``wait`` look at its ``stop`` at once."""
        with self._cond:
            self._cond.notify_all()

    def wait(self, frame: float, tolerance: float, stop: Callable[[], bool] = lambda: False) -> float:
        """Block until every stepping client is done with ``frame`` (to within
        ``tolerance`` s of stamp) or has been silent for ``timeout`` s, or ``stop()``.
        Returns the wall time waited (0.0: nobody was waited for)."""
        start = self._clock()
        waited = False
        with self._cond:
            while True:
                now = self._clock()
                late, release_at = self._waiting_for(frame, tolerance, now)
                if not late or stop():
                    break
                waited = True
                self._cond.wait(min(release_at - now, 0.05))
            if not waited:
                return 0.0
            self.waits += 1
        return self._clock() - start


__all__ = ["LockstepGate"]
