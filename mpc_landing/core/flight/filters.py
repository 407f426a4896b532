"""Low-pass filters (second and first order) and the paper's "finite difference + low-pass"
differentiator.

Frames touched: none. The filters act component-wise on whatever vector they are given
(positions [m; map], velocities [m/s; map], ...); they never mix components, so the frame
of the output is the frame of the input.

Both filters take explicit stamps ``t`` [s] and compute their own ``dt`` from consecutive
stamps, so they stay exact when samples arrive irregularly (mocap jitter, dropped camera
frames). The continuous prototype is

    H(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2),   wn = 2 pi cutoff_hz,

discretised *exactly* for each actual ``dt`` with the input taken as linear between two
samples (first-order hold): the blocks of the matrix exponential of the augmented system, in
closed form (:func:`foh_transition`). With the default damping 1/sqrt(2) this is a
Butterworth filter and ``cutoff_hz`` is its -3 dB frequency; with any other damping
``cutoff_hz`` is the natural frequency.
"""

from __future__ import annotations

import math

import numpy as np

#: Butterworth damping: maximally flat pass band, -3 dB at the natural frequency.
BUTTERWORTH_DAMPING = 1.0 / math.sqrt(2.0)


def lowpass_gain(f_hz: float, cutoff_hz: float, damping: float = BUTTERWORTH_DAMPING) -> float:
    """Magnitude |H(j 2 pi f)| of the continuous second-order low-pass prototype."""
    r = f_hz / cutoff_hz
    return 1.0 / math.sqrt((1.0 - r * r) ** 2 + (2.0 * damping * r) ** 2)


def lowpass_step_response(t: np.ndarray, cutoff_hz: float,
                          damping: float = BUTTERWORTH_DAMPING) -> np.ndarray:
    """Analytic unit-step response y(t) of the continuous prototype (t [s] since the step)."""
    t = np.asarray(t, dtype=float)
    wn = 2.0 * math.pi * cutoff_hz
    z = damping
    if z < 1.0:
        wd = wn * math.sqrt(1.0 - z * z)
        return 1.0 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1.0 - z * z)
                                            * np.sin(wd * t))
    if z == 1.0:
        return 1.0 - np.exp(-wn * t) * (1.0 + wn * t)
    s = math.sqrt(z * z - 1.0)
    p1, p2 = -wn * (z - s), -wn * (z + s)
    return 1.0 + (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2)


def foh_transition(wn: float, zeta: float, dt: float):
    """Exact first-order-hold transition of the prototype over ``dt`` [s], in closed form.

    For ``x = (y, dy/dt)``, ``x' = A x + b u``, ``A = [[0, 1], [-wn^2, -2 zeta wn]]``,
    ``b = (0, wn^2)`` and ``u`` linear over the interval: returns ``(phi, g_u, g_du)`` with
    ``x(dt) = phi x(0) + g_u u(0) + g_du du/dt``, i.e. ``phi = e^(A dt)``,
    ``g_u = A^-1 (phi - I) b`` and ``g_du = A^-1 (g_u - dt b)``: the blocks of the matrix
    exponential of the augmented system ``[x; u; du/dt]`` (``test_filters`` checks them
    against ``scipy.linalg.expm``), from a few floating-point operations instead of an
    ``expm`` per jittered interval.
    """
    a = zeta * wn                          # e^(A t) = e^(-a t) (c I + s (A + a I))
    w2 = wn * wn
    q2 = a * a - w2                        # (eigenvalue spread / 2)^2
    if q2 < 0.0:
        q = math.sqrt(-q2)
        e = math.exp(-a * dt)
        ec, es = e * math.cos(q * dt), e * math.sin(q * dt) / q
    elif q2 * dt * dt > 1e-12:
        q = math.sqrt(q2)                  # e^(-a t) cosh, sinh: as sums, no overflow
        lo, hi = math.exp((q - a) * dt), math.exp(-(q + a) * dt)
        ec, es = 0.5 * (lo + hi), 0.5 * (lo - hi) / q
    else:                                  # critically damped (to the series)
        e = math.exp(-a * dt)
        ec, es = e * (1.0 + 0.5 * q2 * dt * dt), e * dt * (1.0 + q2 * dt * dt / 6.0)
    p00, p01 = ec + a * es, es
    p10, p11 = -w2 * es, ec - a * es
    if (wn + 2.0 * a) * dt < 0.5:
        # Short interval: the closed forms below cancel; the series of
        # g_u = sum A^k b dt^(k+1)/(k+1)!, g_du = sum A^k b dt^(k+2)/(k+2)! instead.
        v0, v1 = 0.0, w2                   # A^k b
        f = dt                             # dt^(k+1)/(k+1)!
        gu0 = gu1 = gd0 = gd1 = 0.0
        for k in range(24):
            fd = f * dt / (k + 2)
            gu0, gu1 = gu0 + f * v0, gu1 + f * v1
            gd0, gd1 = gd0 + fd * v0, gd1 + fd * v1
            v0, v1 = v1, -w2 * v0 - 2.0 * a * v1
            f = fd
        return ((p00, p01), (p10, p11)), (gu0, gu1), (gd0, gd1)
    # A^-1 = [[-2 a / w2, -1 / w2], [1, 0]]; b = (0, w2)
    v0, v1 = p01 * w2, (p11 - 1.0) * w2    # (phi - I) b
    g_u = ((-2.0 * a * v0 - v1) / w2, v0)
    r0, r1 = g_u[0], g_u[1] - dt * w2      # g_u - dt b
    g_du = ((-2.0 * a * r0 - r1) / w2, r0)
    return ((p00, p01), (p10, p11)), g_u, g_du


