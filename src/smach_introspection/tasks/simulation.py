"""A task's part in the simulated cell written once (``tasks/plugin.py``'s
``SimulatedTask``): a task subclasses :class:`SceneSimulation`, gives its scene and its
``AnomalyKinds``, and gets the robot, the injector, the teacher and the episode.

Imported only when a command simulates (it imports the simulator, and pybullet)::

    class DrawerSimulation(SceneSimulation):
        anomalies = AnomalyKinds(accidental=("human_collision",),
                                 skills={"human_collision": ("reach", "pull")})
        def scene(self):
            return DrawerScene()
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from smach_introspection.robot import Pose
from smach_introspection.robot.sim.anomalies import AnomalyInjector, Planned, TaskProfile
from smach_introspection.robot.sim.cell import SimCell, SimScene
from smach_introspection.robot.sim.config import SimConfig
from smach_introspection.robot.sim.effects import Effect
from smach_introspection.robot.sim.human import SimulatedHuman
from smach_introspection.robot.sim.robot import SimRobot
from smach_introspection.robot.sim.teacher import SimulatedTeacher

from .episode import Episode
from .plugin import AnomalyKinds, TaskPlugin


class SceneWorld:
    """The world of a task that needs nothing of its scene but the cell: the home pose
    and the simulated human (who pushes, takes objects away and teaches)."""

    def __init__(self, cell: SimCell, human: SimulatedHuman | None = None) -> None:
        self.cell = cell
        self.human = human if human is not None else SimulatedHuman(cell)

    @property
    def home_pose(self) -> Pose:
        return self.cell.home_pose


class SceneSimulation:
    """A task in the simulated cell (see the module's docstring). Class attributes:

    - ``anomalies``: which labels can happen in which skills (``AnomalyKinds``);
    - ``obstacle_plan``: (skill, s into it) where a run with the persistent obstacle
      puts it in place, in the first execution of that skill in which it can (None: the
      task has no persistent obstacle);
    - ``approach`` / ``closing``: the skills that go to the waiting object and close the
      hand on it (``no_object``);
    - ``obstacle_skills``: the skills where the persistent obstacle is met (no random
      anomaly there while it stands);
    - ``effects``: the task's own labels and their ``Effect`` classes;
    - ``ros_world_services``: ``module:attr`` of what the sim node serves for the task's
      world (``factory(node, namespace)``; None: nothing).

    Override :meth:`scene` (default: the empty table), :meth:`world` (default: a
    :class:`SceneWorld`) and :meth:`profile` (for an effect that needs more numbers)."""

    anomalies: AnomalyKinds = AnomalyKinds(accidental=(), skills={})
    obstacle_plan: tuple[str, float] | None = None
    approach: tuple[str, ...] = ()
    closing: tuple[str, ...] = ()
    obstacle_skills: tuple[str, ...] = ()
    effects: Mapping[str, type[Effect]] = {}
    ros_world_services: str | None = None

    def __init__(self, task: TaskPlugin) -> None:
        self.task = task
        if (self.anomalies.persistent is None) != (self.obstacle_plan is None):
            raise ValueError(f"task {task.name!r}: a persistent anomaly needs an obstacle_plan "
                             f"(skill, time) and an obstacle_plan a persistent anomaly")

    def scene(self) -> SimScene:
        return SimScene()

    def world(self, robot: SimRobot, objects: int | None = None) -> Any:
        return SceneWorld(robot.cell)

    def make(self, seed: int, objects: int | None = None, **sim: Any) -> tuple[SimRobot, Any]:
        config = SimConfig(seed=seed, **({} if objects is None else {"objects": objects}), **sim)
        robot = SimRobot(config, scene=self.scene())
        return robot, self.world(robot)

    def profile(self, durations: Mapping[str, float] | None = None) -> TaskProfile:
        """What the injector must know of the task with ``durations`` (None: nominal)."""
        return TaskProfile(durations=self.task.timed(durations), skills=dict(self.anomalies.skills),
                           windows=dict(self.anomalies.windows), approach=self.approach,
                           closing=self.closing, obstacle_skills=self.obstacle_skills,
                           effects=dict(self.effects))

    def injector(self, robot: SimRobot, world: Any, seed: int, labels: Sequence[str] = (),
                 anomaly_rate: float = 0.0, persistent: bool = False,
                 durations: Mapping[str, float] | None = None) -> AnomalyInjector:
        """Each skill execution draws one of ``labels`` with probability ``anomaly_rate``
        (the run's own stream, ``[seed, 1]``); with ``persistent`` the obstacle is put in
        place at ``obstacle_plan`` (at a skill's start, say: a skill stopped early must
        not take it with it; if it cannot be placed then, the skill's next execution
        tries) and stays."""
        known = self.anomalies.labels
        unknown = [label for label in labels if label not in known]
        if unknown:
            raise ValueError(f"task {self.task.name!r}: random anomalies must be of {list(known)}, "
                             f"got {unknown}")
        if not 0.0 <= anomaly_rate <= 1.0:
            raise ValueError(f"anomaly_rate must be in [0, 1], got {anomaly_rate}")
        if persistent and self.obstacle_plan is None:
            raise ValueError(f"task {self.task.name!r} has no persistent obstacle")
        profile = self.profile(durations)
        plan = []
        if persistent and self.obstacle_plan is not None:
            skill, at = self.obstacle_plan
            plan = [Planned(str(self.anomalies.persistent), skill, at=at)]
        schedule = (profile.schedule(np.random.default_rng([seed, 1]), anomaly_rate, tuple(labels))
                    if labels and anomaly_rate > 0 else None)
        return AnomalyInjector(robot, world.human, plan=plan, schedule=schedule, task=profile)

    def teacher(self, world: Any, injector: Any) -> SimulatedTeacher:
        return SimulatedTeacher(world.human, injector)

    def episode(self, world: Any, robot: Any, durations: Mapping[str, float] | None = None) -> Episode:
        return self.task.episode(world, robot, durations)


__all__ = ["SceneSimulation", "SceneWorld"]
