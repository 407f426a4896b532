"""Second-order low-pass and filtered differentiator against analytic references."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from mpc_landing.core.flight.filters import (
    BUTTERWORTH_DAMPING,
    FilteredDifferentiator,
    FirstOrderLowPass,
    SecondOrderLowPass,
    lowpass_gain,
    lowpass_step_response,
)


def run(filt, ts, us):
    return np.array([filt.update(t, u) for t, u in zip(ts, us)])


def steady_amplitude(cutoff_hz, damping, f_hz, dt):
    """Measured steady-state output amplitude for a unit sine of f_hz sampled at dt."""
    filt = SecondOrderLowPass(cutoff_hz, damping)
    n_settle = int(round(3.0 / dt))
    n_meas = int(round(10.0 / f_hz / dt))
    ts = np.arange(n_settle + n_meas) * dt
    ys = run(filt, ts, np.sin(2 * math.pi * f_hz * ts))[:, 0]
    return float(np.max(np.abs(ys[n_settle:])))


def test_dc_gain_is_one_for_vectors():
    filt = SecondOrderLowPass(2.0)
    ts = np.arange(0, 5.0, 0.02)
    u = np.array([1.5, -2.0, 0.25])
    filt.update(-0.02, np.zeros(3))
    ys = run(filt, ts, [u] * len(ts))
    np.testing.assert_allclose(ys[-1], u, atol=1e-9)


def test_analytic_gains():
    # Butterworth: -3 dB at the cutoff, 1/sqrt(99^2 + 200) = 0.0099995 at 10x cutoff.
    assert lowpass_gain(2.0, 2.0) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert lowpass_gain(20.0, 2.0) == pytest.approx(1 / math.sqrt(99 ** 2 + 200), rel=1e-12)
    # Critically damped: |H(j wn)| = 1/2.
    assert lowpass_gain(3.0, 3.0, 1.0) == pytest.approx(0.5, rel=1e-12)


@pytest.mark.parametrize("damping", [BUTTERWORTH_DAMPING, 1.0])
def test_attenuation_at_ten_times_cutoff_matches_analytic(damping):
    # 1 kHz sampling so the discrete response equals the continuous one to < 1 %.
    measured = steady_amplitude(2.0, damping, 20.0, 1e-3)
    assert measured == pytest.approx(lowpass_gain(20.0, 2.0, damping), rel=0.01)
    assert measured < 0.0105  # ~ -40 dB, the 2nd-order roll-off


def test_gain_at_cutoff_is_minus_3db_for_butterworth():
    measured = steady_amplitude(5.0, BUTTERWORTH_DAMPING, 5.0, 1e-3)
    assert measured == pytest.approx(1 / math.sqrt(2), rel=0.005)


@pytest.mark.parametrize("damping", [0.5, BUTTERWORTH_DAMPING, 1.0, 1.5])
def test_step_response_matches_analytic(damping):
    dt = 1e-3
    filt = SecondOrderLowPass(5.0, damping)
    filt.update(-dt, 0.0)
    ts = np.arange(0.0, 1.0, dt)
    ys = run(filt, ts, np.ones_like(ts))[:, 0]
    # First-order hold sees the step as a ramp over the first interval: the response is
    # the continuous one shifted by dt/2, to O(dt^2).
    ref = lowpass_step_response(ts + dt / 2, 5.0, damping)
    assert np.max(np.abs(ys - ref)) < 1e-4
    if damping >= 1.0:
        assert np.max(ys) <= 1.0 + 1e-12  # no overshoot when (over)critically damped
    else:
        overshoot = math.exp(-damping * math.pi / math.sqrt(1 - damping ** 2))
        assert np.max(ys) - 1.0 == pytest.approx(overshoot, abs=1e-4)


def test_exact_for_piecewise_linear_input_with_irregular_dt():
    # FOH discretisation is exact for a ramp, whatever the (irregular) stamps.
    fc, zeta = 1.5, BUTTERWORTH_DAMPING
    filt = SecondOrderLowPass(fc, zeta)
    filt.update(0.0, 0.0)
    rng = np.random.default_rng(3)
    ts = np.cumsum(rng.uniform(0.005, 0.2, size=30))
    ys = run(filt, ts, ts)[:, 0]  # u(t) = t
    for t, y in zip(ts[::5], ys[::5]):
        ref = quad(lambda s: float(lowpass_step_response(s, fc, zeta)), 0.0, t)[0]
        assert y == pytest.approx(ref, abs=1e-9)


def test_first_sample_initialises_at_rest():
    filt = SecondOrderLowPass(2.0)
    assert filt.update(0.0, [3.0]) == pytest.approx([3.0])
    assert filt.update(0.02, [3.0]) == pytest.approx([3.0])
    np.testing.assert_allclose(filt.rate, [0.0], atol=1e-12)


def test_bad_inputs_raise_naming_the_problem():
    with pytest.raises(ValueError, match="cutoff_hz"):
        SecondOrderLowPass(0.0)
    with pytest.raises(ValueError, match="damping"):
        SecondOrderLowPass(1.0, -1.0)
    filt = SecondOrderLowPass(2.0)
    filt.update(0.0, [1.0, 2.0])
    with pytest.raises(ValueError, match="non-finite"):
        filt.update(0.02, [math.nan, 1.0])
    with pytest.raises(ValueError, match="not after"):
        filt.update(0.0, [1.0, 2.0])
    with pytest.raises(ValueError, match="shape"):
        filt.update(0.04, [1.0])


def test_differentiator_of_ramp_converges_to_slope():
    slope = np.array([0.7, -1.3, 0.0])
    diff = FilteredDifferentiator(2.0)
    rng = np.random.default_rng(0)
    ts = np.cumsum(rng.uniform(0.015, 0.025, size=200))  # ~50 Hz with jitter
    out = np.array([diff.update(t, slope * t + [2.0, 1.0, 0.5]) for t in ts])
    np.testing.assert_allclose(out[0], 0.0)      # one sample: no derivative yet
    np.testing.assert_allclose(out[-1], slope, atol=1e-9)
    # Finite differences of a ramp are exact and the low-pass starts at rest on the first
    # one, so the estimate is the slope from the second sample on.
    np.testing.assert_allclose(out[1:], np.tile(slope, (len(ts) - 1, 1)), atol=1e-9)


def test_differentiator_of_velocity_step_settles_like_the_lowpass():
    diff = FilteredDifferentiator(2.0)
    dt = 0.02
    for k in range(10):
        diff.update(k * dt, [0.0])  # at rest
    ts = np.arange(10, 200) * dt
    out = np.array([diff.update(t, [0.5 * (t - 9 * dt)]) for t in ts])[:, 0]
    assert out[-1] == pytest.approx(0.5, abs=1e-6)
    # Lag of a Butterworth at 2 Hz: 63 % reached after ~0.15 s, 90 % after ~0.25 s.
    k90 = int(np.argmax(out >= 0.45))
    assert 0.15 < k90 * dt < 0.35


def test_differentiator_restarts_after_long_gap():
    diff = FilteredDifferentiator(2.0, max_dt=0.1)
    diff.update(0.0, [0.0])
    diff.update(0.02, [0.02])
    assert diff.update(1.0, [5.0]) == pytest.approx([0.0])  # restarted, not 5 m/s


@settings(max_examples=30, deadline=None)
@given(st.floats(0.2, 20.0), st.floats(0.3, 2.0), st.floats(-100.0, 100.0))
def test_constant_input_is_a_fixed_point(fc, zeta, value):
    filt = SecondOrderLowPass(fc, zeta)
    filt.update(0.0, value)
    for k in range(1, 20):
        y = filt.update(k * 0.013, value)
    assert y[0] == pytest.approx(value, abs=1e-9 * max(1.0, abs(value)))


@pytest.mark.parametrize("zeta", [0.05, 0.3, BUTTERWORTH_DAMPING, 1.0, 1.0 + 1e-9, 1.5, 4.0])
def test_closed_form_transition_equals_the_matrix_exponential(zeta):
    """foh_transition (closed form, series for short intervals) against expm of the
    augmented [x; u; du/dt] system, from 0.1 us to 1 s and 0.5 to 200 Hz."""
    from scipy.linalg import expm

    from mpc_landing.core.flight.filters import foh_transition

    for fc in (0.5, 5.0, 30.0, 200.0):
        wn = 2 * math.pi * fc
        aug = np.zeros((4, 4))
        aug[0:2, 0:2] = [[0.0, 1.0], [-wn * wn, -2 * zeta * wn]]
        aug[0:2, 2] = [0.0, wn * wn]
        aug[2, 3] = 1.0
        for dt in (1e-7, 1e-6, 1e-4, 1e-3, 0.0101, 0.05, 0.2, 1.0):
            e = expm(aug * dt)
            phi, g_u, g_du = foh_transition(wn, zeta, dt)
            for got, want in ((phi, e[0:2, 0:2]), (g_u, e[0:2, 2]), (g_du, e[0:2, 3])):
                scale = max(np.abs(want).max(), 1e-3)
                assert np.max(np.abs(np.array(got) - want)) <= 1e-9 * scale, (fc, dt)


# --- first order -----------------------------------------------------------------------------

def test_first_order_step_response_is_exact_at_irregular_stamps():
    """A unit step held from t = 0: y(t) = 1 - exp(-t / tau) at every stamp, whatever the
    intervals (the zero-order hold is exact for a held input)."""
    lp = FirstOrderLowPass(0.5)
    assert lp.update(0.0, [0.0, 2.0]) == [0.0, 2.0]          # initialised on the sample
    t = 0.0
    for dt in (0.02, 0.013, 0.3, 0.001, 0.2):
        t += dt
        y = lp.update(t, [1.0, 2.0])
        assert y[0] == pytest.approx(1.0 - math.exp(-t / 0.5), rel=1e-12)
        assert y[1] == pytest.approx(2.0, rel=1e-15)         # a constant stays put


def test_first_order_repeated_stamp_changes_nothing_and_reset_restarts():
    lp = FirstOrderLowPass(0.5)
    lp.update(0.0, 0.0)
    y = lp.update(0.1, 1.0)
    assert lp.update(0.1, 5.0) == y                           # no time passed
    lp.reset()
    assert lp.update(0.2, 5.0) == [5.0]


def test_first_order_bad_inputs_raise_naming_the_problem():
    for tau in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="tau_s"):
            FirstOrderLowPass(tau)
    lp = FirstOrderLowPass(0.5)
    lp.update(1.0, [0.0, 0.0])
    with pytest.raises(ValueError, match="before"):
        lp.update(0.5, [0.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        lp.update(2.0, [0.0])
    with pytest.raises(ValueError, match="non-finite"):
        lp.update(2.0, [math.nan, 0.0])
