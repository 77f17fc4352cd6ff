"""The multimodal node (``multimodal``): a robot's raw sensor topics -> one fixed-rate
sample stream with the model features, tagged with the active skill, published and
buffered in Redis.

In (topic names are parameters; defaults: the sim node's):
    ~wrench_topic        geometry_msgs/WrenchStamped   /sim/wrench
    ~pose_topic          geometry_msgs/PoseStamped     /sim/pose
    ~twist_topic         geometry_msgs/TwistStamped    /sim/twist
    ~tactile_left_topic  std_msgs/Float32MultiArray    /sim/tactile/left   (4 x 7 pad)
    ~tactile_right_topic std_msgs/Float32MultiArray    /sim/tactile/right
    ~gripper_topic       std_msgs/Float32              /sim/gripper/width
    ~skill_topic         std_msgs/String               /sim/command/active_skill
    ~skill_tag_topic     smach_introspection/SkillTag  /sim/command/skill_tag (stamped)
    ~external_torque_topic sensor_msgs/JointState      /sim/external_torques (efforts;
                         subscribed only when the models use the external joint torques)
Out:
    ~sample_topic        smach_introspection/MultimodalSample   /introspection/sample

Synchronisation. The stamped streams (wrench, pose, twist) go through a
``features.StreamSynchronizer`` at ``~rate`` Hz on the absolute clock of their stamps
(``k / rate``), interpolated linearly between the two messages bracketing each grid time,
exactly as ``train`` resamples recordings. The external joint torques, when the models use them,
are a fourth stamped stream (a JointState's header). The tactile pads and the gripper
width carry no stamp: each grid sample takes their latest value (zero-order hold), received at most
``~stale_after`` s (ROS time of receipt) before the grid time. The skill tag of a grid
sample is the last tag received at or before its time; a stamped tag (``SkillTag``)
counts from its stamp instead (the start of the first control period it applies to: the
samples after it), so that the first tagged sample is the motion's first, however late
the tag arrives.

Nothing is invented: a stamped stream silent for more than ``~stale_after`` s drops the
grid samples it cannot cover (``StreamSynchronizer``'s stale rule), an unstamped one
that is too old (or never came) drops the sample too; both are counted (``node.stats``)
and warned about (throttled). Messages with NaN/inf values, a wrong size or layout, a
pose that is no unit quaternion or a stamp that does not advance are skipped and
counted. A clock that jumps back by more than ``CLOCK_JUMP`` s (a restarted simulation
or bag) restarts the synchroniser.

Features: the ``FeaturePipeline`` of the models bundle ``~models`` (its extractor reads
the raw channels by name: ``features.raw.RAW_CHANNELS``), i.e. the scaled model input
the introspection node monitors. ``~rate`` defaults to the rate the models were trained
at (else 100 Hz); another rate is allowed with a warning.

Redis (``~buffer``, default true; URL from ``~redis_url`` or the redis node's
``/introspection/redis/url``). Stream names, ``<robot>`` = ``~robot`` (default "robot"):
    <robot>/raw                every grid sample's raw channels (RAW_CHANNELS; without
                               the external torques when not subscribed), any tag
    <robot>/features/<skill>   the model features of the samples tagged <skill> (not "")
Appending never blocks or raises (``SampleBuffer``); while Redis is away the samples are
kept locally and written when it is back.
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float32, Float32MultiArray, String

from smach_introspection.features import raw as raw_columns
from smach_introspection.features.raw import N_JOINTS, RAW_CHANNELS
from smach_introspection.features.resample import StreamSynchronizer
from smach_introspection.msg import MultimodalSample, SkillTag
from smach_introspection.ros import conversions as conv
from smach_introspection.ros.params import RosParams, param, run_node

CLOCK_JUMP = 1.0  # s: a stamp this far behind the newest one restarts the synchroniser
_WARN_PERIOD = 5.0  # s between repeated warnings of one kind
#: the stamped streams the synchroniser joins, in the order of their raw channels
_STAMPED = tuple((name, columns.stop - columns.start) for name, columns in (
    ("wrench", raw_columns.WRENCH), ("pose", raw_columns.POSE), ("twist", raw_columns.TWIST)))
_STAMPED_COLUMNS = slice(raw_columns.WRENCH.start, raw_columns.TWIST.stop)
_N_STAMPED = _STAMPED_COLUMNS.stop - _STAMPED_COLUMNS.start
assert _N_STAMPED == sum(n for _, n in _STAMPED)
_EXTERNAL = raw_columns.EXTERNAL_TORQUE


def raw_stream(robot: str) -> str:
    """The Redis stream of a robot's raw samples."""
    return f"{robot}/raw"


