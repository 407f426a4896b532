"""The simulated PX4-like inner loop: attitude P -> rate PID -> torques -> motor allocation.

Frames: attitude setpoints and the state's attitude as (w, x, y, z) quaternions FLU -> ``map``;
rates [rad/s; FLU], torques [N m; FLU]. Shaped like PX4's ``mc_att_control`` and
``mc_rate_control``; run once per internal plant step by
:class:`mpc_landing.core.sim.quadrotor.QuadrotorPlant`.
"""

from __future__ import annotations

import math

from mpc_landing.core.flight import frames
from mpc_landing.core.sim.quadrotor_params import _DEG, QuadrotorParams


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
