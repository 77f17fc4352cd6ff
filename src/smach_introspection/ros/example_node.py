"""The example task as a ROS node, with its introspection server."""
from __future__ import annotations

from dataclasses import dataclass

import rospy

import smach_introspection.core as smach
from smach_introspection.ros.introspection_server import IntrospectionServer
from smach_introspection.ros.params import RosParams, param, run_node
from smach_introspection.tasks.example import ExampleConfig, build_example_task


@dataclass(frozen=True)
class ExampleNodeSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    steps: int = param(ExampleConfig.steps, "motion steps of the example task", low=1)
    step_time: float = param(ExampleConfig.step_time, "s per step", low=0.0, low_open=True, high=10.0)
    anomaly_at_step: int | None = param(None, "step at which an anomaly is injected; empty or -1: "
                                              "none", low=-1)
    server_name: str = param("example", "name of the introspection server", required=True, plain=True)
    root_name: str = param("EXAMPLE", "name of the task's root state in the server's structure",
                           required=True)
    wait_for_subscribers: float = param(0.0, "s to wait for a status subscriber before starting",
                                        low=0.0)
    linger: float = param(1.0, "s to stay up after the task ends, so that late readers get the "
                               "latched messages", low=0.0)

    def config(self) -> ExampleConfig:
        anomaly = None if self.anomaly_at_step in (None, -1) else self.anomaly_at_step
        return ExampleConfig(steps=self.steps, step_time=self.step_time, anomaly_at_step=anomaly)


def use_rospy_logging() -> None:
    smach.set_loggers(rospy.loginfo, rospy.logwarn, rospy.logdebug, rospy.logerr)
    smach.set_shutdown_check(rospy.is_shutdown)


class ExampleNode:
    """The example task and its introspection server, ready to run."""

    def __init__(self, settings: ExampleNodeSettings) -> None:
        use_rospy_logging()
        self.settings = settings
        self.task = build_example_task(settings.config())
        self.server = IntrospectionServer(settings.server_name, self.task, settings.root_name).start()

    def run(self) -> None:
        wait = self.settings.wait_for_subscribers
        if wait > 0 and not self.server.wait_for_subscribers(wait):
            rospy.logwarn(f"no subscriber on {self.server.status_topic} after {wait} s; starting anyway")
        outcome = self.task.execute()
        rospy.loginfo(f"example task finished: {outcome} (progress {self.task.userdata.progress})")
        # Latched messages die with the publisher: stay a moment so late readers get them.
        rospy.sleep(self.settings.linger)

    def close(self) -> None:
        self.server.stop()


def main() -> int:
    return run_node("example_task", ExampleNodeSettings, ExampleNode,
                    started=lambda node, settings: f"{settings.steps} steps of {settings.step_time:g} s",
                    spin=ExampleNode.run)
