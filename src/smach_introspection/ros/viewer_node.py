"""The live viewer node (``viewer``): a small web page, served by this node, that shows
the running task — its graph with the active state highlighted and recovery nodes
appearing as they are learned, the anomaly events with their diagnosis, and the live
log-likelihood against its threshold (``smach_introspection.viewer``).

In: ``/introspection/<~server_name>/structure`` and ``status`` (an
``IntrospectionServer``: the task runner's), ``~anomaly_topic``
(/introspection/anomaly), ``~diagnosis_topic`` (/introspection/diagnosis: the same
events again with their diagnosis, from the task runner), ``~loglik_topic``
(/introspection/loglik) and ``~threshold_topic`` (/introspection/loglik_threshold). Open ``http://<~host>:<~port>/``.

Parameters: ``~server_name`` (task), ``~host`` (127.0.0.1: this machine only; 0.0.0.0
serves every interface), ``~port`` (8765; 0 = any free port, logged), the four topics,
``~history`` (2000 log-likelihood points kept), ``~max_events`` (50), ``~collapse``
(IntrospectiveSkill: the container kinds drawn as one node each, comma separated; ""
draws every state) and ``~hide_outcomes`` (preempted: the outcomes whose edges to a
container's outcome are left out; "" draws them all). Bad values: exit 2 with a fatal
log naming the parameter.
"""
from __future__ import annotations

from dataclasses import dataclass

import rospy
from std_msgs.msg import Float64

from smach_introspection.ros.params import RosParams, run_node


@dataclass(frozen=True)
class ViewerNodeSettings(RosParams):
    server_name: str = "task"
    host: str = "127.0.0.1"
    port: int = 8765
    anomaly_topic: str = "/introspection/anomaly"
    diagnosis_topic: str = "/introspection/diagnosis"
    loglik_topic: str = "/introspection/loglik"
    threshold_topic: str = "/introspection/loglik_threshold"
    history: int = 2000
    max_events: int = 50
    collapse: str = "IntrospectiveSkill"
    hide_outcomes: str = "preempted"

    def __post_init__(self) -> None:
        if not isinstance(self.server_name, str) or not self.server_name or "/" in self.server_name:
            raise ValueError(f"~server_name must be a name without '/', got {self.server_name!r}")
        if not isinstance(self.host, str) or not self.host:
            raise ValueError(f"~host must be an address, got {self.host!r}")
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not 0 <= self.port < 65536:
            raise ValueError(f"~port must be an integer in [0, 65535], got {self.port!r}")
        for name in ("history", "max_events"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"~{name} must be an integer >= 1, got {value!r}")
        for name in ("collapse", "hide_outcomes"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"~{name} must be names separated by commas, got {getattr(self, name)!r}")
        for name in ("anomaly_topic", "diagnosis_topic", "loglik_topic", "threshold_topic"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"~{name} must be a topic name")


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


def containers_of(msg) -> list[dict]:
    """A TaskStructure message as the viewer's plain container dicts."""
    return [{"path": c.path, "kind": c.kind, "children": list(c.children),
             "initial_states": list(c.initial_states), "outcomes": list(c.outcomes),
             "edges": [list(e) for e in zip(c.edge_from, c.edge_outcome, c.edge_to)]}
            for c in msg.containers]


class ViewerNode:
    def __init__(self, settings: ViewerNodeSettings) -> None:
        from smach_introspection.msg import AnomalyEvent, TaskStatus, TaskStructure
        from smach_introspection.ros.introspection_server import TOPIC_PREFIX
        from smach_introspection.viewer import ViewerServer, ViewerState

        s = settings
        self.state = ViewerState(history=s.history, max_events=s.max_events,
                                 collapse=_names(s.collapse), hide=_names(s.hide_outcomes))
        try:
            self.server = ViewerServer(self.state, s.host, s.port).start()
        except OSError as error:
            raise OSError(f"cannot serve on {s.host}:{s.port}: {error}") from None
        base = f"{TOPIC_PREFIX}/{s.server_name}"
        self._subs = [
            rospy.Subscriber(f"{base}/structure", TaskStructure, self._structure, queue_size=5),
            rospy.Subscriber(f"{base}/status", TaskStatus, self._status, queue_size=100),
            rospy.Subscriber(s.anomaly_topic, AnomalyEvent, self._anomaly, queue_size=50),
            rospy.Subscriber(s.diagnosis_topic, AnomalyEvent, self._anomaly, queue_size=50),
            rospy.Subscriber(s.loglik_topic, Float64, self._loglik, queue_size=200),
            rospy.Subscriber(s.threshold_topic, Float64, self._threshold, queue_size=200),
        ]

    def _structure(self, msg) -> None:
        try:
            self.state.set_structure(containers_of(msg), msg.root)
        except ValueError as error:  # a structure the graph cannot be drawn from
            rospy.logwarn_throttle(10.0, f"viewer: structure skipped: {error}")

    def _status(self, msg) -> None:
        self.state.set_status(list(msg.active_paths), msg.header.stamp.to_sec(), msg.event)

    def _anomaly(self, msg) -> None:
        self.state.add_anomaly({"stamp": msg.header.stamp.to_sec(), "skill": msg.skill,
                                "task_path": msg.task_path, "detector": msg.detector,
                                "score": msg.score, "threshold": msg.threshold,
                                "label": msg.label, "probability": msg.probability})

    def _loglik(self, msg) -> None:
        self.state.add_loglik(rospy.get_time(), msg.data)

    def _threshold(self, msg) -> None:
        self.state.add_threshold(rospy.get_time(), msg.data)

    def close(self) -> None:
        for sub in self._subs:
            sub.unregister()
        self.server.stop()


def main() -> int:
    return run_node("viewer", ViewerNodeSettings, ViewerNode,
                    started=lambda node, settings: f"serving {node.server.url} (task "
                                                   f"/introspection/{settings.server_name})")
