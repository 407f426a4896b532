"""Backstepping position controller: the fourth controller of the paper's section VI-A.

Frames: like the other baselines (:mod:`mpc_landing.core.evaluation.baselines`): inputs in
``map``, the law in the heading frame, output attitude FLU -> ``map`` and normalised thrust.

The design is the standard Lyapunov recursion on the translational chain, per axis, with
the inner attitude loop kept in the chain as a first-order lag of the commanded acceleration
(tau [s]), so the law knows the vehicle cannot tilt instantly::

    e1 = p - p_r                         alpha1 = v_r - k1 e1          e2 = v - alpha1
    alpha2 = d(alpha1)/dt - e1 - k2 e2   e3 = a - alpha2
    a_c = a + tau (d(alpha2)/dt - e2 - k3 e3)

With a' = (a_c - a) / tau this gives e1' = -k1 e1 + e2, e2' = -e1 - k2 e2 + e3,
e3' = -e2 - k3 e3, so V = (e1^2 + e2^2 + e3^2) / 2 has V' = -k1 e1^2 - k2 e2^2 - k3 e3^2 < 0:
the error decays for any k1, k2, k3 > 0 (the reference jerk is taken as zero). This is the
law for x and y, whose acceleration comes through the tilt; a is read from the measured
attitude (a = g z_xy / z_z, z the body's thrust axis). The collective thrust has no slow
lag, so z stops after two steps: a_c = d(alpha1)/dt - e1 - k2 e2 (V = (e1^2 + e2^2) / 2).
A bounded integral of e1 (ki) removes the offset of a wrong hover thrust, as the LQI does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpc_landing.core.evaluation.baselines import (
    BaselineSettings,
    _accel_to_input,
    _Base,
    _heading_vectors,
)
from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import check_positive, check_range


@dataclass(frozen=True)
class BacksteppingSettings(BaselineSettings):
    """Gains per axis group (xy, z) [1/s]; tau_attitude_s the modelled inner-loop lag [s]."""

    name: str = "backstepping"
    tau_attitude_s: float = 0.165   #: [s] as the MPC's flight default assumes
    k1_xy: float = 2.5
    k2_xy: float = 3.0
    k3_xy: float = 4.0
    k1_z: float = 3.0
    k2_z: float = 4.0
    ki: float = 2.0                 #: [1/s^2] integral gain on e1 (0: none)
    integral_max: float = 1.0       #: [m s] anti-windup bound (ki * 1 = 2 m/s^2: a 20 % thrust error)
    integral_zone_m: float = 0.3    #: [m] integrate only while |e1| is below this

    def __post_init__(self):
        self.check_common()
        for f in ("tau_attitude_s", "k1_xy", "k2_xy", "k3_xy",
                  "k1_z", "k2_z", "integral_max", "integral_zone_m"):
            check_positive(f, getattr(self, f))
        check_range("tau_attitude_s", self.tau_attitude_s, 0.0, 1.0, lo_open=True)
        check_range("ki", self.ki, 0.0, 10.0)


class BacksteppingController(_Base):
    """Three-step backstepping through the attitude lag (see the module docstring)."""

    def __init__(self, settings: BacksteppingSettings):
        s = settings
        self._k1 = np.array([s.k1_xy, s.k1_xy, s.k1_z])
        self._k2 = np.array([s.k2_xy, s.k2_xy, s.k2_z])
        self._k3 = np.array([s.k3_xy, s.k3_xy, 0.0])
        super().__init__(settings)

    def reset(self) -> None:
        super().reset()
        self._integral = np.zeros(3)

    def acceleration(self, state) -> np.ndarray:
        """Horizontal acceleration from the measured tilt [m/s^2; heading frame], z = 0."""
        q = state.orientation / np.linalg.norm(state.orientation)
        z_body = _heading_vectors(self._frame_yaw, frames.rotmat_from_quat(q)[:, 2])[0]
        zz = max(float(z_body[2]), 0.2)
        self._cos_tilt = zz
        g = self.settings.gravity
        return np.array([g * z_body[0] / zz, g * z_body[1] / zz, 0.0])

    def _control(self, state, p, v, rp, rv, ra) -> tuple[float, float, float]:
        s = self.settings
        k1, k2, k3 = self._k1, self._k2, self._k3
        e1 = p - rp
        lim = s.integral_max
        # Conditional integration: only near the reference, so a long move winds nothing up.
        near = np.abs(e1) < s.integral_zone_m
        self._integral = np.clip(self._integral + np.where(near, e1, 0.0) * s.ts_s, -lim, lim)
        a = self.acceleration(state)
        ev, ea = v - rv, a - ra
        e2 = ev + k1 * e1
        de1 = e2 - k1 * e1                       # e1'
        alpha2 = ra - k1 * de1 - e1 - k2 * e2   # alpha1' = a_r - k1 e1'
        e3 = a - alpha2
        de2 = e3 - e1 - k2 * e2                  # e2'
        dalpha2 = -k1 * (ea - k1 * de1) - de1 - k2 * de2   # reference jerk = 0; e1'' = e_a - k1 e1'
        a_c = a + s.tau_attitude_s * (dalpha2 - e2 - k3 * e3)
        a_c[2] = alpha2[2]                        # z: two steps (no lag on the thrust)
        a_c -= s.ki * self._integral
        _, phi, theta = _accel_to_input(a_c, s.gravity, s.mass_kg)
        # Thrust for the attitude the vehicle has now, not the commanded one: the inner loop
        # lags, and a thrust sized for the new tilt would climb until the tilt is reached.
        thrust_n = s.mass_kg * (s.gravity + a_c[2]) / self._cos_tilt - s.mass_kg * s.gravity
        return thrust_n, phi, theta
