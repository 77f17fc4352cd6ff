"""The simulated cell: a Franka Panda on a table, and the scene a task builds on it.

World frame: the origin is the robot's base, on the table top (z = 0 is the table
surface), x forward, y to the left, z up. The floor is 0.75 m below the table top, so a
dropped object lands somewhere.

The cell knows no task. A task hands it a ``SimScene``, whose ``build(cell)`` adds the
task's fixtures (static bodies: ``add_fixture``) and markers before the arm is loaded,
and which names the objects the scene makes (``specs``) and, for the generic anomalies,
the object waiting to be picked (``waiting_object``). The cell keeps the registry of the
graspable objects in it (``spawn_object`` / ``remove_object`` / ``object_pose``) and of
the fixtures, and computes top-down grasps (``grasp_pose``): the fingers close along the
world y axis (``transforms.TOP_DOWN``), an object stands with its ``grasp_width`` side
along y.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pybullet

from ..interface import Pose
from . import kinematics, panda
from .objects import ObjectSpec
from .transforms import matrix_to_quat, quat_to_matrix, top_down_quat
from .world import SimWorld

#: a fixture's part: (name, centre in the world, half extents), a box
Part = tuple[str, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class CellLayout:
    """The table the arm stands on, and how deep a grasp takes an object."""

    table_size: tuple[float, float, float] = (1.2, 1.2, 0.05)  # m (x, y, thickness)
    table_center: tuple[float, float] = (0.30, 0.0)  # m: the robot stands 0.3 m from its back edge
    table_height: float = 0.75  # m above the floor
    grasp_depth: float = 0.02  # m, TCP below an object's top when grasping (pads fully on)


class SimScene:
    """What a task builds in the cell (subclass it; every part has a default, so the
    bare ``SimScene()`` is the empty table).

    ``build(cell)`` adds the scene's fixtures and markers (called once, before the arm is
    loaded); ``specs`` are the objects the scene may spawn (their heights bound what the
    hand can carry, for the demonstrations' clearance); ``home_joints`` the arm's home
    posture (None: the Panda's ready posture, the TCP above the table pointing down);
    ``waiting_object()`` the body of the object that waits to be picked, which the
    ``no_object`` anomaly takes away (None: none now)."""

    home_joints: np.ndarray | None = None

    @property
    def specs(self) -> Sequence[ObjectSpec]:
        return ()

    def build(self, cell: "SimCell") -> None:
        """Add the scene's fixtures and markers to ``cell``."""

    def waiting_object(self) -> int | None:
        return None


class SimCell:
    """Builds the table, the scene and the arm into a ``SimWorld``, and keeps the
    registry of what is in it.

    Attributes: ``world``, ``layout``, ``scene``, ``robot_id`` (the Panda's body),
    ``table_id``, ``floor_id``, ``fixtures`` ({name: body id} of the scene's static
    bodies), ``objects`` ({body id: ObjectSpec} of the spawned graspable objects).
    """

    def __init__(self, world: SimWorld, scene: SimScene | None = None,
                 layout: CellLayout | None = None) -> None:
        self.world = world
        self.layout = layout if layout is not None else CellLayout()
        self.scene = scene if scene is not None else SimScene()
        self.objects: dict[int, ObjectSpec] = {}
        self.fixtures: dict[str, int] = {}
        c = world.client
        lay = self.layout
        # table (top at z = 0) and floor
        half = np.array(lay.table_size) / 2
        table_shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half.tolist())
        table_visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half.tolist(),
                                           rgbaColor=[0.75, 0.65, 0.5, 1.0])
        self.table_id = c.createMultiBody(0.0, table_shape, table_visual,
                                          [lay.table_center[0], lay.table_center[1], -half[2]])
        c.changeDynamics(self.table_id, -1, lateralFriction=world.config.table_friction)
        leg = 0.5 * (lay.table_height - lay.table_size[2])
        corners = [(lay.table_center[0] + sx * (half[0] - 0.05), lay.table_center[1] + sy * (half[1] - 0.05),
                    -lay.table_size[2] - leg) for sx in (-1, 1) for sy in (-1, 1)]
        legs = c.createVisualShapeArray([pybullet.GEOM_BOX] * 4, halfExtents=[[0.03, 0.03, leg]] * 4,
                                        visualFramePositions=corners, rgbaColors=[[0.4, 0.35, 0.3, 1]] * 4)
        c.createMultiBody(0.0, -1, legs, [0.0, 0.0, 0.0])  # legs: to look at only
        floor_shape = c.createCollisionShape(pybullet.GEOM_PLANE)
        self.floor_id = c.createMultiBody(0.0, floor_shape, -1, [0.0, 0.0, -lay.table_height])
        self.scene.build(self)
        # the robot
        home = self.home_joint_positions
        if home.shape != (7,) or not np.all(np.isfinite(home)):
            raise ValueError(f"the scene's home_joints must be 7 finite joint angles, got {home}")
        self.robot_id = c.loadURDF(panda.urdf_path(), [0.0, 0.0, 0.0], useFixedBase=True)
        for j, q in zip(panda.ARM_JOINTS, home):
            c.resetJointState(self.robot_id, j, float(q))
        for j in panda.FINGER_JOINTS:
            c.resetJointState(self.robot_id, j, panda.FINGER_TRAVEL)
        for link in panda.FINGER_JOINTS:
            c.changeDynamics(self.robot_id, link, lateralFriction=world.config.finger_friction)

    # --- the scene's bodies ----------------------------------------------------------
    @property
    def specs(self) -> Sequence[ObjectSpec]:
        """The objects the scene may spawn."""
        return self.scene.specs

    def add_fixture(self, name: str, parts: Sequence[Part], rgba: Sequence[float] = (0.6, 0.45, 0.3, 1.0),
                    friction: float | None = None, *, orientations: Sequence[Sequence[float]] | None = None,
                    contact: tuple[float, float] | None = None) -> int:
        """A static body named ``name``: a compound of the boxes ``parts`` (world
        frame), each turned by its quaternion in ``orientations`` (None: along the
        axes). ``contact``: (stiffness N/m, damping N s/m) of a soft surface (a
        rubber-lined part the stiff arm can press on; None: rigid). Returns its body id
        (also ``fixtures[name]``)."""
        if name in self.fixtures:
            raise ValueError(f"the cell already has a fixture {name!r}")
        if not parts:
            raise ValueError(f"fixture {name!r} has no parts")
        if orientations is not None and len(orientations) != len(parts):
            raise ValueError(f"fixture {name!r}: {len(orientations)} orientations for {len(parts)} parts")
        c = self.world.client
        turned = {} if orientations is None else {"FrameOrientations": [list(map(float, q)) for q in orientations]}
        body = c.createMultiBody(
            0.0,
            c.createCollisionShapeArray([pybullet.GEOM_BOX] * len(parts),
                                        halfExtents=[np.asarray(p[2]).tolist() for p in parts],
                                        collisionFramePositions=[np.asarray(p[1]).tolist() for p in parts],
                                        **{f"collision{k}": v for k, v in turned.items()}),
            c.createVisualShapeArray([pybullet.GEOM_BOX] * len(parts),
                                     halfExtents=[np.asarray(p[2]).tolist() for p in parts],
                                     visualFramePositions=[np.asarray(p[1]).tolist() for p in parts],
                                     rgbaColors=[list(rgba)] * len(parts),
                                     **{f"visual{k}": v for k, v in turned.items()}),
            [0.0, 0.0, 0.0])
        if friction is not None:
            c.changeDynamics(body, -1, lateralFriction=float(friction))
        if contact is not None:
            stiffness, damping = contact
            if not (stiffness > 0 and damping >= 0):
                raise ValueError(f"fixture {name!r}: contact stiffness must be > 0 and damping >= 0, "
                                 f"got {contact}")
            c.changeDynamics(body, -1, contactStiffness=float(stiffness), contactDamping=float(damping))
        self.fixtures[name] = body
        return body

    def add_marker(self, center: Sequence[float], half_extents: Sequence[float],
                   rgba: Sequence[float] = (0.2, 0.6, 0.9, 1.0)) -> int:
        """A box to look at only (no collision), e.g. an area marked on the table."""
        c = self.world.client
        visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba))
        return c.createMultiBody(0.0, -1, visual, list(center))

    # --- the arm's home ----------------------------------------------------------------
    @property
    def home_joint_positions(self) -> np.ndarray:
        home = self.scene.home_joints
        return np.array(kinematics.Q_READY if home is None else home, dtype=float)

    @property
    def home_pose(self) -> Pose:
        """The TCP at the home posture."""
        tcp = kinematics.tcp_transform(self.home_joint_positions)
        return Pose(tcp[:3, 3], matrix_to_quat(tcp[:3, :3]))

    # --- grasps ------------------------------------------------------------------------
    def grasp_pose(self, bottom: Pose, spec: ObjectSpec, yaw: float | None = None) -> Pose:
        """The top-down TCP pose that grasps ``spec`` standing with its bottom centre at
        ``bottom``: ``grasp_depth`` below its top, fingers across its ``grasp_width``."""
        if yaw is None:
            yaw = _yaw(bottom.orientation)
        depth = min(self.layout.grasp_depth, spec.height / 2)
        position = bottom.position + np.array([0.0, 0.0, spec.height - depth])
        return Pose(position, top_down_quat(yaw))

    def carried_hang(self) -> float:
        """How far below the TCP the tallest of the scene's objects hangs when grasped
        (0 without objects)."""
        depth = self.layout.grasp_depth
        return max((s.height - min(depth, s.height / 2) for s in self.specs), default=0.0)

    # --- objects -----------------------------------------------------------------------
    def spawn_object(self, spec: ObjectSpec, bottom: Pose) -> int:
        """Create ``spec`` standing with its bottom centre at ``bottom``. Returns its
        body id."""
        c = self.world.client
        x, y, z = spec.size
        if spec.shape == "box":
            half = [x / 2, y / 2, z / 2]
            shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
            visual = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=list(spec.rgba))
        else:
            shape = c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=x / 2, height=z)
            visual = c.createVisualShape(pybullet.GEOM_CYLINDER, radius=x / 2, length=z,
                                         rgbaColor=list(spec.rgba))
        rot = quat_to_matrix(bottom.orientation)
        center = bottom.position + rot @ np.array([0.0, 0.0, z / 2])
        body = c.createMultiBody(spec.mass, shape, visual, center.tolist(), bottom.orientation.tolist())
        c.changeDynamics(body, -1, lateralFriction=spec.friction,
                         spinningFriction=spec.spinning_friction,
                         rollingFriction=spec.rolling_friction, restitution=spec.restitution,
                         # pybullet damps every body's velocity by 4 %/s by default: no air
                         # drag worth the name acts on these objects
                         linearDamping=0.0, angularDamping=0.01,
                         # an object at rest (packed) sleeps until touched: its resting
                         # contacts stop costing solver time
                         activationState=pybullet.ACTIVATION_STATE_ENABLE_SLEEPING)
        self.objects[body] = spec
        return body

    def remove_object(self, body: int) -> None:
        self.objects.pop(body, None)
        self.world.remove_body(body)

    def object_pose(self, body: int) -> Pose:
        """An object's centre pose (ground truth)."""
        pos, orn = self.world.client.getBasePositionAndOrientation(body)
        return Pose(pos, orn)

    def upright(self, body: int, tilt: float = 0.35) -> bool:
        """Whether the object stands (its up axis within ``tilt`` rad of vertical)."""
        m = quat_to_matrix(self.object_pose(body).orientation)
        return bool(m[2, 2] > math.cos(tilt))

    def touches_robot(self, body: int) -> bool:
        """Whether ``body`` touches the arm (e.g. is in its fingers)."""
        return bool(self.world.client.getContactPoints(bodyA=body, bodyB=self.robot_id))


def _yaw(q: np.ndarray) -> float:
    m = quat_to_matrix(q)
    return float(np.arctan2(m[1, 0], m[0, 0]))
