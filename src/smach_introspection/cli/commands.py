"""The registry of subcommands: each subcommand module registers its functions with
``@subcommand``; ``build_parser`` (``cli/__init__.py``) turns the registry into argparse
subparsers, in registration order."""
import argparse
import logging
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
