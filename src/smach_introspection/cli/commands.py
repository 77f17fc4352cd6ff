"""The registry of subcommands: each subcommand module registers its functions with
``@subcommand``; ``build_parser`` (``cli/__init__.py``) turns the registry into argparse
subparsers, in registration order."""
import argparse
import logging
import sys
from dataclasses import dataclass
from typing import Callable

PROG = "smach-introspection"
LOG = logging.getLogger("smach_introspection.cli")


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    run: Callable[[argparse.Namespace], int | None]
    args: tuple  # of (flags, kwargs) for ArgumentParser.add_argument
    description: str | None = None  # longer text for the subcommand's --help


COMMANDS: dict[str, Command] = {}  # name -> Command, in registration order (= order in --help)


def arg(*flags, **kwargs):
    """Describe one argument of a subcommand, as for ``add_argument``."""
    return flags, kwargs


def subcommand(name, help, *args, description=None):
    """Register the decorated function as subcommand ``name``."""
    def register(run):
        if name in COMMANDS:
            raise ValueError("subcommand %r registered twice" % name)
        COMMANDS[name] = Command(name, help, run, args, description)
        return run
    return register


TASK_HELP = ("the task: a registered name (%s) or package.module:attr of a TaskPlugin "
             "(default: %s)")


def task_arg(prefix="", default="", suffix=""):
    """The ``--task`` option of every command that runs a task (``prefix``, ``suffix``:
    of its help; ``default``: the registry's default task unless given, None for none)."""
    from smach_introspection.tasks.registry import DEFAULT_TASK, task_names

    default = DEFAULT_TASK if default == "" else default
    return arg("--task", default=default, metavar="NAME",
               help=prefix + TASK_HELP % (", ".join(task_names()), DEFAULT_TASK) + suffix)


def load_task_or_exit(name, prog):
    """The task ``name``, or None after printing why it cannot be loaded."""
    from smach_introspection.tasks.plugin import TaskError
    from smach_introspection.tasks.registry import load_task

    try:
        return load_task(name)
    except TaskError as error:
        print("%s: %s" % (prog, error), file=sys.stderr)
        return None
