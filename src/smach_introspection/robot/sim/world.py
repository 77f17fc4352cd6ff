"""One pybullet world: its own physics client, a simulated clock, step hooks and timed
external forces.

Each ``SimWorld`` talks to its own physics server through
``pybullet_utils.bullet_client.BulletClient``, so several worlds live side by side in one
process (tests, parallel runs) without seeing each other.

Time advances only in whole control periods (``step``); each period is
``config.substeps`` fixed physics steps. Step hooks run once per control period, before
its physics steps, and may:

- apply an external force to any body/link for a while: ``world.apply_force(...)``
  (pybullet clears external forces after every physics step, so the world re-applies it
  on each step until it expires);
- spawn, move or remove bodies: ``world.client`` is the pybullet client,
  ``world.move_body`` / ``world.remove_body`` / ``SimCell.spawn_object``;
- read any state: ``world.time``, ``world.client.getBasePositionAndOrientation`` ...

A hook is any callable ``hook(world)``; references it needs (the robot, the cell) are best
bound in a closure or a small class.
"""
from __future__ import annotations

import functools
import time as _time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils.bullet_client import BulletClient

from .config import SimConfig


StepHook = Callable[["SimWorld"], object]


@dataclass
class ExternalForce:
    """A force (N) on ``link`` of ``body`` (``link=-1``: the base), applied on every physics
    step from ``start`` until ``end`` (world time, s). ``position`` is the point of
    application in the link's centre-of-mass frame (``None``: the centre of mass itself);
    ``frame`` is the frame of the force vector, "world" or "link" (centre-of-mass axes)."""

    body: int
    link: int
    force: np.ndarray
    start: float
    end: float
    position: np.ndarray | None = None
    frame: str = "world"
    cancelled: bool = False

    def cancel(self) -> None:
        self.cancelled = True


