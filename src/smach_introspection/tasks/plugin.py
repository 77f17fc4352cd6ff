"""The task plug-in contract: everything a command needs to know of a task, from one
object (``docs/tasks.md``).

A task is a :class:`TaskPlugin`. Its part that works on any arm:

- ``name``, ``skills`` (the skill names, each with one DMP and one model) and
  ``durations`` (each skill's nominal duration, s);
- :meth:`TaskPlugin.build`: the state machine on a ``Robot``, given the skills' DMPs and
  the task's ``world`` (whatever tells the task where things are: a simulated scene, a
  camera's node);
- :meth:`TaskPlugin.demonstrations`: one scripted demonstration per skill, on the
  world's typical poses, to teach the skills (kinesthetically in simulation);
- :meth:`TaskPlugin.episode`: how a run starts, the re-entry hook, when a run is
  complete (``tasks.episode.Episode``; default: a run is one execution of the machine);
- :meth:`TaskPlugin.nominal_run` (optional, for ``learn-graph``): one nominal run of
  the whole task as a sequence of skills with their paths and gripper actions;
- ``ros_world_factory``: ``module:attr`` of what makes the world when it is reached
  through ROS services (``factory(namespace, timeout)``: the world under ``namespace``,
  ready within ``timeout`` s; None: the task needs no world). The task runner gives the
  world's ``home_pose`` (if it has one) to its log and calls its ``close()`` (if it has
  one) when it shuts down.
  A reference, not an import: the ROS shell imports it, a layer above the tasks.

Its part in simulation is a :class:`SimulatedTask` (:meth:`TaskPlugin.simulation`):
the scene it builds in the simulated cell, which anomalies can happen where, the
persistent obstacle a human teaches the robot past, and the simulated teacher.

Commands name a task by a registered name or ``module:attr`` (``tasks/registry.py``).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.robot import Robot

from .demonstrations import Demonstration, record_demonstration
from .episode import Episode, PlainEpisode


@dataclass(frozen=True)
class AnomalyKinds:
    """Which anomalies a simulated task can have: ``accidental`` labels (drawn at random
    per skill execution, recovered by reverse execution), each with the ``skills`` it may
    start in and its ``windows`` (fractions of the skill's duration it starts within);
    ``persistent``: the label of the obstacle that stays until a taught recovery gets
    past it (None: the task has none; ``skills`` and ``windows`` may name it too, for a
    schedule that places it at random)."""

    accidental: tuple[str, ...]
    skills: Mapping[str, tuple[str, ...]]
    windows: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    persistent: str | None = None

    def __post_init__(self) -> None:
        missing = [label for label in self.accidental if label not in self.skills]
        if missing:
            raise ValueError(f"no skills given for anomaly labels {missing}")
        if self.persistent is not None and self.persistent in self.accidental:
            raise ValueError(f"{self.persistent!r} cannot be both accidental and persistent")

    @property
    def labels(self) -> tuple[str, ...]:
        """Every label, the persistent one last."""
        return self.accidental + ((self.persistent,) if self.persistent else ())


@dataclass(frozen=True)
class SkillStep:
    """One skill of a nominal run (:meth:`TaskPlugin.nominal_run`): the ``skill``, the
    ``path`` the arm follows in it (starting where the previous step ended) and what the
    gripper does at its end (``"close"``, ``"open"`` or None), as a ``SkillState`` does."""

    skill: str
    path: Demonstration
    gripper: Literal["close", "open"] | None = None


class SimulatedTask(Protocol):
    """A task's part in the simulated cell (``robot/sim``), imported only when a command
    simulates (pybullet is heavy)."""

    anomalies: AnomalyKinds
    #: ``module:attr`` of the services the sim node offers for the task's world
    #: (``factory(node, namespace)``, with ``close()``; None: none). A reference, not an
    #: import: the ROS shell imports it, a layer above the tasks.
    ros_world_services: str | None

    def scene(self) -> Any:
        """A fresh ``robot.sim.SimScene`` of the task, for ``SimRobot(config, scene=...)``
        (one per robot: the cell builds it)."""

    def world(self, robot: Any) -> Any:
        """The task's ``world`` on ``robot``, whose cell holds the task's scene."""

    def make(self, seed: int, objects: int | None = None, **sim: Any) -> tuple[Any, Any]:
        """A ``SimRobot`` of ``seed`` in a cell with the task's scene built, and the
        task's ``world`` in it (``objects``: ``SimConfig.objects``, how many the scene
        makes, None: its default; ``sim``: further ``SimConfig`` fields)."""

    def injector(self, robot: Any, world: Any, seed: int, labels: tuple[str, ...] = (),
                 anomaly_rate: float = 0.0, persistent: bool = False,
                 durations: Mapping[str, float] | None = None) -> Any:
        """The ``AnomalyInjector`` of one run: each skill execution draws one of
        ``labels`` with probability ``anomaly_rate`` (accidental ones, or the persistent
        one too where ``anomalies.skills`` gives it skills: then it is placed at random
        and stays); with ``persistent`` the task's obstacle is put in place as the task
        plans it and stays."""

    def teacher(self, world: Any, injector: Any) -> Any:
        """The simulated human as the recovery manager's ``Teacher``."""

    def episode(self, world: Any, robot: Any, durations: Mapping[str, float] | None = None) -> Episode:
        """The task's episode in the simulated world (what completed means there)."""


