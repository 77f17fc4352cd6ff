"""The kitting cell's scene and its simulated human's hand-overs (``robot/sim`` is the
generic cell; this is what kitting builds in it).

Seen from above (world frame: the robot's base on the table top, x forward, y left)::

        y
        ^    [ box: 3 x 2 slots ]   centre (0.45, +0.30)
        |
  robot +-----------------------> x
        |
        |    [ collection area ]    centre (0.45, -0.30)

- :class:`KittingScene` (a ``SimScene``): the packaging box (one fixture, "box": four
  walls and a floor) with its six slots, the collection area marked on the table, and
  the seed's objects (``SimConfig.objects`` specs drawn from the "objects" stream);
  where an object is grasped and released (``place_pose``), and which object waits to
  be picked (the newest in the collection area).
- :class:`SimKittingWorld`: the task's ``KittingWorld`` in the simulated cell. It wraps
  the generic ``SimulatedHuman`` (pushes, demonstrations, re-entry choices, taking an
  object away) and adds the hand-overs: the human puts the objects into the collection
  area one at a time (each when the area is clear, at a slightly different place and
  angle), tells the robot where they are as a camera would (truth plus a few mm of
  noise), hands a dropped one again and counts what was taken away.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from smach_introspection.robot import Pose, Robot, SeenObject
from smach_introspection.robot.sim.cell import SimCell, SimScene
from smach_introspection.robot.sim.human import ANY, SAME, HumanConfig, ReentryPreference, SimulatedHuman
from smach_introspection.robot.sim.objects import ObjectSpec, generate_specs
from smach_introspection.robot.sim.transforms import quat_to_matrix

from .episode import HandOvers


@dataclass(frozen=True)
class BoxGeometry:
    """The packaging box: an open box of four walls on a floor, resting on the table.
    ``center`` is the centre of its footprint on the table (z = 0)."""

    center: tuple[float, float] = (0.45, 0.30)
    inner_size: tuple[float, float] = (0.28, 0.38)  # m, inside (x, y)
    wall_thickness: float = 0.01
    # The hand is 0.21 m long along the finger axis (world y), so it reaches over a wall or
    # a neighbour: the walls stay below the hand when it places the shortest object
    # (0.06 m: hand 0.094 m up), and the y pitch keeps it clear of a neighbour's side.
    wall_height: float = 0.06  # m, from the table to the walls' top
    floor_thickness: float = 0.01
    slot_pitch: tuple[float, float] = (0.09, 0.20)  # m, slot spacing along x (3) and y (2)

    @property
    def floor_top(self) -> float:
        return self.floor_thickness

    def parts(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, centre, half extents) of the floor and the four walls, in the world."""
        cx, cy = self.center
        ix, iy = self.inner_size[0] / 2, self.inner_size[1] / 2
        t, h, f = self.wall_thickness, self.wall_height, self.floor_thickness
        ox, oy = ix + t, iy + t
        wall_h = (h - f) / 2
        return [
            ("floor", np.array([cx, cy, f / 2]), np.array([ox, oy, f / 2])),
            ("wall_near", np.array([cx - ix - t / 2, cy, f + wall_h]), np.array([t / 2, oy, wall_h])),
            ("wall_far", np.array([cx + ix + t / 2, cy, f + wall_h]), np.array([t / 2, oy, wall_h])),
            ("wall_right", np.array([cx, cy - iy - t / 2, f + wall_h]), np.array([ix, t / 2, wall_h])),
            ("wall_left", np.array([cx, cy + iy + t / 2, f + wall_h]), np.array([ix, t / 2, wall_h])),
        ]

    def slot_positions(self) -> list[np.ndarray]:
        """Six slot centres on the box floor: index = 2 * row + column, rows along x from
        the robot outwards, columns along y from right (-y) to left (+y)."""
        cx, cy = self.center
        px, py = self.slot_pitch
        return [np.array([cx + (row - 1) * px, cy + (col - 0.5) * py, self.floor_top])
                for row in range(3) for col in range(2)]


@dataclass(frozen=True)
class KittingLayout:
    """Where the kitting scene's parts stand on the table (m)."""

    collection_center: tuple[float, float] = (0.45, -0.30)
    collection_size: float = 0.16  # m, the marked square where objects appear
    box: BoxGeometry = BoxGeometry()
    place_clearance: float = 0.005  # m, an object's bottom above the box floor at release


