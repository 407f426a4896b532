"""Backstepping baseline: the Lyapunov recursion's claims, checked on the light plant."""

import math

import numpy as np
import pytest

from mpc_landing.core.evaluation.backstepping import (
    BacksteppingController,
    BacksteppingSettings,
)
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.types import Reference
from mpc_landing.core.sim.linear_plant import (
    LinearPlant,
    LinearPlantParams,
    run_closed_loop,
)

GOAL = np.array([1.0, -0.5, 2.0])


def _fly(tau_s: float, delay_s: float, thrust_scale: float = 1.0, duration_s: float = 8.0,
         settings: BacksteppingSettings | None = None, goal=GOAL):
    ctrl = BacksteppingController(settings or BacksteppingSettings())
    plant = LinearPlant(LinearPlantParams(tau_s=tau_s, delay_s=delay_s,
                                          thrust_scale=thrust_scale), position=(0.0, 0.0, 2.0))
    ref = Reference(0.0, np.asarray(goal, dtype=float), np.zeros(3), np.zeros(3), None)
    return run_closed_loop(ctrl, plant, lambda t: ref, duration_s)


def test_error_dynamics_are_those_of_the_lyapunov_design():
    """With the modelled lag, no delay and a step small enough not to saturate the tilt, the
    error behaves as the recursion says: V = (e1^2 + e2^2 + e3^2) / 2 decays, so the vehicle
    settles with almost no overshoot."""
    goal = np.array([0.2, -0.1, 2.0])
    log = _fly(tau_s=0.165, delay_s=0.0, goal=goal, settings=BacksteppingSettings(ki=0.0))
    assert np.linalg.norm(log.position[-1] - goal) < 0.002
    d = (goal - log.position[0]) / np.linalg.norm(goal - log.position[0])
    overshoot = float(((log.position - goal) @ d).max())
    assert overshoot < 0.02                                  # 1.5 cm measured on 0.22 m
    assert math.degrees(float(np.max(log.tilt))) < 35.0     # no saturation: the design holds
    # The same recursion that ignores the lag (tau -> 0: two steps) rings: measured 26 cm.
    naive = _fly(tau_s=0.165, delay_s=0.0, goal=goal,
                 settings=BacksteppingSettings(ki=0.0, tau_attitude_s=0.02))
    assert float(((naive.position - goal) @ d).max()) > 5 * overshoot


@pytest.mark.parametrize("tau_s, delay_s", [(0.1, 0.03), (0.165, 0.08), (0.25, 0.1)])
def test_stable_against_a_slower_and_delayed_attitude_loop(tau_s, delay_s):
    """Against inner loops faster, as modelled, and slower + delayed: converges, tilt bounded."""
    log = _fly(tau_s, delay_s)
    assert np.all(np.isfinite(log.position))
    assert np.linalg.norm(log.position[-1] - GOAL) < 0.02
    assert math.degrees(float(np.max(log.tilt))) <= 35.0 + 1e-6
    # settled, not oscillating: the last two seconds stay within 2 cm
    tail = log.position[log.t > log.t[-1] - 2.0]
    assert float(np.max(np.linalg.norm(tail - GOAL, axis=1))) < 0.02


def test_integral_removes_a_hover_thrust_error():
    """10 % weaker motors: the PD part alone sags 8.4 cm (g * 0.1 / (1 + k1 k2)); the
    bounded integral brings it under 5 mm within 20 s (measured 3.8 mm)."""
    with_i = _fly(0.165, 0.03, thrust_scale=0.9, duration_s=20.0)
    without = _fly(0.165, 0.03, thrust_scale=0.9, duration_s=20.0,
                   settings=BacksteppingSettings(ki=0.0))
    assert abs(with_i.position[-1][2] - GOAL[2]) < 0.005
    assert abs(without.position[-1][2] - GOAL[2]) > 0.07


@pytest.mark.parametrize("key, value", [("k1_xy", 0.0), ("k3_xy", -1.0), ("tau_attitude_s", 2.0),
                                        ("ki", -0.1), ("hover_thrust", 1.2)])
def test_bad_settings_are_refused_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=key):
        BacksteppingSettings(**{key: value})
