"""The peg-in-hole scene in the generic simulated cell (``robot/sim`` knows no task; this
is what the assembly task builds in it): a square peg standing in a holder it is pulled
out of, and a fixture block with a square hole it is pressed into.

- :class:`AssemblyScene` (a ``SimScene``, built by the cell: ``SimRobot(config,
  scene=AssemblyScene())``): the holder and the fixture (the cell's fixtures "holder",
  "fixture" and "floor", soft static bodies), the seed's peg (an object of the cell,
  named "peg"), where the robot perceives the parts (``poses``) and where they really
  are (the ground truth the anomalies and the episode read).
- :class:`SimAssemblyWorld`: the task's pose world in the simulated cell (``world.py``:
  the task reads it through ``PoseAssemblyWorld``, as it reads the same view over ROS).
  It wraps the generic ``SimulatedHuman`` (pushes, demonstrations, re-entry choices,
  taking the peg away) and adds what the task asks of the cell: where the parts are,
  whether there is a peg to grasp (``view(look=True)``: a peg the robot dropped the
  human puts back into the holder) and how the run went (peg in the hole, taken away,
  put back).

The arm is stiff and position controlled: pressed into rigid parts, its force climbs to
the joints' torque limits within millimetres. So the parts the peg slides against have
soft contact (``SimCell.add_fixture(contact=(stiffness, damping))``, a rubber-lined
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

Measured over seeds 0-2 (``bench/bench_assembly.py``): |F| at the wrist 11-12 N on
average and 25-30 N at its peak while extracting, 10-11 N and 36-42 N while inserting,
about 1 N in free motion.

What varies per seed (``AssemblyScene.build``, from the world's own "assembly" stream):
the peg's width, height, mass and friction, and where the fixture stands (a few mm
around ``fixture_center``); the fixture's hole is made for the seed's peg. The scene
knows where it put the parts (``poses``): that is what the robot perceives before a
run, and an anomaly that moves a part afterwards (a knocked fixture) leaves it as it
was.

World frame: the robot's base, z = 0 the table top, x forward, y left. The peg stands
with its faces along the axes; grasps are top-down with the fingers closing along x
(``AssemblyLayout.grasp_yaw``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import pybullet

from smach_introspection.robot import Pose
from smach_introspection.robot.sim.cell import SimCell, SimScene
from smach_introspection.robot.sim.human import ANY, SAME, HumanConfig, ReentryPreference, SimulatedHuman
from smach_introspection.robot.sim.objects import ObjectSpec
from smach_introspection.robot.sim.transforms import top_down_quat

from ..pose_world import WorldView
from .task import AssemblyPoses
from .world import AssemblyState, assembly_view

#: a static box part: (name, centre, half extents, orientation) in the world
Part = tuple[str, list[float], list[float], list[float]]


#: the names of the scene's parts: the peg among the cell's objects, the rest among its fixtures
PEG, HOLDER, FIXTURE, FLOOR = "peg", "holder", "fixture", "floor"


@dataclass(frozen=True)
class AssemblyLayout:
    """Where the parts stand and how they are made (m, kg, N/m).

    The defaults place the holder and the fixture in front of the robot; the transfer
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

    def draw_peg(self, rng: np.random.Generator) -> ObjectSpec:
        """A peg of the layout's ranges (one draw per quantity: width, height, mass,
        friction), a square box standing with its faces along the axes."""
        width, height = float(rng.uniform(*self.peg_width)), float(rng.uniform(*self.peg_height))
        mass, friction = float(rng.uniform(*self.peg_mass)), float(rng.uniform(*self.peg_friction))
        return ObjectSpec.box(PEG, (width, width, height), mass, friction, rgba=(0.85, 0.6, 0.15, 1.0))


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
    for side, sx, sy in (("+x", 1, 0), ("-x", -1, 0), ("+y", 0, 1), ("-y", 0, -1)):
        offset = middle + 0.5 * thickness / math.cos(theta)
        centre = [cx + sx * offset, cy + sy * offset, z]
        if sx:  # the wall facing x: its top leans out along x (about y)
            orientation = list(pybullet.getQuaternionFromEuler([0.0, sx * theta, 0.0]))
            half = [thickness / 2, along, half_height]
        else:  # facing y: its top leans out along y (about x)
            orientation = list(pybullet.getQuaternionFromEuler([-sy * theta, 0.0, 0.0]))
            half = [along, thickness / 2, half_height]
        parts.append((f"wall{side}", centre, half, orientation))
    return parts




