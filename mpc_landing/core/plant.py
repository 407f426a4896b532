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
  rotating FLU into ``map`` (see :mod:`mpc_landing.core.frames`).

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

from mpc_landing.core import frames
from mpc_landing.core.config import ConfigError, check_positive, check_range, check_vector
from mpc_landing.core.types import AttitudeThrustSetpoint

_DEG = math.pi / 180.0
_SIN45 = math.sqrt(0.5)


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical and inner-loop parameters of the simulated quadrotor (SI units).

    Values not given by the paper come from published AR.Drone 2.0 data, cited per field.
    Where no published number was found, the value is an estimate and says why.

    Rigid body and motors
    ---------------------
    mass : [kg] 0.538, the paper's AR.Drone 2.0 frame with a PX4 board (the m of eq. (17),
        DESIGN section 4).
    gravity : [m/s^2] 9.81, the paper's g.
    inertia : (Ixx, Iyy, Izz) [kg m^2; FLU] (2.237568e-3, 2.985236e-3, 4.80374e-3):
        AR.Drone 2.0 identified values reported by Q. Li, "Grey-box system identification
        of a quadrotor unmanned aerial vehicle", MSc thesis, TU Delft, 2014, as they appear
        in public AR.Drone 2.0 simulation models (an ``ArDrone2`` ``iParameters.m``); that
        identification was done at 0.429 kg. The 0.11 kg PX4 board and battery sit near the
        centre, so the inertia is kept (estimate: a 0.11 kg mass within 3 cm of the CoG
        adds < 1e-4 kg m^2).
    arm_length : [m] 0.1785, motor axis to CoG (same source, AR.Drone 2.0).
    k_f : [N/(rad/s)^2] 8.048e-6, rotor thrust constant of eq. (5) (same source). Check:
        at the hover speed the AR.Drone developer guide reports (28 500 rpm at the motor,
        8.625:1 gear, i.e. 346 rad/s at the rotor) this gives 4 x 0.96 N = 3.9 N, the weight
        of the stock 0.4 kg drone.
    k_tau : [N m/(rad/s)^2] 2.423e-7, rotor drag-torque constant of eq. (6) (same
        source); k_c = k_tau / k_f = 0.030 m.
    motor_tau : [s] 0.025, first-order time constant of the rotor speed. Estimate: no
        AR.Drone figure was found; 20-30 ms is the usual value for brushless motors with
        ~20 cm propellers (the design brief's range).
    hover_thrust : [-] 0.5, normalized collective thrust that holds hover in the
        controller's belief (PX4's MPC_THR_HOVER convention). Full thrust (1.0) is
        ``mass * gravity / hover_thrust`` = 10.6 N, a thrust-to-weight ratio of 2.
        Estimate: the stock AR.Drone hovers near mid-throttle with its 0.4 kg; with the
        heavier 0.538 kg frame the ratio 2 is kept as the brief's default.
    thrust_scale : [-] 1.0, true thrust / believed thrust (k_f and k_tau of the real
        rotors are multiplied by it). 0.98 makes the real vehicle 2 % weaker than the
        controller thinks (a battery sagging, a hover-thrust error).
    drag : (dx, dy, dz) [N s/m; FLU] (0.20, 0.20, 0.10), linear drag force per unit of
        body-frame velocity. Estimate: Parrot's 5 m/s top speed at the 12 deg tilt limit of
        the AR.Drone firmware gives d = m g tan(12 deg) / 5 m/s = 0.22 N s/m horizontally
        (for 0.538 kg); the vertical value is a guess at half of it.

    Inner loop (PX4-like)
    ---------------------
    att_p : (roll, pitch, yaw) [1/s] (5.0, 5.0, 2.8): attitude P gains. PX4's defaults are
        MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8; roll/pitch are lowered to 5.0 because
        this plant has no gyro filtering or ESC delay, with which 6.5 settles a 10 deg step
        in 0.32 s, faster than a real PX4 on this frame; 5.0 gives 0.455 s, inside the
        paper's < 0.6 s and without overshoot.
    yaw_weight : [-] 0.4, PX4's MC_YAW_WEIGHT: yaw is given less priority than tilt.
    rate_max : (roll, pitch, yaw) [rad/s] (3.84, 3.84, 3.49): rate setpoint limits, PX4's
        MC_ROLLRATE_MAX, MC_PITCHRATE_MAX = 220 deg/s, MC_YAWRATE_MAX = 200 deg/s.
    rate_p : (roll, pitch, yaw) [1/s] (20, 20, 10): rate loop P, as angular acceleration
        per rate error (PX4 normalizes torque by its actuator range instead); with the
        25 ms motor lag the roll/pitch rate loop is a well-damped ~28 rad/s loop.
    rate_i : [1/s^2] rate loop I gains; rate_d : [-] rate loop D gains (on the measured
        rate); rate_i_max : [rad/s^2] integrator limit.
    tilt_bias_deg : (roll, pitch) [deg] (0, 0): the attitude estimate of the inner loop is
        off by this rotation (a mis-levelled IMU); the vehicle settles with its true tilt
        off by minus this amount.

    Integration and landing gear
    ----------------------------
    dt_internal : [s] 0.002 (500 Hz), RK4 step and inner-loop period; at most 0.002.
    gear_height : [m] 0.05, landing-gear contact point below the CoG (AR.Drone 2.0 with
        the indoor hull stands a few cm tall; estimate).
    footprint_radius : [m] 0.12, horizontal radius of the gear footprint: the UAV rests on
        the pad as long as its CoG is within the pad square grown by this radius (estimate,
        the motors sit 0.18 m from the centre).
    gear_friction : [-] 0.8, Coulomb friction coefficient of the gear on ground and pad
        (estimate for rubber feet on plywood).
    """

    mass: float = 0.538
    gravity: float = 9.81
    inertia: tuple = (2.237568e-3, 2.985236e-3, 4.80374e-3)
    arm_length: float = 0.1785
    k_f: float = 8.048e-6
    k_tau: float = 2.423e-7
    motor_tau: float = 0.025
    hover_thrust: float = 0.5
    thrust_scale: float = 1.0
    drag: tuple = (0.20, 0.20, 0.10)
    att_p: tuple = (5.0, 5.0, 2.8)
    yaw_weight: float = 0.4
    rate_max: tuple = (220.0 * _DEG, 220.0 * _DEG, 200.0 * _DEG)
    rate_p: tuple = (20.0, 20.0, 10.0)
    rate_i: tuple = (8.0, 8.0, 4.0)
    rate_d: tuple = (0.05, 0.05, 0.0)
    rate_i_max: float = 20.0
    tilt_bias_deg: tuple = (0.0, 0.0)
    dt_internal: float = 0.002
    gear_height: float = 0.05
    footprint_radius: float = 0.12
    gear_friction: float = 0.8

    def __post_init__(self) -> None:
        for name in ("mass", "gravity", "arm_length", "k_f", "k_tau", "rate_i_max"):
            check_positive(name, getattr(self, name))
        check_range("motor_tau", self.motor_tau, 0.001, 0.5)
        check_range("hover_thrust", self.hover_thrust, 0.05, 0.95)
        check_range("thrust_scale", self.thrust_scale, 0.5, 1.5)
        check_range("yaw_weight", self.yaw_weight, 0.0, 1.0, lo_open=True)
        check_range("dt_internal", self.dt_internal, 1e-4, 0.002)
        check_range("gear_height", self.gear_height, 0.0, 1.0)
        check_range("footprint_radius", self.footprint_radius, 0.0, 1.0)
        check_range("gear_friction", self.gear_friction, 0.0, 5.0)
        vectors = {"inertia": 3, "drag": 3, "att_p": 3, "rate_max": 3, "rate_p": 3,
                   "rate_i": 3, "rate_d": 3, "tilt_bias_deg": 2}
        for name, size in vectors.items():
            vec = check_vector(name, getattr(self, name), size)
            object.__setattr__(self, name, vec)
        for i, v in enumerate(self.inertia):
            check_positive(f"inertia[{i}]", v)
        for name in ("att_p", "rate_max", "rate_p"):
            for i, v in enumerate(getattr(self, name)):
                check_positive(f"{name}[{i}]", v)
        for name in ("drag", "rate_i", "rate_d"):
            for i, v in enumerate(getattr(self, name)):
                check_range(f"{name}[{i}]", v, 0.0)
        for i, v in enumerate(self.tilt_bias_deg):
            check_range(f"tilt_bias_deg[{i}]", v, -10.0, 10.0)
        ixx, iyy, izz = self.inertia
        # Triangle inequality of principal moments: anything else is not a rigid body.
        if ixx + iyy < izz * (1 - 1e-9) or iyy + izz < ixx or izz + ixx < iyy:
            raise ConfigError(f"inertia: {self.inertia} violates the triangle inequality")

    @property
    def max_total_thrust(self) -> float:
        """Collective thrust at normalized thrust 1.0, as the controller believes [N]."""
        return self.mass * self.gravity / self.hover_thrust

    @property
    def max_motor_speed(self) -> float:
        """Rotor speed at full thrust [rad/s]."""
        return math.sqrt(self.max_total_thrust / 4.0 / self.k_f)

    @property
    def lever_arm(self) -> float:
        """k_a of eq. (11) for the X frame: arm_length * sin(45 deg) [m]."""
        return self.arm_length * _SIN45

    @property
    def hover_motor_speed(self) -> float:
        """Rotor speed that holds the true vehicle in hover [rad/s]."""
        return math.sqrt(self.mass * self.gravity / 4.0 / (self.k_f * self.thrust_scale))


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


class AttitudeController:
    """PX4-like inner loop: attitude P (mc_att_control) and rate PID (mc_rate_control).

    The attitude law follows PX4's design (Brescianini et al., "Nonlinear quadrocopter
    attitude control", ETH 2013): the tilt (thrust direction) error is corrected at full
    gain and the heading error through a reduced attitude weighted by ``yaw_weight``, so
    a large yaw error never steals authority from roll and pitch. The rate setpoint is
    the quaternion error vector times the P gains, limited. The rate loop turns the rate
    error into an angular acceleration (PID, D on the measurement, clamped integrator),
    times the nominal inertia gives the torque; the allocator inverts eq. (11) with
    roll/pitch before thrust before yaw, like PX4's mixer without airmode.

    All arithmetic is on Python floats: it runs once per internal step. The parameters
    it reads are copied into plain attributes at construction (the params are frozen),
    and the thrust axis of the setpoint is kept until the setpoint changes.
    """

    def __init__(self, params: QuadrotorParams) -> None:
        self.p = params
        self._kp_att = (params.att_p[0], params.att_p[1], params.att_p[2] / params.yaw_weight)
        self._ka = params.lever_arm
        self._kc = params.k_tau / params.k_f
        self._fmax = params.max_total_thrust / 4.0
        self._tmax = params.max_total_thrust
        # Per-step constants of update() / allocate(), unpacked once.
        self._yaw_weight = params.yaw_weight
        self._rate_max = tuple(params.rate_max)
        self._rate_i = tuple(params.rate_i)
        self._rate_i_max = params.rate_i_max
        self._rate_p = tuple(params.rate_p)
        self._rate_d = tuple(params.rate_d)
        self._inertia = tuple(params.inertia)
        self._a4 = 4.0 * self._ka
        self._c4 = 4.0 * self._kc
        br, bp = params.tilt_bias_deg
        if br != 0.0 or bp != 0.0:
            self._q_bias = tuple(frames.quat_from_euler(br * _DEG, bp * _DEG, 0.0))
        else:
            self._q_bias = None
        # Setpoint tuple of the last call and its thrust axis (third column of R) in map.
        self._sp_key = None
        self._sp_axis = (0.0, 0.0, 1.0)
        self.reset()

    def reset(self) -> None:
        """Zero the rate integrators and the D-term memory (PX4 does so while disarmed)."""
        self._integ = [0.0, 0.0, 0.0]
        self._w_prev = None
        self.rate_setpoint = (0.0, 0.0, 0.0)

    def update(self, h: float, q: tuple, w: tuple, q_sp: tuple, thrust: float,
               freeze_integrator: bool = False) -> tuple[float, float, float, float]:
        """One inner-loop period: returns the commanded rotor thrusts f1..f4 [N].

        h: period [s]; q: attitude (w, x, y, z) FLU -> map; w: body rates [rad/s; FLU];
        q_sp: attitude setpoint (unit, w >= 0); thrust: normalized collective 0..1.
        """
        qw, qx, qy, qz = q
        if self._q_bias is not None:
            bw, bx, by, bz = self._q_bias
            qw, qx, qy, qz = (qw * bw - qx * bx - qy * by - qz * bz,
                              qw * bx + qx * bw + qy * bz - qz * by,
                              qw * by - qx * bz + qy * bw + qz * bx,
                              qw * bz + qx * by - qy * bx + qz * bw)
        sw, sx, sy, sz = q_sp
        # Thrust axes (third column of R) of the estimate and of the setpoint, in map.
        ex = 2.0 * (qx * qz + qw * qy)
        ey = 2.0 * (qy * qz - qw * qx)
        ez = 1.0 - 2.0 * (qx * qx + qy * qy)
        if q_sp is not self._sp_key or type(q_sp) is not tuple:
            # A tuple is immutable: the same object means the same setpoint as last step.
            self._sp_key = q_sp
            self._sp_axis = (2.0 * (sx * sz + sw * sy), 2.0 * (sy * sz - sw * sx),
                             1.0 - 2.0 * (sx * sx + sy * sy))
        dx, dy, dz = self._sp_axis
        dot = ex * dx + ey * dy + ez * dz
        if dot > -1.0 + 1e-6:
            # Shortest rotation e -> d (world frame), then applied to the current attitude:
            # the "reduced" setpoint that only corrects the tilt.
            cw = 1.0 + dot
            cx = ey * dz - ez * dy
            cy = ez * dx - ex * dz
            cz = ex * dy - ey * dx
            n = math.sqrt(cw * cw + cx * cx + cy * cy + cz * cz)
            cw, cx, cy, cz = cw / n, cx / n, cy / n, cz / n
            rw = cw * qw - cx * qx - cy * qy - cz * qz
            rx = cw * qx + cx * qw + cy * qz - cz * qy
            ry = cw * qy - cx * qz + cy * qw + cz * qx
            rz = cw * qz + cx * qy - cy * qx + cz * qw
            # Remaining heading rotation red^-1 * sp (a pure z rotation), scaled by yaw_weight.
            yw = rw * sw + rx * sx + ry * sy + rz * sz
            yz = rw * sz - rx * sy + ry * sx - rz * sw
            if yw < 0.0:
                yw, yz = -yw, -yz
            half = self._yaw_weight * math.atan2(yz, yw)
            hw, hz = math.cos(half), math.sin(half)
            tw = rw * hw - rz * hz
            tx = rx * hw + ry * hz
            ty = ry * hw - rx * hz
            tz = rz * hw + rw * hz
        else:
            # Upside-down corner case: the full setpoint already holds the right heading.
            tw, tx, ty, tz = sw, sx, sy, sz
        # Error rotation from the estimate to the target, in the body frame: q^-1 * target.
        e_w = qw * tw + qx * tx + qy * ty + qz * tz
        e_x = qw * tx - qx * tw - qy * tz + qz * ty
        e_y = qw * ty + qx * tz - qy * tw - qz * tx
        e_z = qw * tz - qx * ty + qy * tx - qz * tw
        s = 2.0 if e_w >= 0.0 else -2.0
        kp0, kp1, kp2 = self._kp_att
        rl0, rl1, rl2 = self._rate_max
        # Unrolled per axis: this runs once per internal step and dominates the cost.
        r0 = s * e_x * kp0
        r0 = rl0 if r0 > rl0 else (-rl0 if r0 < -rl0 else r0)
        r1 = s * e_y * kp1
        r1 = rl1 if r1 > rl1 else (-rl1 if r1 < -rl1 else r1)
        r2 = s * e_z * kp2
        r2 = rl2 if r2 > rl2 else (-rl2 if r2 < -rl2 else r2)
        self.rate_setpoint = (r0, r1, r2)

        # Rate PID -> angular acceleration -> torque with the nominal inertia.
        w0, w1, w2 = w
        if self._w_prev is None:
            p0, p1, p2 = w
        else:
            p0, p1, p2 = self._w_prev
        self._w_prev = w
        e0, e1, e2 = r0 - w0, r1 - w1, r2 - w2
        integ = self._integ
        if not freeze_integrator:
            ilim = self._rate_i_max
            ki0, ki1, ki2 = self._rate_i
            i0 = integ[0] + ki0 * e0 * h
            i1 = integ[1] + ki1 * e1 * h
            i2 = integ[2] + ki2 * e2 * h
            integ[0] = ilim if i0 > ilim else (-ilim if i0 < -ilim else i0)
            integ[1] = ilim if i1 > ilim else (-ilim if i1 < -ilim else i1)
            integ[2] = ilim if i2 > ilim else (-ilim if i2 < -ilim else i2)
        kp_r, kd, ii = self._rate_p, self._rate_d, self._inertia
        inv_h = 1.0 / h
        return self.allocate(
            thrust * self._tmax,
            ii[0] * (kp_r[0] * e0 + integ[0] - kd[0] * (w0 - p0) * inv_h),
            ii[1] * (kp_r[1] * e1 + integ[1] - kd[1] * (w1 - p1) * inv_h),
            ii[2] * (kp_r[2] * e2 + integ[2] - kd[2] * (w2 - p2) * inv_h))

    def allocate(self, thrust: float, tx: float, ty: float, tz: float) -> tuple:
        """Invert eq. (11): rotor thrusts [N] for a collective thrust [N] and torques [N m; FLU].

        Priorities as in PX4's mixer without airmode: roll/pitch torques are kept by
        shifting the collective when a rotor saturates, yaw gets what is left.
        """
        fmax = self._fmax
        base = thrust * 0.25
        rx = tx / self._a4
        ry = ty / self._a4
        f1, f2, f3, f4 = base + rx - ry, base - rx - ry, base - rx + ry, base + rx + ry
        hi = max(f1, f2, f3, f4)
        lo = min(f1, f2, f3, f4)
        if hi - lo > fmax:
            # Not even the torques fit: scale them down around mid-range.
            k = fmax / (hi - lo)
            mid = 0.5 * fmax
            f1, f2, f3, f4 = (mid + (f1 - base) * k, mid + (f2 - base) * k,
                              mid + (f3 - base) * k, mid + (f4 - base) * k)
        elif hi > fmax:
            s = hi - fmax
            f1, f2, f3, f4 = f1 - s, f2 - s, f3 - s, f4 - s
        elif lo < 0.0:
            f1, f2, f3, f4 = f1 - lo, f2 - lo, f3 - lo, f4 - lo
        # Yaw: +delta on M1/M3, -delta on M2/M4, limited so no rotor leaves [0, fmax].
        d = tz / self._c4
        if d > 0.0:
            d = min(d, fmax - f1, fmax - f3, f2, f4)
        elif d < 0.0:
            d = max(d, -f1, -f3, f2 - fmax, f4 - fmax)
        return (f1 + d, f2 - d, f3 + d, f4 - d)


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