def feature_stream(robot: str, skill: str) -> str:
    """The Redis stream of the features of a robot's samples tagged ``skill``."""
    if not skill:
        raise ValueError("feature streams are per skill: the skill must not be empty")
    return f"{robot}/features/{skill}"


@dataclass(frozen=True)
class MultimodalSettings(RosParams):
    """The node's parameters (see ``ros/params.py`` for how they are checked)."""

    models: str = param("", "models directory written by `smach-introspection train`",
                        required=True, expect="name a models directory (smach-introspection train)")
    rate: float = param(0.0, "sample rate in Hz; 0: the rate the models were trained at", low=0.0)
    stale_after: float = param(0.2, "s without a message after which a stream is stale",
                               low=0.0, low_open=True)
    robot: str = param("robot", "robot name: Redis streams ROBOT/raw and ROBOT/features/SKILL",
                       required=True, plain=True)
    wrench_topic: str = param("/sim/wrench", "WrenchStamped at the F/T sensor", required=True)
    pose_topic: str = param("/sim/pose", "PoseStamped of the tool centre point", required=True)
    twist_topic: str = param("/sim/twist", "TwistStamped of the tool centre point", required=True)
    tactile_left_topic: str = param("/sim/tactile/left", "Float32MultiArray of the left pad (4 x 7)",
                                    required=True)
    tactile_right_topic: str = param("/sim/tactile/right",
                                     "Float32MultiArray of the right pad (4 x 7)", required=True)
    gripper_topic: str = param("/sim/gripper/width", "Float32 gripper opening in m", required=True)
    skill_topic: str = param("/sim/command/active_skill", "String: the skill running (a tag)",
                             required=True)
    skill_tag_topic: str = param("/sim/command/skill_tag", "SkillTag: stamped skill tags",
                                 required=True)
    external_torque_topic: str = param("/sim/external_torques",
                                       "JointState: external joint torques (read only when the "
                                       "models use them)", required=True)
    sample_topic: str = param("/introspection/sample", "where the MultimodalSample goes out",
                              required=True)
    buffer: bool = param(True, "append raw samples and features to the Redis buffer")
    redis_url: str = param("", "the Redis to use; empty: the URL published on ~redis_url_topic")
    redis_url_topic: str = param("/introspection/redis/url", "latched topic with the Redis URL",
                                 required=True)
    redis_timeout: float = param(30.0, "s to wait for the Redis URL", low=0.0, low_open=True)


@dataclass
class MultimodalStats:
    """What the node counted. ``bad_<stream>``: messages skipped (NaN, size, layout,
    stamp); ``stale_events``/``stale_samples``: the synchroniser's outages and the grid
    samples they dropped; ``held_stale``: grid samples dropped because an unstamped
    stream was too old (or had not started); ``bad_features``: non-finite features."""

    messages: int = 0
    samples: int = 0  # published
    bad: dict[str, int] = field(default_factory=dict)
    stale_events: int = 0
    stale_samples: int = 0
    held_stale: int = 0
    bad_features: int = 0
    clock_jumps: int = 0
    skill_changes: int = 0

    @property
    def skipped(self) -> int:
        return sum(self.bad.values())


