"""The simulated cell as a ROS node (``sim``): it owns a ``SimRobot`` in a cell with the
scene of the task ``~task`` (``load_task(task).simulation()``), steps it one control
period (10 ms of simulated time) at a time and publishes every frame.

Topics out (``~`` = the node's name, ``/sim/`` under ``launch/sim.launch``), one message
per frame, 100 Hz of simulated time:
    ~wrench          geometry_msgs/WrenchStamped   wrist F/T, frame ``ft_sensor``
    ~pose            geometry_msgs/PoseStamped     TCP pose, frame ``world``
    ~twist           geometry_msgs/TwistStamped    TCP velocity, frame ``world``
    ~tactile/left    std_msgs/Float32MultiArray    4 x 7 taxels (dims rows, cols; row-major)
    ~tactile/right   std_msgs/Float32MultiArray
    ~gripper/width   std_msgs/Float32              m between the fingers
    ~joint_states    sensor_msgs/JointState        panda_joint1..7
    ~external_torques sensor_msgs/JointState       effort: external joint torque estimate
    ~sample          smach_introspection/MultimodalSample, tagged with the active skill
    /clock           rosgraph_msgs/Clock           simulated time, when ~publish_clock
and, when an injected anomaly physically starts (ground truth):
    ~injected_anomalies  smach_introspection/InjectedAnomaly (label, onset, skill, params)
Stamps are simulated time when ``~publish_clock`` is set (run the other nodes with
``/use_sim_time``), else ``rospy.Time.now()`` when the frame is published.

Topics in:
    ~command/pose          geometry_msgs/PoseStamped (frame ``world`` or ""): a streamed
                           Cartesian set-point, applied at the start of the first control
                           period at or after ``header.stamp`` (robot/sim/setpoints.py: the
                           latest stamp due wins; stamp 0: the next period, dropping those
                           still scheduled). Set-points sent ahead of time ride out a hiccup
                           of the transport or of the pacing. No new one for
                           ``~command_timeout`` s of simulated time (0.5): the arm holds.
    ~command/gripper       smach_introspection/GripperCommand ("open" / "close", force)
    ~command/active_skill  std_msgs/String: tags the following frames ("" for none)
    ~command/skill_tag     smach_introspection/SkillTag: the same, from the period at its
                           ``header.stamp`` (0: at once), as pose set-points are applied;
                           every tag is applied, in the order they arrived, also several
                           in one period (the anomaly injector counts skill executions
                           by them: none may be lost to a late or bunched delivery)
    ~step_done             smach_introspection/StepDone, under ``~lockstep`` only: a client
                           (the task's ``RosRobot``, the introspection node) is done with a
                           frame; see Lockstep below
Bad commands (NaN, no unit quaternion, another frame, unknown gripper command) are
counted (``node.stats``) and skipped with a throttled warning; they never stop the node.

Services:
    ~inject_anomaly  smach_introspection/InjectAnomaly: an anomaly of robot/sim/anomalies.py
                     due at a time; it starts then or once its preconditions hold (e.g.
                     object_slip needs a carried object), and is dropped (logged) if the
                     skill running at the request ends first (robot/sim/injections.py)
    ~reset           smach_introspection/ResetSim: a fresh episode; time keeps going
                     (robot/sim/episodes.py)
    ~human/...       the simulated human (choose_reentry, and demonstrations under
                     ``~simulated_teacher``): ros/sim_world.py
    ~world/...       the task's world, if the task serves one
                     (``SimulatedTask.ros_world_services``; kitting's in
                     ros/kitting_sim_world.py)

Parameters: ``SimNodeSettings`` (ros/sim_settings.py, ``docs/ros.md``). Bad values: the
node exits (2) with a fatal log naming the parameter.

Lockstep (``~lockstep``, with ``~publish_clock`` and ``/use_sim_time``): before each
control period the loop waits until every client that is stepping has published a
``StepDone`` for the newest frame, and until the set-points it announces there have
arrived (``ros/lockstep.py``). A loaded machine then slows simulated time down instead
of making the task late for the arm's periods. A client silent for ``~lockstep_timeout``
s of wall time (a task that waits for a person, say) no longer holds the loop until its
next ``StepDone``. ``~rate_factor`` stays the upper bound of the pace (0: as fast as the
slowest client).

Threads: rospy's callbacks only hand commands and service requests over
(robot/sim/loop_calls.py); the loop thread alone touches the simulator, applying them at
the start of the next control period. Pacing (robot/sim/pacing.py) follows a monotonic
clock; late periods are counted (``stats.late_steps``) and warned about (throttled).
With wall-clock stamps a short hiccup is caught up (the mean rate holds) and only a long
lag is given up (``stats.resyncs``); under ``~publish_clock`` every late period is given
up at once (back-to-back frames would be too fast for the task and the monitors).
"""
from __future__ import annotations

