"""Node parameters: one declaration, one set of parsing rules, launch files that agree."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields
from pathlib import Path

import pytest

from smach_introspection.ros.params import (NODE_SETTINGS, RosParams, documented_nodes,
                                            markdown_table, param, parse_value, settings_class,
                                            spec_of, update_tables)

ROOT = Path(__file__).resolve().parents[2]
LAUNCH_FILES = sorted((ROOT / "launch").glob("*.launch")) + sorted((ROOT / "test" / "rostest").glob("*.test"))


@dataclass(frozen=True)
class Example(RosParams):
    flag: bool = param(False, "a switch")
    count: int = param(1, "how many", low=1)
    seed: int | None = param(None, "a seed; empty: none")
    ratio: float = param(0.5, "a probability", low=0.0, high=1.0)
    period: float = param(0.1, "s between checks", low=0.0, low_open=True)
    name: str = param("robot", "a plain name", required=True, plain=True)
    method: str = param("a", "a choice", choices=("a", "b"))
    note: str = param("", "free text")


@pytest.mark.parametrize("given, expected", [
    ({"flag": True}, {"flag": True}), ({"flag": "TRUE"}, {"flag": True}),
    ({"flag": "false"}, {"flag": False}),
    ({"count": "3"}, {"count": 3}), ({"seed": ""}, {"seed": None}), ({"seed": "7"}, {"seed": 7}),
    ({"ratio": 1}, {"ratio": 1.0}), ({"ratio": "0.25"}, {"ratio": 0.25}),
    ({"method": "b"}, {"method": "b"}), ({"note": "x/y"}, {"note": "x/y"}),
])
def test_values_are_converted_by_one_rule(given, expected):
    settings = Example(**given)
    for name, value in expected.items():
        assert getattr(settings, name) == value and type(getattr(settings, name)) is type(value)


@pytest.mark.parametrize("given, message", [
    ({"flag": "yes"}, "~flag must be true or false, got 'yes'"),
    ({"flag": 1}, "~flag must be true or false"),
    ({"count": True}, "~count must be an integer >= 1, got True"),
    ({"count": 0}, "~count must be an integer >= 1"),
    ({"count": 2.0}, "~count must be an integer"),
    ({"seed": "x"}, "~seed must be an integer (or empty: not set)"),
    ({"ratio": 1.5}, "~ratio must be a number in [0, 1]"),
    ({"ratio": float("nan")}, "~ratio must be a number"),
    ({"ratio": False}, "~ratio must be a number"),
    ({"period": 0}, "~period must be a number > 0"),
    ({"name": ""}, "~name must be a plain name (no '/')"),
    ({"name": "a/b"}, "~name must be a plain name (no '/')"),
    ({"method": "c"}, "~method must be one of a, b"),
    ({"note": 3}, "~note must be a string"),
])
def test_bad_values_are_errors_naming_the_parameter(given, message):
    with pytest.raises(ValueError) as error:
        Example(**given)
    assert message in str(error.value)


def test_from_params_reads_every_field_with_its_default():
    asked = {}

    def get_param(name, default):
        asked[name] = default
        return {"~count": 4}.get(name, default)

    settings = Example.from_params(get_param)
    assert settings.count == 4 and settings.name == "robot"
    assert asked == {"~" + f.name: f.default for f in fields(Example)}


def test_markdown_table_lists_every_parameter():
    table = markdown_table(Example)
    assert table.count("\n") == len(fields(Example)) + 2
    assert "| `~period` | float, > 0 | `0.1` | s between checks |" in table
    assert "| `~method` | str, one of `a`, `b` | `a` | a choice |" in table
    assert "| `~seed` | int or empty | (not set) |" in table


@pytest.mark.parametrize("node_type", sorted(NODE_SETTINGS))
def test_every_node_declares_every_parameter(node_type):
    cls = settings_class(node_type)
    assert issubclass(cls, RosParams)
    for f in fields(cls):
        assert spec_of(f).doc, f"{node_type}: ~{f.name} has no doc"


def _launched_nodes():
    for path in LAUNCH_FILES:
        for node in ET.parse(path).getroot().iter("node"):
            if node.get("pkg") == "smach_introspection":
                yield path, node


def test_launch_files_start_only_nodes_with_declared_parameters():
    unknown = []
    for path, node in _launched_nodes():
        node_type = node.get("type")
        assert node_type in NODE_SETTINGS, f"{path.name}: node type {node_type} is not in NODE_SETTINGS"
        declared = {f.name for f in fields(settings_class(node_type))}
        for p in node.iter("param"):
            if p.get("name") not in declared:
                unknown.append(f"{path.name}: {node_type} has no parameter ~{p.get('name')}")
    assert not unknown, "\n".join(unknown)
    assert sum(1 for _ in _launched_nodes()) >= len(NODE_SETTINGS)


def _as_roslaunch_types(text: str, kind: str | None):
    """A <param value> as roslaunch hands it to the parameter server (its type rules)."""
    if kind == "str":
        return text
    if kind == "int":
        return int(text)
    if kind == "double":
        return float(text)
    if kind == "bool" or text.strip().lower() in ("true", "false"):
        return text.strip().lower() == "true"
    for convert in (int, float):
        try:
            return convert(text)
        except ValueError:
            pass
    return text


def test_launch_argument_defaults_are_valid_parameter_values():
    """Every <param value="$(arg A)"> whose argument has a plain default parses under the
    parameter's declaration, as roslaunch would type it."""
    bad = []
    for path, node in _launched_nodes():
        defaults = {a.get("name"): a.get("default") for a in ET.parse(path).getroot().iter("arg")}
        declared = {f.name: f for f in fields(settings_class(node.get("type")))}
        for p in node.iter("param"):
            match = re.fullmatch(r"\$\(arg (\w+)\)", p.get("value") or "")
            default = defaults.get(match.group(1)) if match else None
            if default is None or "$(" in default or p.get("if") or p.get("unless"):
                continue  # not a plain value, or only set when the argument is given
            try:
                parse_value(declared[p.get("name")], _as_roslaunch_types(default, p.get("type")))
            except ValueError as error:
                bad.append(f"{path.name}: {match.group(1)}:={default!r}: {error}")
    assert not bad, "\n".join(bad)


def test_docs_hold_every_nodes_parameter_table_as_declared():
    text = (ROOT / "docs" / "ros.md").read_text()
    assert sorted(documented_nodes(text)) == sorted(NODE_SETTINGS)
    assert update_tables(text) == text, (
        "docs/ros.md's parameter tables differ from the declarations: run "
        "python -m smach_introspection.ros.params docs/ros.md")
