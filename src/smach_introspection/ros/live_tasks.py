"""The tasks the task runner (ros/task_runner_node.py) can run, and the contract for
your own: ``~task`` is one of :data:`LIVE_TASKS` (``reach_back``, ``kitting``) or
``package.module:factory``, a function ``factory(robot, settings) -> LiveTask``.
``robot`` is the task's arm (the ``SampleTap`` around the ROS robot client: give it to
every skill state, so the monitors see what the skills step); ``settings`` the runner's
:class:`~smach_introspection.ros.task_runner_node.TaskRunnerSettings` (a task's own
parameters it reads itself, e.g. ``rospy.get_param("~my_option")``).

``LiveTask`` is the machine plus its episode (``tasks.episode.Episode``: how a run
starts, the re-entry hook, what "completed" means; the in-process recovery runs use
the same one) and what the runner needs besides (the home pose it logs, a ``close``).
"""
from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import smach_introspection.core as smach
from smach_introspection.tasks.episode import Episode, PlainEpisode


@dataclass
class LiveTask:
    """``machine``: the task; ``episode``: how the runner runs it (``PlainEpisode``:
    completed when it succeeded); ``home``: the pose it starts from, for the log;
    ``close()``: called when the runner shuts down."""

    machine: smach.StateMachine
    episode: Episode = PlainEpisode()
    home: Any = None
    close: Callable[[], None] | None = None


@dataclass(frozen=True)
class BuiltinTask:
    """A task the runner knows by name: its factory and the settings it needs
    (names of ``TaskRunnerSettings`` fields that must not be empty, each with why)."""

    factory: Callable[[Any, Any], LiveTask]
    needs: tuple[tuple[str, str], ...] = ()


def check_task(name: object, settings: Any) -> None:
    """A built-in task with the settings it needs, or ``module:function`` (imported only
    when the runner starts)."""
    if not isinstance(name, str) or not (name in LIVE_TASKS or _is_entry(name)):
        raise ValueError(f"~task must be one of {', '.join(LIVE_TASKS)} or package.module:factory, "
                         f"got {name!r}")
    for field, why in LIVE_TASKS[name].needs if name in LIVE_TASKS else ():
        if not getattr(settings, field):
            raise ValueError(f"~{field} must name {why}")


def _is_entry(name: str) -> bool:
    module, sep, attribute = name.partition(":")
    return bool(sep and module and attribute and all(p.isidentifier() for p in module.split("."))
                and attribute.isidentifier())


def build_live_task(name: str, robot: Any, settings: Any) -> LiveTask:
    """The task ``name`` on ``robot``."""
    check_task(name, settings)
    if name in LIVE_TASKS:
        return LIVE_TASKS[name].factory(robot, settings)
    module_name, _, attribute = name.partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"~task {name!r}: {error}") from error
    task = factory(robot, settings)
    if not isinstance(task, LiveTask):
        raise ValueError(f"~task {name!r} returned a {type(task).__name__}, not a LiveTask")
    return task


def reach_back(robot: Any, settings: Any) -> LiveTask:
    """tasks/reach_back.py: home measured once, at start."""
    from smach_introspection.tasks import reach_back as task

    home = task.measure_home(robot)
    return LiveTask(task.build_task(robot, home), home=home)


def kitting(robot: Any, settings: Any) -> LiveTask:
    """tasks/kitting/task.py with the skills' DMPs from ``~skills`` and the cell behind the
    world services under ``~world_ns``; its episode (tasks/kitting/episode.py) asks the
    world services how the hand-overs went."""
    from smach_introspection.ros.kitting_world import RosKittingWorld
    from smach_introspection.tasks.kitting import build_kitting_task, load_kitting_skills
    from smach_introspection.tasks.kitting.episode import HandOvers, KittingEpisode

    skills = load_kitting_skills(Path(settings.skills))
    world = RosKittingWorld(settings.world_ns)
    world.wait_ready(settings.ready_timeout)
    machine = build_kitting_task(robot, world, skills)

    def hand_overs() -> HandOvers:
        info = world.refresh()
        return HandOvers(int(info.objects_total), int(info.taken_back), int(info.returned))

    return LiveTask(machine, KittingEpisode(world, hand_overs, robot, refresh=world.refresh),
                    home=world.home_pose, close=world.close)


#: the tasks ``~task`` names
LIVE_TASKS: dict[str, BuiltinTask] = {
    "reach_back": BuiltinTask(reach_back),
    "kitting": BuiltinTask(kitting, needs=(
        ("skills", "the directory of the kitting skills' DMPs "
                   "(smach-introspection experiment kitting writes DIR/skills)"),)),
}

__all__ = ["LIVE_TASKS", "BuiltinTask", "LiveTask", "build_live_task", "check_task", "kitting",
           "reach_back"]
