"""The task runner node (``task_runner``): runs a task on the arm behind ROS topics, with
every skill inside its introspection container and the recovery manager in charge —
the live SPAIR loop of the ROS shell.

The skills drive the arm through :class:`~smach_introspection.ros.robot_client.RosRobot`
(``~robot_ns``: the sim node's topics, or a real arm's with the same layout), their
monitors follow the introspection node's ``/introspection/anomaly`` and ask
``/introspection/classify`` (:class:`~smach_introspection.ros.live.RosIntrospection`),
and the human is reached by :class:`~smach_introspection.ros.teacher.RosTeacher`
(demonstration requests and the kinesthetic demo topic, re-entry choices from
``~reentry``). The task is run ``~runs`` times; what was learned (graph, policies,
taught behaviours) is kept in ``~store`` and loaded from it at start.

Out: ``~outcome`` (std_msgs/String, JSON per run: run, outcome, the recovery events of
the run, sim and wall seconds) and ``~done`` (latched JSON once all runs are over: the
outcomes, the taught behaviours). The node then stays up (``~exit_when_done`` false) so
that a launch file's other nodes are not torn down with it.

The running task's tree and live status go out on ``/introspection/<~server_name>/``
``structure`` and ``status`` (ros/introspection_server.py; the viewer shows them); the
structure is sent again when recovery adds a node.

The task (``~task``, ros/live_tasks.py) is a task plug-in (tasks/plugin.py) named as
the CLI's ``--task`` names it: ``kitting`` (the skills' DMPs from ``~skills``, the cell
from the world services under ``~world_ns``, ros/kitting_world.py), ``assembly`` (its
world the cell's pose world under ``~world_ns``, ros/pose_world.py), ``reach_back``
(tasks/reach_back.py), a task a package registers, or your own as
``package.module:attr``. With ``~reset_service`` (the sim node's ``/sim/reset``) every
run starts in a fresh cell, of seed ``~seed`` + run when ``~seed`` >= 0. Each run goes
through the task's episode (tasks/episode.py, the same as the in-process recovery
runs): its start, its re-entry hook and its end, which goes into the run's outcome as
``end`` (``completed`` and the task's own fields; kitting, tasks/kitting/episode.py: what
was placed and what the human took back or handed again).

Parameters: ``TaskRunnerSettings`` (``docs/ros.md``). Bad values: exit 2 with a fatal
log naming the parameter.
"""
from __future__ import annotations

import json
from collections import deque
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import rospy
from std_msgs.msg import String

from smach_introspection.ros.params import RosParams, param, run_node

#: wall s a run's end waits for the simulator's last ground truth messages (they go out
#: on their own topic, in no order with the frames that ended the run)
INJECTED_GRACE = 0.3


@dataclass(frozen=True)
class TaskRunnerSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    models: str = param("", "models directory the introspection nodes load",
                        required=True, expect="name a models directory (smach-introspection train)")
    task: str = param("reach_back", "the task: a registered name (tasks/registry.py) or "
                                    "package.module:attr of a TaskPlugin", required=True)
    runs: int = param(1, "how many times the task runs", low=1)
    store: str = param("", "directory of what recovery learned, kept across runs and restarts; "
                           "empty: nothing kept")
    robot_ns: str = param("/sim", "namespace of the arm's topics (sample, command/*)", required=True)
    stale_after: float = param(1.0, "s without a sample after which the arm's data is stale",
                               low=0.0, low_open=True)
    detectors: str = param("", "comma-separated detectors whose events count; empty: all")
    max_reverse_attempts: int = param(2, "reverse executions before a recurring anomaly asks for "
                                         "a demonstration", low=1)
    min_counts: int = param(3, "re-entry counts before the robot chooses without the human", low=0)
    pause: float = param(1.0, "s the arm holds before re-entering a behaviour", low=0.0)
    start_timeout: float = param(30.0, "s the teacher waits for a demonstration to start",
                                 low=0.0, low_open=True)
    demo_timeout: float = param(120.0, "s a demonstration may take", low=0.0, low_open=True)
    end_wait: float = param(0.5, "wall s a monitor waits, after its motion ended, for the "
                                 "introspection node's last events", low=0.0)
    wait_for_subscribers: int = param(0, "outcome subscribers to wait for before the first run",
                                      low=0)
    ready_timeout: float = param(60.0, "s to wait for the arm's topics, the introspection nodes "
                                       "and the services", low=0.0, low_open=True)
    exit_when_done: bool = param(False, "exit after the last run")
    server_name: str = param("task", "the task's tree and status go out on "
                                     "/introspection/NAME/{structure,status}; empty: not published",
                             plain=True, expect="be a name without '/'")
    skills: str = param("", "directory of the task's skills' DMPs (an experiment's DIR/skills); "
                            "a task that makes them in code reads none")
    graph: str = param("", "YAML graph of the task's states (tasks/graph_file.py) built instead "
                           "of the task's own state machine; empty: the task's")
    world_ns: str = param("/sim/world", "namespace of the task's world services (a task with a "
                                        "ros_world_factory, e.g. kitting)")
    reset_service: str = param("", "ResetSim service called before every run; empty: none")
    seed: int = param(-1, "with ~reset_service: run i starts in the cell of seed + i; -1: keep "
                          "the cell's seed", low=-1)
    reentry_service: str = param("", "ChooseReentry service asked where to resume while the "
                                     "counts are few; empty: re-run the behaviour")
    injected_topic: str = param("", "InjectedAnomaly ground truth put into each run's outcome; "
                                    "empty: none")
    results: str = param("", "JSON file every run's outcome is written to when all runs are "
                             "over; empty: none")

    def __post_init__(self) -> None:
        super().__post_init__()
        from smach_introspection.tasks.registry import check_task_name
        try:
            check_task_name(self.task)
        except ValueError as error:
            raise ValueError(f"~task: {error}") from None

    def detector_names(self) -> tuple[str, ...] | None:
        names = tuple(n.strip() for n in self.detectors.split(",") if n.strip())
        return names or None


