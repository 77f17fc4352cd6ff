"""The tasks the task runner (ros/task_runner_node.py) can run, and the contract for
your own: ``~task`` is ``reach_back``, ``kitting`` or ``package.module:factory``, a
function ``factory(robot, settings) -> LiveTask``. ``robot`` is the task's arm (the
``SampleTap`` around the ROS robot client: give it to every skill state, so the
monitors see what the skills step); ``settings`` the runner's
:class:`~smach_introspection.ros.task_runner_node.TaskRunnerSettings` (a task's own
parameters it reads itself, e.g. ``rospy.get_param("~my_option")``).

``LiveTask`` is the machine plus what recovery needs to know about it (the re-entry
hook and its keys and targets, the states that begin an episode) and two optional hooks
the runner calls around each run.
"""
from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import smach_introspection.core as smach

BUILTIN = ("reach_back", "kitting")


@dataclass
class LiveTask:
    """``machine``: the task; ``reentry``, ``reentry_keys``, ``reentry_targets``: as
    ``RecoveryManager`` takes them; ``episode_start``: as ``RecoveryConfig`` does;
    ``before_run()``: called before each run (after the cell's reset), e.g. to start
    the userdata afresh; ``after_run(outcome)``: fields added to the run's outcome."""

    machine: smach.StateMachine
    home: Any = None
    reentry: Callable[[Any, str], str] | None = None
    reentry_keys: tuple[str, ...] = ()
    reentry_targets: Mapping[str, str | None] = field(default_factory=dict)
    episode_start: tuple[str, ...] = ()
    before_run: Callable[[], None] | None = None
    after_run: Callable[[str], dict[str, Any]] | None = None
    close: Callable[[], None] | None = None


def check_task_name(name: object) -> None:
    """A built-in task or ``module:function`` (imported only when the runner starts)."""
    if not isinstance(name, str) or not (name in BUILTIN or _is_entry(name)):
        raise ValueError(f"~task must be one of {BUILTIN} or package.module:factory, got {name!r}")


def _is_entry(name: str) -> bool:
    module, sep, attribute = name.partition(":")
    return bool(sep and module and attribute and all(p.isidentifier() for p in module.split("."))
                and attribute.isidentifier())


def build_live_task(name: str, robot: Any, settings: Any) -> LiveTask:
    """The task ``name`` on ``robot``."""
    check_task_name(name)
    if name == "reach_back":
        return reach_back(robot, settings)
    if name == "kitting":
        return kitting(robot, settings)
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
    """tasks/kitting.py with the skills' DMPs from ``~skills`` and the cell behind the
    world services under ``~world_ns``. Each run starts with nothing placed; its
    outcome says what was placed and whether the run completed (succeeded, with every
    object the human left in the box)."""
    from smach_introspection.ros.kitting_world import RosKittingWorld
    from smach_introspection.tasks.kitting import (
        REENTRY_KEYS,
        REENTRY_TARGETS,
        build_kitting_task,
        kitting_reentry,
        load_kitting_skills,
    )

    skills = load_kitting_skills(Path(settings.skills))
    world = RosKittingWorld(settings.world_ns)
    world.wait_ready(settings.ready_timeout)
    machine = build_kitting_task(robot, world, skills)

    def before_run() -> None:
        world.refresh()
        ud = machine.userdata
        ud.placed, ud.object, ud.slot, ud.counted = 0, None, 0, None

    def after_run(outcome: str) -> dict[str, Any]:
        info = world.refresh()
        placed = int(machine.userdata.placed)
        return {"placed": placed, "objects": int(info.objects_total), "taken_back": int(info.taken_back),
                "returned": int(info.returned),
                "completed": outcome == "succeeded" and placed + info.taken_back >= info.objects_total}

    return LiveTask(machine, home=world.home_pose, reentry=kitting_reentry(world, robot),
                    reentry_keys=REENTRY_KEYS, reentry_targets=REENTRY_TARGETS,
                    episode_start=("NEXT_OBJECT",), before_run=before_run, after_run=after_run,
                    close=world.close)


__all__ = ["BUILTIN", "LiveTask", "build_live_task", "check_task_name", "kitting", "reach_back"]
