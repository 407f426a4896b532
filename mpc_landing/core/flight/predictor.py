"""The state monitor's predictor: where the vehicle must be from what it was commanded
(ROS-free).

Frames: positions [m; map], velocities [m/s; map], attitudes (w, x, y, z) FLU -> map. A
per-axis Kalman predictor on position and velocity driven by the commanded acceleration:
collective thrust along the commanded body z, the roll/pitch reaching the vehicle through a
first-order lag, the vertical disturbance, a linear drag (:mod:`state_monitor`).
"""

from __future__ import annotations

import math

#: Largest integration step of the predictor [s].
PREDICT_STEP_S = 0.02


def thrust_direction(q) -> tuple[float, float, float]:
    """Body +z of attitude ``q`` (w, x, y, z) FLU -> map, in ``map``."""
    w, x, y, z = (float(c) for c in q)
    n = w * w + x * x + y * y + z * z
    if n <= 0.0:
        return 0.0, 0.0, 1.0
    s = 2.0 / n
    return s * (x * z + w * y), s * (y * z - w * x), 1.0 - s * (x * x + y * y)


class Predictor:
    """Position/velocity of the vehicle from the commanded acceleration, with covariance.

    t [s]; p, v [m, m/s; map]; a_h: the horizontal thrust acceleration the vehicle has now
    (the command through the attitude lag) [m/s^2; map]; pp, pv, vv: the shared per-axis
    covariance [m^2, m^2/s, m^2/s^2].
    """

    def __init__(self, t: float, p, v, a_h=(0.0, 0.0), pos_var: float = 1e-5,
                 vel_var: float = 1e-2):
        self.t = float(t)
        self.p = [float(x) for x in p]
        self.v = [float(x) for x in v]
        self.a_h = [float(a_h[0]), float(a_h[1])]
        self.pp, self.pv, self.vv = pos_var, 0.0, vel_var

    def copy(self) -> "Predictor":
        out = Predictor.__new__(Predictor)
        out.t, out.p, out.v, out.a_h = self.t, list(self.p), list(self.v), list(self.a_h)
        out.pp, out.pv, out.vv = self.pp, self.pv, self.vv
        return out

    def advance(self, t: float, accel, accel_noise: float, tau: float, drag: float) -> None:
        """Propagate to ``t`` [s] (no-op backwards). ``accel(t) -> (thrust_acc (3,), dz)``:
        the commanded thrust acceleration vector acting at ``t`` [m/s^2; map] and the
        vertical disturbance [m/s^2]."""
        q2 = accel_noise * accel_noise
        while self.t < t - 1e-9:
            dt = min(PREDICT_STEP_S, t - self.t)
            (fx, fy, fz), dz = accel(self.t)
            k = 1.0 - math.exp(-dt / tau)
            ax, ay = self.a_h
            ax += (fx - ax) * k
            ay += (fy - ay) * k
            self.a_h = [ax, ay]
            # The vertical thrust follows the thrust magnitude at once and the lagged tilt.
            f2 = fx * fx + fy * fy + fz * fz
            h2 = ax * ax + ay * ay
            az = math.sqrt(max(f2 - h2, 0.0)) - 9.81 + dz
            p, v = self.p, self.v
            acc = (ax - drag * v[0], ay - drag * v[1], az)
            for i in range(3):
                p[i] += v[i] * dt + 0.5 * acc[i] * dt * dt
                v[i] += acc[i] * dt
            # Covariance of [p, v] per axis: F P F' + G G' q.
            pp, pv, vv = self.pp, self.pv, self.vv
            pp = pp + 2.0 * dt * pv + dt * dt * vv + 0.25 * dt ** 4 * q2
            pv = pv + dt * vv + 0.5 * dt ** 3 * q2
            vv = vv + dt * dt * q2
            self.pp, self.pv, self.vv = pp, pv, vv
            self.t += dt

    def innovation(self, z, r: float) -> tuple[float, float]:
        """(|z - p| [m], its predicted standard deviation [m]) for a position ``z``."""
        d = math.sqrt(sum((float(z[i]) - self.p[i]) ** 2 for i in range(3)))
        return d, math.sqrt(self.pp + r)

    def update(self, z, r: float) -> None:
        """Fuse position ``z`` [m; map] with measurement variance ``r`` [m^2]."""
        s = self.pp + r
        k0, k1 = self.pp / s, self.pv / s
        for i in range(3):
            nu = float(z[i]) - self.p[i]
            self.p[i] += k0 * nu
            self.v[i] += k1 * nu
        pp, pv, vv = self.pp, self.pv, self.vv
        self.pp, self.pv, self.vv = (1.0 - k0) * pp, (1.0 - k0) * pv, vv - k1 * pv
