"""Baseline position controllers of the paper's section VI-A: PID and LQR (backstepping is
in :mod:`mpc_landing.core.evaluation.backstepping`).

Frames: like :mod:`mpc_landing.core.flight.mpc`: inputs in ``map``, solved in the heading frame,
output attitude FLU -> ``map`` and normalised thrust. Both expose the MPC's interface
(``settings.ts_s``, ``reset()``, ``step(t, state, ref) -> MPCCommand``) so any of them can
fly the mission, and share its output stage (:func:`mpc.attitude_thrust`).

- PID: PX4's multicopter position controller structure (``mc_pos_control``): position P ->
  velocity setpoint (+ reference velocity) -> velocity PID with derivative on the
  measurement -> acceleration setpoint (+ reference acceleration) -> thrust vector. Gains
  default to PX4's MPC_XY_P, MPC_XY_VEL_{P,I,D}_ACC, MPC_Z_P, MPC_Z_VEL_{P,I}_ACC.
- LQR: infinite-horizon discrete LQR on the same prediction model as the MPC (eq. 17 or the
  attitude-lag model), Q from the MPC's W_y, feed-forward of the reference acceleration, an
  integral of the position error (an LQI: without it a 2 % thrust error leaves centimetres of
  offset), and no constraints other than saturating the result (which is what distinguishes
  it from the MPC).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import (
    ConfigError,
    check_positive,
    check_range,
    check_vector,
)
from mpc_landing.core.flight.model import attitude_lag_model, paper_model
from mpc_landing.core.flight.mpc import (
    MPCCommand,
    Status,
    attitude_thrust,
    invalid_input,
)
from mpc_landing.core.flight.types import Reference, VehicleState


def _heading_vectors(yaw: float, *vectors) -> np.ndarray:
    """Rows of ``vectors`` [map] rotated into the heading frame of ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    rot_t = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.array(vectors, dtype=float) @ rot_t


def _accel_to_input(acc: np.ndarray, gravity: float, mass: float) -> tuple[float, float, float]:
    """Heading-frame acceleration setpoint [m/s^2] -> (thrust deviation N, phi, theta rad)."""
    f = np.array([acc[0], acc[1], gravity + acc[2]])
    f[2] = max(f[2], 0.1 * gravity)       # never ask for a thrust vector pointing down
    n = float(np.linalg.norm(f))
    z = f / n
    phi = math.asin(max(-1.0, min(1.0, -z[1])))
    theta = math.atan2(z[0], z[2])
    return mass * n - mass * gravity, phi, theta


class _Base:
    """Validation, yaw handling and output shared by the baselines."""

    def __init__(self, settings):
        self.settings = settings
        self._mg = settings.mass_kg * settings.gravity
        self._tilt_max = math.radians(settings.tilt_max_deg)
        self.reset()

    def reset(self) -> None:
        self._yaw_hold = None
        self._last_yaw = 0.0

    def _yaw(self, state: VehicleState, ref: Reference) -> float:
        if ref.yaw is not None:
            return frames.wrap_angle(ref.yaw)
        if self._yaw_hold is None:
            q = state.orientation / np.linalg.norm(state.orientation)
            self._yaw_hold = frames.yaw_from_quat(q)
        return self._yaw_hold

    def step(self, t: float, state: VehicleState, ref: Reference) -> MPCCommand:
        """Validate, go to the heading frame, run the law (:meth:`_control`), output."""
        t0 = time.perf_counter()
        problem = invalid_input(t, state, ref)
        if problem:
            return self._fallback(t, problem, t0)
        yaw = self._yaw(state, ref)
        self._frame_yaw = yaw
        rows = _heading_vectors(yaw, state.position, state.velocity, ref.position,
                                ref.velocity, ref.acceleration)
        thrust_n, phi, theta = self._control(state, *rows)
        return self._command(t, thrust_n, phi, theta, yaw, t0)

    def _control(self, state: VehicleState, p, v, rp, rv, ra) -> tuple[float, float, float]:
        """The law: heading-frame rows [m, m/s, m/s^2] -> (thrust deviation N, phi, theta rad)."""
        raise NotImplementedError

    def _command(self, t, thrust_n, phi, theta, yaw, t0) -> MPCCommand:
        s = self.settings
        thrust_n = min(max(thrust_n, -0.5 * self._mg), 0.5 * self._mg)
        lim = math.radians(45.0)
        phi, theta = min(max(phi, -lim), lim), min(max(theta, -lim), lim)
        phi, theta, q, thrust = attitude_thrust(thrust_n, phi, theta, yaw, self._mg,
                                                s.hover_thrust, self._tilt_max)
        self._last_yaw = yaw
        return MPCCommand(t=t, status=Status.OK, u=np.array([thrust_n, phi, theta, yaw]),
                          orientation=q, thrust=thrust, step_time_s=time.perf_counter() - t0)

    def _fallback(self, t, problem, t0) -> MPCCommand:
        return MPCCommand(t=t, status=Status.INVALID_INPUT, u=np.array([0.0, 0.0, 0.0, self._last_yaw]),
                          orientation=frames.quat_from_euler(0.0, 0.0, self._last_yaw),
                          thrust=self.settings.hover_thrust, step_time_s=time.perf_counter() - t0,
                          detail=problem)


