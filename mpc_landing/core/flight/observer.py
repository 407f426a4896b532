"""Disturbance observer for offset-free MPC: a steady-state Kalman filter on the model.

Frames: the heading frame of :mod:`mpc_landing.core.flight.model` (the caller rotates into it).

The prediction model is augmented with constant disturbances ``d`` (an acceleration
[m/s^2] per axis and, for the attitude-lag model, a roll/pitch offset [rad]):
``[x; d](k+1) = [[A, Bd], [0, I]] [x; d](k) + [B; 0] u(k)``, measured ``y = x`` (mocap gives
position and attitude, the bridge differentiates velocity). Because the MPC predicts with
the *same* augmented model, a constant thrust-scale error, tilt bias or push is estimated
and cancelled with no steady-state error (the mav_control_rw approach). The gain is the
steady-state Kalman gain from the discrete Riccati equation, so one update costs one small
matrix product.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mpc_landing.core.flight.config import check_positive
from mpc_landing.core.flight.model import LinearModel


class DisturbanceObserver:
    """Estimates the disturbance vector of a :class:`LinearModel` from measured states.

    Parameters
    ----------
    model : the prediction model (discrete at ``model.ts``).
    q_state : process noise variance of each physical state per step.
    q_disturbance : random-walk variance of each disturbance per step; larger = faster.
    r_measurement : measurement noise variance of each physical state.
    """

    def __init__(self, model: LinearModel, q_state: float, q_disturbance: float,
                 r_measurement: float):
        check_positive("observer.q_state", q_state)
        check_positive("observer.q_disturbance", q_disturbance)
        check_positive("observer.r_measurement", r_measurement)
        nx, nd = model.nx, model.nd
        self.nx, self.nd = nx, nd
        self.ao = np.block([[model.a, model.bd], [np.zeros((nd, nx)), np.eye(nd)]])
        self.bo = np.vstack([model.b, np.zeros((nd, model.nu))])
        co = np.hstack([np.eye(nx), np.zeros((nx, nd))])
        q = np.diag([q_state] * nx + [q_disturbance] * nd)
        r = np.eye(nx) * r_measurement
        p = scipy.linalg.solve_discrete_are(self.ao.T, co.T, q, r)
        self.gain = p @ co.T @ np.linalg.inv(co @ p @ co.T + r)
        self._co = co
        self.xo: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the estimate; the next update starts from the measurement and d = 0."""
        self.xo = None

    @property
    def disturbance(self) -> np.ndarray:
        """Current disturbance estimate (zeros before the first update)."""
        return np.zeros(self.nd) if self.xo is None else self.xo[self.nx:].copy()

    def update(self, x_meas: np.ndarray, u_applied: np.ndarray | None) -> np.ndarray:
        """Fuse a measured state after ``u_applied`` acted for one step; returns d-hat."""
        if self.xo is None or u_applied is None:
            self.xo = np.concatenate([x_meas, self.disturbance])
            return self.disturbance
        prior = self.ao @ self.xo + self.bo @ u_applied
        self.xo = prior + self.gain @ (x_meas - prior[:self.nx])
        return self.disturbance

    def rotate(self, transform) -> None:
        """Apply ``transform(xo) -> xo`` (a heading change of the frame) to the estimate."""
        if self.xo is not None:
            self.xo = transform(self.xo)
