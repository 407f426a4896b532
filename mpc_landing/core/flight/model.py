"""Linear prediction models of the position dynamics, and the paper's prediction matrices.

Frames: every model here is written in the *heading frame* (``map`` rotated about z by the
yaw setpoint, Z up), where the paper's linearisation at yaw = 0 holds (eq. 16-17).
The controller rotates states into it and the attitude command back out
(:mod:`mpc_landing.core.flight.mpc`).

States (paper): ``x = [x, y, z, vx, vy, vz]`` [m, m/s; heading frame].
Inputs (paper): ``u = [u, phi, theta, psi]``: thrust deviation from hover [N] and ZYX Euler
angles [rad]. Eq. (16) linearised at hover: ``ax = g*theta``, ``ay = -g*phi``,
``az = u/m``; psi has a zero column (the MPC cannot steer it).

The attitude-lag model adds ``[phi, theta]`` [rad] as states following the command with a
first-order lag ``tau`` (the inner attitude loop of PX4), so the horizontal acceleration
comes from the *achieved* attitude, which is what a real attitude loop delivers.

Discretisation is exact zero-order hold from the continuous matrices (``scipy.linalg.expm``),
so eq. (17)'s entries follow from m, g, Ts: ``g Ts^2/2``, ``g Ts``, ``Ts^2/(2m)``, ``Ts/m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from mpc_landing.core.flight.config import check_positive


def zoh(ac: np.ndarray, bc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = Ac x + Bc u`` over ``dt`` [s]."""
    n, m = bc.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = ac
    block[:n, n:] = bc
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A discrete linear model ``x(k+1) = A x(k) + B u(k) + Bd d``, ``y = C x``.

    ``ac``, ``bc``, ``bdc`` are the continuous-time matrices it was built from, kept so that
    the state can be propagated over any interval (delay compensation). ``bd`` maps a
    constant disturbance acceleration vector ``d`` [m/s^2; heading frame] (and, for models
    with attitude states, an attitude offset [rad]) into the states; the disturbance does
    not appear in the outputs.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    ts: float
    ac: np.ndarray
    bc: np.ndarray
    bdc: np.ndarray
    bd: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def nx(self) -> int:
        return self.a.shape[0]

    @property
    def nu(self) -> int:
        return self.b.shape[1]

    @property
    def ny(self) -> int:
        return self.c.shape[0]

    @property
    def nd(self) -> int:
        return self.bd.shape[1]

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, Bd) of the exact ZOH discretisation over ``dt`` [s] (cached per 1e-5 s, at
        most ``DISCRETIZE_CACHE_SIZE`` of them)."""
        key = round(dt, 5)
        hit = self._cache.get(key)
        if hit is None:
            n, m = self.bc.shape
            a, bb = zoh(self.ac, np.hstack([self.bc, self.bdc]), key)
            hit = (a, bb[:, :m], bb[:, m:])
            self._cache[key] = hit
            if len(self._cache) > DISCRETIZE_CACHE_SIZE:
                # Jittered wall-clock intervals give ever new keys: keep the newest.
                self._cache.pop(next(iter(self._cache)))
        return hit


#: Discretisations kept per model (``LinearModel.discretize``; oldest dropped first).
DISCRETIZE_CACHE_SIZE = 4096


def _build(ac, bc, bdc, c, ts, names) -> LinearModel:
    check_positive("ts_s", ts)
    a, bb = zoh(ac, np.hstack([bc, bdc]), ts)
    m = bc.shape[1]
    return LinearModel(a=a, b=bb[:, :m], c=c, ts=ts, ac=ac, bc=bc, bdc=bdc, bd=bb[:, m:],
                       state_names=names[0], input_names=names[1], output_names=names[2],
                       disturbance_names=names[3])


_INPUTS = ("u_thrust", "phi", "theta", "psi")
_OUTPUTS = ("x", "y", "z", "vx", "vy", "vz")


def _drag(drag) -> np.ndarray:
    d = np.zeros(3) if drag is None else np.asarray(drag, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError(f"drag_per_s: expected 3 finite values >= 0, got {drag!r}")
    return d


def paper_model(mass: float, gravity: float, ts: float, drag=None) -> LinearModel:
    """The paper's eq. (17): a double integrator per axis driven by [u, phi, theta, psi].

    mass [kg], gravity [m/s^2], ts [s]. Disturbance: an acceleration [m/s^2] per axis.
    drag: optional linear drag [1/s] per axis (``v' = ... - drag * v``; none in the paper).
    (Eq. 17 as printed has a stray seventh row in A; this is the 6-state model it means.)
    """
    check_positive("mass_kg", mass)
    check_positive("gravity", gravity)
    ac = np.zeros((6, 6))
    ac[0:3, 3:6] = np.eye(3)
    ac[3:6, 3:6] = -np.diag(_drag(drag))
    bc = np.zeros((6, 4))
    bc[3, 2] = gravity          # ax = g * theta
    bc[4, 1] = -gravity         # ay = -g * phi
    bc[5, 0] = 1.0 / mass       # az = u / m
    bdc = np.zeros((6, 3))
    bdc[3:6, :] = np.eye(3)
    return _build(ac, bc, bdc, np.eye(6), ts,
                  (_OUTPUTS, _INPUTS, _OUTPUTS, ("dax", "day", "daz")))


def attitude_lag_model(mass: float, gravity: float, ts: float, tau: float, drag=None) -> LinearModel:
    """Eq. (17) with roll/pitch following their command through a first-order lag.

    States ``[x, y, z, vx, vy, vz, phi, theta]``; ``phi' = (phi_cmd + d_phi - phi)/tau``,
    tau [s] the closed-loop time constant of the inner attitude loop. Disturbances:
    acceleration [m/s^2] per axis, and a roll/pitch offset [rad] of the attitude loop (a
    mis-trimmed vehicle), so both are removed without steady-state error. drag: linear drag
    [1/s] per axis, as in :func:`paper_model`.
    """
    check_positive("mass_kg", mass)
    check_positive("gravity", gravity)
    check_positive("tau_attitude_s", tau)
    ac = np.zeros((8, 8))
    ac[0:3, 3:6] = np.eye(3)
    ac[3:6, 3:6] = -np.diag(_drag(drag))
    ac[3, 7] = gravity
    ac[4, 6] = -gravity
    ac[6, 6] = -1.0 / tau
    ac[7, 7] = -1.0 / tau
    bc = np.zeros((8, 4))
    bc[5, 0] = 1.0 / mass
    bc[6, 1] = 1.0 / tau
    bc[7, 2] = 1.0 / tau
    bdc = np.zeros((8, 5))
    bdc[3:6, 0:3] = np.eye(3)
    bdc[6, 3] = 1.0 / tau
    bdc[7, 4] = 1.0 / tau
    c = np.zeros((6, 8))
    c[:, :6] = np.eye(6)
    return _build(ac, bc, bdc, c, ts,
                  (_OUTPUTS + ("phi", "theta"), _INPUTS, _OUTPUTS,
                   ("dax", "day", "daz", "dphi", "dtheta")))


def augment_delta_u(a: np.ndarray, b: np.ndarray, c: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (20): the Delta-u form with state ``[x(k); u(k-1)]`` and input ``Delta u(k)``."""
    n, m = b.shape
    p = c.shape[0]
    a_aug = np.block([[a, b], [np.zeros((m, n)), np.eye(m)]])
    b_aug = np.vstack([b, np.eye(m)])
    c_aug = np.hstack([c, np.zeros((p, m))])
    return a_aug, b_aug, c_aug


def prediction_matrices(a: np.ndarray, b: np.ndarray, c: np.ndarray, n_p: int, n_c: int
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (26): ``Y = F x(k) + Phi dU`` over ``n_p`` outputs and ``n_c`` input moves.

    ``a, b, c`` are the (augmented) model of eq. (21). ``F`` is (n_p*p, n), ``Phi`` is
    (n_p*p, n_c*m); moves beyond the control horizon are zero (the input is held).
    """
    if not (isinstance(n_p, int) and isinstance(n_c, int)) or n_c < 1 or n_p < n_c:
        raise ValueError(f"horizons: need n_p >= n_c >= 1, got n_p={n_p}, n_c={n_c}")
    n, m = b.shape
    p = c.shape[0]
    if a.shape != (n, n) or c.shape[1] != n:
        raise ValueError(f"model shapes: A {a.shape}, B {b.shape}, C {c.shape} do not agree")
    f = np.zeros((n_p * p, n))
    phi = np.zeros((n_p * p, n_c * m))
    # CA^i B for i = 0..n_p-1 fills every block-Toeplitz diagonal of Phi.
    cab = []
    a_pow = np.eye(n)
    for i in range(n_p):
        cab.append(c @ a_pow @ b)
        a_pow = a_pow @ a
        f[i * p:(i + 1) * p, :] = c @ a_pow
    for i in range(n_p):
        for j in range(min(i + 1, n_c)):
            phi[i * p:(i + 1) * p, j * m:(j + 1) * m] = cab[i - j]
    return f, phi

