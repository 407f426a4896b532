"""Inner-loop identification: roll/pitch response as first-order lag plus dead time.

The MPC's ``attitude_lag`` model assumes that the vehicle's roll (and pitch) follows the
commanded roll with ``tau * dy/dt = u(t - delay) - y``; ``tau_attitude_s`` and
``input_delay_s`` are its two numbers. This module fits them from a trace of the
attitude setpoint and the measured attitude (a recorded flight or a step test), ROS-free:

- :func:`fit_fopdt`: dead time by a grid search (``grid_s`` resolution), the lag by a
  bounded scalar search, gain and offset by linear least squares for each candidate
  (gain ~ 1 on a healthy loop, the offset is the trim); fit quality as R² and NRMSE;
- :func:`identify_attitude`: roll and pitch fitted separately and jointly (one tau and one
  delay for both axes, what the vehicle file stores);
- :func:`step_test_trace`: a step test flown by the simulator's plant (hover, a sequence of
  small roll/pitch steps, the setpoints through a link delay, the attitude sampled like
  mocap), used by the tests and by the robustness sweep's calibration.

Angles: [rad], ZYX roll/pitch of the attitude FLU -> ``map`` (setpoint and measurement in
the same convention); times [s] on one clock (the setpoint's issue stamp and the
measurement's sample stamp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import lfilter

#: Searched ranges [s]: dead time, lag.
DELAY_RANGE_S = (0.0, 0.5)
TAU_RANGE_S = (0.01, 1.5)


@dataclass(frozen=True)
class AxisFit:
    """One fitted first-order-plus-dead-time response.

    tau_s: lag [s]; delay_s: dead time [s]; gain [-]; offset [rad]; r2: coefficient of
    determination of the fit [-] (1 = perfect); nrmse: RMS residual over the measured
    signal's standard deviation [-]; rms_rad: RMS residual [rad]; samples: measurements used;
    excitation_rad: standard deviation of the setpoint over the window [rad].
    """

    tau_s: float
    delay_s: float
    gain: float
    offset: float
    r2: float
    nrmse: float
    rms_rad: float
    samples: int
    excitation_rad: float

    def to_json(self) -> dict:
        return {k: round(float(v), 5) if isinstance(v, float) else v
                for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class AttitudeFit:
    """Roll, pitch and the joint fit (one tau, one delay for both axes)."""

    roll: AxisFit | None
    pitch: AxisFit | None
    joint: AxisFit

    def to_json(self) -> dict:
        return {"roll": self.roll.to_json() if self.roll else None,
                "pitch": self.pitch.to_json() if self.pitch else None,
                "joint": self.joint.to_json()}


def _clean(t, y, name: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if t.size != y.size:
        raise ValueError(f"{name}: {t.size} times but {y.size} values")
    keep = np.isfinite(t) & np.isfinite(y)
    t, y = t[keep], y[keep]
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    if t.size < 2:
        raise ValueError(f"{name}: fewer than 2 finite samples")
    return t, y


class _Problem:
    """One or more axes of (setpoint, measurement) on a common uniform grid."""

    def __init__(self, axes, grid_s: float):
        self.h = grid_s
        self.axes = []
        for t_sp, u, t_m, y in axes:
            t_sp, u = _clean(t_sp, u, "setpoint")
            t_m, y = _clean(t_m, y, "measurement")
            t0 = max(t_sp[0], t_m[0])
            t1 = min(t_sp[-1], t_m[-1])
            keep = (t_m >= t0 + DELAY_RANGE_S[1]) & (t_m <= t1)
            if np.count_nonzero(keep) < 20:
                raise ValueError(f"too little overlap of setpoint and measurement: "
                                 f"{np.count_nonzero(keep)} measurements in "
                                 f"[{t0 + DELAY_RANGE_S[1]:.2f}, {t1:.2f}] s (need 20, "
                                 f"the first {DELAY_RANGE_S[1]:g} s of overlap are the "
                                 f"delay search's margin)")
            grid = np.arange(t0, t1 + 0.5 * grid_s, grid_s)
            # The setpoint holds until the next one (zero-order hold, as the autopilot).
            idx = np.clip(np.searchsorted(t_sp, grid, side="right") - 1, 0, len(u) - 1)
            self.axes.append((grid, u[idx], t_m[keep], y[keep]))

    def residual(self, tau: float, delay: float):
        """Least-squares gain and offset per axis set (shared), residuals, SSE."""
        cols, ys = [], []
        for grid, ug, tm, ym in self.axes:
            a = math.exp(-self.h / tau)
            # Exact discretisation of tau y' = u - y with u held over each grid step.
            resp = lfilter([1.0 - a], [1.0, -a], ug, zi=[a * ug[0]])[0]
            resp_m = np.interp(tm - delay, grid, resp)
            cols.append(resp_m)
            ys.append(ym)
        resp_all = np.concatenate(cols)
        y_all = np.concatenate(ys)
        # Offsets per axis (each its trim), one gain.
        n_ax = len(self.axes)
        mat = np.zeros((resp_all.size, 1 + n_ax))
        mat[:, 0] = resp_all
        k = 0
        for i, c in enumerate(cols):
            mat[k:k + c.size, 1 + i] = 1.0
            k += c.size
        coef, *_ = np.linalg.lstsq(mat, y_all, rcond=None)
        res = y_all - mat @ coef
        return coef, res, y_all

    def sse(self, tau: float, delay: float) -> float:
        _, res, _ = self.residual(tau, delay)
        return float(res @ res)


def _fit(problem: _Problem) -> AxisFit:
    h = problem.h

    def best_over(delays, best=None):
        for delay in delays:
            opt = minimize_scalar(lambda tau: problem.sse(tau, delay), bounds=TAU_RANGE_S,
                                  method="bounded", options={"xatol": 1e-4})
            if best is None or opt.fun < best[0]:
                best = (float(opt.fun), float(opt.x), float(delay))
        return best

    # Coarse grid of the dead time (10 grid steps), then every grid step around the best.
    coarse = 10 * h
    best = best_over(np.arange(DELAY_RANGE_S[0], DELAY_RANGE_S[1] + 0.5 * coarse, coarse))
    lo = max(DELAY_RANGE_S[0], best[2] - coarse)
    hi = min(DELAY_RANGE_S[1], best[2] + coarse)
    _, tau, delay = best_over(np.arange(lo, hi + 0.5 * h, h), best)
    coef, res, y = problem.residual(tau, delay)
    # Quality against each axis's own mean (the offsets are fitted per axis).
    centred = np.concatenate([ym - ym.mean() for *_, ym in problem.axes])
    sst = float(centred @ centred)
    sse = float(res @ res)
    r2 = 1.0 - sse / sst if sst > 0 else 0.0
    rms = math.sqrt(sse / res.size)
    std = math.sqrt(sst / res.size)
    exc = float(np.std(np.concatenate([ug for _, ug, _, _ in problem.axes])))
    return AxisFit(tau_s=tau, delay_s=delay, gain=float(coef[0]), offset=float(coef[1]),
                   r2=r2, nrmse=rms / std if std > 0 else math.inf, rms_rad=rms,
                   samples=int(res.size), excitation_rad=exc)


def fit_fopdt(t_setpoint, setpoint, t_measured, measured, grid_s: float = 0.002) -> AxisFit:
    """Fit ``tau y' = gain u(t - delay) - y (+ offset)`` to one axis [s, rad].

    The setpoint is held between its samples; the measurement is compared at its own
    times. Raises ValueError when the trace is too short or not excited.
    """
    if not 1e-4 <= grid_s <= 0.02:
        raise ValueError(f"grid_s: {grid_s} is outside [0.0001, 0.02] s")
    prob = _Problem([(t_setpoint, setpoint, t_measured, measured)], grid_s)
    _check_excited(prob)
    return _fit(prob)


def _check_excited(prob: _Problem, min_std_rad: float = math.radians(0.5)) -> None:
    for _, ug, _, _ in prob.axes:
        if np.std(ug) < min_std_rad:
            raise ValueError(f"setpoint hardly moves (std {math.degrees(np.std(ug)):.2f} deg "
                             f"< {math.degrees(min_std_rad):.1f} deg): nothing to identify; "
                             f"fly small roll/pitch steps (docs/hardware.md)")


def identify_attitude(t_setpoint, roll_sp, pitch_sp, t_measured, roll, pitch,
                      grid_s: float = 0.002) -> AttitudeFit:
    """Roll and pitch fitted separately (an axis without excitation gives None) and
    jointly (one tau and delay, gain shared, an offset per axis) [s, rad]."""
    if not 1e-4 <= grid_s <= 0.02:
        raise ValueError(f"grid_s: {grid_s} is outside [0.0001, 0.02] s")
    fits, usable = {}, []
    for name, u, y in (("roll", roll_sp, roll), ("pitch", pitch_sp, pitch)):
        prob = _Problem([(t_setpoint, u, t_measured, y)], grid_s)
        try:
            _check_excited(prob)
        except ValueError:
            fits[name] = None
            continue
        fits[name] = _fit(prob)
        usable.append((t_setpoint, u, t_measured, y))
    if not usable:
        prob = _Problem([(t_setpoint, roll_sp, t_measured, roll)], grid_s)
        _check_excited(prob)          # raises with the message
    joint = _fit(_Problem(usable, grid_s)) if len(usable) > 1 else fits[
        "roll" if fits["roll"] else "pitch"]
    return AttitudeFit(roll=fits["roll"], pitch=fits["pitch"], joint=joint)


# --- a step test in the simulator ----------------------------------------------------------

#: The default step sequence: (duration [s], roll [deg], pitch [deg]) from hover.
STEP_SEQUENCE = ((0.6, 0.0, 0.0), (0.8, 5.0, 0.0), (0.8, -5.0, 0.0), (0.8, 0.0, 0.0),
                 (0.8, 0.0, 5.0), (0.8, 0.0, -5.0), (0.8, 0.0, 0.0), (0.8, 4.0, 4.0),
                 (0.8, -4.0, -4.0), (0.8, 0.0, 0.0))


@dataclass(frozen=True)
class StepTrace:
    """Setpoints (t_sp [s], roll_sp, pitch_sp [rad]) and sampled attitude (t, roll, pitch)."""

    t_sp: np.ndarray
    roll_sp: np.ndarray
    pitch_sp: np.ndarray
    t: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray

    def identify(self, grid_s: float = 0.002) -> AttitudeFit:
        return identify_attitude(self.t_sp, self.roll_sp, self.pitch_sp, self.t, self.roll,
                                 self.pitch, grid_s)


def step_test_trace(params=None, link_delay_s: float = 0.0, rate_hz: float = 50.0,
                    sample_hz: float = 100.0, steps=STEP_SEQUENCE, noise_std_deg: float = 0.0,
                    seed: int = 0) -> StepTrace:
    """Fly ``steps`` with the simulator's plant from hover at 2 m (ROS-free).

    Setpoints are issued at ``rate_hz`` and act ``link_delay_s`` later; the attitude is
    sampled at ``sample_hz`` (with Gaussian noise of ``noise_std_deg``), stamped at the
    sample time. The thrust is the hover thrust tilt-compensated, so the vehicle stays near
    its altitude over the few seconds of the test.
    """
    from mpc_landing.core.flight import frames
    from mpc_landing.core.flight.types import AttitudeThrustSetpoint
    from mpc_landing.core.sim.quadrotor import QuadrotorPlant, hover_state
    from mpc_landing.core.sim.quadrotor_params import QuadrotorParams

    p = params or QuadrotorParams()
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 2.0]))
    rng = np.random.default_rng(seed)
    dt_sp, dt_m = 1.0 / rate_hz, 1.0 / sample_hz
    # Setpoint times and values.
    t_sp, r_sp, p_sp = [], [], []
    t_cur = 0.0
    for dur, r, pt in steps:
        n = int(round(dur / dt_sp))
        for _ in range(n):
            t_sp.append(t_cur)
            r_sp.append(math.radians(r))
            p_sp.append(math.radians(pt))
            t_cur += dt_sp
    t_sp = np.array(t_sp)
    r_sp, p_sp = np.array(r_sp), np.array(p_sp)
    t_end = t_cur
    # Events: setpoint arrivals (t + delay) and samples, advanced in time order.
    arrivals = [(ts + link_delay_s, i) for i, ts in enumerate(t_sp)]
    samples = np.arange(0.0, t_end + 1e-9, dt_m)
    events = sorted([(ta, 0, i) for ta, i in arrivals if ta <= t_end]
                    + [(ts, 1, j) for j, ts in enumerate(samples)])
    hover_sp = AttitudeThrustSetpoint(0.0, np.array([1.0, 0.0, 0.0, 0.0]), p.hover_thrust)
    pending = hover_sp
    out_t, out_r, out_p = [], [], []
    noise = math.radians(noise_std_deg)
    for te, kind, i in events:
        if te > plant.t + 1e-12:
            plant.step(plant.t, te - plant.t, pending, True)
            pending = None
        if kind == 0:
            r, pt = float(r_sp[i]), float(p_sp[i])
            thrust = p.hover_thrust / max(0.5, math.cos(r) * math.cos(pt))
            pending = AttitudeThrustSetpoint(te, frames.quat_from_euler(r, pt, 0.0), thrust)
        else:
            roll, pitch, _ = plant.state.euler
            out_t.append(te)
            out_r.append(roll + (rng.normal(0.0, noise) if noise else 0.0))
            out_p.append(pitch + (rng.normal(0.0, noise) if noise else 0.0))
    return StepTrace(t_sp, r_sp, p_sp, np.array(out_t), np.array(out_r), np.array(out_p))
