"""Node settings as dataclasses, read field by field from private ROS parameters."""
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