class AssemblyScene(SimScene):
    """The holder, the fixture and the seed's peg in the cell (see the module). Built by
    the cell (``build``); then ``layout``, ``peg_spec``, ``hole_center`` (x, y of the
    hole as built) and ``poses`` (where the robot perceives the parts) are known."""

    def __init__(self, layout: AssemblyLayout | None = None) -> None:
        self.layout = layout if layout is not None else AssemblyLayout()
        self._cell: SimCell | None = None
        self._spec: ObjectSpec | None = None
        self._poses: AssemblyPoses | None = None
        self.hole_center = (0.0, 0.0)
        self._fixture_offset = np.zeros(2)

    def build(self, cell: SimCell) -> None:
        """The seed's peg (from the "assembly" stream: the peg, then the fixture's
        offset), the holder and the fixture with its hole made for that peg, and the
        peg standing in the holder."""
        self._cell = cell
        lay = self.layout
        rng = cell.world.config.rng("assembly")
        self._spec = peg = lay.draw_peg(rng)
        jitter = rng.uniform(-lay.fixture_jitter, lay.fixture_jitter, 2)
        self.hole_center = (lay.fixture_center[0] + float(jitter[0]), lay.fixture_center[1] + float(jitter[1]))
        half = peg.grasp_width / 2
        self._static(cell, HOLDER, tapered_walls(lay.holder_center, half - lay.holder_interference,
                                                 half - lay.holder_interference, lay.holder_depth, 0.0,
                                                 lay.wall_thickness),
                     lay.stiffness, (0.25, 0.3, 0.6, 1.0))
        self._static(cell, FIXTURE, tapered_walls(self.hole_center, half + lay.mouth_clearance,
                                                  half - lay.fit_interference, lay.fixture_top,
                                                  lay.floor_height, lay.wall_thickness),
                     lay.stiffness, (0.55, 0.55, 0.58, 1.0))
        outer = half + lay.mouth_clearance + 2 * lay.wall_thickness
        self._static(cell, FLOOR, [("floor", [*self.hole_center, lay.floor_height / 2],
                                    [outer, outer, lay.floor_height / 2], [0.0, 0.0, 0.0, 1.0])],
                     lay.floor_stiffness, (0.4, 0.4, 0.42, 1.0))
        self.spawn_peg()
        self._poses = self._perceived_poses()

    def _static(self, cell: SimCell, name: str, parts: list[Part], stiffness: float,
                rgba: Sequence[float]) -> int:
        """A soft fixture, critically damped for the peg's mass."""
        return cell.add_fixture(name, [(p[0], np.asarray(p[1]), np.asarray(p[2])) for p in parts], rgba,
                                friction=self.layout.wall_friction, orientations=[p[3] for p in parts],
                                contact=(stiffness, 2.0 * math.sqrt(stiffness * self.peg_spec.mass)))

    def spawn_peg(self) -> int:
        """A peg of the seed standing in the holder (its body). Its friction anchors keep
        the contacts that squeeze it there from creeping (without them the soft walls
        tilt it by a degree or more within seconds)."""
        cell = self.cell
        body = cell.spawn_object(self.peg_spec, Pose([*self.layout.holder_center, 1e-4], [0.0, 0.0, 0.0, 1.0]))
        cell.world.client.changeDynamics(body, -1, frictionAnchor=1)
        return body

    # --- what the cell has ------------------------------------------------------------
    @property
    def cell(self) -> SimCell:
        if self._cell is None:
            raise RuntimeError("the assembly scene is not built yet (SimRobot(config, scene=...) builds it)")
        return self._cell

    @property
    def peg_spec(self) -> ObjectSpec:
        if self._spec is None:
            raise RuntimeError("the assembly scene is not built yet: no peg drawn")
        return self._spec

    @property
    def specs(self) -> Sequence[ObjectSpec]:
        return () if self._spec is None else (self._spec,)

    @property
    def poses(self) -> AssemblyPoses:
        """Where the robot perceives the parts (as built)."""
        if self._poses is None:
            raise RuntimeError("the assembly scene is not built yet: no poses")
        return self._poses

    @property
    def peg_id(self) -> int | None:
        """The peg's body (None: taken away)."""
        return next((b for b, spec in self.cell.objects.items() if spec.name == PEG), None)

    @property
    def holder_id(self) -> int:
        return self.cell.fixtures[HOLDER]

    @property
    def fixture_id(self) -> int:
        return self.cell.fixtures[FIXTURE]

    @property
    def floor_id(self) -> int:
        return self.cell.fixtures[FLOOR]

    def waiting_object(self) -> int | None:
        """The peg while it stands in the holder (``no_object`` takes it away)."""
        return self.peg_id if self.peg_in_holder() else None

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

    # --- ground truth ---------------------------------------------------------------------
    def peg_pose(self) -> Pose | None:
        """The peg's centre pose (None: it was taken away)."""
        body = self.peg_id
        return None if body is None else self.cell.object_pose(body)

    def peg_inserted(self, tolerance: float = 0.003) -> bool:
        """Whether the peg stands in the hole (where the fixture is now), its bottom
        within ``tolerance`` of the floor and upright."""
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

    # --- changes anomalies make -----------------------------------------------------------
    def shift_fixture(self, dx: float, dy: float) -> None:
        """Move the fixture (walls and floor) by (dx, dy) m on the table; the perceived
        poses stay where they were."""
        self._fixture_offset = self._fixture_offset + np.array([dx, dy])
        for body in (self.fixture_id, self.floor_id):
            self.cell.world.move_body(body, [*self._fixture_offset, 0.0])

    @property
    def fixture_offset(self) -> np.ndarray:
        return self._fixture_offset.copy()


