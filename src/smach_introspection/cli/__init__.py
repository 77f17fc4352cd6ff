"""The ``smach-introspection`` command: one entry point, many subcommands.

Adding a subcommand is one decorated function in one of the subcommand modules of
this package (``general``, ``models``, ``learning``, ``experiment``; the order they are
imported in below is the order of ``--help``)::

    @subcommand("graph", "render a task graph",
                arg("task", help="task config (YAML)"),
                arg("--format", choices=["dot", "svg"], default="dot"))
    def _graph(args):
        from smach_introspection.recovery.graph import render  # heavy imports here
        render(args.task, args.format)
        return 0

Import heavy modules (numpy, rospy, pybullet) inside the function, not at the top
of a module, so that ``--help`` and the other subcommands stay fast and work
without ROS. A subcommand returns an exit code (``None`` means 0).
"""

import argparse
import logging
import sys

from smach_introspection import __version__

from . import general, models, learning, experiment  # noqa: F401  (register, in --help order)
from .commands import COMMANDS, LOG, PROG, Command, arg, subcommand

__all__ = ["COMMANDS", "PROG", "Command", "arg", "build_parser", "main", "setup_logging",
           "subcommand"]


def build_parser():
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Introspective hierarchical state machines for robot skills.")
    parser.add_argument("--version", action="version", version="%(prog)s " + __version__)
    parser.add_argument(
        "--log-level", default="WARNING", type=str.upper,
        choices=["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"],
        help="logging threshold (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for cmd in COMMANDS.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.description or cmd.help,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        for flags, kwargs in cmd.args:
            p.add_argument(*flags, **kwargs)
        p.set_defaults(_run=cmd.run)
    return parser


def setup_logging(level):
    logging.basicConfig(
        level=getattr(logging, level),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr)


def main(argv=None):
    """Entry point of the console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.log_level)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    LOG.debug("running %s with %s", args.command, vars(args))
    try:
        return args._run(args) or 0
    except KeyboardInterrupt:
        return 130
