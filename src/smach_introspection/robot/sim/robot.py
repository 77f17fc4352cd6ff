"""``SimRobot``: the ``Robot`` contract on a simulated Panda in the cell (``cell.py``).

Control: a streamed Cartesian set-point is rate limited (``max_linear_speed``,
``max_angular_speed``), turned into joint positions by ``PandaIK`` (warm started from
the previous solution), limited to the joints' speed limits, and tracked by pybullet's
joint position servos with Franka's torque limits (87 / 12 N m): a stiff position-
controlled arm. Within a control period the servo target moves linearly on every physics
step, with the period's joint velocity as feed-forward, like a real arm's joint
interpolator. The velocity feed-forward comes from successive set-points (exact for a
stream at the control rate); the ``twist`` given to ``command_pose`` is checked and kept
as ``commanded_twist``. The servo's position-error time constant is
``servo_time_constant`` (20 ms).

The gripper's two fingers are velocity servos (``gripper_speed``, at most the grasp force
each) pulled to their mean position, so they stay symmetric like the Franka Hand's
coupled fingers, and a closed grasp squeezes with the requested force.

Bad input: a non-finite or malformed pose is refused with ``ValueError`` (and counted);
a set-point too far from the last one is approached at the speed limits (counted, logged
once per episode); a target the arm cannot reach is approached until the IK cannot
follow, and the arm stops there (the command is dropped, and the same target streamed
again is skipped; counted, logged once per episode). If the physics ever produced a
non-finite state, ``step`` raises ``FloatingPointError`` instead of returning it.
``robot.stats`` has the counters.

Sensing: every frame has the wrist wrench, the TCP pose and twist, both tactile pads,
the gripper width, the joints (with their measured torques) and the external joint
torque estimate (``sensors.ExternalTorqueEstimator``), each with its noise.
"""
from __future__ import annotations

import dataclasses
import functools
import logging
import math
from dataclasses import dataclass

import numpy as np
import pybullet

from ..interface import Pose, Robot, SensorFrame, Twist, Wrench
from . import kinematics, panda
from .cell import SimCell, SimScene
from .config import SimConfig
from .kinematics import PandaIK
from .sensors import ExternalTorqueEstimator, JointSensor, PoseSensor, TactilePad, WristFTSensor
from .transforms import axis_angle_matrix, matrix_to_quat, quat_to_matrix, rotation_vector
from .world import SimWorld

_log = logging.getLogger(__name__)

_SENSED_JOINTS = list(panda.ARM_JOINTS) + list(panda.FINGER_JOINTS)
_STATE_LINKS = [panda.TCP_LINK, panda.LEFT_FINGER, panda.RIGHT_FINGER]
_IK_POSITION_OK = 1e-3  # m: a worse IK residual means the target is out of reach
_IK_ORIENTATION_OK = 0.01  # rad
_ZERO_TWIST = Twist()
_ZERO_VELOCITIES = [0.0] * 7
#: a set-point more than this many control periods' travel away is logged as a warning
#: (a shorter jump at DEBUG: the speed limit covers it in a few periods)
JUMP_WARNING = 5.0
_FINGER_SYMMETRY_TIME = 0.02  # s, time constant pulling the fingers to their mean position


@dataclass
class CommandStats:
    """Counters of commands that were not executed as given."""

    rejected: int = 0  # refused input (non-finite, malformed): ValueError raised
    speed_limited: int = 0  # control periods in which the set-point was rate limited
    unreachable: int = 0  # control periods in which the IK could not reach the set-point
    joint_speed_limited: int = 0  # control periods in which a joint speed limit applied


