"""Node parameters declared once, parsed one way, and the life cycle every node shares.

A node's settings are a frozen dataclass whose fields are declared with :func:`param`:
name (the field), type (its annotation), default, range and a one-line doc. From that
one declaration ``from_params()`` reads ``~<name>`` from the parameter server, every
value is checked and converted by the same rules (below), the launch files are checked
against it and ``docs/ros.md``'s parameter tables are written from it
(:func:`markdown_table`).

The rules, for every node:

- ``bool``: ``true``/``false``, or the strings ``"true"``/``"false"`` (any case), which is
  what a ``<param value="$(arg x)" type="str">`` or a ``rosparam set`` of text gives.
- ``int``: an integer, or a string of one; never a bool or a float.
- ``float``: a number or a string of one, finite; never a bool.
- ``str``: a string. ``required``: not empty. ``plain``: no ``/`` in it.
- ``int | None`` / ``float | None``: also ``None`` or ``""`` (meaning "not set").
- ``low``/``high`` bound numbers (``low_open``/``high_open`` exclude the bound);
  ``choices`` lists the values a string may take.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import MISSING, Field, dataclass, field, fields
from typing import Any, Callable

import rospy

_SPEC = "smach_introspection.param"


@dataclass(frozen=True)
class ParamSpec:
    """What a parameter may be, and the line of documentation that says it."""

    doc: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    required: bool = False
    plain: bool = False
    #: the phrase after "must" in an error, when the default one would say less
    expect: str = ""


def param(default: Any, doc: str, **spec: Any) -> Any:
    """A settings field with its declaration (see :class:`ParamSpec` for ``spec``)."""
    return field(default=default, metadata={_SPEC: ParamSpec(doc, **spec)})


def spec_of(f: Field) -> ParamSpec:
    spec = f.metadata.get(_SPEC)
    if spec is None:
        raise TypeError(f"settings field {f.name!r} is not declared with param()")
    return spec


def _kind(f: Field) -> tuple[str, bool]:
    """(base type name, whether None is allowed) from the field's annotation."""
    annotation = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    parts = [p.strip() for p in annotation.split("|")]
    optional = "None" in parts
    base = [p for p in parts if p != "None"]
    if len(base) != 1 or base[0] not in ("bool", "int", "float", "str"):
        raise TypeError(f"settings field {f.name!r}: type {annotation!r} is not bool, int, float "
                        f"or str (optionally | None)")
    return base[0], optional


def _range_text(spec: ParamSpec) -> str:
    if spec.low is not None and spec.high is not None:
        left = "(" if spec.low_open else "["
        right = ")" if spec.high_open else "]"
        return f" in {left}{spec.low:g}, {spec.high:g}{right}"
    if spec.low is not None:
        return f" {'>' if spec.low_open else '>='} {spec.low:g}"
    if spec.high is not None:
        return f" {'<' if spec.high_open else '<='} {spec.high:g}"
    return ""


def _expectation(kind: str, optional: bool, spec: ParamSpec) -> str:
    if spec.expect:
        return spec.expect
    if kind == "bool":
        text = "be true or false"
    elif kind == "int":
        text = "be an integer" + _range_text(spec)
    elif kind == "float":
        text = "be a number" + _range_text(spec)
    elif spec.choices is not None:
        text = "be one of " + ", ".join(spec.choices)
    elif spec.plain:
        text = "be a plain name (no '/')"
    elif spec.required:
        text = "be a non-empty string"
    else:
        text = "be a string"
    return text + (" (or empty: not set)" if optional else "")


def _in_range(value: float, spec: ParamSpec) -> bool:
    if spec.low is not None and (value < spec.low or (spec.low_open and value == spec.low)):
        return False
    return not (spec.high is not None and (value > spec.high or (spec.high_open and value == spec.high)))


def parse_value(f: Field, value: Any) -> Any:
    """``value`` for field ``f``, converted by the module's rules; ValueError naming
    ``~<name>``, what it must be and what it got."""
    kind, optional = _kind(f)
    spec = spec_of(f)
    if optional and (value is None or value == ""):
        return None
    bad = ValueError(f"~{f.name} must {_expectation(kind, optional, spec)}, got {value!r}")
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in ("true", "false"):
            return value.strip().lower() == "true"
        raise bad
    if kind == "str":
        if not isinstance(value, str) or (spec.required and not value) \
                or (spec.plain and "/" in value) \
                or (spec.choices is not None and value not in spec.choices):
            raise bad
        return value
    if isinstance(value, bool):
        raise bad
    if kind == "int":
        if isinstance(value, str):
            try:
                value = int(value.strip())
            except ValueError:
                raise bad from None
        if not isinstance(value, int) or not _in_range(value, spec):
            raise bad
        return value
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            raise bad from None
    if not isinstance(value, (int, float)) or not math.isfinite(value) or not _in_range(value, spec):
        raise bad
    return float(value)


