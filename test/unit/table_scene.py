"""A tiny scene of the tests' own for the generic simulated cell: a pick spot and a drop
spot on the table, a low block (a fixture) between them, and the seed's objects, one at
a time at the pick spot (``put``). No task's parts in it."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from smach_introspection.robot import Pose
from smach_introspection.robot.sim import SimCell, SimConfig, SimRobot, SimScene
from smach_introspection.robot.sim.objects import ObjectSpec, generate_specs

PICK = (0.45, -0.30)
DROP = (0.45, 0.25)
BLOCK = "block"


class TableScene(SimScene):
    def __init__(self) -> None:
        self._specs: list[ObjectSpec] = []
        self.cell: SimCell | None = None

    def build(self, cell: SimCell) -> None:
        self.cell = cell
        self._specs = generate_specs(cell.world.config.rng("objects"), cell.world.config.objects)
        cell.add_fixture(BLOCK, [("block", np.array([0.30, 0.45, 0.02]), np.array([0.03, 0.03, 0.02]))],
                         friction=0.5)

    @property
    def specs(self) -> Sequence[ObjectSpec]:
        return self._specs

    @property
    def pick_pose(self) -> Pose:
        return Pose([*PICK, 0.0], [0.0, 0.0, 0.0, 1.0])

    def drop_pose(self, spec: ObjectSpec) -> Pose:
        """The TCP pose that holds ``spec`` just above the drop spot."""
        return self.cell.grasp_pose(Pose([*DROP, 0.005], [0.0, 0.0, 0.0, 1.0]), spec)

    def put(self, index: int = 0) -> int:
        """Object ``index`` at the pick spot; its body."""
        return self.cell.spawn_object(self._specs[index], self.pick_pose)

    def waiting_object(self) -> int | None:
        for body in reversed(list(self.cell.objects)):
            p = self.cell.object_pose(body).position
            if np.all(np.abs(p[:2] - np.asarray(PICK)) < 0.1):
                return body
        return None


def table_robot(**config) -> SimRobot:
    """A robot in a cell with the tiny scene (``config``: SimConfig fields)."""
    return SimRobot(SimConfig(**config), scene=TableScene())
