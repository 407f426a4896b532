"""The learnt step scatter: what it learns from known noise and stamp errors, what it
refuses to learn from, and the gate it gives."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight.step_noise import CLIP, LAG, SIGMAS, StepNoise

ALONG = np.array([1.3, 0.0, 0.0])          # [m/s; map] the vehicle's velocity


def _steps(n, sigma_p, sigma_t, v, seed=0):
    """Residuals of n steps: two samples' noise per axis, two stamps' error along v."""
    rng = np.random.default_rng(seed)
    r = rng.normal(0.0, math.sqrt(2.0) * sigma_p, (n, 3))
    u = v / np.linalg.norm(v)
    r += np.outer(rng.normal(0.0, math.sqrt(2.0) * sigma_t, n) * np.linalg.norm(v), u)
    return r


@pytest.mark.parametrize("sigma_p", [0.0015, 0.004])
def test_it_learns_the_measurement_noise_from_a_prior_twice_off(sigma_p):
    noise = StepNoise(position_noise_m=0.003)
    for r in _steps(3000, sigma_p, 0.0, ALONG):
        noise.accept(r, ALONG)
    assert noise.position_sd == pytest.approx(sigma_p, rel=0.12)
    assert noise.stamp_sd < 0.003


def test_it_learns_the_stamp_error_along_the_track_only():
    """A receipt-stamping driver: 15 ms of stamp error at 1.3 m/s is 2 cm along the track."""
    noise = StepNoise(position_noise_m=0.003)
    for r in _steps(4000, 0.002, 0.015, ALONG, seed=1):
        noise.accept(r, ALONG)
    assert noise.stamp_sd == pytest.approx(0.015, rel=0.15)
    assert noise.position_sd == pytest.approx(0.002, rel=0.15)
    along = noise.gate((0.01, 0.0, 0.0), ALONG)
    cross = noise.gate((0.0, 0.01, 0.0), ALONG)
    # The gate is SIGMAS standard deviations in each direction.
    assert cross == pytest.approx(SIGMAS * math.sqrt(2.0) * noise.position_sd, rel=1e-9)
    assert along == pytest.approx(SIGMAS * math.sqrt(
        2.0 * noise.position_sd ** 2 + 2.0 * noise.stamp_sd ** 2 * 1.3 ** 2), rel=1e-9)
    # A standing vehicle has no along-track direction: the stamps do not matter.
    assert noise.gate((0.01, 0.0, 0.0), (0.0, 0.0, 0.0)) == pytest.approx(cross, rel=1e-9)


def test_a_brute_force_count_of_gated_noise_matches_the_chi_square():
    """Of a million noise steps, the fraction beyond the gate is chi-square(3)'s tail at
    SIGMAS^2 (1.5e-5 for 5 sigmas): counted, not assumed."""
    noise = StepNoise(position_noise_m=0.002)
    rng = np.random.default_rng(2)
    r = rng.normal(0.0, math.sqrt(2.0) * 0.002, (1_000_000, 3))
    gates = SIGMAS * math.sqrt(noise.noise_var)
    beyond = int(np.count_nonzero(np.linalg.norm(r, axis=1) > gates))
    assert 5 <= beyond <= 35              # expected 15.4


def test_a_faults_first_steps_are_not_learnt_and_one_outlier_is_clipped():
    noise = StepNoise(position_noise_m=0.002)
    var = noise.noise_var
    for _ in range(LAG):
        noise.accept((0.05, 0.05, 0.05), ALONG)    # pending
    noise.forget_pending()                          # the state was lost
    for r in _steps(LAG, 0.002, 0.0, ALONG):
        noise.accept(r, ALONG)
    assert noise.noise_var == var                   # nothing learnt yet
    noise.accept((1.0, 1.0, 1.0), ALONG)           # a 1.7 m outlier, learnt LAG steps on
    for r in _steps(LAG, 0.002, 0.0, ALONG, seed=3):
        noise.accept(r, ALONG)
    assert noise.noise_var <= var * (1.0 + (CLIP ** 2) / 11.0) * 1.5