class RosParams:
    """Mixin for a frozen settings dataclass whose fields are declared with
    :func:`param`: every field is parsed in ``__post_init__`` (a subclass that checks
    more calls ``super().__post_init__()`` first), and ``from_params()`` reads
    ``~<field>`` for every field, with the field's default."""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            object.__setattr__(self, f.name, parse_value(f, getattr(self, f.name)))

    @classmethod
    def from_params(cls, get_param: Callable[[str, Any], Any] = rospy.get_param,
                    namespace: str = "~"):
        return cls(**{f.name: get_param(namespace + f.name, _default(f)) for f in fields(cls)})


def _default(f: Field) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    raise TypeError(f"settings field {f.name!r} has no default")


def _default_text(f: Field) -> str:
    value = _default(f)
    if spec_of(f).required and value == "":
        return "(required)"
    if value is None or value == "":
        return "(not set)"
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"


def markdown_table(settings_cls: type) -> str:
    """The parameters of ``settings_cls`` as a Markdown table (name, type, default, doc)."""
    rows = ["| parameter | type | default | meaning |", "|---|---|---|---|"]
    for f in fields(settings_cls):
        kind, optional = _kind(f)
        spec = spec_of(f)
        extra = _range_text(spec).strip() if kind in ("int", "float") else ""
        if spec.choices:
            extra = "one of " + ", ".join(f"`{c}`" for c in spec.choices)
        kind_text = kind + (" or empty" if optional else "") + (f", {extra}" if extra else "")
        doc = spec.doc.replace("|", "\\|")
        rows.append(f"| `~{f.name}` | {kind_text} | {_default_text(f)} | {doc} |")
    return "\n".join(rows) + "\n"


#: Each node script (a launch file's ``type=``) and the settings class it reads.
NODE_SETTINGS: dict[str, str] = {
    "diagnosis_node.py": "smach_introspection.ros.diagnosis_node:DiagnosisSettings",
    "example_task.py": "smach_introspection.ros.example_node:ExampleNodeSettings",
    "introspection_node.py": "smach_introspection.ros.introspection_node:IntrospectionNodeSettings",
    "multimodal_node.py": "smach_introspection.ros.multimodal_node:MultimodalSettings",
    "redis_node.py": "smach_introspection.ros.redis_node:RedisNodeSettings",
    "sim_node.py": "smach_introspection.ros.sim_settings:SimNodeSettings",
    "task_runner_node.py": "smach_introspection.ros.task_runner_node:TaskRunnerSettings",
    "viewer_node.py": "smach_introspection.ros.viewer_node:ViewerNodeSettings",
}


_TABLE = re.compile(r"(<!-- params: (?P<node>[\w.]+) -->\n)(?P<table>.*?)(<!-- /params -->)", re.S)


def update_tables(text: str) -> str:
    """``text`` (Markdown) with every block between ``<!-- params: NODE_TYPE -->`` and
    ``<!-- /params -->`` replaced by that node's :func:`markdown_table`."""
    return _TABLE.sub(lambda m: m.group(1) + markdown_table(settings_class(m.group("node")))
                      + m.group(4), text)


def documented_nodes(text: str) -> list[str]:
    """The node types whose parameter tables ``text`` holds."""
    return [m.group("node") for m in _TABLE.finditer(text)]


def settings_class(node_type: str) -> type:
    """The settings class of the node script ``node_type`` (see ``NODE_SETTINGS``)."""
    import importlib

    module, _, name = NODE_SETTINGS[node_type].partition(":")
    return getattr(importlib.import_module(module), name)


def run_node(name: str, settings_cls: type, node_cls: Callable[[Any], Any],
             started: Callable[[Any, Any], str], stopped: Callable[[Any], str] | None = None,
             spin: Callable[[Any], Any] | None = None, log_level: int | None = None) -> int:
    """Start ROS node ``name`` (library logs routed to rosout, at ``log_level`` if
    given), build ``node_cls`` from ``settings_cls.from_params()``, log
    ``started(node, settings)``, run ``spin(node)`` (default ``rospy.spin``) and, on the
    way out, log ``stopped(node)`` and close the node.

    Bad parameters or a resource that cannot be had: a fatal log naming the node, exit
    2. ``spin`` failing with ValueError, RuntimeError or a ROSException: a fatal log,
    exit 1. Otherwise the exit code is what ``spin`` returns (None: 0)."""
    from smach_introspection.ros.rosout import route_library_logs

    rospy.init_node(name)
    if log_level is None:
        route_library_logs()
    else:
        route_library_logs(log_level)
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
        code = (spin or (lambda _: rospy.spin()))(node)
    except (ValueError, RuntimeError, rospy.ROSException) as error:
        rospy.logfatal(f"{name}: {error}")
        return 1
    finally:
        if stopped is not None:
            rospy.loginfo(f"{name}: {stopped(node)}")
        node.close()
    return int(code or 0)


def main(argv: list[str] | None = None) -> int:
    """``python -m smach_introspection.ros.params docs/ros.md``: rewrite the file's
    parameter tables from the declarations."""
    from pathlib import Path

    from smach_introspection.storage import atomic_write

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m smach_introspection.ros.params MARKDOWN_FILE", file=sys.stderr)
        return 2
    path = Path(args[0])
    text = path.read_text()
    updated = update_tables(text)
    if updated != text:
        atomic_write(path, updated)
    print(f"{path}: parameter tables of {', '.join(documented_nodes(text)) or 'no node'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
