"""The simulated human as the recovery manager's teacher (``recovery.manager.Teacher``):
it says which behaviour to re-enter after an anomaly and guides the arm over the task's
persistent obstacle, if one stands, when asked for a demonstration."""
from __future__ import annotations

from typing import Any

import numpy as np

from smach_introspection.robot.interface import Pose

from .demonstration import demo_arrays
from .human import SimulatedHuman


class SimulatedTeacher:
    """``human``: the cell's simulated human; ``injector``: the anomaly injector, whose
    obstacle (if any) the demonstrations go over."""

    def __init__(self, human: SimulatedHuman, injector: Any = None) -> None:
        self.human = human
        self.injector = injector

    def choose_reentry(self, label: str, behaviour: str, candidates: list[str]) -> str:
        return self.human.choose_reentry(label, behaviour, list(candidates))

    def demonstrate(self, behaviour: str, label: str, start: Pose,
                    goal: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        avoid = getattr(self.injector, "obstacle", None)
        return demo_arrays(self.human.demonstrate(start, goal, avoid=avoid))
