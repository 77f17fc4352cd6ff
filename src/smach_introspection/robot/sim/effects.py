"""The physics of each anomaly: what happens in the scene once the injector starts one.

An ``Effect`` per label changes the cell by pybullet forces and bodies, never the
robot's sensors: ``start`` when the anomaly is due (False while its preconditions do not
hold), then ``step`` once per control period until it is over. ``EFFECTS`` are the
generic ones; a task adds its own (``TaskProfile.effects``): a subclass of ``Effect``
whose ``carrying`` says what the hand must hold for it, and which, if ``persistent``,
puts an ``Obstacle`` in the scene with ``AnomalyInjector.place_obstacle`` that stays
(every contact with it is logged). The labels' physics are described in
``anomalies.py``, whose ``AnomalyInjector`` tracks the skills, times and logs the
effects; this module holds what they do to the scene.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence

import numpy as np
import pybullet

from . import panda
from .labels import HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT, NO_OBJECT, OBJECT_SLIP, TOOL_COLLISION
from .schedules import InjectedAnomaly, Planned

if TYPE_CHECKING:
    from .anomalies import AnomalyInjector, TaskProfile

#: Tolerance (s) of the world-time comparisons.
EPS = 1e-9


# --- persistent obstacles ----------------------------------------------------------------

class Obstacle(Protocol):
    """What a persistent effect leaves in the scene until it is taken away: its
    ``body``, its bounding box ``aabb`` (for ``SimulatedHuman.demonstrate(avoid=...)``),
    its ``params()`` (logged with each contact) and ``remove()``. ``name`` names its
    events in ``AnomalyInjector.events`` (``<name>_raised``, ``<name>_removed``)."""

    name: str
    body: int

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]: ...

    def params(self) -> dict[str, Any]: ...

    def remove(self) -> None: ...


# --- effects in progress ------------------------------------------------------------------------

class Effect:
    """An anomaly being injected. ``start`` returns False while its preconditions do
    not hold (it is tried again next period); ``step`` is called once per control
    period until it returns False. ``carrying``: the hand must carry an object (True)
    or be empty (False) for a random schedule to draw it (None: either way);
    ``persistent``: it places an obstacle that stays (it is not stepped)."""

    carrying: bool | None = None
    persistent: bool = False

    @classmethod
    def check(cls, task: "TaskProfile") -> None:
        """Refuse (ValueError) a task whose numbers this effect cannot work with, before
        the run."""

    def __init__(self, injector: "AnomalyInjector", planned: Planned) -> None:
        self.injector = injector
        self.planned = planned
        self.params: dict[str, Any] = {}

    def start(self) -> bool:
        raise NotImplementedError

    def step(self) -> bool:
        return False

    def skill_ended(self) -> None:
        """A skill has ended."""

    entry: InjectedAnomaly | None = None

    def note(self, name: str, value: Any) -> None:
        """Add a parameter known only later (also to the logged entry, if any)."""
        self.params[name] = value
        if self.entry is not None:
            self.entry.params[name] = plain(value)

    def option(self, name: str, draw: Callable[[], Any]) -> Any:
        """``planned.params[name]`` if given, else ``draw()`` (once: kept in ``params``)."""
        if name in self.params:
            return self.params[name]
        value = self.planned.params[name] if name in self.planned.params else draw()
        self.params[name] = value
        return value


class _PushEffect(Effect):
    """human_collision: the human pushes the arm while it carries nothing."""

    carrying = False

    def start(self) -> bool:
        inj = self.injector
        carried = inj.carried_object()
        if (carried is not None) != self.carrying:
            return False
        keys = ("target", "peak_force", "duration", "direction", "point")
        overrides = {k: self.planned.params[k] for k in keys if k in self.planned.params}
        self.push = inj.human.push(carried=carried, **overrides)
        self.params.update(self.push.params())
        if carried is not None:
            self.params["object"] = inj.cell.objects[carried].name
        inj.record(self, inj.world.time)
        return True

    def step(self) -> bool:
        return self.injector.world.time < self.push.end - EPS


class _PushWithObjectEffect(_PushEffect):
    """human_collision_with_object: the same while carrying (the push may land on the
    object)."""

    carrying = True


class _ToolEffect(Effect):
    """tool_collision: a tool on the table, in the way of the moving hand."""

    body: int | None = None
    contact: float | None = None

    def _draw(self) -> None:
        cfg, rng = self.injector.config, self.injector.rng
        self.gap = self.option("gap", lambda: float(rng.uniform(*cfg.tool_gap)))
        self.size = self.option("size", lambda: [float(v) for v in rng.uniform(*cfg.tool_size, 2)])
        self.overlap = self.option("overlap", lambda: float(rng.uniform(*cfg.tool_overlap)))
        static = self.option("static", lambda: bool(rng.random() < cfg.tool_static_probability))
        self.mass = 0.0 if static else float(self.option("mass", lambda: float(rng.uniform(*cfg.tool_mass))))
        self.friction = self.option("friction", lambda: float(rng.uniform(*cfg.tool_friction)))
        self.linger = self.option("linger", lambda: float(rng.uniform(*cfg.tool_linger)))

    def start(self) -> bool:
        inj = self.injector
        cfg = inj.config
        c = inj.world.client
        if not hasattr(self, "linger"):
            self._draw()
        state = c.getLinkState(inj.robot.body_id, panda.TCP_LINK, computeLinkVelocity=1,
                               computeForwardKinematics=1)
        tcp, velocity = np.asarray(state[4]), np.asarray(state[6])
        horizontal = float(np.linalg.norm(velocity[:2]))
        if horizontal < cfg.tool_min_speed:
            return False  # the hand is not going anywhere: wait
        ahead = velocity[:2] / horizontal
        gap, size = float(self.gap), self.size
        speed = float(np.linalg.norm(velocity))
        # the TCP's height when it gets there, at its current velocity (to 5 mm)
        arrive = tcp[2] + velocity[2] * (gap + 0.05) / max(speed, 1e-6)
        top = math.ceil((max(tcp[2], arrive) + float(self.overlap)) / 0.005) * 0.005
        if top > cfg.tool_max_height:
            return False
        half = [size[0] / 2, size[1] / 2, top / 2]
        shape = inj.box_shape(half)
        yaw = math.atan2(ahead[1], ahead[0])
        orientation = c.getQuaternionFromEuler([0.0, 0.0, yaw])
        carried = inj.carried_object()
        hand = [inj.robot.body_id] + ([carried] if carried is not None else [])
        # slide it along the way ahead until ``gap`` is left between it and the hand
        # (a bare shape: the scene does not change until it is placed)
        distance = gap + size[0] / 2 + 0.12
        placed = False
        centre = [0.0, 0.0, 0.0]
        for _ in range(8):
            centre = [float(tcp[0] + ahead[0] * distance), float(tcp[1] + ahead[1] * distance),
                      top / 2 + 1e-4]
            free = min(shape_distance(c, shape, centre, orientation, b, gap + 0.2) for b in hand)
            if abs(free - gap) < 0.002:
                placed = True
                break
            distance += gap - free
            if distance < size[0] / 2:
                break
        if not placed or any(shape_distance(c, shape, centre, orientation, b, 0.0) < 0.0
                             for b in inj.scene_bodies() if b not in hand):
            return False  # no room here now: try again next period
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.3, 0.35, 1.0])
        body = c.createMultiBody(self.mass, shape, visual, centre, orientation)
        c.changeDynamics(body, -1, lateralFriction=float(self.friction))
        self.body = body
        self.params.update(position=centre, yaw=yaw, height=top, mass=self.mass)
        self.spawned = inj.world.time
        return True

    def step(self) -> bool:
        inj = self.injector
        now = inj.world.time
        if self.body is None:
            return False
        if self.contact is None:
            if inj.touching(self.body):
                self.contact = now - inj.world.control_period
                inj.record(self, self.contact, previous_period=True)
            elif now - self.spawned > inj.config.tool_timeout:
                self._take_away()
                inj.skip(self.planned, "the hand never reached the tool")
                return False
            return True
        if now - self.contact >= self.linger:
            self._take_away()
            return False
        return True

    def skill_ended(self) -> None:
        if self.contact is not None:
            self._take_away()

    def _take_away(self) -> None:
        if self.body is not None:
            self.injector.world.remove_body(self.body)
            self.body = None
            self.note("removed_at", self.injector.world.time)


class _SlipEffect(Effect):
    """object_slip: the carried object's friction fails."""

    carrying = True

    def start(self) -> bool:
        inj = self.injector
        body = inj.carried_object()
        if body is None:
            return False
        cfg = inj.config
        rng = inj.rng
        c = inj.world.client
        spec = inj.cell.objects[body]
        gravity = inj.world.config.gravity
        grip = inj.grip_force(body)
        finger = c.getDynamicsInfo(inj.robot.body_id, panda.LEFT_FINGER)[1]
        holds = spec.mass * gravity / max(2.0 * grip * finger, 1e-6)  # Coulomb, two pads
        relative = self.option("relative_friction", lambda: float(rng.uniform(*cfg.slip_friction)))
        self.ramp = self.option("ramp", lambda: float(rng.uniform(*cfg.slip_ramp)))
        pulls = self.option("pull", lambda: bool(rng.random() < cfg.slip_pull_probability))
        pull = np.zeros(3)
        if pulls:
            factor = self.option("pull_factor", lambda: float(rng.uniform(*cfg.slip_pull)))
            sideways = self.option("pull_sideways", lambda: bool(rng.random() < 0.5))
            if sideways:  # in the finger plane: along the hand's x axis, either way
                sign = self.option("pull_sign", lambda: 1.0 if rng.random() < 0.5 else -1.0)
                direction = float(sign) * _tcp_rotation(inj)[:, 0]
            else:
                direction = np.array([0.0, 0.0, -1.0])
            pull = direction * float(factor) * spec.mass * gravity
        self.body = body
        self.start_friction = float(c.getDynamicsInfo(body, -1)[1])
        self.end_friction = float(relative) * holds
        self.pull = pull
        self.params.update(object=spec.name, mass=spec.mass, grip_force=grip,
                           friction_before=self.start_friction, friction_after=self.end_friction,
                           holding_friction=holds, pull_force=pull)
        self.began = inj.world.time
        self.left: float | None = None
        self.restored = False
        self.slipping = False
        # The friction ramps from start_friction to end_friction over ``ramp``; nothing
        # changes until it passes what holds the object (or a pull starts): then the
        # pads' friction anchors (which keep a sticking contact at the friction it was
        # made with) are let go, so the contacts take the object's falling friction, and
        # it slides.
        falls = self.start_friction - self.end_friction
        fraction = 0.0 if falls <= 0 else (self.start_friction - holds) / falls
        self.lets_go = self.began + (0.0 if np.any(pull) else max(0.0, fraction) * self.ramp)
        self._set_friction()
        return True

    def _set_friction(self) -> None:
        inj = self.injector
        c = inj.world.client
        now = inj.world.time
        if not self.slipping:
            if now < self.lets_go - EPS:
                # while it still holds, a lower friction changes nothing: the object
                # keeps its friction until the ramp passes what holds it
                return
            self.slipping = True
            for link in panda.FINGER_JOINTS:
                c.changeDynamics(inj.robot.body_id, link, frictionAnchor=0)
            inj.record(self, now)
        u = min(1.0, (now + inj.world.control_period - self.began) / max(self.ramp, 1e-6))
        friction = self.start_friction + (self.end_friction - self.start_friction) * u
        c.changeDynamics(self.body, -1, lateralFriction=float(friction))
        if self.slipping and np.any(self.pull) and self.left is None:
            inj.world.apply_force(self.body, -1, self.pull, inj.world.control_period)

    def step(self) -> bool:
        inj = self.injector
        now = inj.world.time
        if self.body not in inj.cell.objects:
            self._restore()
            return False
        if self.slipping and self.left is None and not inj.touches_fingers(self.body):
            self.left = now
            self.note("left_hand_at", now)
        if self.left is not None and now - self.left >= 0.1:
            self._restore()
            return False
        if now - self.began > inj.config.slip_timeout:
            self._restore()
            return False
        self._set_friction()
        return True

    def _restore(self) -> None:
        if self.restored:
            return
        c = self.injector.world.client
        if self.body in self.injector.cell.objects:
            c.changeDynamics(self.body, -1, lateralFriction=self.start_friction)
        for link in panda.FINGER_JOINTS:
            c.changeDynamics(self.injector.robot.body_id, link, frictionAnchor=1)
        self.restored = True