def _float_list(u, who: str) -> list:
    """``u`` (a scalar or a 1-D sequence) as a list of Python floats."""
    if type(u) is np.ndarray and u.ndim == 1 and u.dtype == np.float64:
        return u.tolist()
    if type(u) is float:
        return [u]
    arr = np.atleast_1d(np.asarray(u, dtype=float))
    if arr.ndim != 1:
        raise ValueError(f"{who}: expected a scalar or a 1-D vector, got shape {arr.shape}")
    return arr.tolist()


def _all_finite(vals: list) -> bool:
    for v in vals:
        if not math.isfinite(v):
            return False
    return True


class FirstOrderLowPass:
    """First-order low-pass ``dy/dt = (u - y) / tau_s`` with ``dt`` from the stamps, exact for
    an input held over each interval at its newest sample (zero-order hold):
    ``y+ = y + (1 - exp(-dt / tau_s)) (u - y)``. The first sample initialises it on that
    value; a repeated stamp (no time passed) leaves it unchanged. Scalars or 1-D vectors,
    component-wise; :meth:`update` returns a list of floats.
    """

    def __init__(self, tau_s: float) -> None:
        if not (math.isfinite(tau_s) and tau_s > 0.0):
            raise ValueError(f"tau_s: must be a finite number > 0, got {tau_s!r}")
        self.tau_s = float(tau_s)
        self.reset()

    def reset(self) -> None:
        """Forget the state; the next sample re-initialises the filter on its value."""
        self._t: float | None = None
        self._y: list | None = None

    def update(self, t: float, u) -> list:
        """Feed sample ``u`` stamped ``t`` [s]; returns the filtered value. Raises ValueError
        if ``u`` or ``t`` is not finite, ``u`` changes shape, or ``t`` goes backwards."""
        u = _float_list(u, "FirstOrderLowPass.update")
        if not (_all_finite(u) and math.isfinite(t)):
            raise ValueError(f"FirstOrderLowPass.update: non-finite input {u} at {t!r}")
        if self._y is None:
            self._t, self._y = float(t), u
            return list(u)
        if len(u) != len(self._y):
            raise ValueError(f"FirstOrderLowPass.update: input shape {(len(u),)} != "
                             f"{(len(self._y),)}")
        dt = float(t) - self._t
        if dt < 0.0:
            raise ValueError(f"FirstOrderLowPass.update: stamp {t!r} is before {self._t!r}")
        k = 1.0 - math.exp(-dt / self.tau_s)
        self._t, self._y = float(t), [y + k * (x - y) for y, x in zip(self._y, u)]
        return list(self._y)


