"""Target estimator: convergence (paper and Kalman), gating, gaps, loss, validation."""

import functools
import math

import numpy as np
import pytest

from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.estimator import (
    EstimatorConfig,
    TargetEstimator,
    extrapolate,
    gaussian_log_likelihood,
)
from mpc_landing.core.flight.types import PoseSample, TargetEstimate

DT = 0.02
P0 = np.array([1.0, 2.0, 0.2])
V = np.array([0.5, -0.3, 0.0])


def truth(t):
    return P0 + V * t


def run_line(est, t_end, noise=0.005, seed=0, t_start=0.0):
    """Feed a constant-velocity platform at 50 Hz; returns the last estimate and errors."""
    rng = np.random.default_rng(seed)
    verr, perr, e = [], [], None
    for k in range(int(round(t_start / DT)), int(round(t_end / DT)) + 1):
        t = k * DT
        e = est.update(t, PoseSample(t, truth(t) + rng.normal(0.0, noise, 3)))
        if t >= t_end - 2.0:
            verr.append(np.linalg.norm(e.velocity - V))
            perr.append(np.linalg.norm(e.position - truth(t)))
    return e, np.sqrt(np.mean(np.square(verr))), np.sqrt(np.mean(np.square(perr)))


@pytest.mark.parametrize("method, v_rms_max, p_rms_max", [
    # Measured over the last 2 s of 10 s, 5 mm noise per axis, 50 Hz, seed 0:
    # kalman cv (q = 0.02): 0.039 m/s, 4.7 mm; paper (2 Hz): 0.029 m/s, 8.9 mm (raw noise).
    ("kalman", 0.06, 0.006),
    ("paper", 0.05, 0.011),
])
def test_converges_on_constant_velocity_platform(method, v_rms_max, p_rms_max):
    est = TargetEstimator(EstimatorConfig(method=method))
    e, v_rms, p_rms = run_line(est, 10.0)
    assert v_rms < v_rms_max and p_rms < p_rms_max
    assert e.detected and e.age == pytest.approx(0.0)
    np.testing.assert_allclose(e.acceleration, 0.0)  # cv and paper carry no acceleration


@pytest.mark.parametrize("method", ["kalman", "paper"])
def test_noise_free_convergence_is_exact(method):
    est = TargetEstimator(EstimatorConfig(method=method))
    e, v_rms, p_rms = run_line(est, 10.0, noise=0.0)
    assert v_rms < 1e-6 and p_rms < 1e-6


def test_constant_acceleration_model_estimates_acceleration():
    a = np.array([0.4, 0.0, 0.0])
    est = TargetEstimator(EstimatorConfig(model="ca", process_noise=0.1))
    for k in range(501):
        t = k * DT
        e = est.update(t, PoseSample(t, P0 + V * t + 0.5 * a * t * t))
    np.testing.assert_allclose(e.acceleration, a, atol=1e-3)
    np.testing.assert_allclose(e.velocity, V + a * 10.0, atol=1e-3)


def test_kalman_gates_a_one_metre_outlier():
    est = TargetEstimator()
    run_line(est, 5.0)
    t = 5.0 + DT
    outlier = truth(t) + np.array([1.0, 0.0, 0.0])
    e = est.update(t, PoseSample(t, outlier))
    assert est.rejected_gate == 1
    assert est.last_mahalanobis > 50.0  # measured 164: ~1 m over a ~6 mm innovation std
    assert np.linalg.norm(e.position - truth(t)) < 0.02  # the outlier left no trace
    # The next good measurement is accepted as usual.
    e = est.update(t + DT, PoseSample(t + DT, truth(t + DT)))
    assert est.rejected_gate == 1 and e.age == pytest.approx(0.0)


def test_paper_method_has_no_gate():
    est = TargetEstimator(EstimatorConfig(method="paper"))
    run_line(est, 2.0, noise=0.0)
    t = 2.0 + DT
    e = est.update(t, PoseSample(t, truth(t) + [1.0, 0.0, 0.0]))
    np.testing.assert_allclose(e.position, truth(t) + [1.0, 0.0, 0.0])  # passed through
    assert est.rejected_gate == 0


