"""Anomalies requested for a world time, and what an injector reports back.

``check_request`` turns a request (label, delay or absolute time, YAML parameters) into
its start time and parameters, or refuses it with a message. ``InjectionQueue`` holds
the accepted ones until they start through ``AnomalyInjector.inject``: at their time or
once their preconditions hold, one at a time in order of time, each within the skill
execution going on when it was requested (one requested while no skill runs belongs to
the next that starts); one whose execution ends first is dropped. ``InjectorFeed`` hands
out what an injector logged since the last read. ROS-free: the sim node's
``~inject_anomaly`` and ``~injected_anomalies`` are these plus messages.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Collection
from typing import Any

import yaml

from .anomalies import (
    HUMAN_COLLISION,
    HUMAN_COLLISION_WITH_OBJECT,
    LABELS,
    AnomalyInjector,
    InjectedAnomaly,
    Planned,
    check_label,
)
from .human import OBJECT, PUSH_LINKS

_EPS = 1e-9


def check_request(label: str, now: float, delay: float, at_time: float, params: str,
                  labels: Collection[str] = LABELS) -> tuple[float, dict[str, Any]]:
    """The world time a request is due at (``at_time`` if > 0, else ``now + delay``) and
    its parameters (a YAML / JSON mapping; "" for none). ``labels``: the ones the
    injector knows (``AnomalyInjector.effects``: the generic ones and the task's).
    ValueError: why it is refused."""
    check_label(label, labels)
    delay, at_time = float(delay), float(at_time)
    if not (math.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay must be >= 0 s, got {delay!r}")
    if not (math.isfinite(at_time) and at_time >= 0):
        raise ValueError(f"at_time must be >= 0 s, got {at_time!r}")
    if at_time > 0 and at_time < now - _EPS:
        raise ValueError(f"at_time {at_time:.3f} s is in the past (now {now:.3f} s)")
    try:
        parsed = yaml.safe_load(params) if params.strip() else {}
    except yaml.YAMLError as error:
        raise ValueError(f"params is not YAML/JSON: {error}") from None
    check_params(label, parsed)
    return (at_time if at_time > 0 else now + delay), parsed


def check_params(label: str, params: object) -> None:
    """Parameters are a mapping of names to numbers, booleans, strings or lists of
    numbers (all finite); a push's target is one the human can push."""
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise ValueError(f"params must be a mapping of names to values, got {params!r}")
    for name, value in params.items():
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"params.{name} is not finite: {value!r}")
            if not isinstance(v, (int, float, bool, str)) or (isinstance(v, str) and isinstance(value, list)):
                raise ValueError(f"params.{name} must be a number, boolean, string or list of "
                                 f"numbers, got {value!r}")
    if "target" in params and label in (HUMAN_COLLISION, HUMAN_COLLISION_WITH_OBJECT):
        targets = (*PUSH_LINKS, OBJECT) if label == HUMAN_COLLISION_WITH_OBJECT else PUSH_LINKS
        if params["target"] not in targets:
            raise ValueError(f"params.target {params['target']!r}: the human pushes one of "
                             f"{', '.join(targets)}")


@dataclass
class Request:
    """An accepted request, waiting for its time (``due``, world time) and
    preconditions. ``execution``: the skill execution (``AnomalyInjector.execution``)
    it must happen in; None while no skill runs: it binds to the next one."""

    label: str
    due: float
    params: dict[str, Any]
    skill: str
    execution: int | None


@dataclass(frozen=True)
class Dropped:
    """A request that never started: why, and whether it failed (an error as it
    started) rather than ran out of time."""

    request: Request
    reason: str
    failed: bool = False


class InjectionQueue:
    """The requests waiting to start on ``injector``."""

    def __init__(self, injector: AnomalyInjector) -> None:
        self.injector = injector
        self.waiting: list[Request] = []

    def schedule(self, label: str, due: float, params: dict[str, Any]) -> str:
        """Queue ``label`` for world time ``due``, for the skill execution going on;
        returns that skill ("" for none: then for the next one to start)."""
        injector = self.injector
        skill = injector.current_skill
        self.waiting.append(Request(label, due, dict(params), skill, injector.execution if skill else None))
        return skill

    def start_due(self, now: float) -> list[Dropped]:
        """Before a period's physics at world time ``now``: try the earliest due request
        (only that one, like the injector's own schedule; not while another anomaly goes
        on); one whose preconditions do not hold yet waits. Returns the dropped ones."""
        if not self.waiting:
            return []
        injector = self.injector
        skill, execution = injector.current_skill, injector.execution
        waiting, dropped = [], []
        attempted = False
        for item in sorted(self.waiting, key=lambda i: i.due):
            if item.execution is None and skill:  # requested while idle: this skill's
                item.skill, item.execution = skill, execution
            if item.execution is not None and (skill, execution) != (item.skill, item.execution):
                dropped.append(Dropped(item, f"its preconditions did not come before {item.skill!r} ended"))
                continue
            if attempted or item.due > now + _EPS or injector.busy:
                waiting.append(item)
                continue
            attempted = True
            try:
                started = injector.inject(item.label, **item.params)
            except Exception as error:  # bad parameters the request's checks let through
                dropped.append(Dropped(item, f"failed to start ({type(error).__name__}: {error})", True))
                continue
            if not started:
                waiting.append(item)
        self.waiting = waiting
        return dropped


@dataclass
class News:
    """What an injector logged since the last read: scene events (kind, world time,
    params), planned anomalies that never could start (planned, reason) and the
    anomalies that happened."""

    events: list[tuple[str, float, dict[str, Any]]]
    skipped: list[tuple[Planned, str]]
    happened: list[InjectedAnomaly]


class InjectorFeed:
    """Reads ``injector``'s logs one new entry at a time (they only grow)."""

    def __init__(self, injector: AnomalyInjector) -> None:
        self.injector = injector
        self._events = self._skipped = self._happened = 0

    def read(self) -> News:
        injector = self.injector
        news = News(injector.events[self._events:], injector.skipped[self._skipped:],
                    injector.log[self._happened:])
        self._events += len(news.events)
        self._skipped += len(news.skipped)
        self._happened += len(news.happened)
        return news