class TaskPlugin(ABC):
    """Base class of a task (see the module's docstring). Subclass it, set ``name``,
    ``skills`` and ``durations``, and write :meth:`demonstrations` and either
    :meth:`build` or a ``graph`` file with :meth:`skill_state` (and :meth:`make_state`
    for states that are not skills); the rest has defaults."""

    name: str = ""
    skills: tuple[str, ...] = ()
    durations: Mapping[str, float] = {}
    ros_world_factory: str | None = None
    #: a YAML graph of the task's states (``tasks/graph_file.py``) that the default
    #: :meth:`build` builds; None: the task writes ``build`` itself
    graph: str | Path | None = None

    def build(self, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
              durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        """The task's state machine on ``robot`` (``durations``: each skill's, default
        ``self.durations``); by default the graph file ``graph``."""
        if self.graph is None:
            raise TaskError(f"task {self.name!r} has neither a build() nor a graph file")
        return self.build_graph(self.graph, robot, world, dmps, durations)

    def build_graph(self, path: str | Path, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
                    durations: Mapping[str, float] | None = None) -> smach.StateMachine:
        """The state machine of the YAML graph at ``path``, of this task's skill states
        (:meth:`skill_state`) and state classes (:meth:`make_state`)."""
        from .graph_file import TaskGraphSpec, build_from_graph

        return build_from_graph(TaskGraphSpec.from_yaml(path), self, robot, world, dmps, durations)

    def skill_state(self, skill: str, robot: Robot, world: Any, dmps: Mapping[str, CartesianDMP],
                    durations: Mapping[str, float]) -> smach.State:
        """The state that runs ``skill`` (a ``SkillState``), for a graph file."""
        raise TaskError(f"task {self.name!r} cannot be built from a graph file: it has no skill_state()")

    def make_state(self, name: str, robot: Robot, world: Any, params: Mapping[str, Any]) -> smach.State:
        """The task's state class ``name`` built with ``params``, for a graph file."""
        raise TaskError(f"task {self.name!r} has no state class {name!r}")

    @abstractmethod
    def demonstrations(self, world: Any, durations: Mapping[str, float] | None = None
                       ) -> dict[str, Demonstration]:
        """One scripted demonstration per skill."""

    def episode(self, world: Any, robot: Robot | None = None,
                durations: Mapping[str, float] | None = None) -> Episode:
        """How the task is run again and again (default: one execution per run,
        completed when it succeeded)."""
        return PlainEpisode()

    def nominal_run(self, robot: Robot, world: Any, start: Any, duration: Callable[[str], float],
                    objects: int, timeout: float = 20.0) -> Iterator[SkillStep]:
        """One nominal run of the whole task from the pose ``start``, skill after skill
        (``learn-graph`` chains them into one untagged demonstration): a generator, so
        that between two steps the task may ask ``world`` (an object handed over) while
        the arm waits (its ``robot``; ``timeout`` s at most). ``duration(skill)`` is the
        skill's duration in this run, to be called once per step in order (it draws the
        run's tempo); ``objects``: how many objects the run handles, for a task that has
        them."""
        raise TaskError(f"task {self.name!r} has no nominal run of the whole task: learn-graph "
                        f"needs TaskPlugin.nominal_run")

    def simulation(self) -> SimulatedTask:
        """The task's part in the simulated cell."""
        raise TaskError(f"task {self.name!r} has no simulated scene: it runs on a real arm only")

    # --- shared by every task ------------------------------------------------------------
    def timed(self, durations: Mapping[str, float] | None) -> dict[str, float]:
        """``durations`` checked against the skills (None: the nominal ones)."""
        timed = dict(self.durations if durations is None else durations)
        missing = [s for s in self.skills if s not in timed]
        if missing:
            raise ValueError(f"task {self.name!r}: no duration for skills {missing}")
        bad = {s: d for s, d in timed.items() if not d > 0}
        if bad:
            raise ValueError(f"task {self.name!r}: durations must be > 0 s, got {bad}")
        return timed

    def learn_skills(self, robot: Robot, world: Any,
                     durations: Mapping[str, float] | None = None) -> dict[str, CartesianDMP]:
        """Each skill demonstrated on ``robot`` (guided along its scripted path, recording
        what the arm did, as kinesthetic teaching would) and its DMP fitted."""
        skills = {}
        for name, demo in self.demonstrations(world, durations).items():
            shown = record_demonstration(robot, demo)
            skills[name] = CartesianDMP().fit(shown.times, shown.positions, shown.quaternions)
        return skills

    def load_skills(self, folder: str | Path) -> dict[str, CartesianDMP]:
        """The skills' DMPs saved as ``folder/<skill>.json`` (an experiment's
        ``DIR/skills``); a missing or unreadable one is an error naming the file."""
        if not str(folder) or not Path(folder).is_dir():
            raise ValueError(f"no skills directory {str(folder)!r} (smach-introspection experiment "
                             f"--task {self.name} writes DIR/skills)")
        folder = Path(folder)
        skills = {}
        for name in self.skills:
            path = folder / f"{name}.json"
            if not path.is_file():
                raise ValueError(f"no DMP of skill {name!r} of task {self.name!r}: {path} is missing")
            try:
                skills[name] = CartesianDMP.load(path)
            except (OSError, ValueError, KeyError, TypeError) as error:
                raise ValueError(f"{path}: not a DMP ({error})") from error
        return skills

    def __repr__(self) -> str:
        return f"<task {self.name!r}: {', '.join(self.skills)}>"


class TaskError(ValueError):
    """A task that cannot be found or cannot do what a command asks of it."""


__all__ = ["AnomalyKinds", "SimulatedTask", "SkillStep", "TaskError", "TaskPlugin"]
