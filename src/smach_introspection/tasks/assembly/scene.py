"""The peg-in-hole scene, built into a simulated cell's pybullet world: a square peg
standing in a holder it is pulled out of, and a fixture block with a square hole it is
pressed into.

The arm is stiff and position controlled: pressed into rigid parts, its force climbs to
the joints' torque limits within millimetres. So the parts the peg slides against have
soft contact (``changeDynamics(contactStiffness, contactDamping)``, a rubber-lined
fixture), and the nominal skills are in gentle contact every time:

- the holder's walls are ``holder_interference`` inside the peg's faces: pulling the peg
  out drags it along four walls that press it with ``stiffness * interference`` each,
  a friction of some N over the whole stroke;
- the hole tapers from ``mouth_clearance`` outside the peg's faces at its mouth (a
  lead-in, like a chamfer) to ``fit_interference`` inside them at its floor: the peg
  enters freely, then the walls grip it more the deeper it goes, and the insertion ends
  pressing the peg ``press_depth`` into the hole's soft floor (``floor_stiffness``).
  (A hole narrower than the peg at its mouth would catch the peg's bottom on the walls'
  top faces, and a wide one leaves the insertion in contact only by chance.)

Measured over seeds 0-9 (``bench/bench_assembly.py``): |F| at the wrist 9-14 N on
average and 25-37 N at its peak while extracting, 10-12 N and 39-48 N while inserting,
about 1 N in free motion.

What varies per seed (``AssemblyScene.build``, from the world's "assembly" stream): the
peg's width, height, mass and friction, and where the fixture stands (a few mm around
``fixture_center``); the fixture's hole is made for the seed's peg. The scene knows where
it put the parts (``poses``): that is what the robot perceives before a run, and an
anomaly that moves a part afterwards (a knocked fixture) leaves it as it was.

World frame: the robot's base, z = 0 the table top, x forward, y left. The peg stands
with its faces along the axes; grasps are top-down with the fingers closing along x
(``AssemblyLayout.grasp_yaw``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet

from smach_introspection.robot import Pose
from smach_introspection.robot.sim.transforms import top_down_quat

from .task import AssemblyPoses

#: contact frames of a static box part: (centre, half extents, orientation) in the world
Part = tuple[list[float], list[float], list[float]]


@dataclass(frozen=True)
class PegSpec:
    """The seed's peg: a box of ``width`` x ``width`` x ``height`` (m), ``mass`` (kg),
    lateral ``friction`` (pybullet multiplies the two bodies' frictions)."""

    width: float
    height: float
    mass: float
    friction: float

    def __post_init__(self) -> None:
        for name in ("width", "height", "mass", "friction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"PegSpec.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class AssemblyLayout:
    """Where the parts stand and how they are made (m, kg, N/m).

    The defaults place the holder and the fixture in front of the robot, clear of the
    kitting cell's box (y >= 0.10) and collection area (y <= -0.22); the transfer
    between them runs along y, 19 cm."""

    holder_center: tuple[float, float] = (0.55, -0.14)
    fixture_center: tuple[float, float] = (0.55, 0.05)
    #: the fixture stands up to this far (m, per axis) from ``fixture_center``, per seed
    fixture_jitter: float = 0.004
    peg_width: tuple[float, float] = (0.023, 0.027)
    peg_height: tuple[float, float] = (0.075, 0.09)
    peg_mass: tuple[float, float] = (0.1, 0.3)
    peg_friction: tuple[float, float] = (0.5, 0.8)
    wall_thickness: float = 0.012
    holder_depth: float = 0.03  # the holder's walls stand on the table, this high
    holder_interference: float = 0.001  # per side, walls inside the peg's faces
    floor_height: float = 0.01  # the hole's floor above the table
    hole_depth: float = 0.03  # from the floor to the fixture's top
    mouth_clearance: float = 0.0015  # per side at the mouth
    fit_interference: float = 0.0005  # per side at the floor
    stiffness: float = 5000.0  # the holder's and the fixture's walls
    floor_stiffness: float = 3000.0
    wall_friction: float = 0.5
    #: TCP below the peg's top when grasping (the pads cover its upper 2 cm)
    grasp_depth: float = 0.02
    #: the top-down grasp's turn about z (rad): pi/2 closes the fingers along x, so the
    #: hand (21 cm along its finger axis) lies along x and sweeps a narrow band in y, the
    #: transfer's direction: nothing standing beside the holder or the fixture is under it
    grasp_yaw: float = math.pi / 2
    #: how far the insertion presses the peg into the hole's floor (m)
    press_depth: float = 0.003
    #: the peg's bottom above the fixture's top at the mouth (the align skill's end)
    mouth_gap: float = 0.005

    def __post_init__(self) -> None:
        for name in ("fixture_jitter", "wall_thickness", "holder_depth", "holder_interference",
                     "floor_height", "hole_depth", "mouth_clearance", "fit_interference",
                     "stiffness", "floor_stiffness", "wall_friction", "grasp_depth",
                     "press_depth", "mouth_gap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"AssemblyLayout.{name} must be a number >= 0, got {value!r}")
        for name in ("peg_width", "peg_height", "peg_mass", "peg_friction"):
            low, high = getattr(self, name)
            if not 0 < low <= high:
                raise ValueError(f"AssemblyLayout.{name} must be a range 0 < low <= high, got {(low, high)}")
        if self.peg_height[0] - self.grasp_depth <= self.hole_depth:
            raise ValueError("the shortest peg must stand out of the hole by more than the grasp depth")

    @property
    def fixture_top(self) -> float:
        return self.floor_height + self.hole_depth

    def draw_peg(self, rng: np.random.Generator) -> PegSpec:
        """A peg of the layout's ranges (one draw per quantity, in this order)."""
        return PegSpec(width=float(rng.uniform(*self.peg_width)), height=float(rng.uniform(*self.peg_height)),
                       mass=float(rng.uniform(*self.peg_mass)), friction=float(rng.uniform(*self.peg_friction)))


def tapered_walls(center: tuple[float, float], top_half: float, bottom_half: float, top: float,
                  bottom: float, thickness: float) -> list[Part]:
    """Four walls around a square hole centred on ``center``: its half width is
    ``top_half`` at height ``top`` and ``bottom_half`` at ``bottom`` (equal: straight
    walls). Each wall is a box tilted about its face's horizontal axis, long enough to
    close the corners."""
    cx, cy = center
    depth = top - bottom
    theta = math.atan2(top_half - bottom_half, depth)  # > 0: wider at the top
    middle = 0.5 * (top_half + bottom_half)
    half_height = 0.5 * depth / math.cos(theta)
    along = top_half + 2 * thickness  # half length along the face: covers the corners
    z = 0.5 * (top + bottom)
    parts: list[Part] = []
    for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        offset = middle + 0.5 * thickness / math.cos(theta)
        centre = [cx + sx * offset, cy + sy * offset, z]
        if sx:  # the wall facing x: its top leans out along x (about y)
            orientation = list(pybullet.getQuaternionFromEuler([0.0, sx * theta, 0.0]))
            half = [thickness / 2, along, half_height]
        else:  # facing y: its top leans out along y (about x)
            orientation = list(pybullet.getQuaternionFromEuler([-sy * theta, 0.0, 0.0]))
            half = [along, thickness / 2, half_height]
        parts.append((centre, half, orientation))
    return parts


class AssemblyScene:
    """The parts of one peg-in-hole run in ``robot``'s world (a ``SimRobot``), and where
    the robot believes they are. Build it with ``AssemblyScene.build(robot)``.

    Attributes: ``layout``, ``peg_spec``, ``holder_id``, ``fixture_id`` (the walls),
    ``floor_id`` (the hole's soft floor), ``peg_id`` (None once taken away),
    ``hole_center`` (x, y of the hole as built), ``poses`` (the perceived poses)."""

    def __init__(self, robot: Any, layout: AssemblyLayout, peg: PegSpec,
                 hole_center: tuple[float, float]) -> None:
        self.robot = robot
        self.world = robot.world
        self.layout = layout
        self.peg_spec = peg
        self.hole_center = (float(hole_center[0]), float(hole_center[1]))
        lay = layout
        half = peg.width / 2
        # the bodies' soft contact, critically damped for the peg's mass
        self.holder_id = self._static(
            tapered_walls(lay.holder_center, half - lay.holder_interference, half - lay.holder_interference,
                          lay.holder_depth, 0.0, lay.wall_thickness),
            lay.stiffness, peg.mass, [0.25, 0.3, 0.6, 1.0])
        self.fixture_id = self._static(
            tapered_walls(self.hole_center, half + lay.mouth_clearance, half - lay.fit_interference,
                          lay.fixture_top, lay.floor_height, lay.wall_thickness),
            lay.stiffness, peg.mass, [0.55, 0.55, 0.58, 1.0])
        outer = half + lay.mouth_clearance + 2 * lay.wall_thickness
        self.floor_id = self._static(
            [([*self.hole_center, lay.floor_height / 2], [outer, outer, lay.floor_height / 2], [0, 0, 0, 1])],
            lay.floor_stiffness, peg.mass, [0.4, 0.4, 0.42, 1.0])
        self._fixture_offset = np.zeros(2)
        self.peg_id: int | None = None
        self._spawn_peg()
        self.poses = self._perceived_poses()

    def _spawn_peg(self) -> None:
        """The peg standing in the holder. Its friction anchors keep the contacts that
        squeeze it there from creeping (without them the soft walls tilt it by a degree
        or more within seconds)."""
        c = self.world.client
        peg = self.peg_spec
        half = [peg.width / 2, peg.width / 2, peg.height / 2]
        shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.85, 0.6, 0.15, 1.0])
        self.peg_id = c.createMultiBody(peg.mass, shape, visual, [*self.layout.holder_center, peg.height / 2 + 1e-4])
        c.changeDynamics(self.peg_id, -1, lateralFriction=peg.friction, linearDamping=0.0,
                         angularDamping=0.01, frictionAnchor=1)

    def reset(self, settle: float = 0.2) -> None:
        """The parts as built, for the next run: the fixture back in its place, the peg
        (a new one if it was taken away) standing in the holder, settled for ``settle`` s."""
        if self._fixture_offset.any():
            self.shift_fixture(*(-self._fixture_offset))
        if self.peg_id is not None:
            self.world.remove_body(self.peg_id)
        self._spawn_peg()
        if settle > 0:
            self.robot.run(settle)

    @classmethod
    def build(cls, robot: Any, layout: AssemblyLayout | None = None, settle: float = 0.2) -> "AssemblyScene":
        """The seed's scene (``robot.world.config.rng("assembly")``: the peg, then the
        fixture's offset), settled for ``settle`` s (the peg comes to rest in the holder)."""
        layout = layout or AssemblyLayout()
        rng = robot.world.config.rng("assembly")
        peg = layout.draw_peg(rng)
        jitter = rng.uniform(-layout.fixture_jitter, layout.fixture_jitter, 2)
        scene = cls(robot, layout, peg, (layout.fixture_center[0] + float(jitter[0]),
                                         layout.fixture_center[1] + float(jitter[1])))
        if settle > 0:
            robot.run(settle)
        return scene

    def _static(self, parts: list[Part], stiffness: float, mass: float, rgba: list[float]) -> int:
        c = self.world.client
        n = len(parts)
        kinds = [pybullet.GEOM_BOX] * n
        halves = [p[1] for p in parts]
        positions = [p[0] for p in parts]
        orientations = [p[2] for p in parts]
        collision = c.createCollisionShapeArray(kinds, halfExtents=halves, collisionFramePositions=positions,
                                                collisionFrameOrientations=orientations)
        visual = c.createVisualShapeArray(kinds, halfExtents=halves, visualFramePositions=positions,
                                          visualFrameOrientations=orientations, rgbaColors=[rgba] * n)
        body = c.createMultiBody(0.0, collision, visual, [0.0, 0.0, 0.0])
        c.changeDynamics(body, -1, lateralFriction=self.layout.wall_friction, contactStiffness=stiffness,
                         contactDamping=2.0 * math.sqrt(stiffness * mass))
        return body

    # --- what the robot perceives ---------------------------------------------------------
    def _perceived_poses(self) -> AssemblyPoses:
        lay, peg = self.layout, self.peg_spec
        down = top_down_quat(lay.grasp_yaw)
        above_bottom = peg.height - lay.grasp_depth  # the TCP above the peg's bottom

        def tcp(x: float, y: float, bottom: float) -> Pose:
            return Pose([x, y, bottom + above_bottom], down)

        hx, hy = lay.holder_center
        fx, fy = self.hole_center
        return AssemblyPoses(
            grasp=tcp(hx, hy, 0.0),
            extracted=tcp(hx, hy, lay.holder_depth + 0.02),
            mouth=tcp(fx, fy, lay.fixture_top + lay.mouth_gap),
            seat=tcp(fx, fy, lay.floor_height - lay.press_depth),
        )

    @property
    def home_pose(self) -> Pose:
        return self.robot.cell.home_pose

    def demonstration_poses(self) -> AssemblyPoses:
        """The poses the skills are demonstrated on: this scene's."""
        return self.poses

    # --- ground truth ---------------------------------------------------------------------
    def peg_pose(self) -> Pose | None:
        """The peg's centre pose (None: it was taken away)."""
        if self.peg_id is None:
            return None
        position, orientation = self.world.client.getBasePositionAndOrientation(self.peg_id)
        return Pose(position, orientation)

    def peg_inserted(self, tolerance: float = 0.003) -> bool:
        """Whether the peg stands in the hole, its bottom within ``tolerance`` of the
        floor and upright."""
        pose = self.peg_pose()
        if pose is None:
            return False
        fx, fy = np.asarray(self.hole_center) + self._fixture_offset
        bottom = float(pose.position[2]) - self.peg_spec.height / 2
        upright = abs(float(pose.orientation[3])) > math.cos(math.radians(5.0) / 2)
        return (float(np.hypot(pose.position[0] - fx, pose.position[1] - fy)) < 0.003 and upright
                and abs(bottom - self.layout.floor_height) < tolerance)

    def peg_in_holder(self) -> bool:
        pose = self.peg_pose()
        if pose is None:
            return False
        hx, hy = self.layout.holder_center
        return (float(np.hypot(pose.position[0] - hx, pose.position[1] - hy)) < 0.005
                and float(pose.position[2]) - self.peg_spec.height / 2 < self.layout.holder_depth)

    def peg_in_fingers(self) -> bool:
        """Whether both finger pads touch the peg (ground truth, from the contacts)."""
        if self.peg_id is None:
            return False
        c = self.world.client
        touching = {p[3] for p in c.getContactPoints(bodyA=self.robot.body_id, bodyB=self.peg_id)}
        return all(link in touching for link in self.finger_links)

    @property
    def finger_links(self) -> tuple[int, int]:
        return (self.robot.link_index("panda_leftfinger"), self.robot.link_index("panda_rightfinger"))

    def bodies(self) -> list[int]:
        """The scene's bodies (the peg's while it exists)."""
        return [self.holder_id, self.fixture_id, self.floor_id] + ([self.peg_id] if self.peg_id is not None else [])

    # --- changes anomalies make -----------------------------------------------------------
    def remove_peg(self) -> None:
        """Take the peg away (the robot still believes it is in the holder)."""
        if self.peg_id is not None:
            self.world.remove_body(self.peg_id)
            self.peg_id = None

    def shift_fixture(self, dx: float, dy: float) -> None:
        """Move the fixture (walls and floor) by (dx, dy) m on the table; the perceived
        poses stay where they were."""
        self._fixture_offset = self._fixture_offset + np.array([dx, dy])
        for body in (self.fixture_id, self.floor_id):
            self.world.move_body(body, [*self._fixture_offset, 0.0])

    @property
    def fixture_offset(self) -> np.ndarray:
        return self._fixture_offset.copy()