def test_persistent_offset_reinitialises_after_gate_reset_count():
    est = TargetEstimator(EstimatorConfig(gate_reset_count=5))
    run_line(est, 3.0, noise=0.0)
    moved = np.array([5.0, 5.0, 0.2])
    for k in range(1, 6):
        t = 3.0 + k * DT
        e = est.update(t, PoseSample(t, moved))
    assert est.rejected_gate == 4
    np.testing.assert_allclose(e.position, moved)


@pytest.mark.parametrize("method, tol", [("kalman", 0.02), ("paper", 0.03)])
def test_prediction_through_a_short_gap(method, tol):
    est = TargetEstimator(EstimatorConfig(method=method))
    run_line(est, 5.0)
    for k in range(1, 16):  # 0.3 s without measurements
        t = 5.0 + k * DT
        e = est.update(t, None)
    assert e.detected and e.age == pytest.approx(0.3)
    # CV prediction over 0.3 s: 15 cm travelled; measured error 4.3 mm (kalman), 1.3 mm
    # (paper, seed 0), from the velocity estimate only.
    assert np.linalg.norm(e.position - truth(t)) < tol
    p, v = est.predict(t)
    np.testing.assert_allclose(p, e.position)
    np.testing.assert_allclose(v, e.velocity)
    # Measurements resume without a reset (same track).
    resets = est.resets
    t += DT
    est.update(t, PoseSample(t, truth(t)))
    assert est.resets == resets


@pytest.mark.parametrize("method", ["kalman", "paper"])
def test_lost_after_lost_timeout(method):
    est = TargetEstimator(EstimatorConfig(method=method, lost_timeout=0.5))
    run_line(est, 2.0)
    e = est.update(2.5, None)
    assert e.detected and e.age == pytest.approx(0.5)
    e = est.update(2.52, None)
    assert not e.detected and e.age == pytest.approx(0.52)
    # A measurement after the loss starts a new track, without gating.
    far = np.array([-1.0, -1.0, 0.2])
    e = est.update(3.0, PoseSample(3.0, far))
    assert e.detected and est.rejected_gate == 0
    np.testing.assert_allclose(e.position, far)


def test_before_first_measurement():
    est = TargetEstimator()
    e = est.update(0.0, None)
    assert not e.detected and math.isinf(e.age)
    with pytest.raises(ValueError, match="no measurement"):
        est.predict(1.0)


def test_predict_is_constant_velocity_extrapolation():
    est = TargetEstimator()
    run_line(est, 3.0, noise=0.0)
    p, v = est.predict(4.0)
    np.testing.assert_allclose(p, truth(4.0), atol=1e-6)
    np.testing.assert_allclose(v, V, atol=1e-6)


def test_extrapolate_hand_values():
    e = TargetEstimate(1.0, np.array([1.0, 0.0, 0.0]), np.array([0.5, 0.0, 0.0]),
                       np.array([0.0, 2.0, 0.0]), True, 0.0)
    p, v = extrapolate(e, 1.5)
    np.testing.assert_allclose(p, [1.25, 0.25, 0.0])
    np.testing.assert_allclose(v, [0.5, 1.0, 0.0])


def test_late_and_out_of_order_measurements():
    est = TargetEstimator()
    est.update(1.0, PoseSample(1.0, P0))
    e = est.update(1.02, PoseSample(0.99, P0))   # older than the state: dropped, counted
    assert est.rejected_stale == 1
    # A measurement stamped before the tick is used at its own stamp, output at the tick.
    est.update(1.04, PoseSample(1.03, P0 + [0.01, 0, 0]))
    assert est.estimate(1.04).age == pytest.approx(0.01)
    assert e.detected


def test_bad_time_and_measurement_raise():
    est = TargetEstimator()
    est.update(1.0, None)
    with pytest.raises(ValueError, match="backwards"):
        est.update(0.9, None)
    with pytest.raises(ValueError, match="non-finite"):
        est.update(1.1, PoseSample(1.1, np.array([math.nan, 0.0, 0.0])))