class SimWorld:
    """A pybullet world with a fixed physics step, a control period and a clock."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config if config is not None else SimConfig()
        mode = pybullet.GUI if self.config.gui else pybullet.DIRECT
        self.client = BulletClient(connection_mode=mode)
        self.client.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.client.setGravity(0.0, 0.0, -self.config.gravity)
        # deterministicOverlappingPairs: contact pairs in a fixed order, so the same calls
        # give the same trajectory (bit for bit) in any world.
        self.client.setPhysicsEngineParameter(
            fixedTimeStep=self.config.physics_dt, numSubSteps=0,
            numSolverIterations=self.config.solver_iterations,
            deterministicOverlappingPairs=1)
        if self.config.gui:
            self.client.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0)
            self.client.resetDebugVisualizerCamera(1.4, 50.0, -35.0, [0.4, 0.0, 0.1])
        self.physics_dt = self.config.physics_dt
        self.control_period = self.config.control_period
        self.substeps = self.config.substeps
        self._steps = 0  # control periods elapsed
        self._hooks: list[StepHook] = []
        self._forces: list[ExternalForce] = []
        self._wall_start: float | None = None
        self._closed = False
        #: The physics server's id, for hot paths calling pybullet directly
        #: (``BulletClient`` wraps every call through ``inspect`` and ``functools.partial``).
        self.client_id: int = self.client._client
        self._step_simulation = functools.partial(pybullet.stepSimulation,
                                                  physicsClientId=self.client_id)

    # --- clock ---------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time (s): whole control periods since the world was made."""
        return self._steps * self.control_period

    @property
    def steps(self) -> int:
        return self._steps

    # --- hooks ---------------------------------------------------------------------
    def add_step_hook(self, hook: StepHook) -> StepHook:
        """Call ``hook(world)`` once per control period, before its physics steps, in the
        order added. Returns the hook (for ``remove_step_hook``)."""
        if not callable(hook):
            raise TypeError(f"step hook must be callable, got {hook!r}")
        self._hooks.append(hook)
        return hook

    def remove_step_hook(self, hook: StepHook) -> None:
        self._hooks.remove(hook)

    @property
    def step_hooks(self) -> tuple[StepHook, ...]:
        return tuple(self._hooks)

    # --- external forces -----------------------------------------------------------
    def apply_force(self, body: int, link: int, force: Sequence[float], duration: float,
                    position: Sequence[float] | None = None, frame: str = "world") -> ExternalForce:
        """Push ``link`` of ``body`` with ``force`` (N) for ``duration`` s from now (whole
        physics steps; at least one). Returns a handle whose ``cancel()`` stops it early."""
        vector = np.asarray(force, dtype=float).reshape(3)
        if not np.all(np.isfinite(vector)):
            raise ValueError(f"force must be finite, got {vector}")
        if frame not in ("world", "link"):
            raise ValueError(f"frame must be 'world' or 'link', got {frame!r}")
        if duration <= 0 or not np.isfinite(duration):
            raise ValueError(f"duration must be a positive number of seconds, got {duration}")
        point = None if position is None else np.asarray(position, dtype=float).reshape(3)
        push = ExternalForce(int(body), int(link), vector, self.time, self.time + duration,
                             point, frame)
        self._forces.append(push)
        return push

    @property
    def active_forces(self) -> tuple[ExternalForce, ...]:
        return tuple(self._forces)

    def _apply_forces(self, now: float) -> None:
        keep = []
        c = self.client
        for push in self._forces:
            if push.cancelled or now >= push.end - 1e-12:
                continue
            keep.append(push)
            if push.link == -1:
                pos, orn = c.getBasePositionAndOrientation(push.body)
            else:
                state = c.getLinkState(push.body, push.link, computeForwardKinematics=1)
                pos, orn = state[0], state[1]  # centre of mass frame
            local = np.zeros(3) if push.position is None else push.position
            if push.frame == "link":
                c.applyExternalForce(push.body, push.link, push.force.tolist(), local.tolist(),
                                     pybullet.LINK_FRAME)
            else:
                rot = np.asarray(c.getMatrixFromQuaternion(orn)).reshape(3, 3)
                world_point = np.asarray(pos) + rot @ local
                c.applyExternalForce(push.body, push.link, push.force.tolist(),
                                     world_point.tolist(), pybullet.WORLD_FRAME)
        self._forces = keep

    # --- bodies ----------------------------------------------------------------------
    def move_body(self, body: int, position: Sequence[float],
                  orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> None:
        """Teleport a body (its velocity is zeroed)."""
        self.client.resetBasePositionAndOrientation(body, list(position), list(orientation))
        self.client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def remove_body(self, body: int) -> None:
        self._forces = [f for f in self._forces if f.body != body]
        self.client.removeBody(body)

    # --- stepping --------------------------------------------------------------------
    def step(self, before_physics_step: Callable[[int], object] | None = None,
             after_physics_step: Callable[[int], object] | None = None) -> float:
        """Let one control period pass: run the hooks, then ``substeps`` physics steps.
        Before each physics step the active external forces are re-applied and
        ``before_physics_step(i)`` is called (e.g. a servo interpolating its set-point);
        after each, ``after_physics_step(i)`` (e.g. a sensor integrating). Returns the
        new time."""
        if self._closed:
            raise RuntimeError("this SimWorld is closed")
        for hook in list(self._hooks):
            hook(self)
        start = self.time
        step_simulation = self._step_simulation
        for i in range(self.substeps):
            if self._forces:
                self._apply_forces(start + i * self.physics_dt)
            if before_physics_step is not None:
                before_physics_step(i)
            step_simulation()
            if after_physics_step is not None:
                after_physics_step(i)
        self._steps += 1
        if self.config.gui and self.config.realtime:
            self._follow_wall_clock()
        return self.time

    def _follow_wall_clock(self) -> None:
        now = _time.perf_counter()
        if self._wall_start is None:
            self._wall_start = now - self.time
        ahead = self.time - (now - self._wall_start)
        if ahead > 0:
            _time.sleep(ahead)

    def close(self) -> None:
        """Disconnect from the physics server (idempotent)."""
        if not self._closed:
            self._closed = True
            try:
                self.client.disconnect()
            except pybullet.error:  # already gone
                pass

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
