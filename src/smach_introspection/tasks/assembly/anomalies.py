"""The assembly task's own anomalies, effects it adds to the simulator's generic ones
(``AssemblyProfile.effects``; the generic human collisions, tool and missing object work
on the peg as they are, configured in ``sim.py``):

``peg_slip``
    The grasp loses the carried peg: its friction falls to 10-40 % of what holds its
    weight in the measured grip, so it slides out of the fingers. (The generic
    ``object_slip`` lowers the friction with the pads' contacts kept: on the peg, held
    by its friction anchors and pressed by a 40 N grasp, those contacts keep the
    friction they were made with and it slips in some seeds only. Here the peg's and
    the pads' anchors let go, and the pads let go of the peg for one period as it
    starts, so that their contacts are made afresh with the low friction.)

``jam``
    The fixture is knocked 8-12 mm out of place, along the fingers' closing axis, while
    the peg is carried; the robot still aims at where it was, the peg lands on the
    hole's rim and is pressed against it (60-200 N at the wrist against the 40-48 N
    peak of a nominal insertion's final press) instead of sliding in. ``time`` is the
    first contact of the peg with the shifted fixture. (Up to about 6 mm the hole's
    lead-in absorbs the shift, and knocked across the closing axis the peg slides
    across the pads into the hole: it goes in, with more force.) When the skill that
    met it ends (the anomaly was flagged, or it ran to its end) and the peg is off the
    fixture, the human sets the fixture right again: the recovery runs the insertion
    again.
``cable_across`` (persistent)
    A hose lies across the transfer's way, its top 6-9 mm above the lowest point of the
    carried peg on the learned transfer: a soft contact (0.8-1.4 kN/m) that every
    transfer drags the peg through (10-30 N at the wrist; much deeper or stiffer and
    the drag twists the peg out of the pads), until the robot is taught a transfer that
    goes higher (``SimulatedHuman.demonstrate(start, goal, avoid=injector.obstacle)``).
    It stays; each skill execution that touches it logs one entry (the injector's
    obstacle watch); ``injector.remove_obstacle()`` takes it away.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pybullet

from smach_introspection.robot.sim import panda
from smach_introspection.robot.sim.anomalies import AnomalyInjector, Effect, TaskProfile
from smach_introspection.robot.sim.effects import EPS, shape_distance
from smach_introspection.robot.sim.world import SimWorld

from .scene import AssemblyScene
from .task import AssemblyConfig, transfer_height

PEG_SLIP = "peg_slip"
JAM = "jam"
CABLE_ACROSS = "cable_across"


@dataclass(frozen=True)
class SlipConfig:
    """Ranges of the failing grasp."""

    relative_friction: tuple[float, float] = (0.1, 0.4)  # friction left / friction that holds
    timeout: float = 2.0  # s: the peg gets its friction back


@dataclass(frozen=True)
class JamConfig:
    """Ranges of the knocked fixture (m, rad, s)."""

    distance: tuple[float, float] = (0.008, 0.012)
    #: within this of the fingers' closing axis (either way), where the grasp holds the
    #: peg stiffly; knocked the other way, the peg pressed on the rim slides across the
    #: pads into the hole
    spread: float = 0.3
    #: s after the shift without the peg reaching the fixture: the human sets it right
    timeout: float = 6.0
    #: s after the skill that met it ended: the human sets it right even if the peg
    #: still touches it
    restore_after: float = 2.0


@dataclass(frozen=True)
class CableConfig:
    """Ranges and make of the hose (m, N/m)."""

    penetration: tuple[float, float] = (0.006, 0.009)  # its top above the carried bottom
    stiffness: tuple[float, float] = (800.0, 1400.0)
    damping_ratio: float = 1.0  # of the soft contact, with the peg's mass
    radius: float = 0.01
    length: float = 0.3  # along x, across the transfer (which runs along y)
    friction: float = 0.6


@dataclass(frozen=True)
class AssemblyProfile(TaskProfile):
    """The assembly task's ``TaskProfile``, with what its own effects need: the task's
    geometry (``config``: the transfer's height) and their ranges."""

    config: AssemblyConfig = field(default_factory=AssemblyConfig)
    slip: SlipConfig = field(default_factory=SlipConfig)
    jam: JamConfig = field(default_factory=JamConfig)
    cable: CableConfig = field(default_factory=CableConfig)


def assembly_numbers(task: TaskProfile) -> AssemblyProfile:
    """``task`` if it is the assembly task's profile, else an error saying so."""
    if not isinstance(task, AssemblyProfile):
        raise TypeError(f"{PEG_SLIP}, {JAM} and {CABLE_ACROSS} need the assembly task's numbers (an AssemblyProfile), "
                        f"got {type(task).__name__}")
    return task


def assembly_scene(injector: AnomalyInjector) -> AssemblyScene:
    scene = injector.cell.scene
    if not isinstance(scene, AssemblyScene):
        raise TypeError(f"{PEG_SLIP}, {JAM} and {CABLE_ACROSS} act on the assembly scene: the cell's scene is a "
                        f"{type(scene).__name__}")
    return scene


class AssemblyEffect(Effect):
    """An effect of the assembly task: it needs the task's numbers (``AssemblyProfile``)."""

    @classmethod
    def check(cls, task: TaskProfile) -> None:
        assembly_numbers(task)


class CarriedPegEffect(AssemblyEffect):
    """An effect that starts only while the hand carries the peg."""

    carrying = True

    def carried_peg(self) -> tuple[Any, int] | None:
        """The scene and the peg's body, if the hand carries it now."""
        scene = assembly_scene(self.injector)
        peg = scene.peg_id
        if peg is None or self.injector.carried_object() != peg:
            return None
        return scene, peg


class PegSlipEffect(CarriedPegEffect):
    """peg_slip: the carried peg's friction fails (see the module). Parameter that may
    be fixed (``Planned.params``): relative_friction."""

    def start(self) -> bool:
        inj = self.injector
        carried = self.carried_peg()
        if carried is None:
            return False
        scene, peg = carried
        c = inj.world.client
        cfg = assembly_numbers(inj.task).slip
        grip = inj.grip_force(peg)
        finger = c.getDynamicsInfo(inj.robot.body_id, panda.LEFT_FINGER)[1]
        holds = scene.peg_spec.mass * inj.world.config.gravity / max(2.0 * grip * finger, 1e-6)  # Coulomb
        relative = float(self.option("relative_friction", lambda: float(inj.rng.uniform(*cfg.relative_friction))))
        self.body = peg
        self.before = float(c.getDynamicsInfo(peg, -1)[1])
        for link in panda.FINGER_JOINTS:
            c.changeDynamics(inj.robot.body_id, link, frictionAnchor=0)
        c.changeDynamics(peg, -1, lateralFriction=relative * holds, frictionAnchor=0)
        self._pads_touch(False)
        self.regrip = True
        self.began = inj.world.time
        self.left: float | None = None
        self.params.update(object=scene.peg_spec.name, grip_force=grip, friction_before=self.before,
                           friction_after=relative * holds, holding_friction=holds)
        inj.record(self, self.began)
        return True

    def _pads_touch(self, enable: bool) -> None:
        inj = self.injector
        for link in panda.FINGER_JOINTS:
            inj.world.client.setCollisionFilterPair(inj.robot.body_id, self.body, link, -1, int(enable))

    def step(self) -> bool:
        inj = self.injector
        now = inj.world.time
        if self.body not in inj.cell.objects:
            return self._restore()
        if self.regrip:  # (the last period's contacts were without the pads)
            self._pads_touch(True)
            self.regrip = False
            return True
        if self.left is None and not inj.touches_fingers(self.body):
            self.left = now
            self.note("left_hand_at", now)
        if (self.left is not None and now - self.left >= 0.1) or \
                now - self.began > assembly_numbers(inj.task).slip.timeout:
            return self._restore()
        return True

    def _restore(self) -> bool:
        c = self.injector.world.client
        if self.body in self.injector.cell.objects:
            c.changeDynamics(self.body, -1, lateralFriction=self.before, frictionAnchor=1)
            if self.regrip:
                self._pads_touch(True)
        for link in panda.FINGER_JOINTS:
            c.changeDynamics(self.injector.robot.body_id, link, frictionAnchor=1)
        return False


class JamEffect(CarriedPegEffect):
    """jam: the fixture is knocked out of place while the peg is carried (see the
    module). Parameters that may be fixed (``Planned.params``): distance, direction (rad
    in the table's plane)."""

    def start(self) -> bool:
        inj = self.injector
        carried = self.carried_peg()
        if carried is None:
            return False
        scene, peg = carried
        cfg, rng = assembly_numbers(inj.task).jam, inj.rng
        distance = float(self.option("distance", lambda: float(rng.uniform(*cfg.distance))))

        def direction() -> float:
            # the top-down grasp of yaw 0 closes the fingers along y
            closing = scene.layout.grasp_yaw + math.pi / 2 + (math.pi if rng.random() < 0.5 else 0.0)
            return float(rng.uniform(closing - cfg.spread, closing + cfg.spread))

        angle = float(self.option("direction", direction))
        scene.shift_fixture(distance * math.cos(angle), distance * math.sin(angle))
        self.shifted = inj.world.time
        self.params.update(shifted_at=self.shifted, shifted_in=inj.current_skill)
        self.met: float | None = None
        self.ended: float | None = None
        self.restored = False
        return True

    def step(self) -> bool:
        inj = self.injector
        scene = assembly_scene(inj)
        now = inj.world.time
        peg = scene.peg_id
        touching = peg is not None and bool(inj.world.client.getContactPoints(bodyA=peg, bodyB=scene.fixture_id))
        if self.met is None:
            if touching:
                self.met = now - inj.world.control_period
                inj.record(self, self.met, previous_period=True)
                return True
            if peg is None or now - self.shifted > assembly_numbers(inj.task).jam.timeout:
                self._restore()
                inj.skip(self.planned, "the peg never reached the shifted fixture")
                return False
            return True
        if self.ended is not None and (not touching or
                                       now - self.ended >= assembly_numbers(inj.task).jam.restore_after - EPS):
            self._restore()
            return False
        return True

    def skill_ended(self) -> None:
        if self.met is not None and self.ended is None:
            self.ended = self.injector.world.time

    def _restore(self) -> None:
        """The human sets the fixture right."""
        if not self.restored:
            scene = assembly_scene(self.injector)
            offset = scene.fixture_offset
            scene.shift_fixture(-float(offset[0]), -float(offset[1]))
            self.restored = True
            self.note("restored_at", self.injector.world.time)


@dataclass
class Cable:
    """The hose across the transfer: a static horizontal cylinder along x, its top at
    ``top`` over (``x``, ``y``), with soft contact of ``stiffness`` N/m and ``damping``
    N s/m. An ``effects.Obstacle``: ``aabb`` is its bounding box, for
    ``SimulatedHuman.demonstrate(avoid=...)``."""

    world: SimWorld
    body: int
    x: float
    y: float
    top: float
    stiffness: float
    damping: float
    laid_at: float
    #: its events: "cable_raised", "cable_removed"
    name: str = "cable"

    @classmethod
    def build(cls, world: SimWorld, x: float, y: float, top: float, stiffness: float, damping: float,
              config: CableConfig, avoid: Sequence[int] = ()) -> "Cable | None":
        """Lay the hose, unless it would overlap one of the bodies ``avoid`` (None then:
        the scene is left as it was)."""
        c = world.client
        along_x = c.getQuaternionFromEuler([0.0, math.pi / 2, 0.0])
        shape = c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=config.radius, height=config.length)
        centre = [float(x), float(y), float(top) - config.radius]
        if any(shape_distance(c, shape, centre, along_x, b, 0.0) < 0.0 for b in avoid):
            return None
        visual = c.createVisualShape(pybullet.GEOM_CYLINDER, radius=config.radius, length=config.length,
                                     rgbaColor=[0.15, 0.5, 0.2, 1.0])
        body = c.createMultiBody(0.0, shape, visual, centre, along_x)
        c.changeDynamics(body, -1, lateralFriction=config.friction, contactStiffness=stiffness,
                         contactDamping=damping)
        return cls(world, body, float(x), float(y), float(top), float(stiffness), float(damping), world.time)

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.world.client.getAABB(self.body)
        return np.asarray(low), np.asarray(high)

    def params(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y, "top": self.top, "stiffness": self.stiffness,
                "damping": self.damping, "laid_at": self.laid_at}

    def remove(self) -> None:
        if self.body >= 0:
            self.world.remove_body(self.body)
            self.body = -1