def test_config_validation_names_the_key():
    with pytest.raises(ConfigError, match="method"):
        EstimatorConfig(method="magic")
    with pytest.raises(ConfigError, match="model"):
        EstimatorConfig(model="cj")
    with pytest.raises(ConfigError, match="lost_timeout"):
        EstimatorConfig(lost_timeout=0.0)
    with pytest.raises(ConfigError, match="gate"):
        EstimatorConfig(gate=0.5)
    with pytest.raises(ConfigError, match="process_noise"):
        from_mapping(EstimatorConfig, {"process_noise": -1.0})
    with pytest.raises(ConfigError, match="cutof_hz"):
        from_mapping(EstimatorConfig, {"cutof_hz": 2.0})


# --- the coordinated-turn model ------------------------------------------------------------

from mpc_landing.core.flight import estimator as est_mod  # noqa: E402


@pytest.mark.parametrize("w", [0.8, -1.3, 1e-9, 0.0])
def test_ct_jacobian_matches_finite_differences(w):
    x = np.array([0.3, -1.2, 0.25, 0.9, -0.4, 0.05, w])
    dt = 0.04
    f = est_mod.ct_jacobian(x, dt)
    num = np.zeros((7, 7))
    for j in range(7):
        h = np.zeros(7)
        h[j] = 1e-6
        num[:, j] = (est_mod.ct_propagate(x + h, dt) - est_mod.ct_propagate(x - h, dt)) / 2e-6
    assert np.allclose(f, num, atol=1e-6)


def test_ct_propagation_stays_on_the_circle():
    r, speed = 1.5, 1.0
    w = speed / r
    x = np.array([r, 0.0, 0.2, 0.0, speed, 0.0, w])       # on a circle about the origin
    for _ in range(100):
        x = est_mod.ct_propagate(x, 0.05)
    assert math.hypot(x[0], x[1]) == pytest.approx(r, abs=1e-9)
    assert math.hypot(x[3], x[4]) == pytest.approx(speed, abs=1e-12)
    assert math.atan2(x[1], x[0]) == pytest.approx(math.remainder(w * 5.0, 2 * math.pi), abs=1e-9)


def _track_circle(model, seconds=8.0, r=1.5, speed=1.0, noise=0.005, seed=3):
    """Velocity and acceleration errors (rms over the last half) on a noisy 50 Hz circle."""
    rng = np.random.default_rng(seed)
    cfg = est_mod.EstimatorConfig(model=model, process_noise=0.02 if model != "ca" else 0.5)
    f = est_mod.TargetEstimator(cfg)
    w = speed / r
    ev, ea, ws = [], [], []
    for k in range(int(seconds * 50)):
        t = k * 0.02
        p = np.array([r * math.cos(w * t), r * math.sin(w * t), 0.2])
        v = np.array([-speed * math.sin(w * t), speed * math.cos(w * t), 0.0])
        a = -w * w * np.array([p[0], p[1], 0.0])
        e = f.update(t, PoseSample(t, p + rng.normal(0.0, noise, 3), np.array([1.0, 0, 0, 0])))
        if t > seconds / 2:
            ev.append(np.linalg.norm(e.velocity - v))
            ea.append(np.linalg.norm(e.acceleration - a))
            if model == "ct":
                ws.append(f._kf.x[6, 0])
    return math.sqrt(np.mean(np.square(ev))), math.sqrt(np.mean(np.square(ea))), ws


def test_ct_follows_a_turning_platform_better_than_cv_and_ca():
    """A 1 m/s circle of 1.5 m radius (0.67 rad/s), 5 mm noise at 50 Hz: the turn model
    estimates the turn rate within 3 % and is at least as good as both linear models on
    velocity (measured: 0.041 m/s rms against cv 0.071, ca 0.042) and better than ca on the
    centripetal acceleration (0.09 m/s^2 against 0.22; cv has none: 0.67)."""
    v_ct, a_ct, ws = _track_circle("ct")
    v_cv, a_cv, _ = _track_circle("cv")
    v_ca, a_ca, _ = _track_circle("ca")
    assert np.mean(ws) == pytest.approx(1.0 / 1.5, rel=0.03)
    assert v_ct < 0.6 * v_cv and v_ct <= v_ca
    assert a_ct < 0.5 * a_ca and a_cv == pytest.approx(1.0 / 1.5, rel=0.01)
    assert v_ct < 0.05 and a_ct < 0.12


