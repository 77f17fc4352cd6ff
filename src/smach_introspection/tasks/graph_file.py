"""A task's state machine written as a YAML graph instead of Python: its states are the
task's skills and the state classes the task registers, with their transitions.

::

    outcomes: [succeeded, failed, preempted]
    userdata: {parts_done: 0}
    initial: WAIT                    # default: the first state
    states:
      - label: WAIT
        state: wait_for_part         # one of the task's state classes (TaskPlugin.make_state)
        params: {timeout: 20.0}      # given to it
        transitions: {ready: REACH, finished: succeeded, timeout: failed}
      - label: REACH
        skill: reach                 # a skill state of the task (TaskPlugin.skill_state)
        transitions: {succeeded: WAIT, failed: failed, preempted: preempted}

Every name is checked before anything is built (an unknown skill, state class, key,
target or outcome is an error naming the file, the state and what is known). The file
is read with ``yaml.safe_load``: plain data, nothing in it is run.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

import smach_introspection.core as smach

STATE_KEYS = frozenset({"label", "skill", "state", "params", "transitions"})
GRAPH_KEYS = frozenset({"outcomes", "userdata", "initial", "states"})


class GraphFileError(ValueError):
    """A task graph file that cannot be read or does not fit its task."""


@dataclass(frozen=True)
class GraphState:
    """One state of the graph: a skill of the task (``skill``) or one of its state
    classes (``state``, built with ``params``), and where each outcome goes."""

    label: str
    transitions: Mapping[str, str]
    skill: str | None = None
    state: str | None = None
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TaskGraphSpec:
    """A whole graph (see the module's docstring)."""

    outcomes: tuple[str, ...]
    states: tuple[GraphState, ...]
    userdata: Mapping[str, Any] = field(default_factory=dict)
    initial: str | None = None
    source: str = "<graph>"

    @classmethod
    def from_dict(cls, data: Any, source: str = "<graph>") -> "TaskGraphSpec":
        def fail(message: str) -> GraphFileError:
            return GraphFileError(f"{source}: {message}")

        if not isinstance(data, Mapping):
            raise fail(f"a task graph is a mapping with keys {sorted(GRAPH_KEYS)}, got {type(data).__name__}")
        unknown = sorted(set(data) - GRAPH_KEYS)
        if unknown:
            raise fail(f"unknown keys {unknown}; known: {sorted(GRAPH_KEYS)}")
        outcomes = data.get("outcomes", ["succeeded", "failed", "preempted"])
        if not (isinstance(outcomes, list) and outcomes and all(isinstance(o, str) for o in outcomes)):
            raise fail(f"outcomes must be a list of names, got {outcomes!r}")
        userdata = data.get("userdata") or {}
        if not isinstance(userdata, Mapping) or not all(isinstance(k, str) for k in userdata):
            raise fail(f"userdata must map names to values, got {userdata!r}")
        raw_states = data.get("states")
        if not isinstance(raw_states, list) or not raw_states:
            raise fail("states must be a non-empty list")
        states = []
        for i, raw in enumerate(raw_states):
            where = f"state {i + 1}"
            if not isinstance(raw, Mapping):
                raise fail(f"{where} must be a mapping, got {raw!r}")
            label = raw.get("label")
            if not isinstance(label, str) or not label:
                raise fail(f"{where} has no label")
            where = f"state {label!r}"
            unknown = sorted(set(raw) - STATE_KEYS)
            if unknown:
                raise fail(f"{where}: unknown keys {unknown}; known: {sorted(STATE_KEYS)}")
            if ("skill" in raw) == ("state" in raw):
                raise fail(f"{where} needs exactly one of skill: and state:")
            name = raw.get("skill", raw.get("state"))
            if not isinstance(name, str) or not name:
                raise fail(f"{where}: its skill/state must be a name, got {name!r}")
            params = raw.get("params") or {}
            if not isinstance(params, Mapping) or ("skill" in raw and params):
                raise fail(f"{where}: params must be a mapping, and only for a state class")
            transitions = raw.get("transitions") or {}
            if not isinstance(transitions, Mapping) or not all(
                    isinstance(k, str) and isinstance(v, str) for k, v in transitions.items()):
                raise fail(f"{where}: transitions must map outcomes to state labels or outcomes")
            states.append(GraphState(label, dict(transitions), skill=raw.get("skill"),
                                     state=raw.get("state"), params=dict(params)))
        labels = [s.label for s in states]
        twice = sorted({label for label in labels if labels.count(label) > 1})
        if twice:
            raise fail(f"states named twice: {twice}")
        clash = sorted(set(labels) & set(outcomes))
        if clash:
            raise fail(f"names used both as states and as outcomes: {clash}")
        targets = set(labels) | set(outcomes)
        for s in states:
            bad = {o: t for o, t in s.transitions.items() if t not in targets}
            if bad:
                raise fail(f"state {s.label!r}: transitions to unknown states {bad}; "
                           f"states: {labels}, outcomes: {list(outcomes)}")
        initial = data.get("initial")
        if initial is not None and initial not in labels:
            raise fail(f"initial state {initial!r} is not one of {labels}")
        return cls(tuple(outcomes), tuple(states), dict(userdata), initial, source)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "TaskGraphSpec":
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text())
        except OSError as error:
            raise GraphFileError(f"cannot read task graph {path}: {error}") from error
        except yaml.YAMLError as error:
            raise GraphFileError(f"{path}: not YAML ({error})") from error
        return cls.from_dict(data, str(path))


def build_from_graph(spec: TaskGraphSpec, task: Any, robot: Any, world: Any,
                     dmps: Mapping[str, Any], durations: Mapping[str, float] | None = None
                     ) -> smach.StateMachine:
    """The state machine of ``spec`` with ``task``'s skill states and state classes."""
    unknown = sorted({s.skill for s in spec.states if s.skill is not None} - set(task.skills))
    if unknown:
        raise GraphFileError(f"{spec.source}: task {task.name!r} has no skills {unknown}; "
                             f"its skills: {', '.join(task.skills)}")
    timed = task.timed(durations)
    machine = smach.StateMachine(outcomes=list(spec.outcomes))
    for key, value in spec.userdata.items():
        setattr(machine.userdata, key, value)
    with machine:
        for s in spec.states:
            try:
                state = (task.skill_state(s.skill, robot, world, dmps, timed) if s.skill is not None
                         else task.make_state(s.state, robot, world, dict(s.params)))
            except (TypeError, ValueError) as error:
                raise GraphFileError(f"{spec.source}: state {s.label!r}: {error}") from error
            missing = sorted(set(state.get_registered_outcomes()) - set(s.transitions))
            if missing:
                raise GraphFileError(f"{spec.source}: state {s.label!r} has no transition for its "
                                     f"outcomes {missing}")
            smach.StateMachine.add(s.label, state, transitions=dict(s.transitions))
    if spec.initial is not None:
        machine.set_initial_state([spec.initial])
    return machine


__all__ = ["GraphFileError", "GraphState", "TaskGraphSpec", "build_from_graph"]