def assembly_reentry_weights() -> dict[tuple[str, str], dict[str, float]]:
    """Where the assembly human wants the robot to resume after each anomaly (the
    task's re-entry hook redirects what would lose the peg or has nothing to do)."""
    return {
        # the human steps back / the tool is taken away / the fixture is set right: carry on
        ("human_collision", ANY): {SAME: 0.8, "home": 0.2},
        ("human_collision_with_object", ANY): {SAME: 0.85, "transfer": 0.15},
        ("tool_collision", ANY): {SAME: 0.7, "home": 0.3},
        ("jam", ANY): {"align": 0.7, SAME: 0.3},
        # the peg is gone from the hand or the holder: fetch it again
        ("peg_slip", ANY): {"pre_grasp": 0.85, "home": 0.15},
        ("no_object", ANY): {"pre_grasp": 0.7, "home": 0.3},
        # after the new motion is taught, run it again
        ("cable_across", ANY): {SAME: 0.8, "home": 0.2},
        (ANY, ANY): {SAME: 1.0},
    }


class SimAssemblyWorld:
    """The assembly world of a cell built with an :class:`AssemblyScene`, a pose world
    (``world.py`` names what it offers). ``human``: the generic simulated human it wraps
    (default: one with the assembly re-entry preferences).

    ``returned`` counts the pegs the robot dropped that the human put back into the
    holder; the human's ``taken_away`` names the pegs taken away."""

    def __init__(self, cell: SimCell, human: SimulatedHuman | None = None, *,
                 human_config: HumanConfig | None = None) -> None:
        if not isinstance(cell.scene, AssemblyScene):
            raise TypeError(f"the assembly world needs a cell with the assembly scene, got "
                            f"{type(cell.scene).__name__}")
        self.cell = cell
        self.scene: AssemblyScene = cell.scene
        self.human = human if human is not None else SimulatedHuman(
            cell, human_config, reentry=ReentryPreference(assembly_reentry_weights()))
        self.returned = 0

    # -- PoseWorld -------------------------------------------------------------------------
    @property
    def home_pose(self) -> Pose:
        return self.cell.home_pose

    def view(self, look: bool = False) -> WorldView | None:
        """The perceived poses (as built) and how the run stands; with ``look``, after
        looking for the peg to grasp (``look``): None when there is none."""
        if look and not self.look():
            return None
        scene = self.scene
        return assembly_view(self.home_pose, scene.poses, AssemblyState(
            scene.peg_inserted(), scene.peg_in_holder(), self.taken_away, self.returned))

    def look(self) -> bool:
        """Whether there is a peg to grasp in the holder now. A peg the robot dropped (on
        the table, on the fixture, half in the hole) and does not touch, the human puts
        back into the holder; there is none when it was taken away, is seated in the hole
        or still lies against the robot's fingers."""
        body = self.scene.peg_id
        if body is None:
            return False
        if self.scene.peg_in_holder():
            return True
        if self.scene.peg_inserted() or self.cell.touches_robot(body):
            return False
        self.cell.remove_object(body)
        self.scene.spawn_peg()
        self.returned += 1
        return True

    # -- what the cell knows -----------------------------------------------------------------
    @property
    def poses(self) -> AssemblyPoses:
        """Where the robot perceives the parts (as built)."""
        return self.scene.poses

    @property
    def taken_away(self) -> int:
        return len(self.human.taken_away)


__all__ = ["FIXTURE", "FLOOR", "HOLDER", "PEG", "AssemblyLayout", "AssemblyScene", "SimAssemblyWorld",
           "assembly_reentry_weights", "tapered_walls"]