@dataclass(frozen=True)
class BaselineSettings:
    """What every baseline shares with the MPC: period [s], mass [kg], gravity [m/s^2],
    hover thrust [0..1] and the tilt bound [deg]; :meth:`check_common` validates them."""

    name: str = "baseline"
    ts_s: float = 0.02
    mass_kg: float = 0.538
    gravity: float = 9.81
    hover_thrust: float = 0.5
    tilt_max_deg: float = 35.0

    def check_common(self) -> None:
        for f in ("ts_s", "mass_kg", "gravity"):
            check_positive(f, getattr(self, f))
        check_range("hover_thrust", self.hover_thrust, 0.05, 0.95)
        check_range("tilt_max_deg", self.tilt_max_deg, 1.0, 89.0)


@dataclass(frozen=True)
class PIDSettings(BaselineSettings):
    """PX4-style cascade gains (PX4 parameter names in brackets); units in brackets."""

    name: str = "pid"
    kp_xy: float = 0.95      #: [1/s] MPC_XY_P
    kp_z: float = 1.0        #: [1/s] MPC_Z_P
    kv_xy: float = 1.8       #: [1/s] MPC_XY_VEL_P_ACC
    ki_xy: float = 0.4       #: [1/s^2] MPC_XY_VEL_I_ACC
    kd_xy: float = 0.2       #: [-] MPC_XY_VEL_D_ACC
    kv_z: float = 4.0        #: [1/s] MPC_Z_VEL_P_ACC
    ki_z: float = 2.0        #: [1/s^2] MPC_Z_VEL_I_ACC
    vel_max_xy: float = 2.0  #: [m/s] velocity setpoint bound (indoor)
    vel_max_z: float = 1.0   #: [m/s]
    integral_max: float = 3.0  #: [m/s^2] anti-windup bound of each integrator
    d_cutoff_hz: float = 5.0   #: [Hz] low-pass on the velocity derivative (MPC_VELD_LP)

    def __post_init__(self):
        self.check_common()
        for f in ("kp_xy", "kp_z", "kv_xy", "kv_z", "vel_max_xy",
                  "vel_max_z", "integral_max", "d_cutoff_hz"):
            check_positive(f, getattr(self, f))
        for f in ("ki_xy", "kd_xy", "ki_z"):
            check_range(f, getattr(self, f), 0.0, None)


class PIDController(_Base):
    """PX4's position/velocity cascade as a baseline."""

    def reset(self) -> None:
        super().reset()
        self._integral = np.zeros(3)
        self._v_prev: np.ndarray | None = None
        self._dv = np.zeros(3)

    def _control(self, state, p, v, rp, rv, ra) -> tuple[float, float, float]:
        s = self.settings
        kp = np.array([s.kp_xy, s.kp_xy, s.kp_z])
        v_sp = rv + kp * (rp - p)
        v_sp[:2] = np.clip(v_sp[:2], -s.vel_max_xy, s.vel_max_xy)
        v_sp[2] = min(max(v_sp[2], -s.vel_max_z), s.vel_max_z)
        err = v_sp - v
        ki = np.array([s.ki_xy, s.ki_xy, s.ki_z])
        self._integral = np.clip(self._integral + ki * err * s.ts_s, -s.integral_max, s.integral_max)
        if self._v_prev is not None:
            # derivative on the measurement, low-passed as PX4 does (MPC_VELD_LP)
            alpha = 1.0 - math.exp(-2.0 * math.pi * s.d_cutoff_hz * s.ts_s)
            self._dv += alpha * ((v - self._v_prev) / s.ts_s - self._dv)
        self._v_prev = v
        dv = self._dv
        kv = np.array([s.kv_xy, s.kv_xy, s.kv_z])
        kd = np.array([s.kd_xy, s.kd_xy, 0.0])
        acc = ra + kv * err + self._integral - kd * dv
        return _accel_to_input(acc, s.gravity, s.mass_kg)