import importlib
import logging
import threading
from dataclasses import dataclass
from typing import Any, Callable

import rospy
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32, Float32MultiArray, String

from smach_introspection.msg import GripperCommand, InjectedAnomaly, MultimodalSample, SkillTag, StepDone
from smach_introspection.robot.interface import SensorFrame
from smach_introspection.robot.sim import SimConfig, SimRobot, setpoints
from smach_introspection.robot.sim.anomalies import AnomalyInjector
from smach_introspection.robot.sim.episodes import Episodes
from smach_introspection.robot.sim.injections import check_request
from smach_introspection.robot.sim.loop_calls import LoopCalls
from smach_introspection.robot.sim.pacing import Pacer
from smach_introspection.robot.sim.setpoints import AHEAD, SetpointSchedule, StaleHold
from smach_introspection.ros import conversions as conv
from smach_introspection.ros.lockstep import LockstepGate
from smach_introspection.ros.params import run_node
from smach_introspection.ros.sim_settings import SimNodeSettings
from smach_introspection.srv import (
    InjectAnomaly,
    InjectAnomalyResponse,
    ResetSim,
    ResetSimResponse,
)

_WARN_PERIOD = 5.0  # s between repeated warnings of one kind


@dataclass
class SimNodeStats:
    """What the node counted. ``bad_*``: commands skipped; ``stale_holds``: holds after
    the pose stream went quiet; ``late_steps``/``resyncs``: pacing misses."""

    frames: int = 0
    bad_pose_commands: int = 0
    bad_gripper_commands: int = 0
    pose_commands: int = 0
    superseded_pose_commands: int = 0  # due with a later-stamped one (a continuation replaced)
    dropped_pose_commands: int = 0  # the schedule was full
    stale_holds: int = 0
    lockstep_waits: int = 0  # periods that waited for a client (under ~lockstep)
    lockstep_releases: int = 0  # clients no longer waited for after ~lockstep_timeout of silence
    late_steps: int = 0
    resyncs: int = 0
    step_errors: int = 0  # the physics or an injected anomaly failed: a fresh episode
    resets: int = 0
    injections: int = 0  # requests accepted
    rejected_injections: int = 0
    injected: int = 0  # anomalies that happened (published on ~injected_anomalies)
    skipped_injections: int = 0  # requested or planned, but their preconditions never came

    @property
    def bad_commands(self) -> int:
        return self.bad_pose_commands + self.bad_gripper_commands