class CableEffect(AssemblyEffect):
    """cable_across: the hose is laid across the transfer (and stays). Parameters that
    may be fixed (``Planned.params``): penetration, stiffness."""

    persistent = True

    def start(self) -> bool:
        inj = self.injector
        if inj.obstacle is not None:
            return False
        scene = assembly_scene(inj)
        task = assembly_numbers(inj.task)
        cfg, rng = task.cable, inj.rng
        penetration = float(self.option("penetration", lambda: float(rng.uniform(*cfg.penetration))))
        stiffness = float(self.option("stiffness", lambda: float(rng.uniform(*cfg.stiffness))))
        poses = scene.poses
        bottom = transfer_height(poses, task.config) - (scene.peg_spec.height - scene.layout.grasp_depth)
        a, b = poses.extracted.position, poses.mouth.position
        damping = 2 * cfg.damping_ratio * math.sqrt(stiffness * scene.peg_spec.mass)
        cable = Cable.build(inj.world, 0.5 * float(a[0] + b[0]), 0.5 * float(a[1] + b[1]), bottom + penetration,
                            stiffness, damping, cfg, avoid=inj.scene_bodies())
        if cable is None:
            return False  # something is in the hose's way now
        self.params.update(cable.params(), penetration=penetration, transfer_bottom=bottom)
        inj.place_obstacle(self, cable)
        return True


__all__ = ["CABLE_ACROSS", "JAM", "PEG_SLIP", "AssemblyProfile", "Cable", "CableConfig", "CableEffect",
           "JamConfig", "JamEffect", "PegSlipEffect", "SlipConfig", "assembly_numbers"]
