"""Subcommands about the package and its state machines: ``version``, ``graph``."""
import importlib.util
import platform
import sys

from smach_introspection import __version__

from .commands import PROG, arg, subcommand


@subcommand("version", "print version information (package, Python, ROS)")
def _version(args):
    print("%s %s" % (PROG, __version__))
    print("python %s (%s)" % (platform.python_version(), sys.executable))
    # find_spec locates rospy without importing it (importing takes ~0.3 s).
    spec = importlib.util.find_spec("rospy")
    print("rospy %s" % (spec.origin if spec else "not found (see README: make setup)"))
    return 0


@subcommand("graph", "print the DOT graph of a state machine",
            arg("task", metavar="MODULE:ATTR",
                help="a container, or a function returning one, e.g. "
                     "smach_introspection.tasks.example:build_example_task"),
            arg("--name", help="graph name (default: ATTR)"),
            arg("--output", "-o", help="write to this file instead of standard output"),
            arg("--no-check", action="store_true",
                help="draw even if the machine fails its consistency checks"))
def _graph(args):
    from smach_introspection.core import SmachError
    from smach_introspection.core.introspection import to_dot
    from smach_introspection.core.loading import load_container

    try:
        task = load_container(args.task)
        if not args.no_check:
            task.check_consistency()
    except (ValueError, SmachError) as error:
        print("%s graph: %s" % (PROG, error), file=sys.stderr)
        return 2
    dot = to_dot(task, name=args.name or args.task.partition(":")[2])
    if args.output:
        from pathlib import Path
        Path(args.output).write_text(dot)
    else:
        sys.stdout.write(dot)
    return 0