#: the name of the box among the cell's fixtures
BOX = "box"


class KittingScene(SimScene):
    """The box, the collection area and the seed's objects (see the module)."""

    def __init__(self, layout: KittingLayout | None = None) -> None:
        self.layout = layout if layout is not None else KittingLayout()
        self._specs: list[ObjectSpec] = []
        self._cell: SimCell | None = None

    def build(self, cell: SimCell) -> None:
        config = cell.world.config
        self._cell = cell
        self._specs = generate_specs(config.rng("objects"), config.objects)
        lay = self.layout
        # collection area: a thin coloured square, visual only
        cell.add_marker([*lay.collection_center, 0.0005],
                        [lay.collection_size / 2, lay.collection_size / 2, 0.0005])
        # packaging box: one static body, a compound of floor and walls
        cell.add_fixture(BOX, lay.box.parts(), friction=0.6)

    @property
    def cell(self) -> SimCell:
        if self._cell is None:
            raise RuntimeError("the kitting scene is not built yet (SimRobot(config, scene=...) builds it)")
        return self._cell

    @property
    def specs(self) -> Sequence[ObjectSpec]:
        """The seed's object specs, in kitting order."""
        return self._specs

    @property
    def box_id(self) -> int:
        return self.cell.fixtures[BOX]

    @property
    def box_geometry(self) -> BoxGeometry:
        return self.layout.box

    @property
    def collection_pose(self) -> Pose:
        """Where the next object appears: the centre of its bottom face, on the table."""
        return Pose([*self.layout.collection_center, 0.0], [0.0, 0.0, 0.0, 1.0])

    @property
    def slot_poses(self) -> list[Pose]:
        """The six slots: the centre of an object's bottom face when placed, on the box floor."""
        return [Pose(p, [0.0, 0.0, 0.0, 1.0]) for p in self.layout.box.slot_positions()]

    def place_pose(self, slot: int, spec: ObjectSpec) -> Pose:
        """The TCP pose that holds ``spec`` (grasped by ``cell.grasp_pose``) just above
        slot ``slot``'s floor, ready to release."""
        bottom = self.slot_poses[slot]
        lifted = Pose(bottom.position + [0.0, 0.0, self.layout.place_clearance], bottom.orientation)
        return self.cell.grasp_pose(lifted, spec)

    def in_collection_area(self, body: int) -> bool:
        half = self.layout.collection_size / 2 + 0.03
        center = np.asarray(self.layout.collection_center)
        p = self.cell.object_pose(body).position
        return bool(np.all(np.abs(p[:2] - center) < half) and p[2] > -0.05)

    def in_box(self, body: int) -> bool:
        """Whether the object lies over the box's footprint (walls included)."""
        box = self.layout.box
        half = np.array(box.inner_size) / 2 + box.wall_thickness
        p = self.cell.object_pose(body).position
        return bool(np.all(np.abs(p[:2] - np.asarray(box.center)) < half))

    def waiting_object(self) -> int | None:
        """The newest object in the collection area (the one the robot is to pick)."""
        for body in reversed(list(self.cell.objects)):
            if self.in_collection_area(body):
                return body
        return None


@dataclass(frozen=True)
class HandOverConfig:
    """How the human hands over objects (m, rad, s)."""

    placement_jitter: float = 0.02  # uniform ± offset of the object in x and y
    yaw_jitter: float = 0.25  # uniform ± rotation about z
    placement_delay: tuple[float, float] = (0.3, 1.0)  # s after the area is clear
    settle_time: float = 0.3  # s for a placed object to come to rest
    perception_noise: float = 0.002  # m, standard deviation of the reported position
    #: an object the robot dropped on the table (outside the collection area and the
    #: box) is picked up by the human, who hands it again after the others
    return_dropped: bool = True