class SecondOrderLowPass:
    """Exact-discretised second-order low-pass filter with variable ``dt`` from stamps.

    The state per component is (y, dy/dt) of the continuous filter. The first sample
    initialises the filter at rest on that value (no start-up transient from zero), which
    is what a position or velocity filter wants when a track starts.

    Inputs are scalars or 1-D vectors; a scalar is treated as a 1-vector; outputs are
    fresh numpy arrays. The state x (rows y, dy/dt) is a (2, n) array propagated by one
    matrix product per sample, the input terms are added on Python floats (the vectors
    here have 1-3 entries, for which numpy's per-call overhead would dominate).

    Parameters
    ----------
    cutoff_hz
        Natural frequency [Hz] (the -3 dB point for the Butterworth damping).
    damping
        Damping ratio zeta [-], > 0; 1/sqrt(2) Butterworth, 1.0 critically damped.
    """

    def __init__(self, cutoff_hz: float, damping: float = BUTTERWORTH_DAMPING) -> None:
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
            raise ValueError(f"cutoff_hz: must be a finite number > 0, got {cutoff_hz!r}")
        if not (math.isfinite(damping) and damping > 0.0):
            raise ValueError(f"damping: must be a finite number > 0, got {damping!r}")
        self.cutoff_hz = float(cutoff_hz)
        self.damping = float(damping)
        # The exact first-order-hold transition for any dt: foh_transition.
        self._wn = 2.0 * math.pi * self.cutoff_hz
        self._cached_dt: float | None = None
        # Transition of one interval: x+ = phi x + g0 u0 + g1 u1 (see _matrices).
        self._phi = np.eye(2)
        self._g = (0.0, 0.0, 0.0, 0.0)     # g0[0], g0[1], g1[0], g1[1] as floats
        self.reset()

    def reset(self) -> None:
        """Forget the state; the next sample re-initialises the filter at rest."""
        self._t: float | None = None
        self._u: list | None = None        # last input, per component
        self._x: np.ndarray | None = None  # shape (2, n): rows y, dy/dt

    @property
    def initialized(self) -> bool:
        """True once a sample has been seen since the last reset."""
        return self._x is not None

    @property
    def value(self) -> np.ndarray:
        """Current output y (same shape/unit/frame as the input)."""
        if self._x is None:
            raise ValueError("SecondOrderLowPass.value: no sample yet")
        return self._x[0].copy()

    @property
    def rate(self) -> np.ndarray:
        """Current dy/dt of the output (input unit per second)."""
        if self._x is None:
            raise ValueError("SecondOrderLowPass.rate: no sample yet")
        return self._x[1].copy()

    def _matrices(self, dt: float) -> None:
        # Stamps jitter at the 1e-9 s level only through float rounding; reuse the
        # transition when dt is effectively the same as last time (the usual case).
        if self._cached_dt is not None and abs(dt - self._cached_dt) <= 1e-9 * max(dt, 1e-3):
            return
        phi, g_u, g_du = foh_transition(self._wn, self.damping, dt)
        self._phi = np.array(phi)
        # x+ = phi x + g_u u0 + g_du (u1 - u0)/dt
        g1 = (g_du[0] / dt, g_du[1] / dt)
        self._g = (g_u[0] - g1[0], g_u[1] - g1[1], g1[0], g1[1])
        self._cached_dt = dt

    def update(self, t: float, u) -> np.ndarray:
        """Feed sample ``u`` stamped ``t`` [s]; returns the filtered value.

        Raises ValueError if ``u`` is not finite, changes shape, or ``t`` does not
        increase.
        """
        return np.array(self._update(t, _float_list(u, "SecondOrderLowPass.update")))

    def _update(self, t: float, u: list, hold: bool = False) -> list:
        """:meth:`update` on a list of floats, returning a new list (the caller's hot path).
        ``hold``: the input was ``u`` over the whole interval since the previous sample
        (zero-order), not a ramp from the previous input (first-order)."""
        if not _all_finite(u):
            raise ValueError(f"SecondOrderLowPass.update: non-finite input {list(u)}")
        if not math.isfinite(t):
            raise ValueError(f"SecondOrderLowPass.update: non-finite stamp {t!r}")
        if self._x is None:
            self._t, self._u = float(t), list(u)
            self._x = np.array([u, [0.0] * len(u)], dtype=float)
            return list(u)
        if len(u) != len(self._u):
            raise ValueError(f"SecondOrderLowPass.update: input shape {(len(u),)} != "
                             f"{(len(self._u),)}")
        dt = float(t) - self._t
        if dt <= 0.0:
            raise ValueError(f"SecondOrderLowPass.update: stamp {t!r} is not after {self._t!r}")
        self._matrices(dt)
        if hold:
            self._u = list(u)
        a0, a1, b0, b1 = self._g
        # x+ = (phi @ x) + outer(g0, u0) + outer(g1, u1), the outer products per component.
        m0, m1 = (self._phi @ self._x).tolist()
        y_new = [m + a0 * u0 + b0 * u1 for m, u0, u1 in zip(m0, self._u, u)]
        yd_new = [m + a1 * u0 + b1 * u1 for m, u0, u1 in zip(m1, self._u, u)]
        self._x = np.array([y_new, yd_new])
        self._t, self._u = float(t), list(u)
        return y_new


#: A sample interval this fraction longer or shorter than the one before it is uneven:
#: the differentiator holds its difference instead of interpolating it.
IRREGULAR = 0.25