class _NoObjectEffect(Effect):
    """no_object: the human takes the object waiting to be picked (the scene's
    ``waiting_object``) away; its onset is when the hand, in one of the task's
    ``closing`` skills, closes where the object was. A new execution of one of its
    ``approach`` skills (going to the object) before that means the hand never closed
    there: skipped."""

    @classmethod
    def check(cls, task: "TaskProfile") -> None:
        if not task.closing:
            raise ValueError("no_object needs the skills that close the hand on the waiting object: "
                             "give TaskProfile(closing=...)")

    def start(self) -> bool:
        inj = self.injector
        body = inj.cell.scene.waiting_object()
        if body is None or inj.touching(body):
            return False
        c = inj.world.client
        spec = inj.cell.objects[body]
        # where it was, as a bare collision shape (no body: the scene is as without it),
        # to tell when the closing fingers reach it
        self.where = c.getBasePositionAndOrientation(body)
        x, y, z = spec.size
        self.shape = (c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[x / 2, y / 2, z / 2])
                      if spec.shape == "box" else
                      c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=x / 2, height=z))
        name = inj.human.take_away(body)
        self.params.update(object=name, removed_at=inj.world.time, removed_in=inj.current_skill,
                           object_position=list(self.where[0]))
        self.execution = inj.execution
        return True

    def _reached(self) -> bool:
        """Whether a finger is where the object's side was (after the last physics step)."""
        c = self.injector.world.client
        for link in panda.FINGER_JOINTS:
            points = c.getClosestPoints(bodyA=-1, bodyB=self.injector.robot.body_id, distance=0.0,
                                        linkIndexB=link, collisionShapeA=self.shape,
                                        collisionShapePositionA=self.where[0],
                                        collisionShapeOrientationA=self.where[1])
            if points:
                return True
        return False

    def step(self) -> bool:
        inj = self.injector
        task = inj.task
        if inj.current_skill in task.approach and inj.execution != self.execution:
            inj.skip(self.planned, "the robot never closed the gripper where the object was")
            return False
        if inj.current_skill in task.closing and (self._reached() or inj.robot.gripper_width < 0.002):
            # the fingers would have touched it in the last period's physics
            self.params["width"] = inj.robot.gripper_width
            inj.record(self, inj.world.time - inj.world.control_period, previous_period=True)
            return False
        return True


