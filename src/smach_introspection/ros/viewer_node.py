"""The live viewer node (``viewer``): a small web page, served by this node, that shows
the running task — its graph with the active state highlighted and recovery nodes
appearing as they are learned, the anomaly events with their diagnosis, and the live
log-likelihood against its threshold (``smach_introspection.viewer``).

In: ``/introspection/<~server_name>/structure`` and ``status`` (an
``IntrospectionServer``: the task runner's), ``~anomaly_topic``
(/introspection/anomaly), ``~diagnosis_topic`` (/introspection/diagnosis: the same
events again with their diagnosis, from the task runner), ``~loglik_topic``
(/introspection/loglik) and ``~threshold_topic`` (/introspection/loglik_threshold). Open ``http://<~host>:<~port>/``.

Parameters: ``ViewerNodeSettings`` (``docs/ros.md``); ``~host`` 127.0.0.1 serves this
machine only, 0.0.0.0 every interface; ``~port`` 0 takes any free port (logged). Bad
values: exit 2 with a fatal log naming the parameter.
"""
from __future__ import annotations

from dataclasses import dataclass

import rospy
from std_msgs.msg import Float64

from smach_introspection.ros.params import RosParams, param, run_node


@dataclass(frozen=True)
class ViewerNodeSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    server_name: str = param("task", "the introspection server to show (its topics' prefix)",
                             required=True, plain=True)
    host: str = param("127.0.0.1", "address the web page listens on", required=True)
    port: int = param(8765, "port of the web page; 0: any free one", low=0, high=65535)
    anomaly_topic: str = param("/introspection/anomaly", "AnomalyEvent in", required=True)
    diagnosis_topic: str = param("/introspection/diagnosis", "diagnoses in", required=True)
    loglik_topic: str = param("/introspection/loglik", "Float64 in: the log-likelihood",
                              required=True)
    threshold_topic: str = param("/introspection/loglik_threshold",
                                 "Float64 in: the loglik threshold", required=True)
    history: int = param(2000, "log-likelihood points kept for the plot", low=1)
    max_events: int = param(50, "anomaly events kept in the list", low=1)
    collapse: str = param("IntrospectiveSkill", "container kinds drawn as one node each, "
                                                "comma-separated; empty: every state drawn")
    hide_outcomes: str = param("preempted", "outcomes whose edges to a container's outcome are "
                                            "left out, comma-separated; empty: all drawn")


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