class SimNode:
    """A ``SimRobot`` behind ROS topics and services under ``namespace`` ("~": the node's
    private names). rospy must be initialised. ``run()`` paces the loop until shutdown
    (or ``stop()``); ``step_once()`` does one period, for tests."""

    def __init__(self, settings: SimNodeSettings | None = None, config: SimConfig | None = None,
                 namespace: str = "~") -> None:
        self.settings = s = settings or SimNodeSettings()
        self.stats = SimNodeStats()
        if namespace and not namespace.endswith(("/", "~")):
            namespace += "/"
        self._ns = namespace
        self._lock = threading.Lock()  # guards the pending commands and the counters
        self._commands = SetpointSchedule()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.simulation = simulation = s.simulation()
        self.episodes = Episodes(config if config is not None else s.sim_config(), simulation.scene,
                                 simulation.world,
                                 lambda robot, world, seed: simulation.injector(
                                     robot, world, seed, s.labels(), s.anomaly_rate, s.persistent))
        rate = self.settings.rate_factor
        self._pacer = Pacer(self.robot.control_period / rate if rate > 0 else 0.0,
                            catch_up=not self.settings.publish_clock)
        self.joint_names = self.robot.joint_names
        self._published = -float("inf")  # stamp of the newest frame published
        self._gate = LockstepGate(self.settings.lockstep_timeout) if self.settings.lockstep else None
        # service calls, served by the loop (a lockstep wait is cut short for them)
        self.calls = LoopCalls(wake=self._gate.wake if self._gate is not None else None)
        self._hold = StaleHold(self.settings.command_timeout)
        self.skill = ""
        # publishers: (publisher, message builder)
        q, ns = 10, self._ns

        def pub(name: str, cls: type, build: Callable[[SensorFrame, Any], Any]) -> tuple:
            return rospy.Publisher(ns + name, cls, queue_size=q), build

        self._outputs = [
            pub("wrench", WrenchStamped, lambda f, t: conv.wrench_stamped_msg(f.wrench, t, s.ft_frame_id)),
            pub("pose", PoseStamped, lambda f, t: conv.pose_stamped_msg(f.pose, t, s.frame_id)),
            pub("twist", TwistStamped, lambda f, t: conv.twist_stamped_msg(f.twist, t, s.frame_id)),
            pub("tactile/left", Float32MultiArray, lambda f, t: conv.tactile_to_msg(f.tactile_left)),
            pub("tactile/right", Float32MultiArray, lambda f, t: conv.tactile_to_msg(f.tactile_right)),
            pub("gripper/width", Float32, lambda f, t: Float32(float(f.gripper_width))),
            pub("joint_states", JointState, lambda f, t: conv.joint_state_msg(f, self.joint_names, t)),
            pub("external_torques", JointState,
                lambda f, t: conv.external_torque_msg(f, self.joint_names, t)),
            pub("sample", MultimodalSample, lambda f, t: conv.sample_msg(f, t, s.frame_id)),
        ]
        self._clock_pub = (rospy.Publisher("/clock", Clock, queue_size=q)
                           if s.publish_clock else None)
        self._injected_pub = rospy.Publisher(ns + "injected_anomalies", InjectedAnomaly, queue_size=q)
        self._subscribers = [
            rospy.Subscriber(ns + "command/pose", PoseStamped, self._on_pose, queue_size=100),
            rospy.Subscriber(ns + "command/gripper", GripperCommand, self._on_gripper, queue_size=10),
            rospy.Subscriber(ns + "command/active_skill", String, self._on_skill, queue_size=10),
            rospy.Subscriber(ns + "command/skill_tag", SkillTag, self._on_skill_tag, queue_size=10),
        ]
        if self._gate is not None:
            self._subscribers.append(rospy.Subscriber(ns + "step_done", StepDone, self._on_step_done,
                                                      queue_size=100, tcp_nodelay=True))
        self._services = [
            rospy.Service(ns + "inject_anomaly", InjectAnomaly, self._handle_inject),
            rospy.Service(ns + "reset", ResetSim, self._handle_reset),
        ]
        from smach_introspection.ros.sim_world import SimHumanServices
        self.human_services = SimHumanServices(self, ns, teach=s.simulated_teacher)
        serve = getattr(simulation, "ros_world_services", None)
        self.world_services = _resolve(serve)(self, ns) if serve else None

    # --- names and time --------------------------------------------------------------
    @property
    def robot(self) -> SimRobot:
        return self.episodes.robot

    @property
    def config(self) -> SimConfig:
        return self.episodes.config

    @property
    def world(self) -> Any:
        """The episode's task world (kitting: its simulated human's hand-overs)."""
        return self.episodes.world

    def teacher(self) -> Any:
        """The simulated human as the episode's teacher (its re-entry choices, its
        demonstrations over the episode's obstacle)."""
        return self.simulation.teacher(self.world, self.injector)

    @property
    def injector(self) -> AnomalyInjector:
        """The episode's ``AnomalyInjector``."""
        return self.episodes.injector

    def topic(self, name: str) -> str:
        """The resolved name of one of the node's topics or services (``"wrench"``)."""
        return rospy.resolve_name(self._ns + name)

    def sim_time(self) -> float:
        """Simulated time (s) as published: continues across resets."""
        return self.episodes.now()

    def _stamp_now(self) -> float:
        """The time the frames are stamped in: simulated with ~publish_clock, else ROS time."""
        return self.sim_time() if self._clock_pub is not None else rospy.get_time()

    # --- callbacks (rospy threads): hand over, never touch the simulator ---------------
    def _count(self, name: str) -> None:
        with self._lock:
            setattr(self.stats, name, getattr(self.stats, name) + 1)

    def _on_pose(self, msg: PoseStamped) -> None:
        if self._gate is not None:  # every one counts, bad ones too: the client counted it
            self._gate.pose_received(_caller(msg))
        try:
            pose = conv.pose_command_from_msg(msg, (self.settings.frame_id, ""))
        except (ValueError, TypeError, AttributeError) as error:
            self._count("bad_pose_commands")
            rospy.logwarn_throttle(_WARN_PERIOD, f"sim: skipped a bad pose command ({error}); "
                                   f"{self.stats.bad_pose_commands} so far")
            return
        stamp = msg.header.stamp.to_sec()
        commands = self._commands
        with self._lock:
            refused = commands.add_pose(stamp, pose)
            if refused == AHEAD:
                self.stats.bad_pose_commands += 1
                rospy.logwarn_throttle(_WARN_PERIOD, f"sim: skipped a pose command stamped "
                                       f"{stamp - commands.latest:.1f} s ahead (> {commands.max_ahead:g} s)")
            elif refused:
                self.stats.dropped_pose_commands += 1
                rospy.logwarn_throttle(_WARN_PERIOD, f"sim: {commands.max_scheduled} pose set-points "
                                       f"are waiting for their stamps; dropped one")

    def _on_step_done(self, msg: StepDone) -> None:
        client = _caller(msg)
        if self._gate is not None:
            if self._gate.done(client, msg.header.stamp.to_sec(), msg.pose_commands, msg.interval):
                rospy.loginfo(f"sim: lockstep with {client}")

    def _on_gripper(self, msg: GripperCommand) -> None:
        try:
            command = conv.gripper_command_from_msg(msg)
        except (ValueError, TypeError, AttributeError) as error:
            self._count("bad_gripper_commands")
            rospy.logwarn_throttle(_WARN_PERIOD, f"sim: skipped a bad gripper command ({error}); "
                                   f"{self.stats.bad_gripper_commands} so far")
            return
        with self._lock:
            self._commands.grip(*command)

    def _on_skill(self, msg: String) -> None:
        with self._lock:
            self._commands.tag_now(msg.data)

    def _on_skill_tag(self, msg: SkillTag) -> None:
        with self._lock:
            if not self._commands.add_tag(msg.header.stamp.to_sec(), msg.skill):
                self.stats.dropped_pose_commands += 1  # (the same bound, the same counter)

    def _handle_inject(self, request: Any) -> InjectAnomalyResponse:
        return self.calls.submit(self._inject, request,
                                 lambda m: InjectAnomalyResponse(ok=False, message=m, start_time=0.0))

    def _handle_reset(self, request: Any) -> ResetSimResponse:
        return self.calls.submit(self._reset_request, request, lambda m: ResetSimResponse(ok=False, message=m))

    # --- the loop (one thread) -------------------------------------------------------
    def step_once(self) -> SensorFrame:
        """One control period: serve requests, apply commands, step, publish."""
        self.calls.serve()
        self._apply_commands()
        self._start_injections()
        try:
            frame = self.robot.step()
        except Exception as error:  # diverged physics (FloatingPointError) or a failed anomaly
            self._count("step_errors")
            rospy.logerr(f"sim: the simulation failed at t={self.sim_time():.2f} s "
                         f"({type(error).__name__}: {error}); starting a fresh episode")
            self._report_injections()   # what the episode's injector logged is not lost
            self._reset(None)
            frame = self.robot.read()
        self._publish(frame)
        self._report_injections()
        return frame

    def _apply_commands(self) -> None:
        period_start = self._stamp_now()
        with self._lock:
            due = self._commands.take_due(period_start)
            self.stats.superseded_pose_commands += due.superseded
        if due.tags:
            self.skill = due.tags[-1]
        applied = setpoints.apply(self.robot, due, self._hold, self.sim_time())
        if applied.refused:
            self._count("bad_pose_commands")
            rospy.logwarn_throttle(_WARN_PERIOD, f"sim: the robot refused a pose command ({applied.refused})")
        elif applied.commanded:
            self._count("pose_commands")
        elif applied.held_after is not None:
            self._count("stale_holds")
            rospy.logwarn(f"sim: no pose command for {applied.held_after:.2f} s "
                          f"(> {self.settings.command_timeout} s): holding")

    def _publish(self, frame: SensorFrame) -> None:
        self._count("frames")
        t = self.episodes.time_offset + frame.time
        self._published = t
        if self._clock_pub is not None:
            stamp: Any = conv.to_time(t)
            self._clock_pub.publish(conv.clock_msg(stamp))  # first: stamps never lead /clock
        else:
            stamp = rospy.Time.now()
        for publisher, build in self._outputs:
            if publisher.get_num_connections():
                publisher.publish(build(frame, stamp))

    def _wait_for_clients(self, stop: Callable[[], bool]) -> float:
        """The lockstep wait, serving service requests meanwhile: a client that asks the
        world something before it is done with a frame would otherwise wait for the loop
        while the loop waits for it."""
        assert self._gate is not None
        waited = 0.0
        while True:
            waited += self._gate.wait(self._published, 0.5 * self.robot.control_period,
                                      lambda: stop() or self.calls.pending)
            if not self.calls.pending or stop():
                return waited
            self.calls.serve()

    def run(self) -> None:
        """Step and publish until rospy shuts down or ``stop()``; paced to
        ``rate_factor`` x real time."""
        pacer = self._pacer
        self.calls.running.set()
        try:
            pacer.start()
            stop = lambda: self._stop.is_set() or rospy.is_shutdown()  # noqa: E731
            while not stop():
                if self._gate is not None:
                    waited = self._wait_for_clients(stop)
                    with self._lock:
                        self.stats.lockstep_waits = self._gate.waits
                        self.stats.lockstep_releases = self._gate.released
                    if waited > 0:
                        pacer.waited()  # waiting is no lateness
                self.step_once()
                miss = pacer.tick()
                if miss is not None:
                    self._count("late_steps")
                    if miss.resynced:
                        self._count("resyncs")
                    rospy.logwarn_throttle(
                        _WARN_PERIOD, f"sim: cannot keep up with {self.settings.rate_factor:g} x real "
                        f"time ({miss.behind * 1e3:.0f} ms behind; {self.stats.late_steps} late steps, "
                        f"{self.stats.resyncs} resyncs so far)")
        finally:
            self.calls.running.clear()
            self.calls.drop()

    def start(self) -> "SimNode":
        """Run the loop in a thread (``stop()`` ends it)."""
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name="sim-loop", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def close(self) -> None:
        """Stop the loop, unregister topics and services, close the simulator."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        for publisher, _ in self._outputs:
            publisher.unregister()
        if self._clock_pub is not None:
            self._clock_pub.unregister()
        self._injected_pub.unregister()
        for subscriber in self._subscribers:
            subscriber.unregister()
        for service in self._services:
            service.shutdown("sim node closed")
        self.human_services.close()
        if self.world_services is not None:
            self.world_services.close()
        self.episodes.close()

    # --- services, in the loop thread ------------------------------------------------
    def _reset_request(self, request: Any) -> ResetSimResponse:
        seed = int(request.seed) if request.set_seed else None
        try:
            self._reset(seed)
        except Exception as error:
            return ResetSimResponse(ok=False, message=f"reset failed: {type(error).__name__}: {error}")
        return ResetSimResponse(ok=True, message=f"fresh episode, seed {self.config.seed}, "
                                                 f"at t={self.sim_time():.2f} s")

    def _reset(self, seed: int | None) -> None:
        self.episodes.reset(seed)
        self._hold.reset()
        self.skill = ""
        with self._lock:
            self._commands.clear()
        self._pacer.restart()  # the pause of a reset is no pacing miss
        self._count("resets")
        rospy.loginfo(f"sim: fresh episode (seed {self.config.seed}) at t={self.sim_time():.2f} s")

    def _inject(self, request: Any) -> InjectAnomalyResponse:
        try:
            start, params = check_request(request.label, self.sim_time(), request.delay,
                                          request.at_time, request.params, self.injector.effects)
            skill = self.episodes.injections.schedule(request.label, start - self.episodes.time_offset, params)
        except (ValueError, TypeError) as error:
            self._count("rejected_injections")
            rospy.logwarn(f"sim: anomaly injection refused: {error}")
            return InjectAnomalyResponse(ok=False, message=str(error), start_time=0.0)
        self._count("injections")
        message = (f"{request.label} scheduled at t={start:.3f} s; it starts then, or as soon "
                   f"as its preconditions hold" + (f", unless {skill!r} ends first" if skill else "")
                   + "; ~injected_anomalies reports when it happened")
        rospy.loginfo(f"sim: {message}")
        return InjectAnomalyResponse(ok=True, message=message, start_time=start)

    def _start_injections(self) -> None:
        """Before a period's physics: start the due requested anomaly, if it can."""
        for dropped in self.episodes.injections.start_due(self.robot.now()):
            self._count("skipped_injections")
            label = dropped.request.label
            if dropped.failed:
                rospy.logerr(f"sim: {label} {dropped.reason}; dropped")
            else:
                rospy.logwarn(f"sim: {label} was not injected: {dropped.reason}")

    def _report_injections(self) -> None:
        """Publish what the injector logged since the last period (ground truth), and
        log the scene's changes (an obstacle placed) and the anomalies of its plan or
        schedule that never could start (counted in ``skipped_injections``)."""
        injector, news, offset = self.injector, self.episodes.feed.read(), self.episodes.time_offset
        for kind, when, _ in news.events:
            rospy.loginfo(f"sim: {kind.replace('_', ' ')} at t={offset + when:.3f} s"
                          + (f" in {injector.current_skill!r}" if injector.current_skill else ""))
        for planned, reason in news.skipped:
            self._count("skipped_injections")
            rospy.logwarn(f"sim: {planned.label} planned in {planned.skill or 'no skill'!r} "
                          f"was not injected: {reason}")
        for entry in news.happened:
            stamp = offset + entry.time
            self._injected_pub.publish(conv.injected_anomaly_msg(
                entry.label, stamp, entry.skill, entry.skill_index, entry.params))
            self._count("injected")
            rospy.loginfo(f"sim: injected {entry.label} at t={stamp:.3f} s"
                          + (f" in {entry.skill!r}" if entry.skill else ""))