@pytest.mark.parametrize("model", ["cv", "ca", "ct"])
def test_process_noise_equals_filterpys_white_noise_model(model):
    """Q written out in dt equals filterpy's Q_continuous_white_noise (ordered by
    derivative, 3 axes), for the jittered intervals of a wall-clock tick."""
    from filterpy.common import Q_continuous_white_noise

    est = TargetEstimator(EstimatorConfig(model=model, process_noise=1.7))
    order = 3 if model == "ca" else 2
    for dt in (0.02, 0.0213, 0.0187, 0.5):
        want = Q_continuous_white_noise(order, dt, 1.7, block_size=3, order_by_dim=False)
        np.testing.assert_allclose(est._process_noise(dt), want, rtol=1e-13, atol=1e-18)


# --- imm: a steady and a manoeuvring constant-acceleration filter -------------------------

IMM = dict(method="kalman", model="imm", process_noise=1.0, imm_process_noise=10.0)


def run_step(cfg, seed, step=2.0, t_step=3.0, t_end=4.0):
    """x at 0.5 m/s, then from t_step an acceleration of ``step`` m/s^2 along x; 5 mm noise
    at 50 Hz. Rows (t, estimated x acceleration, manoeuvre probability)."""
    rng = np.random.default_rng(seed)
    est = TargetEstimator(cfg)
    rows = []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        a = step if t >= t_step else 0.0
        x = 0.5 * t + 0.5 * a * (t - t_step) ** 2
        e = est.update(t, PoseSample(t, np.array([x, 0.2, 0.3]) + rng.normal(0.0, 0.005, 3)))
        rows.append((t, e.acceleration[0], est.manoeuvre_probability))
    return np.array(rows)


@functools.lru_cache(maxsize=None)
def step_figures(cfg, seeds=range(40)):
    """Mean over seeds of (rms acceleration over the steady 1.5-3 s, mean |error| of the
    acceleration over the 0.5 s after a 2 m/s^2 step, the largest manoeuvre probability
    after the step, the mean manoeuvre probability while steady)."""
    s, tr, mu_hi, mu_lo = [], [], [], []
    for seed in seeds:
        o = run_step(cfg, seed)
        steady = (o[:, 0] >= 1.5) & (o[:, 0] < 3.0)
        after = (o[:, 0] >= 3.0) & (o[:, 0] < 3.5)
        s.append(math.sqrt(np.mean(o[steady, 1] ** 2)))
        tr.append(np.mean(np.abs(o[after, 1] - 2.0)))
        mu_hi.append(np.max(o[after, 2]))
        mu_lo.append(np.mean(o[steady, 2]))
    return np.mean(s), np.mean(tr), np.mean(mu_hi), np.mean(mu_lo)


def test_imm_is_quieter_than_its_fast_filter_and_quicker_than_its_slow_one():
    """Measured (40 seeds): steady acceleration rms ca q=1 0.167, imm 0.204, ca q=10 0.428
    m/s^2; mean error over the 0.5 s after a 2 m/s^2 step ca q=1 0.830, imm 0.791, ca q=10
    0.742 m/s^2. The imm sits between its two filters on both."""
    slow = step_figures(EstimatorConfig(method="kalman", model="ca", process_noise=1.0))
    fast = step_figures(EstimatorConfig(method="kalman", model="ca", process_noise=10.0))
    imm = step_figures(EstimatorConfig(**IMM))
    assert imm[0] < 0.6 * fast[0]
    assert slow[0] < imm[0]
    assert fast[1] < imm[1] < slow[1]
    assert math.isnan(slow[2]) and math.isnan(fast[2])


