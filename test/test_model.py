"""The prediction model and matrices against the paper's numbers and brute force."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight.model import (
    attitude_lag_model,
    augment_delta_u,
    paper_model,
    prediction_matrices,
)


def sig4(x):
    """Round to 4 significant digits, as the paper prints eq. (17)."""
    return float(f"{x:.4g}")


def test_eq17_entries_from_parameters():
    m = paper_model(0.538, 9.81, 0.02)
    assert sig4(m.b[0, 2]) == 0.001962          # g Ts^2 / 2 (theta -> x)
    assert sig4(m.b[1, 1]) == -0.001962         # -g Ts^2 / 2 (phi -> y)
    assert sig4(m.b[2, 0]) == 0.0003717         # Ts^2 / (2 m)
    assert sig4(m.b[3, 2]) == 0.1962            # g Ts
    assert sig4(m.b[4, 1]) == -0.1962
    assert sig4(m.b[5, 0]) == sig4(0.03717)     # Ts / m
    assert np.all(m.b[:, 3] == 0.0)             # psi has no effect
    expected_a = np.eye(6)
    expected_a[0:3, 3:6] = 0.02 * np.eye(3)
    np.testing.assert_allclose(m.a, expected_a, atol=1e-15)


def test_lag_model_attitude_step_is_first_order():
    tau = 0.13
    m = attitude_lag_model(0.538, 9.81, 0.02, tau)
    x = np.zeros(m.nx)
    u = np.array([0.0, 0.1, 0.0, 0.0])
    for k in range(1, 26):
        x = m.a @ x + m.b @ u
        assert x[6] == pytest.approx(0.1 * (1 - math.exp(-k * 0.02 / tau)), rel=1e-9)
    # the roll lag drives y through -g * phi: y accelerates negative
    assert x[4] < 0 and x[1] < 0


@pytest.mark.parametrize("n_p,n_c", [(10, 10), (12, 5), (1, 1), (25, 25), (7, 3)])
def test_prediction_matrices_equal_brute_force_rollout(n_p, n_c):
    rng = np.random.default_rng(n_p * 100 + n_c)
    for model in (paper_model(0.538, 9.81, 0.02), None):
        if model is None:   # any sizes: a random 5-state, 2-input, 3-output system
            a = rng.normal(size=(5, 5)) * 0.4
            b = rng.normal(size=(5, 2))
            c = rng.normal(size=(3, 5))
        else:
            a, b, c = model.a, model.b, model.c
        aa, ba, ca = augment_delta_u(a, b, c)
        f, phi = prediction_matrices(aa, ba, ca, n_p, n_c)
        for _ in range(3):
            x0 = rng.normal(size=aa.shape[0])
            du = rng.normal(size=(n_c, b.shape[1]))
            # brute force: x(k+1) = A x + B u, u = u(k-1) + du, held after n_c
            n = a.shape[0]
            x, u = x0[:n].copy(), x0[n:].copy()
            ys = []
            for i in range(n_p):
                if i < n_c:
                    u = u + du[i]
                x = a @ x + b @ u
                ys.append(c @ x)
            np.testing.assert_allclose(f @ x0 + phi @ du.reshape(-1), np.concatenate(ys),
                                       rtol=1e-10, atol=1e-10)


def test_prediction_matrices_reject_bad_horizons():
    m = paper_model(0.538, 9.81, 0.02)
    aa, ba, ca = augment_delta_u(m.a, m.b, m.c)
    with pytest.raises(ValueError, match="n_p >= n_c >= 1"):
        prediction_matrices(aa, ba, ca, 5, 10)
    with pytest.raises(ValueError, match="n_p >= n_c >= 1"):
        prediction_matrices(aa, ba, ca, 5, 0)


def test_model_rejects_bad_physical_parameters():
    with pytest.raises(ValueError, match="mass_kg"):
        paper_model(-1.0, 9.81, 0.02)
    with pytest.raises(ValueError, match="ts_s"):
        paper_model(0.538, 9.81, 0.0)
    with pytest.raises(ValueError, match="tau_attitude_s"):
        attitude_lag_model(0.538, 9.81, 0.02, 0.0)


def test_discretize_matches_repeated_steps():
    m = attitude_lag_model(0.538, 9.81, 0.02, 0.13)
    a1, b1, _ = m.discretize(0.01)
    a2 = a1 @ a1
    b2 = a1 @ b1 + b1
    np.testing.assert_allclose(a2, m.a, atol=1e-12)
    np.testing.assert_allclose(b2, m.b, atol=1e-12)
