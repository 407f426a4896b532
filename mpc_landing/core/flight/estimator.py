"""Target (landing platform) estimator: position, velocity and acceleration from the camera.

Frames touched: ``map`` only. Measurements are the pad centre's top surface [m; map] as
published on ``platform/pose`` (only while the camera sees the pad); estimates are
positions [m; map], velocities [m/s; map] and accelerations [m/s^2; map].

Two methods (docs/design.md, "The paper", "Target velocity"):

- ``paper``: the paper's §IV, tracking mode: the measured position is passed through and
  its velocity is the finite difference of the measurements through a second-order
  low-pass filter (:class:`filters.FilteredDifferentiator`);
- ``kalman``: a filterpy ``KalmanFilter`` with a constant-velocity (``cv``) or
  constant-acceleration (``ca``) model on each axis, continuous white-noise process
  noise, Mahalanobis gating of outliers and prediction through gaps; or ``ct``, a
  coordinated-turn model (an extended Kalman filter on the same filterpy object: state
  [x, y, z, vx, vy, vz, omega], the horizontal velocity turning at the turn rate omega
  [rad/s], z constant-velocity), whose prediction follows the arc a turning robot drives
  and whose acceleration is the centripetal one (-omega vy, omega vx, 0); or ``imm``, an
  interacting multiple model (filterpy ``IMMEstimator``) of two ``ca`` filters, a steady
  one (jerk density ``process_noise``) and a manoeuvring one (``imm_process_noise``),
  switching with mean sojourn times ``imm_steady_s`` and ``imm_manoeuvre_s``: the
  acceleration follows a robot's new turn or speed within a few tenths of a second like
  the fast filter, and is as quiet as the slow one in between.

Both report ``detected = False`` once no measurement was accepted for ``lost_timeout``.
The filter state lives at the stamp of the last measurement; every output is extrapolated
from it to the requested time, so a late measurement or an early tick never corrupts it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.filters import BUTTERWORTH_DAMPING, FilteredDifferentiator
from mpc_landing.core.flight.schema import param, validate
from mpc_landing.core.flight.types import PoseSample, TargetEstimate

METHOD_PAPER = "paper"
METHOD_KALMAN = "kalman"
MODEL_CV = "cv"
MODEL_CA = "ca"
MODEL_CT = "ct"
MODEL_IMM = "imm"
#: Below this turn angle per prediction the coordinated-turn model uses its Taylor series [rad].
_SERIES_BELOW = 1e-4

_EYE3 = np.eye(3)


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of the target estimator (``target_estimator`` node, ``estimator.*``); each
    field declared with its unit, range and reason (:func:`schema.param`). ``[paper]``
    settings apply to method 'paper', ``[kalman]`` ones to 'kalman'."""

    method: str = param(METHOD_KALMAN, "", "'paper' (finite difference + 2nd-order low-pass, "
                        "the paper's §IV) or 'kalman'", choices=(METHOD_PAPER, METHOD_KALMAN))
    lost_timeout: float = param(0.5, "s", "no accepted measurement for this long -> "
                                "detected = false; 0.5 s outlasts a few dropped camera frames "
                                "at 50 Hz without hiding a real loss", "(0, 10]")
    cutoff_hz: float = param(2.0, "Hz", "[paper] low-pass cutoff on the differentiated "
                             "position; the paper does not print it; 2 Hz passes a ground "
                             "robot's manoeuvres and cuts the differentiated camera noise",
                             "(0, 25]")
    damping: float = param(BUTTERWORTH_DAMPING, "-", "[paper] damping ratio of that low-pass "
                           "(Butterworth: 1/sqrt(2))", "(0, 5]")
    max_gap: float = param(0.5, "s", "[paper] a measurement gap longer than this restarts the "
                           "differentiator", "(0, 10]")
    model: str = param(MODEL_CV, "", "[kalman] 'cv' constant velocity or 'ca' constant "
                       "acceleration, per axis; 'ct' coordinated turn (horizontal velocity "
                       "turning at an estimated rate, for platforms that steer); 'imm' an "
                       "interacting multiple model of a steady and a manoeuvring 'ca' filter",
                       choices=(MODEL_CV, MODEL_CA, MODEL_CT, MODEL_IMM))
    process_noise: float = param(0.02, "m^2/s^3 (cv), m^2/s^5 (ca)", "[kalman] spectral "
                                 "density of the white acceleration (cv) or jerk (ca) driving "
                                 "each axis; 0.02 (cv): with 5 mm camera noise at 50 Hz the "
                                 "velocity error is 0.04 m/s rms on a line, a 1 m circle at "
                                 "0.5 m/s and a 1 m/s^2 reversal, on par with the paper's 2 Hz "
                                 "filter; larger values follow manoeuvres faster and pass more "
                                 "noise", "(0, 100]")
    measurement_noise: float = param(0.005, "m", "[kalman] standard deviation of one position "
                                     "measurement per axis; 5 mm for camera positions derived "
                                     "from mocap plus detection jitter", "(0, 1]")
    gate: float = param(4.0, "-", "[kalman] reject a measurement whose Mahalanobis distance to "
                        "the prediction exceeds this; 4.0 ~ the 99.9 % quantile for 3 degrees "
                        "of freedom (sqrt 16.27)", "[1, 100]")
    gate_reset_count: int = param(10, "-", "[kalman] after this many consecutive gated "
                                  "measurements the filter re-initialises on the measurement "
                                  "(the platform really is there; the prediction drifted, e.g. "
                                  "it stopped during a gap)", "[1, 1000]")
    initial_velocity_std: float = param(1.0, "m/s", "[kalman] prior standard deviation of the "
                                        "velocity on the first measurement of a track",
                                        "(0, 10]")
    initial_acceleration_std: float = param(1.0, "m/s^2", "[kalman, ca, imm] prior "
                                            "standard deviation of the acceleration",
                                            "(0, 20]")
    imm_process_noise: float = param(10.0, "m^2/s^5", "[kalman, imm] jerk density of the "
                                     "manoeuvring filter (the steady one's is process_noise), "
                                     "more than process_noise", "(0, 1000]")
    imm_steady_s: float = param(1.0, "s", "[kalman, imm] mean time the platform keeps its "
                                "acceleration before a manoeuvre (the steady filter's mean "
                                "sojourn time; switching probability 1 - exp(-dt / this) per "
                                "prediction of dt)", "(0, 600]")
    imm_manoeuvre_s: float = param(0.2, "s", "[kalman, imm] mean duration of a manoeuvre (the "
                                   "manoeuvring filter's mean sojourn time)", "(0, 600]")

    turn_rate_noise: float = param(0.5, "rad^2/s^3", "[kalman, ct] spectral density of the "
                                   "white noise driving the turn rate; 0.5: a ground robot "
                                   "that changes its turn rate by ~1 rad/s within a second "
                                   "is followed in a few tenths of a second", "(0, 100]")
    initial_turn_rate_std: float = param(0.5, "rad/s", "[kalman, ct] prior standard "
                                         "deviation of the turn rate", "(0, 10]")

    def __post_init__(self) -> None:
        validate(self)
        if self.model == MODEL_IMM and not self.imm_process_noise > self.process_noise:
            raise ConfigError(f"imm_process_noise: {self.imm_process_noise:g} m^2/s^5 must be "
                              f"more than process_noise {self.process_noise:g} (the "
                              f"manoeuvring filter is the faster one)")