def test_imm_manoeuvre_probability_rises_at_a_step_and_stays_low_on_a_line():
    """On the straight line the manoeuvring filter's probability stays under its time share
    (0.2 / 1.2 = 0.167; measured 0.11); after a 2 m/s^2 step it more than doubles (0.40)."""
    _, _, mu_hi, mu_lo = step_figures(EstimatorConfig(**IMM))
    assert mu_lo < 0.2 / 1.2
    assert mu_hi > 2.0 * mu_lo


def test_imm_switching_keeps_each_mode_by_its_sojourn_time():
    est = TargetEstimator(EstimatorConfig(**IMM, imm_steady_s=2.0, imm_manoeuvre_s=0.25))
    for dt in (0.02, 0.1, 1.0):
        m = est._imm_switching(dt)
        assert m.sum(axis=1) == pytest.approx([1.0, 1.0], abs=1e-15)
        assert m[0, 0] == pytest.approx(math.exp(-dt / 2.0), abs=1e-15)
        assert m[1, 1] == pytest.approx(math.exp(-dt / 0.25), abs=1e-15)
    assert est._imm_stationary() == pytest.approx([2.0 / 2.25, 0.25 / 2.25])


def test_imm_outlier_leaves_no_trace():
    """A 1 m outlier is gated and the imm's state (both filters, the mode probabilities) is
    as if it never came: the estimates afterwards equal a twin's that never saw it."""
    a, b = TargetEstimator(EstimatorConfig(**IMM)), TargetEstimator(EstimatorConfig(**IMM))
    rng = np.random.default_rng(1)
    for k in range(100):
        t = k * DT
        z = truth(t) + rng.normal(0.0, 0.005, 3)
        a.update(t, PoseSample(t, z))
        b.update(t, PoseSample(t, z))
        if k == 60:
            a.update(t + 0.01, PoseSample(t + 0.01, z + np.array([1.0, 0.0, 0.0])))
    assert a.rejected_gate == 1 and b.rejected_gate == 0
    ea, eb = a.estimate(2.0), b.estimate(2.0)
    np.testing.assert_array_equal(ea.position, eb.position)
    np.testing.assert_array_equal(ea.acceleration, eb.acceleration)
    assert a.manoeuvre_probability == b.manoeuvre_probability
    np.testing.assert_array_equal(a.covariance, b.covariance)


def test_imm_tracks_a_line_and_restarts_after_a_loss():
    est = TargetEstimator(EstimatorConfig(**IMM))
    # Measured: 0.060 m/s, 5.3 mm (ca q=1: 0.053 m/s, 5.1 mm; ca q=10: 0.094 m/s, 5.9 mm).
    e, v_rms, p_rms = run_line(est, 10.0)
    assert v_rms < 0.07 and p_rms < 0.006
    assert np.all(np.isfinite(est.covariance))
    # A loss longer than lost_timeout: a new track, the modes back at their time shares.
    t = 10.0 + est.cfg.lost_timeout + 0.1
    est.update(t, PoseSample(t, truth(t)))
    assert est.resets == 2
    assert est.manoeuvre_probability == pytest.approx(0.2 / 1.2)


@pytest.mark.parametrize("changes, key", [
    (dict(imm_process_noise=1.0), "imm_process_noise"),          # not more than process_noise
    (dict(imm_process_noise=0.5), "imm_process_noise"),
    (dict(imm_process_noise=math.nan), "imm_process_noise"),
    (dict(imm_steady_s=0.0), "imm_steady_s"),
    (dict(imm_manoeuvre_s=-0.2), "imm_manoeuvre_s"),
    (dict(imm_manoeuvre_s=math.inf), "imm_manoeuvre_s"),
])
def test_imm_bad_settings_are_named(changes, key):
    with pytest.raises(ConfigError, match=key):
        EstimatorConfig(**{**IMM, **changes})


@pytest.mark.parametrize("seed", range(5))
def test_gaussian_log_likelihood_equals_scipys(seed):
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, 3))
    s = a @ a.T + 1e-4 * np.eye(3)
    y = rng.normal(scale=0.01, size=(3, 1))
    assert gaussian_log_likelihood(y, s) == pytest.approx(
        multivariate_normal.logpdf(y.reshape(-1), cov=s), rel=1e-12, abs=1e-9)
