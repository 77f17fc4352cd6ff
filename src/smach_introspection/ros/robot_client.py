"""A :class:`~smach_introspection.robot.Robot` over ROS topics: the task runs in its own
node and drives the arm (the sim node, or a real arm's driver with the same topics).

Frames come from one ``MultimodalSample`` topic (the sim node's ``~sample``: wrench,
pose, twist, tactile pads, gripper width and skill tag of one control period in one
message, so a frame is never assembled from topics of different periods). ``step()``
returns the newest frame after the one it returned last, waiting for one if none has
come: a client that fell behind skips the frames it missed instead of replaying them —
a burst of set-points for past periods would reach the arm as one jump, while a skipped
frame only holds the set-point one period longer (``missed_frames`` counts them). The
robot's clock is the newest frame's stamp (simulated time under ``/use_sim_time``). Commands go
out on ``command/pose`` (PoseStamped, one per period), ``command/gripper`` and
``command/skill_tag`` (stamped: the sim and the multimodal node switch tags in the
period of the skill's first set-point). A set-point commanded after ``step()`` is stamped with the
period it is for (the returned frame's time: the arm applies a set-point at its stamp)
and followed by its continuation at the same velocity, stamped for the next
``EXTRAPOLATE`` periods (robot/extrapolation.py): if the task is late for a period, the
arm goes on as it was going instead of stopping for it, and the late set-point, when it
comes, replaces the continuation. ``hold()`` and commands with no period to go by are
stamped 0: the arm applies them at once and drops the continuation. A new skill tag goes out with the
skill's first set-point (or at the next ``step()``), stamped for the same period: the
sim and the multimodal node apply it there, so the first tagged sample is the skill's
first moving one, as in-process (where the models' training data come from), however
late the messages arrive. A tag nobody steps or commands after goes out ``FLUSH``
control periods later, stamped 0. While nobody commands (the task thinks, waits
for a person, trains a model) the last set-point is sent again every ``KEEPALIVE`` s:
the sim node (like an arm's driver) holds by itself when the stream goes quiet, at
the joints it has, and the next command would then jump by the arm's tracking error.
No frame for ``stale_after`` s of wall time: ``step()`` and ``read()`` raise
:class:`StaleTopicError` naming the topic, instead of running a skill on an old pose.
Each ``step()`` first publishes a ``StepDone`` on ``step_done`` (the frame it returned
last, the set-points sent so far): a sim node in lockstep (``~lockstep``) waits for it
before the next period; nobody else subscribes, and then it costs nothing.
"""
from __future__ import annotations

import threading
import time
from collections import deque

import rospy
from geometry_msgs.msg import PoseStamped

from smach_introspection.msg import GripperCommand, MultimodalSample, SkillTag, StepDone
from smach_introspection.robot.extrapolation import extrapolate_pose
from smach_introspection.robot.interface import Pose, Robot, SensorFrame, Twist
from smach_introspection.ros import conversions as conv


RESUME = 5  # control periods without a step() after which stepping starts afresh
FLUSH = 10  # control periods a changed skill tag waits for a step() before it goes out
KEEPALIVE = 0.2  # s without a command after which the last set-point is sent again
EXTRAPOLATE = 3  # control periods each set-point is continued at its velocity


class StaleTopicError(RuntimeError):
    """No (new) frame on the robot's sample topic for too long."""