def ct_propagate(x: np.ndarray, dt: float) -> np.ndarray:
    """The coordinated-turn motion over ``dt`` [s] of x = [x, y, z, vx, vy, vz, omega]
    [m; m/s; rad/s; map]: the horizontal velocity turns by omega dt, the position follows
    the arc, z moves at vz. Below ``|omega dt| < _SERIES_BELOW`` the closed form is replaced
    by its Taylor series (the closed form divides by omega)."""
    px, py, pz, vx, vy, vz, w = (float(v) for v in x)
    th = w * dt
    if abs(th) < _SERIES_BELOW:
        a, b = th * dt / 2.0, th * th * dt / 6.0            # (1-c)/w and dt - s/w, series
        cc, ss = 1.0 - th * th / 2.0, th
        return np.array([px + (dt - b) * vx - a * vy, py + a * vx + (dt - b) * vy,
                         pz + vz * dt, cc * vx - ss * vy, ss * vx + cc * vy, vz, w])
    s, c = math.sin(th), math.cos(th)
    return np.array([px + (s * vx - (1.0 - c) * vy) / w, py + ((1.0 - c) * vx + s * vy) / w,
                     pz + vz * dt, c * vx - s * vy, s * vx + c * vy, vz, w])


def ct_jacobian(x: np.ndarray, dt: float) -> np.ndarray:
    """d ct_propagate / dx at ``x`` (7 x 7), analytic (its series below ``_SERIES_BELOW``)."""
    vx, vy, w = float(x[3]), float(x[4]), float(x[6])
    f = np.eye(7)
    f[2, 5] = dt
    th = w * dt
    if abs(th) < _SERIES_BELOW:
        t2, t3 = dt * dt, dt * dt * dt
        f[0, 3], f[0, 4] = dt - w * w * t3 / 6.0, -w * t2 / 2.0
        f[1, 3], f[1, 4] = w * t2 / 2.0, dt - w * w * t3 / 6.0
        f[3, 3], f[3, 4] = 1.0 - th * th / 2.0, -th
        f[4, 3], f[4, 4] = th, 1.0 - th * th / 2.0
        f[0, 6] = -vy * t2 / 2.0 - vx * w * t3 / 3.0
        f[1, 6] = vx * t2 / 2.0 - vy * w * t3 / 3.0
        f[3, 6] = -vy * dt - vx * w * t2
        f[4, 6] = vx * dt - vy * w * t2
        return f
    s, c = math.sin(th), math.cos(th)
    f[0, 3], f[0, 4] = s / w, -(1.0 - c) / w
    f[1, 3], f[1, 4] = (1.0 - c) / w, s / w
    f[3, 3], f[3, 4], f[4, 3], f[4, 4] = c, -s, s, c
    f[0, 6] = (dt * (c * vx - s * vy)) / w - (s * vx - (1.0 - c) * vy) / (w * w)
    f[1, 6] = (dt * (s * vx + c * vy)) / w - ((1.0 - c) * vx + s * vy) / (w * w)
    f[3, 6] = -dt * (s * vx + c * vy)
    f[4, 6] = dt * (c * vx - s * vy)
    return f


