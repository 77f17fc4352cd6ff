"""Finding a task by name: the tasks this package ships, the ones other packages register
under the ``smach_introspection.tasks`` entry-point group, and ``module:attr`` for any
other (``attr``: a ``TaskPlugin`` instance, or a class or function that makes one with
no arguments).

A package registers its task in its ``pyproject.toml``::

    [project.entry-points."smach_introspection.tasks"]
    drawer = "my_package.drawer_task:DrawerTask"

The names are known without importing a task (or the plug-in contract, which imports
the robot side): the CLI names them in its help.
"""
from __future__ import annotations

import importlib
import logging
from importlib.metadata import entry_points
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .plugin import TaskPlugin

LOG = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "smach_introspection.tasks"
#: the tasks of this package, by name
BUILTIN: dict[str, str] = {
    "assembly": "smach_introspection.tasks.assembly.plugin:AssemblyTask",
    "kitting": "smach_introspection.tasks.kitting.plugin:KittingTask",
    "reach_back": "smach_introspection.tasks.reach_back:ReachBackTask",
}
DEFAULT_TASK = "kitting"


def _registered() -> dict[str, str]:
    """Name -> ``module:attr`` of the entry points (a package's own; the built-in names win)."""
    found = {}
    for point in entry_points(group=ENTRY_POINT_GROUP):
        if point.name in BUILTIN and point.value != BUILTIN[point.name]:
            LOG.warning("task %r of entry point %s is shadowed by the built-in one", point.name, point.value)
            continue
        found[point.name] = point.value
    return found


def task_names() -> list[str]:
    """The tasks known by name, sorted."""
    return sorted({**_registered(), **BUILTIN})


def is_reference(text: str) -> bool:
    """Whether ``text`` has the form ``package.module:attr``."""
    module, sep, attribute = text.partition(":")
    return bool(sep and module and attribute and all(p.isidentifier() for p in module.split("."))
                and all(p.isidentifier() for p in attribute.split(".")))


def check_task_name(text: object) -> str:
    """``text`` if it is a known name or has the form ``module:attr`` (without importing
    it: for checking settings early)."""
    from .plugin import TaskError

    if isinstance(text, str) and (text in BUILTIN or is_reference(text) or text in _registered()):
        return text
    raise TaskError(f"unknown task {text!r}: give one of {', '.join(task_names())} or package.module:attr")


def load_task(text: str | TaskPlugin) -> TaskPlugin:
    """The task named ``text`` (a registered name or ``module:attr``)."""
    from .plugin import TaskError, TaskPlugin

    if isinstance(text, TaskPlugin):
        return text
    reference = BUILTIN.get(text) or _registered().get(text) or check_task_name(text)
    module_name, _, attribute = reference.partition(":")
    try:
        target: object = importlib.import_module(module_name)
        for part in attribute.split("."):
            target = getattr(target, part)
    except ImportError as error:
        raise TaskError(f"task {text!r}: cannot import {module_name} ({error})") from error
    except AttributeError as error:
        raise TaskError(f"task {text!r}: {module_name} has no {attribute} ({error})") from error
    if isinstance(target, type) or (callable(target) and not isinstance(target, TaskPlugin)):
        try:
            target = target()
        except TypeError as error:
            raise TaskError(f"task {text!r}: {reference} must make a task with no arguments ({error})") from error
    if not isinstance(target, TaskPlugin):
        raise TaskError(f"task {text!r}: {reference} is a {type(target).__name__}, not a TaskPlugin")
    if not target.name or not target.skills:
        raise TaskError(f"task {text!r}: {reference} has no name or no skills")
    return target


__all__ = ["BUILTIN", "DEFAULT_TASK", "ENTRY_POINT_GROUP", "check_task_name", "is_reference",
           "load_task", "task_names"]