class RosRobot(Robot):
    """The arm behind the topics under ``namespace`` (e.g. ``/sim``). rospy must be
    initialised. ``control_period``: the arm's frame period (s); ``stale_after``: wall
    s without a new frame before an error; ``frame_id``: the pose commands' frame."""

    def __init__(self, namespace: str = "/sim", control_period: float = 0.01,
                 stale_after: float = 1.0, frame_id: str = "world", backlog: int = 100) -> None:
        if not control_period > 0 or not stale_after > 0:
            raise ValueError("control_period and stale_after must be > 0 s")
        ns = namespace.rstrip("/")
        self.control_period = control_period
        self.stale_after = stale_after
        self.frame_id = frame_id
        self.sample_topic = f"{ns}/sample"
        self._cond = threading.Condition()
        self._frame: SensorFrame | None = None
        self._received = 0.0  # monotonic time of the newest frame
        self._returned = -1.0  # stamp of the last frame step() returned
        self._queue: deque[SensorFrame] = deque(maxlen=backlog)
        self.missed_frames = 0  # frames step() skipped: the task was late for them
        self._stepped = -float("inf")  # monotonic time of the last step()
        self.bad_samples = 0
        self._last_pose: Pose | None = None
        self._pose_pub = rospy.Publisher(f"{ns}/command/pose", PoseStamped, queue_size=10)
        self._gripper_pub = rospy.Publisher(f"{ns}/command/gripper", GripperCommand, queue_size=10)
        self._skill_pub = rospy.Publisher(f"{ns}/command/skill_tag", SkillTag, queue_size=10,
                                          latch=True)
        self._done_pub = rospy.Publisher(f"{ns}/step_done", StepDone, queue_size=10, tcp_nodelay=True)
        self._poses_sent = 0  # pose messages published (StepDone.pose_commands)
        self._command_lock = threading.Lock()
        self._commanded = 0.0  # monotonic time of the last pose command
        self._stamped: tuple[float, Pose] | None = None  # the last set-point for a period
        self._tag_lock = threading.Lock()
        self._tags: list[str] = []  # tag changes not sent yet, in order
        self._last_tag: str | None = None  # the newest tag set (sent or not)
        self._tag_set = 0.0  # monotonic time the newest tag was set
        self._flusher = threading.Thread(target=self._flush_loop, name="tag-flush", daemon=True)
        self._closed = threading.Event()
        self._sub = rospy.Subscriber(self.sample_topic, MultimodalSample, self._on_sample,
                                     queue_size=100, tcp_nodelay=True)
        self._flusher.start()

    # -- input ----------------------------------------------------------------------
    def _on_sample(self, msg: MultimodalSample) -> None:
        try:
            frame = conv.frame_from_sample(msg)
        except (ValueError, TypeError) as error:
            self.bad_samples += 1
            rospy.logwarn_throttle(5.0, f"robot client: skipped a bad sample on "
                                        f"{self.sample_topic} ({error}); {self.bad_samples} so far")
            return
        with self._cond:
            if self._frame is not None and frame.time <= self._frame.time:
                return  # a stamp that goes back: not a new period
            self._queue.append(frame)
            self._frame, self._received = frame, time.monotonic()
            self._cond.notify_all()

    def wait_ready(self, timeout: float = 30.0) -> "RosRobot":
        """Wait for a first frame and for the sim to subscribe to the commands."""
        deadline = time.monotonic() + timeout
        while not (self._frame is not None and self._pose_pub.get_num_connections()
                   and self._skill_pub.get_num_connections()):
            if time.monotonic() > deadline or rospy.is_shutdown():
                raise StaleTopicError(f"no frame on {self.sample_topic} or nobody listening to "
                                      f"the commands within {timeout:.0f} s: is the robot running?")
            time.sleep(0.02)
        return self

    def _stale(self, what: str) -> StaleTopicError:
        age = "never" if self._frame is None else f"{time.monotonic() - self._received:.2f} s ago"
        return StaleTopicError(f"{what}: no new frame on {self.sample_topic} for "
                               f"{self.stale_after:g} s (last {age})")

    def read(self) -> SensorFrame:
        with self._cond:
            if self._frame is None or time.monotonic() - self._received > self.stale_after:
                raise self._stale("read")
            return self._frame

    def now(self) -> float:
        return self.read().time

    def step(self) -> SensorFrame:
        """The next frame after the one the last ``step()`` returned; after a pause
        of stepping (the first call, or more than ``RESUME`` control periods since the
        last one: nobody was driving the arm) the next one to arrive, so that a motion
        never starts by replaying old frames."""
        with self._cond:
            idle = time.monotonic() - self._stepped > RESUME * self.control_period
            if self._returned < 0 or idle:
                self._returned = self._frame.time if self._frame is not None else 0.0
            while self._queue and self._queue[0].time <= self._returned + 1e-9:
                self._queue.popleft()
        self._send_tag()  # a tag set since the last command: from the coming period
        self._step_done()
        with self._cond:
            if not self._cond.wait_for(lambda: bool(self._queue) or rospy.is_shutdown(),
                                       self.stale_after):
                raise self._stale("step")
            if rospy.is_shutdown():
                raise StaleTopicError("step: ROS is shutting down")
            frame = self._queue.pop()
            if self._queue and self._returned > 0 and not idle:
                self.missed_frames += len(self._queue)
            self._queue.clear()
            self._returned, self._stepped = frame.time, time.monotonic()
        return frame

    def _step_done(self) -> None:
        """Tell a sim in lockstep that this client is done with the frame it returned."""
        if not self._done_pub.get_num_connections():
            return
        with self._cond:
            frame = self._returned
        with self._command_lock:
            sent = self._poses_sent
        msg = StepDone(pose_commands=sent)
        msg.header.stamp = conv.to_time(max(frame, 0.0))
        self._done_pub.publish(msg)

    # -- output ---------------------------------------------------------------------
    def command_pose(self, pose: Pose, twist: Twist | None = None) -> None:
        """Publish the set-point for the period after the frame ``step()`` returned,
        with its continuation (the twist is not sent: the sim's controller follows the
        pose stream)."""
        with self._cond:
            stamp = self._returned if self._returned > 0 else 0.0
        self._send_tag()  # a new skill's tag goes with its first set-point
        with self._command_lock:
            if stamp <= 0.0:
                self._send_now(pose)
                return
            self._publish(pose, stamp)
            previous, self._stamped = self._stamped, (stamp, pose)
            gap = stamp - previous[0] if previous is not None else 0.0
            if 0.5 * self.control_period < gap <= (EXTRAPOLATE + 1.5) * self.control_period:
                for n in range(1, EXTRAPOLATE + 1):
                    ahead = n * self.control_period
                    self._publish(extrapolate_pose(previous[1], pose, ahead / gap), stamp + ahead)
            self._last_pose, self._commanded = pose, time.monotonic()

    def _publish(self, pose: Pose, stamp: float) -> None:
        """Call with the command lock held."""
        self._poses_sent += 1
        self._pose_pub.publish(conv.pose_stamped_msg(pose, conv.to_time(stamp), self.frame_id))

    def _send_now(self, pose: Pose) -> None:
        """Stamp 0: applied at the arm's next period, the continuation dropped. Call
        with the command lock held."""
        self._publish(pose, 0.0)
        self._stamped = None
        self._last_pose, self._commanded = pose, time.monotonic()

    @property
    def setpoint(self) -> Pose | None:
        """The last pose this client commanded (None before the first)."""
        return self._last_pose

    def forget_setpoint(self) -> None:
        """Hold at the measured pose from now on: the cell was reset and the arm is
        elsewhere than the last set-point."""
        with self._command_lock:
            self._last_pose = None

    def hold(self) -> None:
        """Stop where the last set-point was (the arm is there, or one period short of
        it: stopping within a period); without one, at the measured pose. Not at the
        measured pose always: its noise and the controller's offset would make every
        hold a small jump. Stamped 0: the continuation of the motion is dropped."""
        pose = self._last_pose if self._last_pose is not None else self.read().pose
        with self._command_lock:
            self._send_now(pose)

    def open_gripper(self) -> None:
        self._gripper_pub.publish(GripperCommand(command=GripperCommand.OPEN, force=0.0))

    def close_gripper(self, force: float = 40.0) -> None:
        self._gripper_pub.publish(GripperCommand(command=GripperCommand.CLOSE, force=float(force)))

    def set_active_skill(self, skill: str) -> None:
        """Queue a change of tag; every change goes out, in order, even several
        between two periods: an execution that ends ("") and one of the same skill that
        starts before the next period are two executions to the sim, as in-process."""
        with self._tag_lock:
            if skill != self._last_tag:
                self._tags.append(skill)
                self._last_tag = skill
            self._tag_set = time.monotonic()

    def _send_tag(self, at_once: bool = False) -> None:
        """Publish the queued tag changes, stamped with the period they apply from: the
        one after the newest frame (the period of the next set-point; a late one is
        applied then too). ``at_once`` (or no frame yet): stamp 0, from when they
        arrive. Changes for one period keep their order (the sim applies each)."""
        with self._tag_lock:  # held while publishing: two senders keep the order
            if not self._tags:
                return
            with self._cond:
                newest = self._frame.time if self._frame is not None else 0.0
                stamp = 0.0 if at_once else max(self._returned, newest)
            for tag in self._tags:
                msg = SkillTag(skill=tag)
                msg.header.stamp = conv.to_time(stamp)
                self._skill_pub.publish(msg)
            self._tags = []

    def _flush_loop(self) -> None:
        period = FLUSH * self.control_period
        while not self._closed.wait(period / 2):
            with self._tag_lock:
                due = bool(self._tags) and time.monotonic() - max(self._tag_set, self._stepped) > period
            if due:
                self._send_tag(at_once=True)
            with self._command_lock:
                if self._last_pose is not None and time.monotonic() - self._commanded > KEEPALIVE:
                    self._send_now(self._last_pose)

    def close(self) -> None:
        self._closed.set()
        for handle in (self._sub, self._pose_pub, self._gripper_pub, self._skill_pub, self._done_pub):
            handle.unregister()


__all__ = ["RosRobot", "StaleTopicError"]