class MultimodalNode:
    """Raw topics -> MultimodalSample + Redis. rospy must be initialised. ``pipeline``:
    a fitted ``FeaturePipeline`` (default: the one of ``settings.models``); ``buffer``:
    a ``SampleBuffer`` (default: one on the redis node's URL when ``settings.buffer``)."""

    def __init__(self, settings: MultimodalSettings, pipeline: Any = None, buffer: Any = None) -> None:
        from smach_introspection.introspection.model_store import load_bundle

        self.settings = s = settings
        if pipeline is None:
            pipeline = load_bundle(s.models).pipeline
        self.pipeline = pipeline
        missing = [c for c in pipeline.input_channels if c not in RAW_CHANNELS]
        if missing:
            raise ValueError(f"the models were trained on columns a robot's raw topics do not "
                             f"give ({missing[:4]}...): train them on raw recordings "
                             f"(smach-introspection record)")
        position = {name: i for i, name in enumerate(RAW_CHANNELS)}
        self._inputs = np.array([position[c] for c in pipeline.input_channels], dtype=np.int64)
        trained = pipeline.rate_hz
        self.rate = s.rate or trained or 100.0
        if trained and abs(self.rate - trained) > 1e-9:
            rospy.logwarn(f"multimodal: ~rate {self.rate:g} Hz differs from the {trained:g} Hz "
                          f"the models were trained at: features and thresholds may not match")
        self.stats = MultimodalStats()
        #: the receipt time of unstamped messages (tactile, gripper, skill tags)
        self.clock: Callable[[], float] = rospy.get_time
        self._lock = threading.Lock()  # the synchroniser, held values, pipeline, counters
        #: whether the models read the external joint torques (a fourth stamped stream)
        self.uses_external_torques = any(c.startswith("joint.external_torque")
                                         for c in pipeline.feature_names)
        stamped = dict(_STAMPED)
        if self.uses_external_torques:
            stamped["external_torque"] = N_JOINTS
        self._sync = StreamSynchronizer(stamped, self.rate, s.stale_after,
                                        on_sample=self._on_grid_sample)
        self._raw = np.zeros(len(RAW_CHANNELS))
        self._raw[_EXTERNAL] = np.nan  # not measured unless subscribed
        #: the raw channels measured (and buffered): all, or all but the external torques
        self._raw_columns = np.array([i for i, name in enumerate(RAW_CHANNELS)
                                      if self.uses_external_torques
                                      or not name.startswith("joint.external_torque")])
        self._model_in = np.zeros(len(self._inputs))
        self._features = np.zeros(pipeline.n_features)
        self._feature_names = list(pipeline.feature_names)
        # unstamped streams: latest value and its receipt time (None: none yet)
        self._held: dict[str, tuple[float, np.ndarray] | None] = {
            "tactile_left": None, "tactile_right": None, "gripper": None}
        self._skills: deque[tuple[float, str]] = deque(maxlen=1000)  # (from time, tag)
        self._newest = -math.inf
        self._frame_id = ""
        self._warned: dict[str, float] = {}
        self._last_stale = (0, 0)
        self.buffer = buffer
        if self.buffer is None and s.buffer:
            from smach_introspection.buffer import SampleBuffer
            from smach_introspection.ros.redis_node import redis_url
            url = redis_url(s.redis_url, s.redis_url_topic, s.redis_timeout)
            self.buffer = SampleBuffer(url)
            self._owns_buffer = True
        else:
            self._owns_buffer = False
        self._declared: set[str] = set()
        if self.buffer is not None:
            self._declare(raw_stream(s.robot), len(self._raw_columns),
                          [RAW_CHANNELS[i] for i in self._raw_columns])
        self._pub = rospy.Publisher(s.sample_topic, MultimodalSample, queue_size=100)
        q = 100
        self._subscribers = [
            rospy.Subscriber(s.wrench_topic, WrenchStamped, self._on_wrench, queue_size=q),
            rospy.Subscriber(s.pose_topic, PoseStamped, self._on_pose, queue_size=q),
            rospy.Subscriber(s.twist_topic, TwistStamped, self._on_twist, queue_size=q),
            rospy.Subscriber(s.tactile_left_topic, Float32MultiArray,
                             lambda m: self._on_tactile("tactile_left", m), queue_size=q),
            rospy.Subscriber(s.tactile_right_topic, Float32MultiArray,
                             lambda m: self._on_tactile("tactile_right", m), queue_size=q),
            rospy.Subscriber(s.gripper_topic, Float32, self._on_gripper, queue_size=q),
            rospy.Subscriber(s.skill_topic, String, self._on_skill, queue_size=q),
            rospy.Subscriber(s.skill_tag_topic, SkillTag, self._on_skill_tag, queue_size=q),
        ]
        if self.uses_external_torques:
            self._subscribers.append(rospy.Subscriber(
                s.external_torque_topic, JointState, self._on_external_torques, queue_size=q))

    # --- topics and streams ------------------------------------------------------------
    @property
    def sample_topic(self) -> str:
        return self._pub.resolved_name

    def streams(self, skill: str | None = None) -> str:
        """The raw stream, or the feature stream of ``skill``."""
        return raw_stream(self.settings.robot) if skill is None \
            else feature_stream(self.settings.robot, skill)

    def _declare(self, stream: str, width: int, channels) -> None:
        if stream not in self._declared:
            self.buffer.declare(stream, width, tuple(channels), self.rate)
            self._declared.add(stream)

    # --- callbacks (rospy threads) -------------------------------------------------------
    def _warn(self, key: str, message: str) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= _WARN_PERIOD:
            self._warned[key] = now
            rospy.logwarn(f"multimodal: {message}")

    def _bad(self, stream: str, why: str) -> None:
        with self._lock:
            self.stats.bad[stream] = self.stats.bad.get(stream, 0) + 1
            count = self.stats.bad[stream]
        self._warn("bad_" + stream, f"skipped a {stream} message ({why}); {count} so far")

    def _on_wrench(self, msg: WrenchStamped) -> None:
        f, t = msg.wrench.force, msg.wrench.torque
        self._push("wrench", msg.header.stamp.to_sec(), (f.x, f.y, f.z, t.x, t.y, t.z))

    def _on_pose(self, msg: PoseStamped) -> None:
        try:
            pose = conv.pose_from_msg(msg.pose)  # finite, unit quaternion (normalised)
        except ValueError as error:
            self._bad("pose", str(error))
            return
        self._frame_id = msg.header.frame_id
        self._push("pose", msg.header.stamp.to_sec(), (*pose.position, *pose.orientation))

    def _on_twist(self, msg: TwistStamped) -> None:
        lin, ang = msg.twist.linear, msg.twist.angular
        self._push("twist", msg.header.stamp.to_sec(), (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))

    def _on_external_torques(self, msg: JointState) -> None:
        try:
            torques = conv.external_torques_from_msg(msg, N_JOINTS)
        except ValueError as error:
            self._bad("external_torque", str(error))
            return
        self._push("external_torque", msg.header.stamp.to_sec(), torques)

    def _push(self, stream: str, stamp: float, values) -> None:
        vector = np.asarray(values, dtype=float)
        with self._lock:
            self.stats.messages += 1
            if stamp < self._newest - CLOCK_JUMP:
                self.stats.clock_jumps += 1
                rospy.logwarn(f"multimodal: the clock jumped back from {self._newest:.3f} to "
                              f"{stamp:.3f} s: restarting the synchronisation")
                self._sync.reset()
                self._newest = -math.inf
                self._skills.clear()
            self._newest = max(self._newest, stamp)
            before = self._sync.n_skipped
            self._sync.push(stream, stamp, vector)
            skipped = self._sync.n_skipped > before
            if skipped:
                self.stats.bad[stream] = self.stats.bad.get(stream, 0) + 1
            stale = (self._sync.n_stale_events, self._sync.stale_samples)
            self.stats.stale_events, self.stats.stale_samples = stale
            newly_stale = stale != self._last_stale
            self._last_stale = stale
        if skipped:
            self._warn("bad_" + stream, f"skipped a {stream} message (NaN/inf or a stamp that "
                       f"does not advance); {self.stats.bad[stream]} so far")
        if newly_stale:
            streams = ", ".join(self._sync.stale_streams) or "a stream"
            self._warn("stale", f"{streams} stale (no message for > {self.settings.stale_after:g} "
                       f"s): {stale[1]} grid samples dropped, not invented ({stale[0]} outages)")

    def _on_tactile(self, name: str, msg: Float32MultiArray) -> None:
        try:
            pad = conv.tactile_from_msg(msg).ravel()
        except ValueError as error:
            self._bad(name, str(error))
            return
        self._hold(name, pad)

    def _on_gripper(self, msg: Float32) -> None:
        width = float(msg.data)
        if not (math.isfinite(width) and width >= 0):
            self._bad("gripper", f"width {msg.data!r}")
            return
        self._hold("gripper", np.array([width]))

    def _hold(self, name: str, value: np.ndarray) -> None:
        now = self.clock()
        with self._lock:
            self.stats.messages += 1
            self._held[name] = (now, value)

    def _on_skill(self, msg: String) -> None:
        self._tag(self.clock(), msg.data)

    def _on_skill_tag(self, msg: SkillTag) -> None:
        stamp = msg.header.stamp.to_sec()
        # from the samples after the period that starts at the stamp
        self._tag(stamp + 0.5 / self.rate if stamp > 0 else self.clock(), msg.skill)

    def _tag(self, since: float, skill: str) -> None:
        with self._lock:
            index = len(self._skills)
            while index and self._skills[index - 1][0] > since:
                index -= 1   # a stamped tag that arrived after a later one
            if index and self._skills[index - 1][1] == skill:
                return
            self._skills.insert(index, (since, skill))
            self.stats.skill_changes += 1

    # --- grid samples (called by the synchroniser, lock held) ----------------------------
    def _skill_at(self, t: float) -> str:
        tag = ""
        for since, skill in self._skills:
            if since <= t:
                tag = skill
            else:
                break
        while len(self._skills) > 1 and self._skills[1][0] <= t - 10.0:
            self._skills.popleft()  # keep what a late grid sample may still need
        return tag

    def _on_grid_sample(self, t: float, vector: np.ndarray) -> None:
        raw = self._raw
        raw[_STAMPED_COLUMNS] = vector[:_N_STAMPED]
        if self.uses_external_torques:
            raw[_EXTERNAL] = vector[_N_STAMPED:]
        limit = self.settings.stale_after
        for name, columns in (("tactile_left", raw_columns.TACTILE_LEFT),
                              ("tactile_right", raw_columns.TACTILE_RIGHT),
                              ("gripper", raw_columns.GRIPPER)):
            held = self._held[name]
            if held is None or t - held[0] > limit:
                self.stats.held_stale += 1
                self._warn("held_" + name, f"{name} " + ("has not started" if held is None else
                           f"is stale ({t - held[0]:.2f} s old)") + f": grid samples dropped "
                           f"({self.stats.held_stale} so far)")
                return
            raw[columns] = held[1]
        np.take(raw, self._inputs, out=self._model_in)
        features = self.pipeline.transform_sample(self._model_in, out=self._features)
        if not np.all(np.isfinite(features)):
            self.stats.bad_features += 1
            self._warn("features", f"non-finite features at t={t:.3f}: skipped "
                       f"({self.stats.bad_features} so far)")
            return
        skill = self._skill_at(t)
        self._publish(t, skill, raw, features)
        if self.buffer is not None:
            self.buffer.append(raw_stream(self.settings.robot), t, raw[self._raw_columns])
            if skill:
                stream = feature_stream(self.settings.robot, skill)
                self._declare(stream, len(features), self._feature_names)
                self.buffer.append(stream, t, features)
        self.stats.samples += 1

    def _publish(self, t: float, skill: str, raw: np.ndarray, features: np.ndarray) -> None:
        msg = conv.sample_msg_from_raw(raw, t, self._frame_id, skill, self._feature_names,
                                       features.tolist())
        try:
            self._pub.publish(msg)
        except rospy.ROSException:
            if not rospy.is_shutdown():
                raise
            # shutting down: a callback still running on a queued message finds the topic
            # closed; nobody listens any more (the buffer still gets the sample)

    # --- life cycle ------------------------------------------------------------------------
    def summary(self) -> str:
        s = self.stats
        bad = ", ".join(f"{k} {v}" for k, v in sorted(s.bad.items())) or "none"
        text = (f"{s.samples} samples from {s.messages} messages at {self.rate:g} Hz; skipped "
                f"messages: {bad}; {s.stale_events} stale outages ({s.stale_samples} grid "
                f"samples dropped), {s.held_stale} dropped for old tactile/gripper data, "
                f"{s.bad_features} bad features, {s.clock_jumps} clock jumps")
        if self.buffer is not None:
            b = self.buffer.stats()
            text += (f"; buffer: {b.written} written, {b.replayed} replayed, {b.pending} "
                     f"pending, {b.dropped} dropped, {b.reconnects} reconnects")
        return text

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.unregister()
        self._pub.unregister()
        if self.buffer is not None and self._owns_buffer:
            self.buffer.close(timeout=5.0)


def main() -> int:
    return run_node(
        "multimodal", MultimodalSettings, MultimodalNode,
        started=lambda node, settings: (
            f"{len(node._feature_names)} features at {node.rate:g} Hz on {node.sample_topic}"
            + (f"; Redis streams {node.streams()} and {settings.robot}/features/<skill>"
               if node.buffer is not None else "")),
        stopped=lambda node: node.summary())
