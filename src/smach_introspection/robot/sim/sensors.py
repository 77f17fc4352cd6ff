"""Simulated sensors, each with its own noise model and its own seeded generator.

Noise models (levels in ``NoiseConfig``; defaults in brackets):

- **Wrist force/torque** (``WristFTSensor``). The true wrench is pybullet's joint reaction
  of the fixed joint between the flange and the hand (``enableJointForceTorqueSensor``,
  which gives it at the hand's centre of mass: moved here to the flange):
  everything beyond the sensor — hand, fingers, held object, contacts, pushes — loads it,
  as on a real arm. It is averaged over the physics steps of a control period (the
  sensor's anti-aliasing filter: a real FT 300 also filters before its 100 Hz output).
  Reported: ``true + offset + drift + white noise - bias``, where ``offset`` is a random
  start-up offset per axis (2 N, 0.1 N m), ``drift`` a random walk (0.005 N/sqrt(s),
  0.0002 N m/sqrt(s)), the white noise 0.1 N and 0.005 N m (an FT 300's signal noise),
  and ``bias`` what the last tare measured (the mean of ``tare_frames`` readings: it
  removes the offset and the hand's own weight). Optional first-order low-pass.
- **End-effector pose and twist** (``PoseSensor``): the TCP link's state with gaussian
  noise, 0.1 mm and a random rotation of 1 mrad; 1 mm/s and 5 mrad/s.
- **Tactile pads** (``TactilePad``): the normal forces of the contact points on a finger's
  pad, placed in the pad's frame; the touching patch (their bounding rectangle, at least
  2 mm wide) is spread over the 4x7 taxels it covers, so a pad's total is the normal
  force it bears (see the class).
  Reported: ``gain * true + white noise`` (0.01 N), with a fixed per-taxel gain spread
  (5 %), then a dead band (readings under 0.04 N are 0, so no contact reads exactly 0,
  like a capacitive pad's threshold) and saturation at 25 N per taxel. Optional low-pass.
- **Joints and gripper** (``JointSensor``): positions 1e-4 rad, velocities 1e-3 rad/s,
  efforts (the servo torques) 0.05 N m, gripper width (sum of the finger joints) 0.1 mm.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pybullet

from ..interface import TACTILE_SHAPE
from .config import NoiseConfig
from .panda import PadGeometry


class LowPass:
    """A first-order low-pass filter sampled every ``period`` s (a pass-through when
    ``cutoff_hz`` <= 0)."""

    def __init__(self, cutoff_hz: float, period: float) -> None:
        self.alpha = 1.0 if cutoff_hz <= 0 else 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)
        self._state: np.ndarray | None = None

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        if self.alpha >= 1.0:
            return raw
        self._state = raw if self._state is None else self._state + self.alpha * (raw - self._state)
        return self._state


class WristFTSensor:
    """6-axis force/torque sensor at the flange, in the sensor frame.

    Sensor frame: the hand's frame at the flange (z along the tool axis, out of the arm;
    y along the left finger's opening direction). Sign: the wrench the tool side (hand,
    fingers, payload and what touches them) applies to the sensor, torque about the
    sensor's origin. So a held mass m with the tool pointing down reads +m g along z
    (after the tare), and pushing the fingertips up against a table reads -z.
    """

    def __init__(self, client_id: int, body: int, joint: int, noise: NoiseConfig,
                 rng: np.random.Generator, period: float) -> None:
        self._cid = client_id
        self._body = body
        self._joint = joint
        self._rng = rng
        self._period = period
        self._std = np.array([noise.force] * 3 + [noise.torque] * 3)
        self._drift_std = np.array([noise.force_drift] * 3 + [noise.torque_drift] * 3) * math.sqrt(period)
        self._offset = rng.normal(0.0, 1.0, 6) * np.array([noise.force_offset] * 3 + [noise.torque_offset] * 3)
        self._drift = np.zeros(6)
        self._bias = np.zeros(6)
        self._lowpass = LowPass(noise.ft_lowpass_hz, period)
        self._sum = np.zeros(6)
        self._count = 0
        self.true_wrench = np.zeros(6)  # the last period's noise-free, bias-free wrench
        pybullet.enableJointForceTorqueSensor(body, joint, True, physicsClientId=client_id)
        # pybullet reports the reaction at the child link's centre of mass, in its inertial
        # frame: move it to the sensor's origin (the joint) and axes (the link frame)
        dynamics = pybullet.getDynamicsInfo(body, joint, physicsClientId=client_id)
        self._com = tuple(float(v) for v in dynamics[3])  # centre of mass in the link frame
        self._inertial_rot = np.asarray(
            pybullet.getMatrixFromQuaternion(dynamics[4]), dtype=float).reshape(3, 3)
        self._rotated = not np.allclose(self._inertial_rot, np.eye(3))

    def accumulate(self) -> None:
        """Add the current physics step's reading (call after each physics step)."""
        reaction = pybullet.getJointState(self._body, self._joint, physicsClientId=self._cid)[2]
        self._sum += reaction
        self._count += 1

    def measure(self) -> np.ndarray:
        """The period's reading (6,) (force N, torque N m), without the tare bias, and
        start the next period."""
        if self._count:
            # pybullet's reaction is what the flange applies to the hand; the sensor reports
            # the opposite (what the tool applies to the sensor), about its own origin
            mean = self._sum * (-1.0 / self._count)
            if self._rotated:
                mean = np.concatenate([self._inertial_rot @ mean[:3], self._inertial_rot @ mean[3:]])
            fx, fy, fz = mean[0], mean[1], mean[2]
            cx, cy, cz = self._com
            mean[3] += cy * fz - cz * fy  # + com x force: the torque about the sensor origin
            mean[4] += cz * fx - cx * fz
            mean[5] += cx * fy - cy * fx
            self.true_wrench = mean
        self._sum = np.zeros(6)
        self._count = 0
        z = self._rng.normal(0.0, 1.0, 12)
        self._drift += z[6:] * self._drift_std
        raw = self.true_wrench + self._offset + self._drift + z[:6] * self._std
        raw = self._lowpass(raw)
        return raw

    def read(self) -> np.ndarray:
        """The period's reading with the tare bias removed."""
        return self.measure() - self._bias

    def set_bias(self, bias: np.ndarray) -> None:
        """Taring: ``bias`` (6,) is subtracted from all later readings."""
        self._bias = np.asarray(bias, dtype=float).reshape(6).copy()

    @property
    def bias(self) -> np.ndarray:
        return self._bias.copy()