class SimRobot(Robot):
    """A simulated Franka Panda with wrist F/T, tactile pads and a gripper.

    ``SimRobot(config, scene=scene)`` builds its own world and a cell with the task's
    ``scene`` in it (``SimConfig()`` and the empty table by default); ``SimRobot(cell=cell)``
    drives the Panda of an existing ``SimCell``. On
    construction the arm holds its home posture for ``settle_time`` and the wrist sensor is
    tared, so the first frame's wrench is ~0 and ``now()`` is ``settle_time`` plus the tare.
    """

    def __init__(self, config: SimConfig | None = None, *, scene: SimScene | None = None,
                 cell: SimCell | None = None) -> None:
        if cell is None:
            cell = SimCell(SimWorld(config), scene)
        elif (config is not None and config is not cell.world.config) or scene is not None:
            raise ValueError("give either a config and a scene or a cell (whose world has its config "
                             "and whose scene is built)")
        self.cell = cell
        self.world: SimWorld = cell.world
        self.config: SimConfig = self.world.config
        self.control_period = self.world.control_period
        self.body_id = cell.robot_id
        self.stats = CommandStats()
        cfg = self.config
        cid = self._cid = self.world.client_id
        body = self.body_id
        self._get_joint_states = functools.partial(
            pybullet.getJointStates, body, _SENSED_JOINTS, physicsClientId=cid)
        self._get_link_states = functools.partial(
            pybullet.getLinkStates, body, _STATE_LINKS, computeLinkVelocity=1,
            computeForwardKinematics=1, physicsClientId=cid)
        self._get_contacts = functools.partial(pybullet.getContactPoints, bodyA=body,
                                               physicsClientId=cid)
        self._set_arm = functools.partial(pybullet.setJointMotorControlArray, body,
                                          list(panda.ARM_JOINTS), pybullet.POSITION_CONTROL,
                                          physicsClientId=cid)
        self._ik = PandaIK(rest=cell.home_joint_positions, position_tolerance=5e-5,
                           orientation_tolerance=5e-4)
        # joint servo: pybullet's position motor drives the joint velocity towards
        # v_ff + kp (q_target - q) / dt, so kp = dt / time constant
        self._kp = [min(1.0, cfg.physics_dt / cfg.servo_time_constant)] * 7
        self._kd = [1.0] * 7
        self._forces = kinematics.TAU_MAX.tolist()
        # gripper: see _drive_fingers
        self._get_finger_states = functools.partial(
            pybullet.getJointStates, body, list(panda.FINGER_JOINTS), physicsClientId=cid)
        self._set_fingers = functools.partial(
            pybullet.setJointMotorControlArray, body, list(panda.FINGER_JOINTS),
            pybullet.VELOCITY_CONTROL, physicsClientId=cid)
        # sensors
        self.ft = WristFTSensor(cid, body, panda.FT_JOINT, cfg.noise, cfg.rng("ft"), self.control_period)
        self.pose_sensor = PoseSensor(cfg.noise, cfg.rng("pose"))
        self.tactile_left = TactilePad(cfg.noise, cfg.rng("tactile_left"), self.control_period)
        self.tactile_right = TactilePad(cfg.noise, cfg.rng("tactile_right"), self.control_period)
        self.joint_sensor = JointSensor(cfg.noise, cfg.rng("joints"))
        self.external_torque = ExternalTorqueEstimator(cid, body, 7, self.control_period, cfg.noise,
                                                       cfg.rng("external_torque"))
        self._skill = ""
        self._frame: SensorFrame | None = None
        # command state
        q = self._true_joint_positions()
        self._q_target = q.copy()  # joint set-point at the end of the current period
        self._q_from = q.copy()
        self._qd_ff: np.ndarray | None = None  # this period's joint velocity (None: still)
        self._arm_targets = [q.tolist()]
        self._arm_velocities = _ZERO_VELOCITIES
        self._fractions = (np.arange(self.world.substeps) + 1.0) / self.world.substeps
        self._inv_joint_step = 1.0 / (kinematics.QD_MAX * self.control_period)
        tcp = kinematics.tcp_transform(q)
        self._sp_pos = tcp[:3, 3].copy()  # Cartesian set-point actually followed
        self._sp_rot = tcp[:3, :3].copy()
        self._cmd_pos: np.ndarray | None = None  # last commanded pose (None: hold)
        self._cmd_rot: np.ndarray | None = None
        self.commanded_twist = _ZERO_TWIST
        self._limiting = False
        self._unreachable = False
        self._catching_up = False
        self._refused: tuple[np.ndarray, np.ndarray] | None = None  # unreachable command
        self._gripper_closing = False
        self._gripper_force = cfg.gripper_max_force
        self._fingers_asymmetric = True
        # settle at home, then tare
        for _ in range(int(round(cfg.settle_time / self.control_period))):
            self.step()
        self.tare()

    # --- Robot contract ----------------------------------------------------------------
    def now(self) -> float:
        return self.world.time

    def read(self) -> SensorFrame:
        assert self._frame is not None
        return self._frame

    def step(self) -> SensorFrame:
        self._update_targets()
        self.world.step(self._before_physics_step, self._after_physics_step)
        self._frame = self._sense(self.ft.read())
        return self._frame

    def command_pose(self, pose: Pose, twist: Twist | None = None) -> None:
        try:
            if type(pose) is Pose:  # validated (finite, unit quaternion) when made
                position, orientation = pose.position, pose.orientation
                values = [position, orientation]
                if twist is not None:
                    values += [twist.linear, twist.angular]
                if not np.isfinite(np.concatenate(values)).all():  # its arrays are mutable
                    raise ValueError(f"non-finite values in {pose} / {twist}")
                position = position.copy()
            else:
                position = _finite(getattr(pose, "position"), 3, "pose.position")
                orientation = _finite(getattr(pose, "orientation"), 4, "pose.orientation")
                if twist is not None:
                    _finite(getattr(twist, "linear"), 3, "twist.linear")
                    _finite(getattr(twist, "angular"), 3, "twist.angular")
            norm = math.sqrt(float(orientation @ orientation))
            if not 0.5 < norm < 1.5:
                raise ValueError(f"pose.orientation must be a unit quaternion, got {orientation}")
        except (AttributeError, ValueError, TypeError) as error:
            self.stats.rejected += 1
            _log.warning("SimRobot: refused set-point (%s)", error)
            raise ValueError(f"SimRobot.command_pose: {error}") from error
        rotation = quat_to_matrix(orientation / norm)
        if self._refused is not None:
            if (np.allclose(position, self._refused[0], atol=1e-6)
                    and np.allclose(rotation, self._refused[1], atol=1e-6)):
                self.stats.unreachable += 1  # the same unreachable target again: skipped
                return
            self._refused = None
        self._cmd_pos = position
        self._cmd_rot = rotation
        self.commanded_twist = twist if twist is not None else _ZERO_TWIST

    def hold(self) -> None:
        self._refused = None
        self._catching_up = False
        q = self._true_joint_positions()
        tcp = kinematics.tcp_transform(q)
        self._sp_pos, self._sp_rot = tcp[:3, 3].copy(), tcp[:3, :3].copy()
        self._cmd_pos = self._cmd_rot = None
        self._q_target = q
        self._q_from = q.copy()
        self._qd_ff = None
        self._arm_targets = [q.tolist()]
        self._arm_velocities = _ZERO_VELOCITIES
        self.commanded_twist = _ZERO_TWIST

    def open_gripper(self) -> None:
        self._gripper_closing = False
        self._gripper_force = self.config.gripper_max_force

    def close_gripper(self, force: float = 40.0) -> None:
        if isinstance(force, bool) or not (isinstance(force, (int, float)) and math.isfinite(force) and force > 0):
            self.stats.rejected += 1
            raise ValueError(f"SimRobot.close_gripper: force must be a positive number, got {force!r}")
        limit = self.config.gripper_max_force
        if force > limit:
            _log.warning("SimRobot: grasp force %.1f N above the hand's %.1f N; using %.1f N",
                         force, limit, limit)
            force = limit
        self._gripper_closing = True
        self._gripper_force = float(force)

    def set_active_skill(self, skill: str) -> None:
        self._skill = str(skill)

    # --- extras ------------------------------------------------------------------------
    def tare(self) -> None:
        """Hold still for ``tare_frames`` periods and take the mean wrist reading as the
        bias (like zeroing a real sensor before a task). Leaves the arm holding."""
        self.hold()
        samples = []
        for _ in range(self.config.tare_frames):
            self._update_targets()
            self.world.step(self._before_physics_step, self._after_physics_step)
            raw = self.ft.measure()
            samples.append(raw)
            self._frame = self._sense(raw - self.ft.bias)
        self.ft.set_bias(np.mean(samples, axis=0))
        self._frame = self._sense(samples[-1] - self.ft.bias)

    def run(self, seconds: float) -> list[SensorFrame]:
        """Step for ``seconds`` (whole periods) with the current command; the frames."""
        return [self.step() for _ in range(max(1, int(round(seconds / self.control_period))))]

    @property
    def joint_names(self) -> list[str]:
        """The arm's joints, as the model names them (panda_joint1..7)."""
        client = self.world.client_id
        return [pybullet.getJointInfo(self.body_id, j, physicsClientId=client)[1].decode()
                for j in panda.ARM_JOINTS]

    @property
    def joint_positions(self) -> np.ndarray:
        """True (noise-free) arm joint positions."""
        return self._true_joint_positions()

    @property
    def tcp_pose(self) -> Pose:
        """True (noise-free) TCP pose."""
        state = pybullet.getLinkState(self.body_id, panda.TCP_LINK, computeForwardKinematics=1,
                                      physicsClientId=self._cid)
        return Pose(state[4], state[5])

    @property
    def gripper_width(self) -> float:
        """True distance between the pads."""
        states = pybullet.getJointStates(self.body_id, list(panda.FINGER_JOINTS), physicsClientId=self._cid)
        return float(states[0][0] + states[1][0])

    @property
    def setpoint(self) -> Pose:
        """The Cartesian set-point being followed (after rate limiting)."""
        return Pose(self._sp_pos, matrix_to_quat(self._sp_rot))

    def link_index(self, name: str) -> int:
        """A Panda link's index by URDF name (e.g. "panda_link7", "panda_hand"), for hooks."""
        for j in range(pybullet.getNumJoints(self.body_id, physicsClientId=self._cid)):
            info = pybullet.getJointInfo(self.body_id, j, physicsClientId=self._cid)
            if info[12].decode() == name:
                return j
        raise KeyError(f"no link {name!r} on the Panda")

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> "SimRobot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- control -----------------------------------------------------------------------
    def _true_joint_positions(self) -> np.ndarray:
        states = pybullet.getJointStates(self.body_id, list(panda.ARM_JOINTS), physicsClientId=self._cid)
        return np.array([s[0] for s in states])

    def _drive_fingers(self) -> None:
        """Both fingers run at ``gripper_speed`` towards open or closed (velocity servos
        with at most the grasp force each), plus a correction towards their mean position
        that keeps them symmetric. A blocked finger squeezes with the grasp force and an
        off-centre object is pushed to the middle, as by the Franka Hand's coupled
        mechanism. (A pybullet gear constraint would couple them too, but its forces are
        missing from the joint force/torque sensor: the wrist would read phantom forces.)"""
        (q1, *_), (q2, *_) = self._get_finger_states()
        middle = 0.5 * (q1 + q2)
        speed = -self.config.gripper_speed if self._gripper_closing else self.config.gripper_speed
        rate = 1.0 / _FINGER_SYMMETRY_TIME
        force = self._gripper_force
        self._set_fingers(targetVelocities=[speed + rate * (middle - q1), speed + rate * (middle - q2)],
                          forces=[force, force])
        # out of step: correct on every physics step; in step, once per period is the same
        self._fingers_asymmetric = abs(q1 - q2) > 5e-4

    def _advance_setpoint(self) -> bool:
        """Move the Cartesian set-point towards the command within the speed limits.
        Returns whether it moved."""
        if self._cmd_pos is None or self._cmd_rot is None:
            return False
        cfg = self.config
        dp = self._cmd_pos - self._sp_pos
        dist = float(np.sqrt(dp @ dp))
        # rotation angle from the trace: tr(R_cmd R_sp^T) = sum(R_cmd * R_sp)
        cos_angle = (float(np.sum(self._cmd_rot * self._sp_rot)) - 1.0) / 2.0
        angle = math.acos(min(1.0, max(-1.0, cos_angle)))
        if dist < 1e-9 and angle < 1e-7:
            return False
        max_dist = cfg.max_linear_speed * self.control_period
        max_angle = cfg.max_angular_speed * self.control_period
        limited = dist > max_dist * (1 + 1e-9) or angle > max_angle * (1 + 1e-9)
        if limited:
            self.stats.speed_limited += 1
            if not self._limiting:
                # a jump of a few periods' travel is what a motion's first set-point after
                # a hold looks like; a larger one is news (a command far from the arm)
                far = dist > JUMP_WARNING * max_dist or angle > JUMP_WARNING * max_angle
                _log.log(logging.WARNING if far else logging.DEBUG,
                         "SimRobot: set-point %.3f m / %.3f rad away; approaching it at "
                         "%.2f m/s, %.2f rad/s", dist, angle, cfg.max_linear_speed,
                         cfg.max_angular_speed)
            scale = min(max_dist / dist if dist > 0 else 1.0, max_angle / angle if angle > 0 else 1.0)
            self._sp_pos = self._sp_pos + dp * scale
            rotvec = rotation_vector(self._cmd_rot @ self._sp_rot.T)
            self._sp_rot = axis_angle_matrix(rotvec * scale) @ self._sp_rot
        else:
            self._sp_pos = self._cmd_pos.copy()
            self._sp_rot = self._cmd_rot.copy()
        self._limiting = limited
        return True

    def _update_targets(self) -> None:
        """Plan this period's joint motion from the set-point."""
        moved = self._advance_setpoint()
        self._q_from = self._q_target
        if not moved and not self._catching_up:
            self._qd_ff = None
            self._arm_targets = [self._q_target.tolist()]
            self._arm_velocities = _ZERO_VELOCITIES
            return
        result = self._ik.solve(self._sp_pos, self._sp_rot, self._q_target)
        q_new = result.q
        if result.position_error > _IK_POSITION_OK or result.orientation_error > _IK_ORIENTATION_OK:
            self.stats.unreachable += 1
            if not self._unreachable:
                _log.warning("SimRobot: set-point out of reach (IK residual %.1f mm, %.2f deg); "
                             "stopping at the closest reachable pose",
                             result.position_error * 1e3, math.degrees(result.orientation_error))
            self._unreachable = True
            # stop at the best reachable pose and drop the command: streaming further into
            # an unreachable region would thrash the arm near its singular, stretched pose
            tcp = kinematics.tcp_transform(q_new)
            self._sp_pos, self._sp_rot = tcp[:3, 3].copy(), tcp[:3, :3].copy()
            if self._cmd_pos is not None and self._cmd_rot is not None:
                self._refused = (self._cmd_pos, self._cmd_rot)
            self._cmd_pos, self._cmd_rot = self._sp_pos.copy(), self._sp_rot.copy()
        else:
            self._unreachable = False
        step = q_new - self._q_from
        ratio = float(np.max(np.abs(step) * self._inv_joint_step))
        # a joint at its speed limit: the joint target reaches the set-point in later periods
        self._catching_up = ratio > 1.0
        if ratio > 1.0:
            self.stats.joint_speed_limited += 1
            step = step / ratio
            q_new = self._q_from + step
        self._q_target = q_new
        self._qd_ff = step / self.control_period
        # the servo target moves linearly through the period, one target per physics step
        self._arm_targets = (self._q_from + np.outer(self._fractions, step)).tolist()
        self._arm_velocities = self._qd_ff.tolist()

    def _before_physics_step(self, i: int) -> None:
        if i == 0 or self._fingers_asymmetric:
            self._drive_fingers()
        if i == 0 or self._qd_ff is not None:
            self._set_arm(targetPositions=self._arm_targets[i if self._qd_ff is not None else 0],
                          targetVelocities=self._arm_velocities, forces=self._forces,
                          positionGains=self._kp, velocityGains=self._kd)

    def _after_physics_step(self, i: int) -> None:
        self.ft.accumulate()

    # --- sensing -----------------------------------------------------------------------
    def _sense(self, wrench: np.ndarray) -> SensorFrame:
        joints = self._get_joint_states()
        q = np.array([s[0] for s in joints])
        qd = np.array([s[1] for s in joints])
        tau = np.array([s[3] for s in joints[:7]])
        links = self._get_link_states()
        tcp = links[0]
        pos, orn, lin, ang = self.pose_sensor.measure(
            np.asarray(tcp[4]), np.asarray(tcp[5]), np.asarray(tcp[6]), np.asarray(tcp[7]))
        left, right = self._pad_contacts(links)
        q_arm, qd_arm, tau_arm, width = self.joint_sensor.measure(q[:7], qd[:7], tau, q[7] + q[8])
        tau_ext = self.external_torque.measure([s[0] for s in joints], [s[1] for s in joints], tau)
        tactile_left = self.tactile_left.measure(*left)
        tactile_right = self.tactile_right.measure(*right)
        check = np.concatenate([pos, orn, lin, ang, wrench, q_arm, qd_arm, tau_arm, tau_ext])
        if not np.all(np.isfinite(check)):
            raise FloatingPointError(
                f"SimRobot: the physics diverged at t={self.world.time:.3f} s (non-finite "
                f"state: pose {pos}, wrench {wrench}, joints {q_arm})")
        # The values are finite and well formed by construction (checked above), so the
        # frame is assembled without the value types' per-field validation (half the
        # cost of a frame).
        return _trusted(SensorFrame, time=self.world.time,
                        pose=_trusted(Pose, position=pos, orientation=orn),
                        twist=_trusted(Twist, linear=lin, angular=ang),
                        wrench=_trusted(Wrench, force=wrench[:3].copy(), torque=wrench[3:].copy()),
                        tactile_left=tactile_left, tactile_right=tactile_right,
                        gripper_width=max(0.0, width), joint_positions=q_arm,
                        joint_velocities=qd_arm, joint_efforts=tau_arm, skill=self._skill,
                        external_torques=tau_ext)

    def _pad_contacts(self, links: tuple) -> tuple[tuple[list, list], tuple[list, list]]:
        """Contact points (in each finger's link frame) and their normal forces, per finger.
        Plain Python: there are a handful of points and numpy's per-call cost dominates."""
        contacts = self._get_contacts()
        if not contacts:
            return ([], []), ([], [])
        out = []
        for link, state in ((panda.LEFT_FINGER, links[1]), (panda.RIGHT_FINGER, links[2])):
            points: list[tuple[float, float, float]] = []
            forces: list[float] = []
            ox, oy, oz = state[4]
            r = None
            for c in contacts:
                if c[3] != link:
                    continue
                if r is None:
                    r = pybullet.getMatrixFromQuaternion(state[5])  # row-major 3x3
                px, py, pz = c[5]
                dx, dy, dz = px - ox, py - oy, pz - oz
                points.append((r[0] * dx + r[3] * dy + r[6] * dz,  # R^T (p - o)
                               r[1] * dx + r[4] * dy + r[7] * dz,
                               r[2] * dx + r[5] * dy + r[8] * dz))
                forces.append(c[9])
            out.append((points, forces))
        return out[0], out[1]


def _trusted(cls: type, **values: object) -> object:
    """An instance of frozen dataclass ``cls`` with exactly ``values`` as its fields,
    skipping ``__post_init__`` (for values already known to be valid)."""
    obj = object.__new__(cls)
    for name, value in values.items():
        object.__setattr__(obj, name, value)
    return obj


# _trusted must set every field: fail at import if the value types gain or lose one
for _cls, _names in ((Pose, {"position", "orientation"}), (Twist, {"linear", "angular"}),
                     (Wrench, {"force", "torque"}),
                     (SensorFrame, {"time", "pose", "twist", "wrench", "tactile_left", "tactile_right",
                                    "gripper_width", "joint_positions", "joint_velocities",
                                    "joint_efforts", "skill", "external_torques"})):
    if {f.name for f in dataclasses.fields(_cls)} != _names:
        raise ImportError(f"robot.interface.{_cls.__name__} changed: update sim/robot.py's frames")


def _finite(values: object, size: int, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).reshape(-1)
    if array.shape != (size,):
        raise ValueError(f"{name} needs {size} values, got shape {np.shape(values)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} has non-finite values: {array}")
    return array.copy()
