"""What the live viewer shows, fed by the ROS node and read by the HTTP server.

Writers (ROS callbacks) and readers (HTTP threads) run concurrently, so every method
takes the one lock. Memory is bounded whatever the length of a run: ring buffers for
the plot and the transitions, at most ``max_events`` anomaly events.
"""
from __future__ import annotations

import math
import threading
from collections import OrderedDict, deque
from collections.abc import Collection, Mapping, Sequence

from .graph import ContainerSpec, leaf_paths, parse_structure, structure_dot

_EVENT_TEXT = ("skill", "task_path", "detector", "label")
_EVENT_NUMBERS = ("score", "threshold", "probability")


def _finite(value: object) -> float | None:
    """``value`` as a float, or None if it is not a finite number (JSON has no NaN)."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _event(data: Mapping) -> dict:
    """An anomaly event with every key, JSON-able."""
    event = {key: str(data.get(key) or "") for key in _EVENT_TEXT}
    event.update({key: _finite(data.get(key)) for key in _EVENT_NUMBERS})
    event["stamp"] = _finite(data.get("stamp"))
    return event


def _event_key(event: Mapping) -> tuple:
    """One anomaly, whether published undiagnosed or again with its diagnosis."""
    return event["stamp"], event["skill"], event["detector"]


def _merge(old: dict, new: dict) -> None:
    """The later publication wins, except that a diagnosis is never taken back."""
    keep_diagnosis = bool(old["label"]) and not new["label"]
    label, probability = old["label"], old["probability"]
    old.update(new)
    if keep_diagnosis:
        old["label"], old["probability"] = label, probability


class ViewerState:
    """Thread-safe, bounded store of the task structure, status, anomalies and plot data."""

    #: Changes of the active set kept for ``snapshot()["transitions"]``.
    max_transitions = 100

    def __init__(self, history: int = 2000, max_events: int = 50,
                 collapse: Collection[str] = (), hide: Collection[str] = ()) -> None:
        for name, value in (("history", history), ("max_events", max_events)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        for name, names in (("collapse", collapse), ("hide", hide)):
            if isinstance(names, str) or not all(isinstance(k, str) for k in names):
                raise ValueError(f"{name} must be a collection of names, got {names!r}")
        #: container kinds the graph draws as one node each, and the outcomes whose edges
        #: to a container's outcome it leaves out (``structure_dot``)
        self.collapse = frozenset(collapse)
        self.hide = frozenset(hide)
        self._lock = threading.Lock()
        self._max_events = max_events
        self._structure_version = 0
        self._root = ""
        self._specs: tuple[ContainerSpec, ...] = ()
        self._dot = ""
        self._first_leaves: frozenset[str] | None = None
        self._learned: list[str] = []
        self._active: tuple[str, ...] = ()
        self._active_since: float | None = None
        self._event = ""
        self._status_count = 0
        self._transitions: deque[tuple[float | None, tuple[str, ...]]] = deque(maxlen=self.max_transitions)
        self._events: OrderedDict[tuple, dict] = OrderedDict()
        self._anomaly_count = 0
        self._loglik: deque[tuple[float, float]] = deque(maxlen=history)
        self._threshold: deque[tuple[float, float]] = deque(maxlen=history)
        self._skipped = 0

    # -- writers -------------------------------------------------------------------
    def set_structure(self, containers: list[dict], root: str) -> None:
        """A new task tree (the first, or one a recovery grew). ValueError if malformed."""
        specs = parse_structure(containers)
        dot = structure_dot(containers, root, self.collapse, self.hide)  # before any change: a bad tree changes nothing
        leaves = leaf_paths(specs)
        with self._lock:
            if self._first_leaves is None:
                self._first_leaves = frozenset(leaves)
            self._learned = [path for path in leaves if path not in self._first_leaves]
            self._specs = tuple(specs.values())
            self._root = root
            self._dot = dot
            self._structure_version += 1

    def set_status(self, active_paths: Sequence[str], stamp: float, event: str = "") -> None:
        """The active leaf paths after a status event at ``stamp``."""
        active = tuple(str(path) for path in active_paths)
        with self._lock:
            first = self._status_count == 0
            self._status_count += 1
            self._event = str(event)
            if first or active != self._active:
                self._active = active
                self._active_since = _finite(stamp)
                self._transitions.append((self._active_since, active))

    def add_anomaly(self, event: Mapping) -> None:
        """A new anomaly, or the diagnosis of one already shown (same stamp, skill, detector)."""
        new = _event(event)
        key = _event_key(new)
        with self._lock:
            if key in self._events:
                _merge(self._events[key], new)
                return
            self._events[key] = new
            self._anomaly_count += 1
            while len(self._events) > self._max_events:
                self._events.popitem(last=False)

    def add_loglik(self, stamp: float, value: float) -> None:
        """One log-likelihood sample of the running skill."""
        self._add_point(self._loglik, stamp, value)

    def add_threshold(self, stamp: float, value: float) -> None:
        """One value of the running skill's anomaly threshold."""
        self._add_point(self._threshold, stamp, value)

    def _add_point(self, series: deque, stamp: float, value: float) -> None:
        point = (_finite(stamp), _finite(value))
        with self._lock:
            if None in point:
                self._skipped += 1
            else:
                series.append(point)

    # -- readers -------------------------------------------------------------------
    def snapshot(self) -> dict:
        """Everything the page shows, JSON-able (no NaN); events newest first."""
        with self._lock:
            events = sorted(self._events.values(), key=lambda e: -math.inf if e["stamp"] is None
                            else e["stamp"], reverse=True)
            return {
                "structure_version": self._structure_version,
                "root": self._root,
                "active": list(self._active),
                "active_since": self._active_since,
                "event": self._event,
                "status_count": self._status_count,
                "learned": list(self._learned),
                "events": [dict(event) for event in events],
                "anomaly_count": self._anomaly_count,
                "loglik": _series(self._loglik),
                "threshold": _series(self._threshold),
                "skipped": self._skipped,
                "transitions": [[stamp, list(active)] for stamp, active in self._transitions],
            }

    def dot(self) -> tuple[int, str]:
        """(structure_version, DOT of that structure); DOT is "" before any structure."""
        with self._lock:
            return self._structure_version, self._dot

    def structure(self) -> tuple[str, list[dict]]:
        """(root, containers) of the current structure, as copies."""
        with self._lock:
            return self._root, [spec.as_dict() for spec in self._specs]


def _series(points: deque[tuple[float, float]]) -> dict[str, list[float]]:
    return {"t": [t for t, _ in points], "value": [v for _, v in points]}