def kitting_reentry_weights() -> dict[tuple[str, str], dict[str, float]]:
    """Where the kitting human wants the robot to resume after each anomaly."""
    return {
        # the human steps back / the tool is taken away: carry on where it happened
        ("human_collision", ANY): {SAME: 0.8, "home": 0.2},
        ("human_collision_with_object", ANY): {SAME: 0.85, "pre_place": 0.15},
        ("tool_collision", ANY): {SAME: 0.7, "home": 0.3},
        # the object is gone from the hand: fetch it (or the next one) again
        ("object_slip", ANY): {"pre_pick": 0.85, "home": 0.15},
        ("no_object", ANY): {"pre_pick": 0.7, "home": 0.3},
        # after the new motion is taught, run it again
        ("wall_collision", ANY): {SAME: 0.8, "home": 0.2},
        (ANY, ANY): {SAME: 1.0},
    }


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


class SimKittingWorld:
    """The kitting world of a cell built with a :class:`KittingScene`: hands the scene's
    objects to the robot in the seed's order (``n_objects``: only the first few).
    ``human``: the generic simulated human it wraps (default: one with kitting's
    re-entry preferences); ``rng``: the hand-overs' draws (default: the world's "human"
    stream)."""

    def __init__(self, cell: SimCell, human: SimulatedHuman | None = None,
                 config: HandOverConfig | None = None, rng: np.random.Generator | None = None, *,
                 n_objects: int | None = None, human_config: HumanConfig | None = None) -> None:
        if not isinstance(cell.scene, KittingScene):
            raise TypeError(f"the kitting world needs a cell with the kitting scene, got "
                            f"{type(cell.scene).__name__}")
        if n_objects is not None and n_objects < 0:
            raise ValueError(f"n_objects must be >= 0, got {n_objects}")
        self.cell = cell
        self.scene: KittingScene = cell.scene
        self.config = config or HandOverConfig()
        self.human = human if human is not None else SimulatedHuman(
            cell, human_config, reentry=ReentryPreference(kitting_reentry_weights()))
        self.rng = rng if rng is not None else cell.world.config.rng("human")
        self._queue: list[ObjectSpec] = list(self.scene.specs)[:n_objects]
        self._by_name: dict[str, ObjectSpec] = {s.name: s for s in self.scene.specs}
        #: body id of each object the human has put down (and not taken away), by name
        self.placed: dict[str, int] = {}
        #: names of the objects the human took back out of the collection area
        self.taken_back: list[str] = []
        #: names of the objects the robot dropped that the human picked up to hand again
        self.returned: list[str] = []
        #: (due time, name put down or "") of the hand-over under way (``hand_over``)
        self._handing: tuple[float, str] | None = None
        self.human.on_take_away.append(self._taken_away)

    # -- KittingWorld ---------------------------------------------------------------------
    @property
    def home_pose(self) -> Pose:
        return self.cell.home_pose

    @property
    def n_slots(self) -> int:
        return len(self.scene.slot_poses)

    @property
    def specs(self) -> Sequence[ObjectSpec]:
        """Every object of the scene (handed over or not)."""
        return self.scene.specs

    def objects_left(self) -> int:
        return len(self._queue)

    def hand_overs(self) -> HandOvers:
        """How the hand-overs went so far (for the kitting episode)."""
        return HandOvers(len(self.scene.specs), len(self.taken_back), len(self.returned))

    def next_object(self, robot: Robot, timeout: float) -> SeenObject | None:
        if not self._queue:
            return None
        deadline = robot.now() + timeout
        while not self._area_clear():
            if robot.now() > deadline:
                return None
            robot.step()
        self._wait(robot, self._placement_delay())
        name = self._put_down_next()
        self._wait(robot, self.config.settle_time)
        return self._seen(name)

    def hand_over(self, now: float) -> tuple[str, SeenObject | None]:
        """``next_object`` without blocking, for a cell that runs by itself (the sim
        node): call it again and again with the time (s). The first call once the
        collection area is clear sends the human for the next object. Returns ("none",
        None) when none is left, ("waiting", None) until it has been put down and has
        settled, then ("ready", the object) once. The draws are those of
        ``next_object``, in its order."""
        if self._handing is None:
            if not self._queue:
                return "none", None
            if not self._area_clear():
                return "waiting", None
            self._handing = (now + self._placement_delay(), "")
        due, name = self._handing
        if now < due:
            return "waiting", None
        if not name:
            name = self._put_down_next()
            self._handing = (now + self.config.settle_time, name)
            return "waiting", None
        self._handing = None
        if name not in self.placed:   # taken away again before it settled
            return "waiting", None
        return "ready", self._seen(name)

    def _placement_delay(self) -> float:
        low, high = self.config.placement_delay
        return float(self.rng.uniform(low, high))

    def _put_down_next(self) -> str:
        """Put the next object of the queue down in the collection area; its name."""
        spec = self._queue.pop(0)
        jitter = self.config.placement_jitter
        offset = np.array([*self.rng.uniform(-jitter, jitter, 2), 0.0])
        yaw = float(self.rng.uniform(-self.config.yaw_jitter, self.config.yaw_jitter))
        bottom = Pose(self.scene.collection_pose.position + offset, _yaw_quat(yaw))
        self.placed[spec.name] = self.cell.spawn_object(spec, bottom)
        return spec.name

    def _seen(self, name: str) -> SeenObject:
        return SeenObject(name, self.cell.grasp_pose(self.seen_bottom(name), self._by_name[name]))

    def release_pose(self, obj: SeenObject, slot: int) -> Pose:
        return self.scene.place_pose(slot, self._by_name[obj.name])

    def demonstration_poses(self) -> tuple[Pose, Pose]:
        spec = self.scene.specs[0]
        return self.cell.grasp_pose(self.scene.collection_pose, spec), self.scene.place_pose(0, spec)

    # -- perception -----------------------------------------------------------------------
    def seen_bottom(self, name: str) -> Pose:
        """Where a camera would see the object's bottom centre: truth plus noise."""
        spec = self._by_name[name]
        centre = self.cell.object_pose(self.placed[name])
        m = quat_to_matrix(centre.orientation)
        down = m @ np.array([0.0, 0.0, spec.size[2] / 2])
        noise = np.array([*self.rng.normal(0.0, self.config.perception_noise, 2), 0.0])
        yaw = float(np.arctan2(m[1, 0], m[0, 0]))
        return Pose(centre.position - down + noise, _yaw_quat(yaw))

    def locate(self, obj: SeenObject) -> SeenObject | None:
        """Look again for ``obj``: where the camera sees it now if it is still in the
        collection area (it may have fallen back there) and standing, else None: gone,
        in the box, or dropped on the table or tipped over — then, with
        ``return_dropped``, the human picks it up and hands it again after the others (a
        co-worker does not leave it lying there; the top grasp cannot take a tipped one)."""
        body = self.placed.get(obj.name)
        if body is None or body not in self.cell.objects:
            return None
        if not self.scene.in_collection_area(body) or not self.cell.upright(body):
            if self.config.return_dropped and not self.scene.in_box(body) and not self.cell.touches_robot(body):
                self.cell.remove_object(body)
                del self.placed[obj.name]
                self._queue.append(self._by_name[obj.name])
                self.returned.append(obj.name)
            return None
        return self._seen(obj.name)

    def object_in_box(self, obj: SeenObject) -> bool:
        """Whether ``obj`` lies in (or on) the box: released there, or dropped into it."""
        body = self.placed.get(obj.name)
        return body is not None and body in self.cell.objects and self.scene.in_box(body)

    def _area_clear(self) -> bool:
        return not any(self.scene.in_collection_area(body) for body in self.cell.objects)

    @staticmethod
    def _wait(robot: Robot, seconds: float) -> None:
        for _ in range(int(np.ceil(seconds / robot.control_period))):
            robot.step()

    # -- taking an object back --------------------------------------------------------------
    def object_in_area(self) -> str | None:
        """The name of the newest object the human put down that is still in the
        collection area, or None."""
        for name in reversed(list(self.placed)):
            body = self.placed[name]
            if body in self.cell.objects and self.scene.in_collection_area(body):
                return name
        return None

    def take_back(self, name: str | None = None) -> str | None:
        """Take an object (default: the one waiting in the collection area) out of the
        cell. Returns its name, or None if there was none."""
        if name is None:
            name = self.object_in_area()
        if name is None or name not in self.placed:
            return None
        return self.human.take_away(self.placed[name])

    def _taken_away(self, name: str, body: int) -> None:
        """The human took ``body`` away (``no_object``, ``take_back``)."""
        if self.placed.get(name) == body:
            del self.placed[name]
            self.taken_back.append(name)


__all__ = ["BOX", "BoxGeometry", "HandOverConfig", "KittingLayout", "KittingScene", "SimKittingWorld",
           "kitting_reentry_weights"]