@dataclass(frozen=True)
class LQRSettings(BaselineSettings):
    """Discrete LQR on the MPC's prediction model. q: weights of [x y z vx vy vz] (the MPC's
    W_y, squared in the cost); r: weights of [u, phi, theta] (squared); model and tau as in
    :class:`mpc.MPCSettings`."""

    name: str = "lqr"
    model: str = "attitude_lag"
    tau_attitude_s: float = 0.13
    q: tuple = (8.0, 8.0, 6.0, 2.0, 2.0, 2.0)
    r: tuple = (4.0, 40.0, 40.0)
    q_integral: float = 2.0   #: weight of the integrated position error [1/s] (0: plain LQR)
    integral_max: float = 0.5   #: [m s] anti-windup bound of each integrator

    def __post_init__(self):
        if self.model not in ("paper", "attitude_lag"):
            raise ConfigError(f"model: {self.model!r} is not one of paper, attitude_lag")
        self.check_common()
        check_positive("tau_attitude_s", self.tau_attitude_s)
        for i, w in enumerate(check_vector("q", self.q, 6)):
            check_range(f"q[{i}]", w, 0.0, None)
        for i, w in enumerate(check_vector("r", self.r, 3)):
            check_range(f"r[{i}]", w, 0.0, None, lo_open=True)
        check_range("q_integral", self.q_integral, 0.0, None)
        check_positive("integral_max", self.integral_max)


class LQRController(_Base):
    """u = u_ff - K [x - x_ref; ∫(p - p_ref)], K from the discrete Riccati equation (an LQI:
    without the integral a 2 % thrust error alone leaves centimetres of offset)."""

    def __init__(self, settings: LQRSettings):
        if settings.model == "paper":
            m = paper_model(settings.mass_kg, settings.gravity, settings.ts_s)
        else:
            m = attitude_lag_model(settings.mass_kg, settings.gravity, settings.ts_s,
                                   settings.tau_attitude_s)
        n = m.nx
        a = np.zeros((n + 3, n + 3))           # + integral of the position error
        a[:n, :n] = m.a
        a[n:, :3] = settings.ts_s * np.eye(3)
        a[n:, n:] = np.eye(3)
        b = np.zeros((n + 3, 3))
        b[:n] = m.b[:, :3]                      # psi has no effect
        q = np.zeros((n + 3, n + 3))
        q[:6, :6] = np.diag(np.square(settings.q))
        q[n:, n:] = settings.q_integral ** 2 * np.eye(3)
        r = np.diag(np.square(settings.r))
        p = scipy.linalg.solve_discrete_are(a, b, q, r)
        self.K = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
        self.nx = n
        super().__init__(settings)

    def reset(self) -> None:
        super().reset()
        self._integral = np.zeros(3)

    def _control(self, state, p, v, rp, rv, ra) -> tuple[float, float, float]:
        s = self.settings
        u_ff, phi_ff, theta_ff = _accel_to_input(ra, s.gravity, s.mass_kg)
        x = np.concatenate([p - rp, v - rv])
        if self.nx == 8:
            roll, pitch, yaw_m = frames.euler_from_quat(state.orientation / np.linalg.norm(state.orientation))
            x = np.concatenate([x, [roll - phi_ff, pitch - theta_ff]])
        lim = s.integral_max
        self._integral = np.clip(self._integral + (p - rp) * s.ts_s, -lim, lim)
        du = -self.K @ np.concatenate([x, self._integral])
        return u_ff + du[0], phi_ff + du[1], theta_ff + du[2]