class FilteredDifferentiator:
    """The paper's velocity estimate: finite difference of samples, then a 2nd-order LPF.

    ``update(t, x)`` returns d x / d t [unit of x per s]. The first sample only stores the
    position (the output is zero); the first finite difference over at least
    ``init_baseline_s`` [s] (from that first sample) initialises the low-pass at rest on
    that value so a target already moving is not reported as accelerating from zero, and
    the outputs before it are zero. A baseline keeps noise and stamp jitter out of the
    start: two samples 5 ms apart with 4 mm of noise differ by 1 m/s. A gap longer than
    ``max_dt`` [s] restarts the filter, because a difference over a long gap is an
    average, not a velocity. With ``hold_uneven``, a difference over an interval 25 % off
    the one before is held over its own interval instead of interpolated (below). Inputs
    are scalars or 1-D vectors, as for :class:`SecondOrderLowPass`.
    """

    def __init__(self, cutoff_hz: float, damping: float = BUTTERWORTH_DAMPING,
                 max_dt: float = math.inf, init_baseline_s: float = 0.0,
                 hold_uneven: bool = False) -> None:
        if not (max_dt > 0.0):
            raise ValueError(f"max_dt: must be > 0, got {max_dt!r}")
        if not (init_baseline_s >= 0.0):
            raise ValueError(f"init_baseline_s: must be >= 0, got {init_baseline_s!r}")
        self.max_dt = float(max_dt)
        self.init_baseline_s = float(init_baseline_s)
        self.hold_uneven = bool(hold_uneven)
        self._lpf = SecondOrderLowPass(cutoff_hz, damping)
        self.reset()

    def reset(self) -> None:
        """Forget the last sample and the filter state."""
        self._lpf.reset()
        self._t: float | None = None
        self._x: list | None = None
        self._out: list | None = None

    @property
    def value(self) -> np.ndarray:
        """Last derivative estimate (zeros before the second sample)."""
        if self._x is None:
            raise ValueError("FilteredDifferentiator.value: no sample yet")
        return np.array(self._out)

    def update(self, t: float, x) -> np.ndarray:
        """Feed sample ``x`` stamped ``t`` [s]; returns the filtered derivative."""
        return np.array(self._update(t, _float_list(x, "FilteredDifferentiator.update")))

    def _update(self, t: float, x: list) -> list:
        """:meth:`update` on a list of floats, returning a new list (the caller's hot path)."""
        if not _all_finite(x):
            raise ValueError(f"FilteredDifferentiator.update: non-finite input {list(x)}")
        if self._x is not None and len(x) != len(self._x):
            raise ValueError(f"FilteredDifferentiator.update: input shape {(len(x),)} != "
                             f"{(len(self._x),)}")
        if self._x is None:
            self._t, self._x, self._out = float(t), list(x), [0.0] * len(x)
            self._t0, self._x0 = self._t, list(x)
            self._dt = math.inf
            return list(self._out)
        dt = float(t) - self._t
        if not dt > 0.0:
            raise ValueError(f"FilteredDifferentiator.update: stamp {t!r} is not after {self._t!r}")
        if dt > self.max_dt:
            self.reset()
            return self._update(t, x)
        if not self._lpf.initialized:
            # Not started yet: the difference from the first sample, once long enough.
            base = float(t) - self._t0
            if base < self.init_baseline_s:
                self._t, self._x = float(t), list(x)
                return list(self._out)
            fd = [(a - b) / base for a, b in zip(x, self._x0)]
            self._t, self._x = float(t), list(x)
            self._out = self._lpf._update(t, fd)
            return list(self._out)
        fd = [(a - b) / dt for a, b in zip(x, self._x)]
        self._t, self._x = float(t), list(x)
        # The difference is the mean velocity over (t - dt, t]. Evenly spaced samples: the
        # filter's input is interpolated between consecutive differences (first-order
        # hold). Unevenly spaced ones, with ``hold_uneven`` (the mocap bridge: stamp
        # jitter, a sample lost, a backlog; not the target estimator's camera frames, whose
        # gaps are detections missed, as the paper's differentiator has them): it is held
        # at the difference over that interval, so that its integral is the position's
        # change whatever the spacing; interpolated, a difference over a short interval
        # would last the whole next one (test_timing.py: 20 ms of receipt jitter at 1 m/s).
        # The LPF's own lag dominates: no midpoint correction.
        hold = self.hold_uneven and abs(dt - self._dt) > IRREGULAR * self._dt
        self._dt = dt
        self._out = self._lpf._update(t, fd, hold=hold)
        return list(self._out)
