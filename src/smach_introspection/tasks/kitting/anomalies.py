"""Kitting's own anomaly: the box's lid, raised over the transfer (``wall_collision``, the
task's persistent obstacle), an effect the kitting task adds to the simulator's generic
ones (``KittingProfile.effects``).

``wall_collision``
    From its onset the box's lid stands open on the box's near side (the one the
    transfer from the collection area crosses), hinged at the near wall and leaning out
    over the way, its rim (a compliant cardboard edge: soft contact of 400-1500 N/m)
    2-10 mm above the lowest point of a carried object on the learned transfer
    (``transfer_bottom``). So every pre_place that carries an object drags it over the
    rim, until the robot is taught a motion that goes higher
    (``SimulatedHuman.demonstrate(start, goal, avoid=injector.obstacle)``). Other low
    passes over the near wall touch it too (pre_pick from a short object's slot). Each
    skill execution that touches the lid logs one entry (the injector's obstacle
    watch); ``injector.remove_obstacle()`` takes the lid away.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pybullet

from smach_introspection.robot.sim.anomalies import AnomalyInjector, Effect, TaskProfile
from smach_introspection.robot.sim.effects import shape_distance
from smach_introspection.robot.sim.world import SimWorld

from .scene import KittingScene

WALL_COLLISION = "wall_collision"


@dataclass(frozen=True)
class LidConfig:
    """Ranges the lid's parameters are drawn from (uniformly; m, N/m)."""

    penetration: tuple[float, float] = (0.002, 0.010)  # rim above the carried bottom
    rim_y: tuple[float, float] = (-0.06, 0.03)  # world y of the rim
    stiffness: tuple[float, float] = (400.0, 1500.0)  # N/m of the rim's soft contact
    damping_ratio: float = 0.5  # of the soft contact (with a 0.5 kg object)
    thickness: float = 0.003
    rim_radius: float = 0.012  # its folded edge
    friction: float = 0.4
    #: The lowest point of a carried object on the learned transfer (m above the table);
    #: None: from the task's numbers and the scene (approach height + transfer
    #: clearance + box floor + place clearance), which is where the kitting skills'
    #: demonstration carries every object (the skills shift their paths with the
    #: object's height).
    transfer_bottom: float | None = None


@dataclass(frozen=True)
class KittingProfile(TaskProfile):
    """Kitting's ``TaskProfile``, with what the lid needs: the approach height above a
    release pose and the transfer's clearance over it (m; None: not known, then
    ``lid.transfer_bottom`` must be given), and the lid's ranges."""

    approach_height: float | None = None
    transfer_clearance: float | None = None
    lid: LidConfig = field(default_factory=LidConfig)


def lid_numbers(task: TaskProfile) -> KittingProfile:
    """``task`` if it has what the lid needs (kitting's numbers, the transfer's height),
    else an error saying what is missing."""
    if not isinstance(task, KittingProfile):
        raise TypeError(f"{WALL_COLLISION} needs kitting's numbers (a KittingProfile), got {type(task).__name__}")
    if task.lid.transfer_bottom is None and (task.approach_height is None or task.transfer_clearance is None):
        raise ValueError("the lid needs the transfer's height: give KittingProfile(approach_height=..., "
                         "transfer_clearance=...) or LidConfig(transfer_bottom=...)")
    return task


def transfer_bottom(task: TaskProfile, scene: Any) -> float:
    """The height of a carried object's lowest point on the learned transfer."""
    task = lid_numbers(task)
    if task.lid.transfer_bottom is not None:
        return float(task.lid.transfer_bottom)
    assert task.approach_height is not None and task.transfer_clearance is not None
    if not isinstance(scene, KittingScene):
        raise TypeError(f"the lid stands on the kitting box: the cell's scene is a {type(scene).__name__}")
    return float(task.approach_height + task.transfer_clearance
                 + scene.layout.box.floor_top + scene.layout.place_clearance)


