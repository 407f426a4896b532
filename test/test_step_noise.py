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
    """Of 600 000 steps drawn with the learnt scatter (2 mm of noise, 15 ms of stamp error at
    1.3 m/s: 2.8 times wider along the track), the fraction beyond ``gate()`` in each
    step's own direction is chi-square(3)'s tail at SIGMAS^2 (1.54e-5): counted, not
    assumed (measured 13). A gate that ignored the along-track spread would flag 6 steps in
    10 (measured 374 596)."""
    noise = StepNoise(position_noise_m=0.002)
    noise.stamp_var = 2.0 * 0.015 ** 2
    r = _steps(600_000, 0.002, 0.015, ALONG, seed=2)
    norms = np.linalg.norm(r, axis=1)
    beyond = sum(1 for ri, n in zip(r, norms) if n > noise.gate(ri, ALONG))
    assert 2 <= beyond <= 22                     # expected 9.3
    isotropic = SIGMAS * math.sqrt(noise.noise_var)
    assert int(np.count_nonzero(norms > isotropic)) > 300_000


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