def extrapolate(est: TargetEstimate, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Position [m; map] and velocity [m/s; map] of ``est`` carried to time ``t`` [s].

    Constant-acceleration kinematics from the estimate's own (p, v, a); this is exactly the
    estimator's mean prediction for the cv/ca models, and it is what a consumer that only
    sees the published estimate (the guidance node) can do.
    """
    dt = float(t) - est.t
    p = np.asarray(est.position, dtype=float)
    v = np.asarray(est.velocity, dtype=float)
    a = np.asarray(est.acceleration, dtype=float)
    return p + v * dt + 0.5 * a * dt * dt, v + a * dt


_LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_likelihood(y: np.ndarray, s: np.ndarray) -> float:
    """log N(y; 0, s) of an innovation ``y`` (k,) or (k, 1) with covariance ``s`` (k, k),
    through the Cholesky factor: what filterpy's ``KalmanFilter.log_likelihood`` computes
    through scipy.stats, in a sixth of the time (``scripts/bench_micro.py``, eleventh
    session, a slow day of this machine: 291-383 us -> 60-65 us a call)."""
    chol = np.linalg.cholesky(s)
    w = np.linalg.solve(chol, np.asarray(y, dtype=float).reshape(-1))
    return -0.5 * (float(w @ w) + len(w) * _LOG_2PI) - float(np.log(np.diag(chol)).sum())


@functools.cache
def _fast_likelihood_filter_class():
    """A filterpy KalmanFilter subclass whose ``log_likelihood`` (which the imm reads every
    update) is :func:`gaussian_log_likelihood` of its innovation; built on first use, so
    that importing this module does not import filterpy."""
    from filterpy.kalman import KalmanFilter

    class FastLikelihoodKalmanFilter(KalmanFilter):
        @property
        def log_likelihood(self):
            if self._log_likelihood is None:
                self._log_likelihood = gaussian_log_likelihood(self.y, self.S)
            return self._log_likelihood

    return FastLikelihoodKalmanFilter


class TargetEstimator:
    """Platform estimator with the API ``update(t, measurement) -> TargetEstimate``.

    Counters: ``accepted``, ``rejected_gate`` (Mahalanobis outliers), ``rejected_stale``
    (measurement not after the last accepted one), ``resets`` (tracks started: the first
    measurement, the first after a loss, and re-initialisations after repeated gating).
    """

    def __init__(self, cfg: EstimatorConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else EstimatorConfig()
        self._ct = self.cfg.model == MODEL_CT
        # States per axis: 2 (cv), 3 (ca, and each filter of imm).
        self._order = 3 if self.cfg.model in (MODEL_CA, MODEL_IMM) else 2
        self._q_cache: tuple[float, np.ndarray] | None = None   # (dt, Q of unit density)
        self.accepted = 0
        self.rejected_gate = 0
        self.rejected_stale = 0
        self.resets = 0
        self._gated_in_row = 0
        self._t_update: float | None = None
        self._t_meas: float | None = None  # stamp of the state (last accepted measurement)
        self.last_mahalanobis = math.nan
        # paper
        self._diff = FilteredDifferentiator(self.cfg.cutoff_hz, self.cfg.damping,
                                            max_dt=self.cfg.max_gap)
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        # kalman
        n = 7 if self._ct else 3 * self._order
        # Imported here: filterpy pulls in scipy.stats (~1.4 s, tens of MB), which the nodes
        # that only read the estimator's settings (node_params) must not pay for.
        from filterpy.kalman import KalmanFilter

        self._kf = KalmanFilter(dim_x=n, dim_z=3)
        self._kf.H = np.hstack([np.eye(3), np.zeros((3, n - 3))])
        self._kf.R = np.eye(3) * self.cfg.measurement_noise ** 2
        # imm: the two filters (steady, manoeuvring); self._kf then holds their combined
        # state and covariance, which every output is extrapolated from.
        self._imm = None
        if self.cfg.model == MODEL_IMM:
            from filterpy.kalman import IMMEstimator

            modes = []
            for _ in range(2):
                f = _fast_likelihood_filter_class()(dim_x=n, dim_z=3)
                f.H, f.R = self._kf.H.copy(), self._kf.R.copy()
                modes.append(f)
            self._imm = IMMEstimator(modes, self._imm_stationary(), np.eye(2))

    # --- public ---------------------------------------------------------------------------

    @property
    def initialized(self) -> bool:
        """True once a measurement has been accepted."""
        return self._t_meas is not None

    def reset(self) -> None:
        """Forget the track; the next measurement starts a new one (no gating)."""
        self._t_meas = None
        self._gated_in_row = 0
        self._diff.reset()

    def update(self, t: float, measurement: PoseSample | None) -> TargetEstimate:
        """Advance to time ``t`` [s] with an optional camera measurement.

        Parameters
        ----------
        t
            Current time [s]; must not decrease between calls.
        measurement
            Pad pose (position [m; map], stamped ``measurement.t`` [s]), or None when the
            camera saw nothing this tick (the estimate is predicted).

        Raises ValueError when ``t`` goes backwards or the measurement is not finite.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"TargetEstimator.update: non-finite time {t!r}")
        if self._t_update is not None and t < self._t_update:
            raise ValueError(f"TargetEstimator.update: time went backwards "
                             f"({t!r} < {self._t_update!r})")
        self._t_update = t
        if measurement is not None:
            self._ingest(measurement)
        return self.estimate(t)

    def estimate(self, t: float) -> TargetEstimate:
        """The estimate at time ``t`` [s] without feeding anything (no state change)."""
        if self._t_meas is None:
            return TargetEstimate(t, np.zeros(3), np.zeros(3), np.zeros(3), False, math.inf)
        # Never extrapolate backwards: a tick stamped before the measurement gets the
        # measurement-time estimate.
        age = max(0.0, t - self._t_meas)
        p, v, a = self._state_at(self._t_meas + age)
        return TargetEstimate(t, p, v, a, age <= self.cfg.lost_timeout, age)

    def predict(self, t_future: float) -> tuple[np.ndarray, np.ndarray]:
        """Predicted position [m; map] and velocity [m/s; map] at ``t_future`` [s].

        For the guidance's re-acquisition search and the horizon preview. Raises
        ValueError before the first measurement.
        """
        if self._t_meas is None:
            raise ValueError("TargetEstimator.predict: no measurement yet")
        p, v, _ = self._state_at(float(t_future))
        return p, v

    @property
    def manoeuvre_probability(self) -> float:
        """[imm] Probability of the manoeuvring filter at the last measurement (NaN for the
        other models)."""
        return float(self._imm.mu[1]) if self._imm is not None else math.nan

    @property
    def covariance(self) -> np.ndarray:
        """[kalman] State covariance at the last measurement (state order p, v[, a] x 3; ct:
        x, y, z, vx, vy, vz, omega)."""
        return self._kf.P.copy()

    # --- internals ------------------------------------------------------------------------

    def _state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        dt = t - self._t_meas
        if self.cfg.method == METHOD_PAPER:
            return self._p + self._v * dt, self._v.copy(), np.zeros(3)
        if self._ct:
            x = ct_propagate(self._kf.x.reshape(-1), dt)
            w = x[6]
            return x[0:3].copy(), x[3:6].copy(), np.array([-w * x[4], w * x[3], 0.0])
        x = (self._transition(dt) @ self._kf.x).reshape(-1)
        p, v = x[0:3], x[3:6]
        a = x[6:9] if self._order == 3 else np.zeros(3)
        return p.copy(), v.copy(), a.copy()

    def _transition(self, dt: float) -> np.ndarray:
        """F = F1 (x) I3 for the state ordered by derivative (p xyz, v xyz, a xyz).

        F1 = [[1, dt], [0, 1]] (cv) or [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]] (ca); the
        Kronecker product is written out (identity plus dt on the super-diagonal blocks),
        which is exact: every other product in it is with 1 or 0.
        """
        n = 3 * self._order
        f = np.eye(n)
        for k in range(n - 3):
            f[k, k + 3] = dt
        if self._order == 3:
            dt2 = 0.5 * dt * dt
            for k in range(3):
                f[k, k + 6] = dt2
        return f

    def _imm_stationary(self) -> np.ndarray:
        """[imm] The mode probabilities the switching settles to: each mode's share of the
        time, [steady, manoeuvring]."""
        ts, tm = self.cfg.imm_steady_s, self.cfg.imm_manoeuvre_s
        return np.array([ts, tm]) / (ts + tm)

    def _imm_switching(self, dt: float) -> np.ndarray:
        """[imm] Mode transition matrix over a prediction of ``dt`` [s] (row: from, column:
        to): each mode kept with probability exp(-dt / its mean sojourn time)."""
        ks = math.exp(-dt / self.cfg.imm_steady_s)
        km = math.exp(-dt / self.cfg.imm_manoeuvre_s)
        return np.array([[ks, 1.0 - ks], [1.0 - km, km]])

    def _process_noise(self, dt: float, density: float | None = None) -> np.ndarray:
        """Q of the white-noise acceleration (cv) or jerk (ca) model on each axis, with the
        state ordered by derivative ([p(3), v(3), a(3)]): filterpy's
        ``Q_continuous_white_noise(order, dt, q, block_size=3, order_by_dim=False)``, written
        out (its polynomials in dt; ``test_estimator`` checks they agree) because the wall-clock
        ticks give a new dt every tick: 3.3-3.5 us instead of filterpy's 19-22 us here
        (``scripts/bench_micro.py``). ``density``: the spectral density, default
        process_noise (imm: each filter's own).

        The last dt's Q of unit density is kept (on a regular clock dt repeats), scaled by
        the density.
        """
        density = self.cfg.process_noise if density is None else density
        if self._q_cache is None or self._q_cache[0] != dt:
            d2, d3 = dt * dt, dt * dt * dt
            if self._order == 2:
                axis = ((d3 / 3.0, d2 / 2.0), (d2 / 2.0, dt))
            else:
                d4, d5 = d3 * dt, d3 * d2
                axis = ((d5 / 20.0, d4 / 8.0, d3 / 6.0), (d4 / 8.0, d3 / 3.0, d2 / 2.0),
                        (d3 / 6.0, d2 / 2.0, dt))
            o = self._order
            unit = (np.array(axis)[:, None, :, None] * _EYE3[None, :, None, :]
                    ).reshape(3 * o, 3 * o)
            self._q_cache = (dt, unit)
        return density * self._q_cache[1]

    def _ingest(self, m: PoseSample) -> None:
        tm = float(m.t)
        z = np.asarray(m.position, dtype=float).reshape(-1)
        if (not math.isfinite(tm) or z.shape != (3,)
                or not all(math.isfinite(v) for v in z.tolist())):
            raise ValueError(f"TargetEstimator: non-finite or malformed measurement "
                             f"t={m.t!r} position={np.asarray(m.position).tolist()}")
        if self._t_meas is not None and tm <= self._t_meas:
            self.rejected_stale += 1
            return
        # A measurement after a loss starts a new track: the old state says nothing
        # trustworthy about where the platform went while unseen.
        if self._t_meas is not None and tm - self._t_meas > self.cfg.lost_timeout:
            self.reset()
        if self.cfg.method == METHOD_PAPER:
            if self._t_meas is None:
                self.resets += 1
            self._v = self._diff.update(tm, z)
            self._p = z.copy()
            self._accept(tm)
            return
        if self._t_meas is None:
            self._init_kalman(z)
            self._accept(tm)
            return
        dt = tm - self._t_meas
        kf, imm = self._kf, self._imm
        # The state before the prediction: an outlier leaves no trace.
        prior = (kf.x.copy(), kf.P.copy())
        prior_imm = None if imm is None else (
            [(f.x.copy(), f.P.copy()) for f in imm.filters], imm.mu.copy())
        if imm is not None:
            # kf holds the combined prediction, as it holds the combined estimate.
            self._predict_imm(dt)
            kf.x, kf.P = imm.x.copy(), imm.P.copy()
        elif self._ct:
            # The EKF prediction: the nonlinear mean, the covariance through the Jacobian.
            f = ct_jacobian(kf.x.reshape(-1), dt)
            kf.x = ct_propagate(kf.x.reshape(-1), dt).reshape(-1, 1)
            kf.P = f @ kf.P @ f.T + self._ct_process_noise(dt)
        else:
            kf.F = self._transition(dt)
            kf.Q = self._process_noise(dt)
            kf.predict()
        innov = z.reshape(3, 1) - kf.H @ kf.x
        s = kf.H @ kf.P @ kf.H.T + kf.R
        d = math.sqrt(float((innov.T @ np.linalg.solve(s, innov)).item()))
        self.last_mahalanobis = d
        if d > self.cfg.gate:
            self._gated_in_row += 1
            if self._gated_in_row < self.cfg.gate_reset_count:
                # Keep the state at the old stamp so the outlier leaves no trace.
                kf.x, kf.P = prior
                if prior_imm is not None:
                    for f, (x, p) in zip(imm.filters, prior_imm[0]):
                        f.x, f.P = x, p
                    imm.mu = prior_imm[1]
                self.rejected_gate += 1
                return
            self._init_kalman(z)
            self._accept(tm)
            return
        if imm is not None:
            imm.update(z.reshape(3, 1))
            kf.x, kf.P = imm.x.copy(), imm.P.copy()
        else:
            kf.update(z.reshape(3, 1))
        self._accept(tm)

    def _predict_imm(self, dt: float) -> None:
        """[imm] Mix and predict both filters over ``dt``: the steady one with process_noise,
        the manoeuvring one with imm_process_noise, the switching over this dt."""
        imm = self._imm
        f_dt = self._transition(dt)
        for f, q in zip(imm.filters, (self.cfg.process_noise, self.cfg.imm_process_noise)):
            f.F = f_dt
            f.Q = self._process_noise(dt, q)
        # The mixing weights from this dt's switching (filterpy computes them at the end of
        # update() from the M of that time; the measurement gaps vary).
        imm.M = self._imm_switching(dt)
        imm._compute_mixing_probabilities()
        imm.predict()

    def _ct_process_noise(self, dt: float) -> np.ndarray:
        """[ct] White acceleration on each axis's (p, v) (the cv model's Q, spectral density
        ``process_noise``) and a random walk of the turn rate (``turn_rate_noise``)."""
        q = np.zeros((7, 7))
        q[:6, :6] = self._process_noise(dt)
        q[6, 6] = self.cfg.turn_rate_noise * dt
        return q

    def _init_kalman(self, z: np.ndarray) -> None:
        if self._ct:
            self._kf.x = np.concatenate([z, np.zeros(4)]).reshape(-1, 1)
            self._kf.P = np.diag([self.cfg.measurement_noise ** 2] * 3
                                 + [self.cfg.initial_velocity_std ** 2] * 3
                                 + [self.cfg.initial_turn_rate_std ** 2])
            self._gated_in_row = 0
            self.resets += 1
            return
        n = 3 * self._order
        x = np.zeros((n, 1))
        x[0:3, 0] = z
        self._kf.x = x
        var = [self.cfg.measurement_noise ** 2, self.cfg.initial_velocity_std ** 2,
               self.cfg.initial_acceleration_std ** 2][: self._order]
        self._kf.P = np.diag(np.repeat(var, 3))
        if self._imm is not None:
            imm = self._imm
            for f in imm.filters:
                f.x, f.P = self._kf.x.copy(), self._kf.P.copy()
            imm.mu = self._imm_stationary()
            imm.x, imm.P = self._kf.x.copy(), self._kf.P.copy()
        self._gated_in_row = 0
        self.resets += 1

    def _accept(self, tm: float) -> None:
        self._t_meas = tm
        self._gated_in_row = 0
        self.accepted += 1