@dataclass
class RaisedLid:
    """The box's lid standing open over the box's near wall (the one the transfer from
    the collection area crosses), hinged at the wall's outer top edge and leaning out
    over the robot's way, its rim (a horizontal cylinder along x) at ``rim_y``,
    ``rim_z`` (its top). Static, with soft contact of ``stiffness`` N/m and ``damping``
    N s/m (the cardboard gives). An ``effects.Obstacle``: ``aabb`` is its bounding box,
    for ``SimulatedHuman.demonstrate(avoid=...)``."""

    world: SimWorld
    body: int
    rim_y: float
    rim_z: float
    stiffness: float
    damping: float
    raised_at: float
    #: its events: "wall_raised", "wall_removed"
    name: str = "wall"

    @classmethod
    def build(cls, world: SimWorld, scene: KittingScene, rim_y: float, rim_z: float, stiffness: float,
              damping: float, config: LidConfig, avoid: Sequence[int] = ()) -> "RaisedLid | None":
        """Make the lid, unless it would overlap one of the bodies ``avoid`` (None then:
        the scene is left as it was)."""
        c = world.client
        box = scene.box_geometry
        parts = {name: (centre, half) for name, centre, half in box.parts()}
        centre, half = parts["wall_right"]
        outer = box.inner_size[0] / 2 + box.wall_thickness
        hinge = np.array([centre[0], centre[1] - half[1], centre[2] + half[2]])
        if rim_y >= hinge[1] - 0.01:
            raise ValueError(f"the lid's rim must stand out of the box (y < {hinge[1] - 0.01:.3f}), got {rim_y}")
        r = config.rim_radius
        rim = np.array([centre[0], rim_y, rim_z - r])
        span = rim - hinge
        length = float(np.linalg.norm(span))
        tilt = float(np.arctan2(-span[1], span[2]))  # about x, from vertical
        orientation = c.getQuaternionFromEuler([tilt, 0.0, 0.0])
        along_x = c.getQuaternionFromEuler([0.0, np.pi / 2, 0.0])
        kinds = [pybullet.GEOM_BOX, pybullet.GEOM_CYLINDER]
        shapes = dict(halfExtents=[[outer, config.thickness / 2, length / 2], [0, 0, 0]],
                      radii=[0.0, r], lengths=[0.0, 2 * outer])
        collision = c.createCollisionShapeArray(
            kinds, collisionFramePositions=[[0, 0, 0], [0, 0, length / 2]],
            collisionFrameOrientations=[[0, 0, 0, 1], along_x], **shapes)
        visual = c.createVisualShapeArray(
            kinds, visualFramePositions=[[0, 0, 0], [0, 0, length / 2]],
            visualFrameOrientations=[[0, 0, 0, 1], along_x],
            rgbaColors=[[0.7, 0.55, 0.35, 1.0]] * 2, **shapes)
        position = ((hinge + rim) / 2).tolist()
        if any(shape_distance(c, collision, position, orientation, b, 0.0) < 0.0 for b in avoid):
            return None
        body = c.createMultiBody(0.0, collision, visual, position, orientation)
        c.changeDynamics(body, -1, lateralFriction=config.friction,
                         contactStiffness=stiffness, contactDamping=damping)
        c.setCollisionFilterPair(body, scene.box_id, -1, -1, 0)
        return cls(world, body, float(rim_y), float(rim_z), float(stiffness), float(damping),
                   world.time)

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.world.client.getAABB(self.body)
        return np.asarray(low), np.asarray(high)

    def params(self) -> dict[str, Any]:
        return {"rim_y": self.rim_y, "rim_z": self.rim_z, "stiffness": self.stiffness,
                "damping": self.damping, "raised_at": self.raised_at}

    def remove(self) -> None:
        if self.body >= 0:
            self.world.remove_body(self.body)
            self.body = -1


class LidEffect(Effect):
    """wall_collision: the lid is raised (and stays). Parameters that may be fixed
    (``Planned.params``): penetration, rim_y, stiffness, rim_z, damping."""

    persistent = True

    @classmethod
    def check(cls, task: TaskProfile) -> None:
        lid_numbers(task)

    def start(self) -> bool:
        inj: AnomalyInjector = self.injector
        if inj.obstacle is not None:
            return False
        task = lid_numbers(inj.task)
        scene = inj.cell.scene
        bottom = transfer_bottom(task, scene)
        cfg = task.lid
        rng = inj.rng
        depth = self.option("penetration", lambda: float(rng.uniform(*cfg.penetration)))
        rim_y = self.option("rim_y", lambda: float(rng.uniform(*cfg.rim_y)))
        stiffness = self.option("stiffness", lambda: float(rng.uniform(*cfg.stiffness)))
        rim_z = float(self.planned.params.get("rim_z", bottom + float(depth)))
        # damping for a carried object of ~0.5 kg: 2 zeta sqrt(k m)
        damping = float(self.planned.params.get(
            "damping", 2 * cfg.damping_ratio * math.sqrt(float(stiffness) * 0.5)))
        lid = RaisedLid.build(inj.world, scene, float(rim_y), rim_z, float(stiffness), damping, cfg,
                              avoid=[b for b in inj.scene_bodies() if b != scene.box_id])
        if lid is None:
            return False  # something is in the lid's way now
        self.params.update(lid.params(), transfer_bottom=bottom)
        inj.place_obstacle(self, lid)
        return True


__all__ = ["WALL_COLLISION", "KittingProfile", "LidConfig", "LidEffect", "RaisedLid", "lid_numbers",
           "transfer_bottom"]
