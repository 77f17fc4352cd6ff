"""The task the task runner (ros/task_runner_node.py) runs: ``~task`` names a task
plug-in (``tasks/plugin.py``) by a registered name (``tasks/registry.py``: ``kitting``,
``reach_back``, or one a package registers) or as ``package.module:attr``.

From the plug-in the runner gets the skills' DMPs (``task.load_skills(~skills)``), the
world (``task.ros_world_factory``, a ``module:attr`` imported here and called as
``factory(~world_ns, ~ready_timeout)``; None: the task needs no world), the machine on
the runner's arm (``task.build``) and the episode (``task.episode(world, robot)``: how a
run starts, the re-entry hook, what "completed" means; the in-process recovery runs use
the same one). ``robot`` is the task's arm: the ``SampleTap`` around the ROS robot
client, so the monitors see what the skills step.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import smach_introspection.core as smach
from smach_introspection.dmp import CartesianDMP
from smach_introspection.tasks.episode import Episode
from smach_introspection.tasks.graph_file import GraphFileError, TaskGraphSpec, build_from_graph
from smach_introspection.tasks.plugin import TaskError, TaskPlugin


@dataclass
class LiveTask:
    """What the runner runs: the ``task`` plug-in, its ``machine`` on the runner's arm,
    its ``episode``, its ``world`` (None: it has none), the pose it starts from for the
    log (``home``, the world's ``home_pose`` if it has one) and ``close()``, called when
    the runner shuts down (the world's ``close``, if it has one)."""

    task: TaskPlugin
    machine: smach.StateMachine
    episode: Episode
    world: Any = None
    home: Any = None
    close: Callable[[], None] | None = None


def load_live_skills(task: TaskPlugin, folder: str) -> dict[str, CartesianDMP]:
    """The task's skills from ``folder`` (``~skills``); an error names the parameter."""
    try:
        return task.load_skills(folder)
    except ValueError as error:
        raise ValueError(f"~skills: {error}") from error


def load_live_graph(path: str) -> TaskGraphSpec | None:
    """The graph file ``~graph`` names, checked as the node starts (None: none given)."""
    if not path:
        return None
    try:
        return TaskGraphSpec.from_yaml(path)
    except GraphFileError as error:
        raise ValueError(f"~graph: {error}") from error


def world_factory(task: TaskPlugin) -> Callable[[str, float], Any] | None:
    """The callable ``task.ros_world_factory`` names (None: the task needs no world)."""
    reference = task.ros_world_factory
    if reference is None:
        return None
    module_name, sep, attribute = reference.partition(":")
    if not (sep and module_name and attribute):
        raise TaskError(f"task {task.name!r}: ros_world_factory must be module:attr, got {reference!r}")
    try:
        target: Any = importlib.import_module(module_name)
        for part in attribute.split("."):
            target = getattr(target, part)
    except (ImportError, AttributeError) as error:
        raise TaskError(f"task {task.name!r}: cannot load its ros_world_factory {reference} "
                        f"({error})") from error
    if not callable(target):
        raise TaskError(f"task {task.name!r}: ros_world_factory {reference} is not callable")
    return target


def build_live_task(task: TaskPlugin, robot: Any, skills: Mapping[str, CartesianDMP],
                    world_ns: str, timeout: float, graph: TaskGraphSpec | None = None) -> LiveTask:
    """``task`` on ``robot`` with ``skills``, its world made under ``world_ns`` (ready
    within ``timeout`` s); its state machine from ``graph`` if given, else its own."""
    factory = world_factory(task)
    world = None if factory is None else factory(world_ns, timeout)
    machine = (task.build(robot, world, skills) if graph is None
               else build_from_graph(graph, task, robot, world, skills))
    return LiveTask(task, machine, task.episode(world, robot), world,
                    home=getattr(world, "home_pose", None), close=getattr(world, "close", None))


__all__ = ["LiveTask", "build_live_task", "load_live_graph", "load_live_skills", "world_factory"]