class PoseSensor:
    """TCP pose and twist (world frame) with gaussian noise."""

    def __init__(self, noise: NoiseConfig, rng: np.random.Generator) -> None:
        self._noise = noise
        self._rng = rng

    def measure(self, position: np.ndarray, orientation: np.ndarray, linear: np.ndarray,
                angular: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = self._noise
        z = self._rng.normal(0.0, 1.0, 12)
        position = position + z[0:3] * n.position
        if n.orientation > 0:  # a small random rotation (world frame), to first order
            h0, h1, h2 = (float(v) * (0.5 * n.orientation) for v in z[3:6])
            x, y, zq, w = (float(v) for v in orientation)
            qx = x + w * h0 + h1 * zq - h2 * y
            qy = y + w * h1 + h2 * x - h0 * zq
            qz = zq + w * h2 + h0 * y - h1 * x
            qw = w - (h0 * x + h1 * y + h2 * zq)
            scale = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
            orientation = np.array([qx * scale, qy * scale, qz * scale, qw * scale])
        linear = linear + z[6:9] * n.linear_velocity
        angular = angular + z[9:12] * n.angular_velocity
        return position, orientation, linear, angular


class TactilePad:
    """A 4x7 taxel pad on a finger's inner face (rows along the finger: row 0 at the
    fingertip; columns across it: column 0 at the hand's -x side, the same on both fingers,
    so an object's edge shows at the same column on both pads).

    From contact points to taxels: pybullet's contact manifold between two flat faces holds
    the corners of the touching patch, so the patch is the bounding rectangle of the pad's
    contact points, at least ``min_patch`` wide each way (a rubber skin flattens under a
    line or point load). Over the patch the pressure is the linear field that carries the
    points' total normal force with their centre of pressure (the two things a tactile
    array really measures), clipped at zero; each taxel reads the force on its part of the
    patch, so the taxels sum to the normal force the pad carries.
    """

    def __init__(self, noise: NoiseConfig, rng: np.random.Generator, period: float,
                 geometry: PadGeometry = PadGeometry(), min_patch: float = 0.004,
                 face_tolerance: float = 0.004, edge_tolerance: float = 0.001) -> None:
        rows, cols = TACTILE_SHAPE
        self._geometry = geometry
        self._lo = np.array([geometry.z_min, -geometry.half_width])  # (along, across)
        self._hi = np.array([geometry.z_max, geometry.half_width])
        length = geometry.z_max - geometry.z_min
        width = 2 * geometry.half_width
        # taxel cells: rows from the tip (z_max) down, columns from -x to +x
        row_edges = geometry.z_max - np.arange(rows + 1) * (length / rows)
        self._row_hi, self._row_lo = row_edges[:-1], row_edges[1:]
        col_edges = -geometry.half_width + np.arange(cols + 1) * (width / cols)
        self._col_lo, self._col_hi = col_edges[:-1], col_edges[1:]
        self._min_patch = min_patch
        self._face_tolerance = face_tolerance
        self._edge_tolerance = edge_tolerance
        self._noise = noise
        self._rng = rng
        self._gain = 1.0 + rng.normal(0.0, 1.0, rows * cols) * noise.tactile_gain_spread
        self._lowpass = LowPass(noise.tactile_lowpass_hz, period)
        self.true_pressure = np.zeros(TACTILE_SHAPE)  # noise-free taxel forces (N)

    def pressure(self, local_points: Sequence[Sequence[float]], normal_forces: Sequence[float]) -> np.ndarray:
        """Noise-free taxel forces (4, 7) from contact points in the finger link frame
        (K x 3) with their normal forces (K). (A handful of points: plain Python floats
        are faster here than numpy.)"""
        g = self._geometry
        tol = self._edge_tolerance
        z_lo, z_hi, x_hi = g.z_min, g.z_max, g.half_width
        total = ca = cc = 0.0
        lo_a = lo_c = math.inf
        hi_a = hi_c = -math.inf
        for (x, y, z), f in zip(local_points, normal_forces):
            if f <= 0 or abs(y) >= self._face_tolerance or not (
                    z_lo - tol < z < z_hi + tol and -x_hi - tol < x < x_hi + tol):
                continue
            a = min(max(z, z_lo), z_hi)
            c = min(max(x, -x_hi), x_hi)
            total += f
            ca += f * a
            cc += f * c
            lo_a, hi_a = min(lo_a, a), max(hi_a, a)
            lo_c, hi_c = min(lo_c, c), max(hi_c, c)
        if total <= 0:
            return np.zeros(TACTILE_SHAPE)
        cop_a, cop_c = ca / total, cc / total  # centre of pressure
        half = 0.5 * self._min_patch
        if hi_a - lo_a < self._min_patch:  # widen a narrow patch about the centre of pressure
            mid = min(max(cop_a, z_lo + half), z_hi - half)
            lo_a, hi_a = mid - half, mid + half
        if hi_c - lo_c < self._min_patch:
            mid = min(max(cop_c, -x_hi + half), x_hi - half)
            lo_c, hi_c = mid - half, mid + half
        # a linear pressure 1 + g (x - centre) on a rectangle of size L has its centre of
        # pressure at centre + g L^2 / 12: g from the measured one
        mid_a, mid_c = 0.5 * (lo_a + hi_a), 0.5 * (lo_c + hi_c)
        g_a = 12.0 * (cop_a - mid_a) / (hi_a - lo_a) ** 2
        g_c = 12.0 * (cop_c - mid_c) / (hi_c - lo_c) ** 2
        a_lo = np.maximum(self._row_lo, lo_a)
        a_hi = np.minimum(self._row_hi, hi_a)
        c_lo = np.maximum(self._col_lo, lo_c)
        c_hi = np.minimum(self._col_hi, hi_c)
        # force on a taxel = overlap area x pressure at the overlap's centre (exact: linear)
        along = np.maximum(a_hi - a_lo, 0.0)
        across = np.maximum(c_hi - c_lo, 0.0)
        p_along = (g_a * 0.5) * (a_lo + a_hi) + (1.0 - g_a * mid_a)
        p_across = (g_c * 0.5) * (c_lo + c_hi) - g_c * mid_c
        share = np.outer(along, across) * np.maximum(p_along[:, None] + p_across[None, :], 0.0)
        norm = float(share.sum())
        if norm <= 0:
            return np.zeros(TACTILE_SHAPE)
        return share * (total / norm)

    def measure(self, local_points: Sequence[Sequence[float]], normal_forces: Sequence[float]) -> np.ndarray:
        """The pad's reading (4, 7) for this period's contacts (see ``pressure``)."""
        n = self._noise
        true = self.pressure(local_points, normal_forces)
        self.true_pressure = true
        raw = true.ravel() * self._gain + self._rng.normal(0.0, 1.0, true.size) * n.tactile
        raw = self._lowpass(raw)
        out = np.where(raw < n.tactile_threshold, 0.0, np.minimum(raw, n.tactile_saturation))
        return out.reshape(TACTILE_SHAPE)


class JointSensor:
    """Arm joint positions, velocities and efforts, and the gripper width, with noise."""

    def __init__(self, noise: NoiseConfig, rng: np.random.Generator) -> None:
        self._noise = noise
        self._rng = rng

    def measure(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        n = self._noise
        k = len(q)
        z = self._rng.normal(0.0, 1.0, 3 * k + 1)
        return (q + z[:k] * n.joint_position, qd + z[k:2 * k] * n.joint_velocity,
                tau + z[2 * k:3 * k] * n.joint_effort, float(width + z[-1] * n.gripper_width))


class ExternalTorqueEstimator:
    """The torques external forces put on the arm's joints, as a torque-sensing arm
    estimates them (Franka's ``tau_ext_hat``): the measured joint torques minus what the
    rigid-body model needs for the motion, tau_ext = tau - ID(q, qd, qdd), with qdd
    the finite difference of qd over one control period, averaged over the last two
    periods (the servo's torque alternates from one period to the next while the arm
    moves; a real arm's estimate is filtered too). A push above the wrist sensor,
    which the stiff arm hardly yields to and the wrist never feels, shows here. The
    model does not know a grasped object or finger contacts: those show too (they are
    part of a skill's nominal signal)."""

    def __init__(self, client_id: int, body: int, n_arm: int, period: float,
                 noise: NoiseConfig, rng: np.random.Generator) -> None:
        self._cid, self._body, self._n_arm = client_id, body, n_arm
        self._period = period
        self._noise = noise.external_torque
        self._rng = rng
        self._previous_qd: list[float] | None = None
        self._previous_residual: np.ndarray | None = None

    def measure(self, q: Sequence[float], qd: Sequence[float], tau: np.ndarray) -> np.ndarray:
        """``q``/``qd``: every movable joint (arm then fingers, true values); ``tau``:
        the arm's measured torques."""
        qd = list(qd)
        previous = self._previous_qd if self._previous_qd is not None else qd
        qdd = [(a - b) / self._period for a, b in zip(qd, previous)]
        self._previous_qd = qd
        model = pybullet.calculateInverseDynamics(self._body, list(q), qd, qdd,
                                                  physicsClientId=self._cid)
        residual = tau - np.asarray(model[:self._n_arm])
        last = self._previous_residual if self._previous_residual is not None else residual
        self._previous_residual = residual
        out = 0.5 * (residual + last)
        if self._noise:
            out += self._rng.normal(0.0, self._noise, self._n_arm)
        return out
