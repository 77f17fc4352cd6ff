"""Node settings as dataclasses, read field by field from private ROS parameters, and
the life cycle the introspection nodes share (``run_node``)."""
from __future__ import annotations

from dataclasses import MISSING, fields
from typing import Any, Callable

import rospy


def _default(field):
    if field.default is not MISSING:
        return field.default
    if field.default_factory is not MISSING:
        return field.default_factory()
    return field.default


class RosParams:
    """Mixin for a settings dataclass: ``from_params()`` reads ``~<field>`` for every
    field, with the field's default (its own validation runs in ``__post_init__``)."""

    @classmethod
    def from_params(cls, get_param: Callable[[str, Any], Any] = rospy.get_param,
                    namespace: str = "~"):
        return cls(**{f.name: get_param(namespace + f.name, _default(f)) for f in fields(cls)})


def run_node(name: str, settings_cls: type, node_cls: type,
             started: Callable[[Any, Any], str], stopped: Callable[[Any], str] | None = None,
             spin: Callable[[Any], None] | None = None) -> int:
    """Start ROS node ``name`` (library logs routed to rosout), build ``node_cls`` from
    ``settings_cls.from_params()``, log ``started(node, settings)``, spin (``spin(node)``,
    default ``rospy.spin``) and, on the way out, log ``stopped(node)`` and close the node.
    Bad parameters or a resource that cannot be had: a fatal log naming the node, exit 2."""
    from smach_introspection.ros.rosout import route_library_logs

    rospy.init_node(name)
    route_library_logs()
    try:
        settings = settings_cls.from_params()
        node = node_cls(settings)
    except (ValueError, RuntimeError, OSError) as error:
        rospy.logfatal(f"{name}: {error}")
        return 2
    message = started(node, settings)
    if message:
        rospy.loginfo(f"{name}: {message}")
    try:
        (spin or (lambda _: rospy.spin()))(node)
    finally:
        if stopped is not None:
            rospy.loginfo(f"{name}: {stopped(node)}")
        node.close()
    return 0