#: The generic effects, by label (a task adds its own: ``TaskProfile.effects``).
EFFECTS: dict[str, type[Effect]] = {
    HUMAN_COLLISION: _PushEffect, HUMAN_COLLISION_WITH_OBJECT: _PushWithObjectEffect,
    TOOL_COLLISION: _ToolEffect, OBJECT_SLIP: _SlipEffect, NO_OBJECT: _NoObjectEffect,
}


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain Python (for YAML / JSON)."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def shape_distance(c: Any, shape: int, position: Sequence[float], orientation: Sequence[float],
                    body: int, limit: float) -> float:
    """Closest distance between a bare collision ``shape`` at a pose and ``body``, or
    ``limit`` + 1 if further than ``limit``."""
    points = c.getClosestPoints(bodyA=-1, bodyB=body, distance=limit, collisionShapeA=shape,
                                collisionShapePositionA=list(position),
                                collisionShapeOrientationA=list(orientation))
    return min((p[8] for p in points), default=limit + 1.0)


def _tcp_rotation(inj: "AnomalyInjector") -> np.ndarray:
    state = inj.world.client.getLinkState(inj.robot.body_id, panda.TCP_LINK, computeForwardKinematics=1)
    return np.asarray(inj.world.client.getMatrixFromQuaternion(state[5])).reshape(3, 3)

