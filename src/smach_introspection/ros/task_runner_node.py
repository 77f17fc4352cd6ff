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

Tasks (``~task``, ros/live_tasks.py): ``reach_back`` (tasks/reach_back.py), ``kitting``
(tasks/kitting.py: the skills' DMPs from ``~skills``, the cell from the world services
under ``~world_ns``, ros/kitting_world.py), or your own as ``package.module:factory``
(a function of the robot and these settings returning a ``LiveTask``). With
``~reset_service`` (the sim node's ``/sim/reset``) every run starts in a fresh cell, of seed ``~seed`` + run when
``~seed`` >= 0. Each run goes through the task's episode (tasks/episode.py, the same
as the in-process recovery runs): its start, its re-entry hook and its end, whose
fields go into the run's outcome (``completed``; kitting, tasks/kitting_episode.py:
also what was placed and what the human took back or handed again).

Parameters: ``~models`` (required: the directory the introspection nodes load),
``~task`` (``reach_back``; ``kitting``; ``module:factory``), ``~runs`` (1), ``~store``
("" = nothing kept), ``~skills`` (kitting: the directory of the skills' DMPs, ``experiment kitting``'s ``DIR/skills``),
``~world_ns`` (/sim/world), ``~reset_service`` ("" = none), ``~seed`` (-1 = keep the
cell's), ``~reentry_service`` ("" = none: the human's ``ChooseReentry``, e.g.
``/sim/human/choose_reentry``), ``~injected_topic`` ("" = none: the simulator's
ground truth, ``/sim/injected_anomalies``, put into each run's outcome as ``injected``),
``~results`` ("" = none: a JSON file the ``~done`` message and every run's outcome are
written to, atomically, when all runs are over),
``~robot_ns`` (/sim), ``~stale_after`` (1.0 s), ``~detectors`` (comma-separated, "" =
all), ``~max_reverse_attempts`` (2), ``~min_counts`` (3), ``~pause`` (1.0 s),
``~start_timeout`` (30 s) and ``~demo_timeout`` (120 s) of the teacher, ``~end_wait``
(0.5 s), ``~wait_for_subscribers`` (0: outcome subscribers to wait for before the first
run), ``~ready_timeout`` (60 s), ``~exit_when_done`` (false), ``~server_name``
(``task``; "" = no introspection server). Bad values: exit 2 with
a fatal log naming the parameter.
"""
from __future__ import annotations

import json
from collections import deque
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import rospy
from std_msgs.msg import String

from smach_introspection.ros.params import RosParams

#: wall s a run's end waits for the simulator's last ground truth messages (they go out
#: on their own topic, in no order with the frames that ended the run)
INJECTED_GRACE = 0.3


@dataclass(frozen=True)
class TaskRunnerSettings(RosParams):
    models: str = ""
    task: str = "reach_back"
    runs: int = 1
    store: str = ""
    robot_ns: str = "/sim"
    stale_after: float = 1.0
    detectors: str = ""
    max_reverse_attempts: int = 2
    min_counts: int = 3
    pause: float = 1.0
    start_timeout: float = 30.0
    demo_timeout: float = 120.0
    end_wait: float = 0.5
    wait_for_subscribers: int = 0
    ready_timeout: float = 60.0
    exit_when_done: bool = False
    server_name: str = "task"
    skills: str = ""
    world_ns: str = "/sim/world"
    reset_service: str = ""
    seed: int = -1
    reentry_service: str = ""
    injected_topic: str = ""
    results: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.models, str) or not self.models:
            raise ValueError("~models must name a models directory (smach-introspection train)")
        for name in ("skills", "world_ns", "reset_service", "reentry_service", "injected_topic",
                     "results"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"~{name} must be a string, got {getattr(self, name)!r}")
        from smach_introspection.ros.live_tasks import check_task
        check_task(self.task, self)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < -1:
            raise ValueError(f"~seed must be an integer >= 0, or -1 (keep the cell's), got {self.seed!r}")
        for name, low in (("runs", 1), ("max_reverse_attempts", 1), ("min_counts", 0),
                          ("wait_for_subscribers", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"~{name} must be an integer >= {low}, got {value!r}")
        for name in ("stale_after", "pause", "start_timeout", "demo_timeout", "end_wait",
                     "ready_timeout"):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if not ok or value < 0 or (value == 0 and name not in ("pause", "end_wait")):
                raise ValueError(f"~{name} must be a number of seconds > 0, got {value!r}")
        if not isinstance(self.detectors, str) or not isinstance(self.store, str):
            raise ValueError("~detectors and ~store must be strings")
        if not isinstance(self.server_name, str) or "/" in self.server_name:
            raise ValueError(f"~server_name must be a name without '/', got {self.server_name!r}")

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
        from smach_introspection.ros.robot_client import RosRobot
        from smach_introspection.ros.teacher import RosTeacher
        from smach_introspection.skills import IntrospectionSettings, SampleTap

        self.settings = s = settings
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
        self.task: Any = None   # the LiveTask, built in prepare()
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
        """Wait for the arm and the introspection nodes; measure home; build the task."""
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
        self.task = task = build_live_task(s.task, self.robot, s)
        self.manager = install_recovery(task.machine, task.episode, self.live, self.teacher,
                                        self._config, store=s.store or None)
        if s.server_name:
            from smach_introspection.ros.introspection_server import IntrospectionServer
            self.server = IntrospectionServer(s.server_name, self.manager.machine,
                                              s.task.rpartition(":")[2].upper()).start()
        home = "" if task.home is None else f", home {task.home.position.round(3).tolist()}"
        rospy.loginfo(f"task_runner: {s.task} ready{home}; "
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
            result = {"run": run, "outcome": outcome, "error": error,
                      "events": [asdict(e) for e in self.manager.events[before:]],
                      "sim_time": round(self.robot.now() - sim_start, 3),
                      "wall_time": round(time.monotonic() - started, 3), **self._finish(outcome)}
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
        """The task's own fields of a run's outcome (its episode's end: completed, and
        for kitting what was placed)."""
        try:
            return asdict(self.task.episode.finish(self.task.machine, outcome))
        except Exception as error:  # the run's outcome goes out anyway
            rospy.logerr(f"task_runner: the episode's finish failed: {type(error).__name__}: {error}")
            return {"finish_error": f"{type(error).__name__}: {error}"}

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
    from smach_introspection.ros.rosout import route_library_logs

    rospy.init_node("task_runner")
    route_library_logs()
    try:
        settings = TaskRunnerSettings.from_params()
        runner = TaskRunner(settings)
    except (ValueError, RuntimeError, OSError) as error:
        rospy.logfatal(f"task_runner: {error}")
        return 2
    try:
        runner.prepare()
        runner.run()
        if not settings.exit_when_done:
            rospy.spin()
    except (ValueError, RuntimeError, rospy.ROSException) as error:
        rospy.logfatal(f"task_runner: {error}")
        return 1
    finally:
        runner.close()
    return 0