def _resolve(reference: str) -> Any:
    """What ``package.module:attr`` names (a task's reference to ROS code of its own)."""
    module, _, attribute = reference.partition(":")
    try:
        target: Any = importlib.import_module(module)
        for part in attribute.split("."):
            target = getattr(target, part)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"~task: cannot load its world services {reference!r} ({error})") from error
    return target


def _caller(msg: Any) -> str:
    """The node that published a received message."""
    header = getattr(msg, "_connection_header", None) or {}
    return str(header.get("callerid", ""))


def _started(node: SimNode, settings: SimNodeSettings) -> str:
    if settings.publish_clock and not rospy.get_param("/use_sim_time", False):
        rospy.logwarn("sim: publishing /clock, but /use_sim_time is not set: other nodes "
                      "will keep the wall clock")
    return (f"seed {node.config.seed}, {1 / node.robot.control_period:.0f} Hz frames, "
            f"rate_factor {settings.rate_factor:g}"
            + (", publishing /clock" if settings.publish_clock else "")
            + (f", lockstep (timeout {settings.lockstep_timeout:g} s)" if settings.lockstep else ""))


def _stopped(node: SimNode) -> str:
    s = node.stats
    return (f"{s.frames} frames; skipped {s.bad_pose_commands} pose and "
            f"{s.bad_gripper_commands} gripper commands; {s.stale_holds} stale holds; "
            f"{s.late_steps} late steps, {s.resyncs} resyncs"
            + (f"; lockstep: {s.lockstep_waits} periods waited, "
               f"{s.lockstep_releases} releases" if node.settings.lockstep else ""))


def main() -> int:
    return run_node("sim", SimNodeSettings, lambda settings: SimNode(settings, settings.sim_config()),
                    started=_started, stopped=_stopped, spin=SimNode.run, log_level=logging.INFO)