class TaskRunner:
    """Builds the task, the ROS robot, introspection and teacher, and the recovery
    manager; :meth:`run` executes the task ``settings.runs`` times."""

    def __init__(self, settings: TaskRunnerSettings) -> None:
        from smach_introspection.introspection.model_store import load_bundle
        from smach_introspection.recovery.manager import RecoveryConfig
        from smach_introspection.ros.live import RosIntrospection
        from smach_introspection.ros.live_tasks import load_live_graph, load_live_skills
        from smach_introspection.ros.robot_client import RosRobot
        from smach_introspection.ros.teacher import RosTeacher
        from smach_introspection.skills import IntrospectionSettings, SampleTap
        from smach_introspection.tasks.registry import load_task

        self.settings = s = settings
        self.plugin = load_task(s.task)
        self.skills = load_live_skills(self.plugin, s.skills)
        self.graph = load_live_graph(s.graph)
        path = Path(s.models)
        if not path.is_dir():
            raise ValueError(f"~models: no such models directory {s.models!r}")
        bundle = load_bundle(path)
        self.client = RosRobot(s.robot_ns, stale_after=s.stale_after)
        self.robot = SampleTap(self.client)
        self.live = RosIntrospection(bundle, self.robot, IntrospectionSettings(
            detectors=s.detector_names(), frame_timeout=max(2.0, s.stale_after)),
            end_wait=s.end_wait)
        self.teacher = RosTeacher(start_timeout=s.start_timeout, demo_timeout=s.demo_timeout,
                                  reentry_service=s.reentry_service)
        self.outcome_pub = rospy.Publisher("~outcome", String, queue_size=10, latch=True)
        self.done_pub = rospy.Publisher("~done", String, queue_size=1, latch=True)
        self._config = RecoveryConfig(max_reverse_attempts=s.max_reverse_attempts,
                                      min_counts=s.min_counts, pause=s.pause)
        self.task: Any = None   # the LiveTask (machine, episode, world), built in prepare()
        self._reset = None
        if s.reset_service:
            from smach_introspection.srv import ResetSim
            self._reset = rospy.ServiceProxy(s.reset_service, ResetSim)
        self._injected: deque[dict[str, Any]] = deque(maxlen=10000)   # ground truth, bounded
        self._injected_sub = None
        if s.injected_topic:
            from smach_introspection.msg import InjectedAnomaly
            self._injected_sub = rospy.Subscriber(s.injected_topic, InjectedAnomaly, self._on_injected,
                                                  queue_size=100)
        self.manager: Any = None
        self.server: Any = None
        self.results: list[dict[str, Any]] = []

    def prepare(self) -> None:
        """Wait for the arm and the introspection nodes; make the task's world; build the task."""
        s = self.settings
        self.client.wait_ready(s.ready_timeout)
        self.live.wait_ready(s.ready_timeout)
        deadline = time.monotonic() + s.ready_timeout
        while self.outcome_pub.get_num_connections() < s.wait_for_subscribers:
            if time.monotonic() > deadline or rospy.is_shutdown():
                raise RuntimeError(f"~wait_for_subscribers: {s.wait_for_subscribers} outcome "
                                   f"subscribers not there within {s.ready_timeout:g} s")
            time.sleep(0.05)
        if self._reset is not None:
            self._reset.wait_for_service(timeout=s.ready_timeout)
        from smach_introspection.ros.live_tasks import build_live_task
        from smach_introspection.tasks.episode import install_recovery
        self.task = task = build_live_task(self.plugin, self.robot, self.skills, s.world_ns,
                                           s.ready_timeout, self.graph)
        self.manager = install_recovery(task.machine, task.episode, self.live, self.teacher,
                                        self._config, store=s.store or None)
        if s.server_name:
            from smach_introspection.ros.introspection_server import IntrospectionServer
            self.server = IntrospectionServer(s.server_name, self.manager.machine,
                                              self.plugin.name.upper()).start()
        home = "" if task.home is None else f", home {task.home.position.round(3).tolist()}"
        rospy.loginfo(f"task_runner: {self.plugin.name} ready{home}; "
                      f"{len(self.manager.taught)} taught behaviours loaded")

    def run(self) -> list[dict[str, Any]]:
        for run in range(self.settings.runs):
            if rospy.is_shutdown():
                break
            before = len(self.manager.events)
            try:
                self._fresh_cell(run)
                started, sim_start = time.monotonic(), self.robot.now()
                outcome = self.manager.machine.execute()
                error = ""
            except Exception as exc:  # a failed run is reported, the next one may work
                outcome, error = "error", f"{type(exc).__name__}: {exc}"
                started, sim_start = time.monotonic(), self.robot.now()
                rospy.logerr(f"task_runner: run {run} failed: {error}")
                self.robot.hold()
            sim_end = self.robot.now()
            if self._injected_sub is not None:
                time.sleep(INJECTED_GRACE)   # the last periods' ground truth still in flight
            end = self._finish(outcome)
            result = {"run": run, "outcome": outcome, "error": error,
                      "events": [asdict(e) for e in self.manager.events[before:]],
                      "sim_time": round(self.robot.now() - sim_start, 3),
                      "wall_time": round(time.monotonic() - started, 3),
                      "completed": bool(end.get("completed")), "end": end}
            if self._injected_sub is not None:
                result["injected"] = [a for a in list(self._injected)
                                      if sim_start <= a["time"] <= sim_end]
            self.results.append(result)
            self.outcome_pub.publish(String(json.dumps(result)))
            rospy.loginfo(f"task_runner: run {run}: {outcome} after {result['sim_time']:.1f} s; "
                          f"recoveries {[(e['label'], e['action'], e['target']) for e in result['events']]}")
        taught = sorted(t.state for t in self.manager.taught.values())
        done = {"outcomes": [r["outcome"] for r in self.results], "taught": taught}
        if self.settings.results:
            from smach_introspection.storage import atomic_write
            path = atomic_write(Path(self.settings.results), json.dumps(
                {**done, "task": self.settings.task, "runs": self.results,
                 "reverse_distribution": self.manager.reverse.table()}, indent=1) + "\n")
            rospy.loginfo(f"task_runner: results in {path}")
        self.done_pub.publish(String(json.dumps(done)))
        return self.results

    def _on_injected(self, msg: Any) -> None:
        self._injected.append({"label": msg.label, "time": round(msg.header.stamp.to_sec(), 3),
                               "skill": msg.skill})

    def _fresh_cell(self, run: int) -> None:
        """Before a run: reset the cell (when there is a reset service), then begin
        the task's episode."""
        s = self.settings
        if self._reset is not None:
            answer = self._reset(set_seed=s.seed >= 0, seed=max(0, s.seed) + run)
            if not answer.ok:
                raise RuntimeError(f"{s.reset_service}: {answer.message}")
            rospy.loginfo(f"task_runner: run {run}: {answer.message}")
            self.client.forget_setpoint()
            self.robot.hold()
        self.task.episode.begin(self.task.machine)

    def _finish(self, outcome: str) -> dict[str, Any]:
        """The run's end as the task's episode says (``completed`` and the task's own
        fields, e.g. kitting's ``placed``): the outcome's ``end``."""
        try:
            return asdict(self.task.episode.finish(self.task.machine, outcome))
        except Exception as error:  # the run's outcome goes out anyway
            rospy.logerr(f"task_runner: the episode's finish failed: {type(error).__name__}: {error}")
            return {"completed": False, "finish_error": f"{type(error).__name__}: {error}"}

    def close(self) -> None:
        if self._injected_sub is not None:
            self._injected_sub.unregister()
        if self.task is not None and self.task.close is not None:
            self.task.close()
        for thing in (self.teacher, self.live, self.client):
            thing.close()
        if self.server is not None:
            self.server.stop()


def main() -> int:
    def spin(runner: TaskRunner) -> None:
        runner.prepare()
        runner.run()
        if not runner.settings.exit_when_done:
            rospy.spin()

    return run_node("task_runner", TaskRunnerSettings, TaskRunner,
                    started=lambda runner, settings: f"task {settings.task}, {settings.runs} run(s)",
                    spin=spin)
