r"""The simulated quadrotor: rigid body, motors, and a PX4-like inner attitude loop.

This stands in for the lab's SimoDrones model (paper section V): the nonlinear rigid-body
dynamics of eq. (12)-(16), the motor mixing of eq. (11) with first-order motor lag,
linear aerodynamic drag, and an attitude controller shaped like PX4's
``mc_att_control`` (quaternion attitude error -> P -> limited rate setpoint) followed by
``mc_rate_control`` (rate PID -> torques). Its input is what PX4 receives from an offboard
computer: an attitude setpoint and a normalized collective thrust.

Frames touched:

- ``map``: world frame, Z up (ENU-style, REP-103); position [m; map], velocity [m/s; map],
  gravity along -z.
- ``FLU``: body frame (x forward, y left, z up); body rates [rad/s; FLU], torques
  [N m; FLU], drag coefficients per body axis. Attitude is the (w, x, y, z) quaternion
  rotating FLU into ``map`` (see :mod:`mpc_landing.core.flight.frames`).

Motor layout (X frame, the AR.Drone 2.0's), numbered as in the paper's Fig. 1, seen from
above with the nose (+x) up the page and +y to the left::

             +x (front)
      M1 (CW)      M2 (CCW)
            \      /
             \    /
    +y <----  CoG
             /    \
            /      \
      M4 (CCW)     M3 (CW)

M1 front-left, M2 front-right, M3 rear-right, M4 rear-left; M1 and M3 spin clockwise
seen from above, so their drag torque on the body is +z (counter-clockwise). In FLU the
mixing matrix is eq. (11) with one difference: the pitch row changes sign, because with
``map`` Z-up and the ZYX convention of eq. (16) a positive pitch tilts the thrust towards
+x (nose down), which the rear motors (M3, M4) produce. :func:`mixer_matrix` holds it.
The paper writes ``k_a = l``; for an X frame the lever arm about the body x and y axes is
``l sin(45 deg)`` with ``l`` the motor-to-centre distance, which is what is used here.

Time is explicit: :meth:`QuadrotorPlant.step` advances the state by ``dt`` from ``t`` with
fixed-step RK4 at ``params.dt_internal``; nothing reads the wall clock. The inner loop
runs once per internal step (zero-order hold over the step), as PX4's rate loop runs at
its own fixed rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.core.sim.attitude_loop import AttitudeController
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams


def substeps(dt: float, h0: float) -> tuple[int, float]:
    """(n, h): ``dt`` [s] cut into ``n`` equal steps ``h`` of at most ``h0`` (exactly ``h0``
    when ``dt`` is a multiple of it)."""
    n = int(round(dt / h0))
    if n < 1 or abs(n * h0 - dt) > 1e-9:
        n = max(1, math.ceil(dt / h0 - 1e-9))
    return n, dt / n


def mixer_matrix(params: QuadrotorParams) -> np.ndarray:
    """Eq. (11) in FLU: ``[u, tau_x, tau_y, tau_z] = M @ [f1, f2, f3, f4]``.

    Rows: collective thrust [N] along body +z, roll, pitch and yaw torques [N m; FLU].
    The pitch row is the negative of the paper's (see the module docstring), k_a is the
    X-frame lever arm and k_c = k_tau / k_f.
    """
    ka = params.lever_arm
    kc = params.k_tau / params.k_f
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [ka, -ka, -ka, ka],
        [-ka, -ka, ka, ka],
        [kc, -kc, kc, -kc],
    ])


#: Motor positions (x, y) in units of the lever arm, FLU, and spin sign (+1 = CW from above).
MOTOR_LAYOUT = ((1.0, 1.0, 1), (1.0, -1.0, -1), (-1.0, -1.0, 1), (-1.0, 1.0, -1))


@dataclass(frozen=True)
class QuadState:
    """State of the simulated quadrotor at time ``t``.

    t: [s]; position: (3,) CoG [m; map]; velocity: (3,) [m/s; map]; orientation: (4,)
    (w, x, y, z) FLU -> map; body_rates: (3,) [rad/s; FLU]; motor_speeds: (4,) rotor
    speeds of M1..M4 [rad/s].
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    body_rates: np.ndarray = field(default_factory=lambda: np.zeros(3))
    motor_speeds: np.ndarray = field(default_factory=lambda: np.zeros(4))

    @property
    def euler(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) [rad], ZYX."""
        return frames.euler_from_quat(self.orientation)

    @property
    def tilt(self) -> float:
        """Angle between body +z and map +z [rad]."""
        w, x, y, z = self.orientation
        return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))


def hover_state(params: QuadrotorParams, position, yaw: float = 0.0, t: float = 0.0) -> QuadState:
    """Hovering at ``position`` [m; map], heading ``yaw`` [rad], rotors at the true hover speed."""
    w = params.hover_motor_speed
    return QuadState(t=float(t), position=np.array(position, dtype=float),
                     orientation=frames.quat_from_euler(0.0, 0.0, yaw),
                     motor_speeds=np.full(4, w))


class QuadrotorPlant:
    """The nonlinear quadrotor with its inner loop; advanced with explicit time.

    Usage::

        plant = QuadrotorPlant(QuadrotorParams(), hover_state(params, [0, 0, 1.5]))
        plant.step(t, 0.02, AttitudeThrustSetpoint(t, q, 0.5), armed=True)
        plant.state  # QuadState at t + 0.02

    State vector (internal, Python floats): position [m; map], velocity [m/s; map],
    quaternion (w, x, y, z) FLU -> map, body rates [rad/s; FLU]; plus the four rotor
    speeds [rad/s], integrated exactly (first-order lag, command held over a step).
    """

    def __init__(self, params: QuadrotorParams, state0: QuadState | None = None) -> None:
        if not isinstance(params, QuadrotorParams):
            raise ValueError(f"params: expected QuadrotorParams, got {type(params).__name__}")
        self.params = params
        self.controller = AttitudeController(params)
        if state0 is None:
            state0 = QuadState(t=0.0, position=np.array([0.0, 0.0, params.gear_height]))
        self._set_state(state0)
        self.armed = False
        #: Whether the contact model holds the vehicle on a surface (freezes integrators).
        self.grounded = False
        yaw = frames.yaw_from_quat(np.asarray(state0.orientation, dtype=float))
        self._sp_q = tuple(frames.quat_from_euler(0.0, 0.0, yaw))
        self._sp_thrust = 0.0
        self.setpoint: AttitudeThrustSetpoint | None = None
        ixx, iyy, izz = params.inertia
        self._inv_i = (1.0 / ixx, 1.0 / iyy, 1.0 / izz)
        self._gyro = ((iyy - izz) / ixx, (izz - ixx) / iyy, (ixx - iyy) / izz)
        self._kf_true = params.k_f * params.thrust_scale
        self._ka = params.lever_arm
        self._kc = params.k_tau / params.k_f
        self._inv_m = 1.0 / params.mass
        self._g = params.gravity
        self._inv_kf = 1.0 / params.k_f
        self._drag = tuple(params.drag)
        self._has_drag = any(d != 0.0 for d in params.drag)
        self._h_cached = None
        # Rotor speeds of the end of the last step and their wrench (see _substep).
        self._w_end = None
        self._u_end = None

    # -- state ----------------------------------------------------------------------

    def _set_state(self, s: QuadState) -> None:
        pos = np.asarray(s.position, dtype=float).reshape(-1)
        vel = np.asarray(s.velocity, dtype=float).reshape(-1)
        q = frames.quat_normalize(np.asarray(s.orientation, dtype=float))
        wb = np.asarray(s.body_rates, dtype=float).reshape(-1)
        ms = np.asarray(s.motor_speeds, dtype=float).reshape(-1)
        for name, arr, n in (("position", pos, 3), ("velocity", vel, 3),
                             ("body_rates", wb, 3), ("motor_speeds", ms, 4)):
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"state0.{name}: expected {n} finite values, got {arr.tolist()}")
        if not math.isfinite(float(s.t)):
            raise ValueError(f"state0.t: non-finite value {s.t!r}")
        self._t = float(s.t)
        self._x = [*map(float, pos), *map(float, vel), *map(float, q), *map(float, wb)]
        self._w = [float(v) for v in ms]

    @property
    def t(self) -> float:
        """Time of the current state [s]."""
        return self._t

    @property
    def state(self) -> QuadState:
        """Snapshot of the current state (new arrays each call)."""
        x = self._x
        return QuadState(t=self._t, position=np.array(x[0:3]), velocity=np.array(x[3:6]),
                         orientation=np.array(x[6:10]), body_rates=np.array(x[10:13]),
                         motor_speeds=np.array(self._w))

    @property
    def raw(self) -> list:
        """The live internal state list [px, py, pz, vx, vy, vz, qw, qx, qy, qz, p, q, r].

        Read-only fast access for the world's contact model; never keep it across steps.
        """
        return self._x

    def constrain(self, position=None, velocity=None, orientation=None, body_rates=None) -> None:
        """Overwrite parts of the state (used by the contact model of :mod:`world`).

        position [m; map], velocity [m/s; map], orientation (w, x, y, z), body_rates
        [rad/s; FLU]; each a sequence of floats or None to keep it.
        """
        x = self._x
        if position is not None:
            x[0], x[1], x[2] = position
        if velocity is not None:
            x[3], x[4], x[5] = velocity
        if orientation is not None:
            w, a, b, c = orientation
            n = math.sqrt(w * w + a * a + b * b + c * c)
            x[6], x[7], x[8], x[9] = w / n, a / n, b / n, c / n
        if body_rates is not None:
            x[10], x[11], x[12] = body_rates

    # -- stepping -------------------------------------------------------------------

    def _accept_setpoint(self, sp: AttitudeThrustSetpoint) -> None:
        if not isinstance(sp, AttitudeThrustSetpoint):
            raise ValueError(f"setpoint: expected AttitudeThrustSetpoint, got {type(sp).__name__}")
        q = np.asarray(sp.orientation, dtype=float).reshape(-1)
        if q.shape != (4,) or not all(math.isfinite(v) for v in q.tolist()):
            raise ValueError(f"setpoint.orientation: expected 4 finite values, got {q.tolist()}")
        thrust = float(sp.thrust)
        if not math.isfinite(thrust):
            raise ValueError(f"setpoint.thrust: non-finite value {sp.thrust!r}")
        # frames.quat_normalize on floats, with the norm taken as np.linalg.norm does.
        qc = q.ravel(order="K")
        n = math.sqrt(qc.dot(qc))
        if not math.isfinite(n) or n < 1e-9:
            raise ValueError(f"setpoint.orientation: zero-norm quaternion {q.tolist()}")
        w, x, y, z = q.tolist()
        if w / n < 0.0:
            n = -n
        self._sp_q = (w / n, x / n, y / n, z / n)
        # PX4 clamps the offboard thrust to 0..1 the same way.
        self._sp_thrust = min(1.0, max(0.0, thrust))
        self.setpoint = sp

    def step(self, t: float, dt: float, setpoint: AttitudeThrustSetpoint | None, armed: bool,
             external_force=None) -> None:
        """Advance from ``t`` by ``dt`` [s].

        setpoint: new attitude/thrust setpoint, or None to keep the last one.
        armed: motors on; when False the rotors spin down to zero (no thrust).
        external_force: (3,) [N; map] added to the rigid body (wind, contact), held over dt.
        Raises ValueError on a non-finite setpoint, force or time, or a ``t`` that is not
        the plant's current time.
        """
        if not (math.isfinite(t) and math.isfinite(dt)) or dt < 0.0:
            raise ValueError(f"t, dt: expected finite t and dt >= 0, got t={t!r}, dt={dt!r}")
        if abs(t - self._t) > 1e-6:
            raise ValueError(f"t: {t:.9f} is not the plant time {self._t:.9f}")
        if setpoint is not None:
            self._accept_setpoint(setpoint)
        if external_force is None:
            fx = fy = fz = 0.0
        else:
            fx, fy, fz = external_force
            if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
                raise ValueError(f"external_force: non-finite value {list(external_force)}")
        armed = bool(armed)
        if armed and not self.armed:
            self.controller.reset()
        self.armed = armed
        if dt == 0.0:
            return
        n, h = substeps(dt, self.params.dt_internal)
        t_end = self._t + dt
        for _ in range(n):
            self._substep(h, fx, fy, fz)
        self._t = t_end

    def _motor_commands(self, h: float) -> tuple:
        """Rotor speed commands [rad/s] from the inner loop (zero when disarmed)."""
        if not self.armed:
            self.controller.reset()
            return (0.0, 0.0, 0.0, 0.0)
        x = self._x
        thrust = self._sp_thrust
        f = self.controller.update(h, (x[6], x[7], x[8], x[9]), (x[10], x[11], x[12]),
                                   self._sp_q, thrust,
                                   freeze_integrator=self.grounded or thrust < 0.05)
        ikf = self._inv_kf
        # The ESC is commanded with the speed the controller believes gives f (nominal k_f).
        f1, f2, f3, f4 = f
        return (math.sqrt(f1 * ikf) if f1 > 0.0 else 0.0, math.sqrt(f2 * ikf) if f2 > 0.0 else 0.0,
                math.sqrt(f3 * ikf) if f3 > 0.0 else 0.0, math.sqrt(f4 * ikf) if f4 > 0.0 else 0.0)

    def _substep(self, h: float, fx: float, fy: float, fz: float) -> None:
        """One RK4 step of length h with the inner loop's command held.

        Only velocity, attitude and body rates enter the derivative (:meth:`_deriv`), and
        the derivative of the position is the velocity, so the stages carry the 10-state
        y = (v, q, body rates) and the position is advanced with the stage velocities:
        the same RK4 update as carrying the full 13-state.
        """
        c1, c2, c3, c4 = self._motor_commands(h)
        if h != self._h_cached:
            self._h_cached = h
            self._e_half = math.exp(-0.5 * h / self.params.motor_tau)
            self._e_full = self._e_half * self._e_half
        eh, ef = self._e_half, self._e_full
        w1, w2, w3, w4 = self._w
        # Exact first-order lag: speeds at the start, middle and end of the step.
        wm = (c1 + (w1 - c1) * eh, c2 + (w2 - c2) * eh, c3 + (w3 - c3) * eh, c4 + (w4 - c4) * eh)
        we = [c1 + (w1 - c1) * ef, c2 + (w2 - c2) * ef, c3 + (w3 - c3) * ef, c4 + (w4 - c4) * ef]
        wrench = self._wrench
        # The wrench at the start of this step is the one at the end of the last step.
        u0 = self._u_end if self._w is self._w_end else wrench(self._w)
        um = wrench(wm)
        ue = wrench(we)
        x = self._x
        d = self._deriv
        h2 = 0.5 * h
        y1 = x[3:13]
        k1 = d(y1, u0, fx, fy, fz)
        y2 = [a + h2 * b for a, b in zip(y1, k1)]
        k2 = d(y2, um, fx, fy, fz)
        y3 = [a + h2 * b for a, b in zip(y1, k2)]
        k3 = d(y3, um, fx, fy, fz)
        y4 = [a + h * b for a, b in zip(y1, k3)]
        k4 = d(y4, ue, fx, fy, fz)
        h6 = h / 6.0
        px = x[0] + h6 * (y1[0] + 2.0 * (y2[0] + y3[0]) + y4[0])
        py = x[1] + h6 * (y1[1] + 2.0 * (y2[1] + y3[1]) + y4[1])
        pz = x[2] + h6 * (y1[2] + 2.0 * (y2[2] + y3[2]) + y4[2])
        vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = [
            a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y1, k1, k2, k3, k4)]
        # Renormalize the quaternion: RK4 keeps it close to unit but not exactly.
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if qw < 0.0:
            n = -n
        # Keep the same list object: the contact model holds a reference via ``raw``.
        x[:] = (px, py, pz, vx, vy, vz, qw * n, qx * n, qy * n, qz * n, wx, wy, wz)
        self._w = self._w_end = we
        self._u_end = ue
        self._t += h

    def _wrench(self, w) -> tuple:
        """Collective thrust [N] and torques [N m; FLU] of eq. (5)-(11) from rotor speeds."""
        kf = self._kf_true
        w1, w2, w3, w4 = w
        f1, f2, f3, f4 = kf * w1 * w1, kf * w2 * w2, kf * w3 * w3, kf * w4 * w4
        ka, kc = self._ka, self._kc
        return (f1 + f2 + f3 + f4, ka * (f1 - f2 - f3 + f4), ka * (-f1 - f2 + f3 + f4),
                kc * (f1 - f2 + f3 - f4))

    def _deriv(self, y, u: tuple, fx: float, fy: float, fz: float) -> tuple:
        """Time derivative of y = (velocity, quaternion, body rates), eq. (13)-(16).

        y: the 10 floats (vx, vy, vz, qw, qx, qy, qz, p, q, r) of the state after the
        position; u: (thrust [N], torques [N m; FLU]); fx, fy, fz: external force [N; map].
        The position's derivative is the velocity itself (see :meth:`_substep`).
        """
        vx, vy, vz, qw, qx, qy, qz, p, q, r = y
        thrust, tx, ty, tz = u
        # Rotation matrix FLU -> map.
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wx, wy, wz = qw * qx, qw * qy, qw * qz
        r02 = 2.0 * (xz + wy)
        r12 = 2.0 * (yz - wx)
        r22 = 1.0 - 2.0 * (xx + yy)
        ax = thrust * r02 + fx
        ay = thrust * r12 + fy
        az = thrust * r22 + fz
        if self._has_drag:
            r00 = 1.0 - 2.0 * (yy + zz)
            r01 = 2.0 * (xy - wz)
            r10 = 2.0 * (xy + wz)
            r11 = 1.0 - 2.0 * (xx + zz)
            r20 = 2.0 * (xz - wy)
            r21 = 2.0 * (yz + wx)
            dx, dy, dz = self._drag
            # Body-frame velocity R^T v, drag per body axis, back to map.
            bx = -dx * (r00 * vx + r10 * vy + r20 * vz)
            by = -dy * (r01 * vx + r11 * vy + r21 * vz)
            bz = -dz * (r02 * vx + r12 * vy + r22 * vz)
            ax += r00 * bx + r01 * by + r02 * bz
            ay += r10 * bx + r11 * by + r12 * bz
            az += r20 * bx + r21 * by + r22 * bz
        im = self._inv_m
        ii0, ii1, ii2 = self._inv_i
        gy0, gy1, gy2 = self._gyro
        return (ax * im, ay * im, az * im - self._g,
                -0.5 * (qx * p + qy * q + qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q - qx * r + qz * p),
                0.5 * (qw * r + qx * q - qy * p),
                gy0 * q * r + tx * ii0,
                gy1 * p * r + ty * ii1,
                gy2 * p * q + tz * ii2)
