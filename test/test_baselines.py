"""PID and LQR baselines: they fly, they hold position under a thrust error, bad input."""

import dataclasses
import math

import numpy as np
import pytest

from mpc_landing.core.evaluation.baselines import (
    LQRController,
    LQRSettings,
    PIDController,
    PIDSettings,
)
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.mpc import Status
from mpc_landing.core.flight.types import Reference, VehicleState
from mpc_landing.core.sim.linear_plant import (
    LinearPlant,
    LinearPlantParams,
    run_closed_loop,
)

PLANT = LinearPlantParams(tau_s=0.165, delay_s=0.08, thrust_scale=0.97)


@pytest.mark.parametrize("make", [lambda: PIDController(PIDSettings()),
                                  lambda: LQRController(LQRSettings())], ids=["pid", "lqr"])
def test_step_settles_without_offset(make):
    c = make()
    plant = LinearPlant(PLANT, position=(0.0, 0.0, 1.0))
    log = run_closed_loop(c, plant, lambda t: Reference(t, np.array([1.0, -0.5, 1.5]), yaw=0.0), 25.0)
    err = np.linalg.norm(log.position[-100:] - [1.0, -0.5, 1.5], axis=1)
    assert err.max() < 0.01               # integral action removes the 3 % thrust error
    tail = log.position[-150:, 0]
    assert tail.max() - tail.min() < 0.005  # no sustained oscillation
    assert np.degrees(log.tilt.max()) < 35.0 + 1e-6


def test_lqr_without_integral_keeps_an_offset():
    c = LQRController(dataclasses.replace(LQRSettings(), q_integral=0.0))
    plant = LinearPlant(PLANT, position=(0.0, 0.0, 1.0))
    log = run_closed_loop(c, plant, lambda t: Reference(t, np.array([0.0, 0.0, 1.0]), yaw=0.0), 10.0)
    assert abs(log.position[-1, 2] - 1.0) > 0.01    # why the LQR baseline is an LQI


@pytest.mark.parametrize("cls,field,value", [
    (PIDSettings, "kp_xy", -1.0), (PIDSettings, "ki_z", -0.1), (PIDSettings, "hover_thrust", 1.5),
    (LQRSettings, "r", (4.0, 0.0, 40.0)), (LQRSettings, "model", "nonlinear"),
    (LQRSettings, "q", (1.0, 2.0)),
])
def test_bad_settings_are_named(cls, field, value):
    with pytest.raises(ConfigError, match=field):
        dataclasses.replace(cls(), **{field: value})


@pytest.mark.parametrize("make", [lambda: PIDController(PIDSettings()), lambda: LQRController(LQRSettings())])
def test_nan_state_gives_bounded_fallback(make):
    c = make()
    s = VehicleState(0.0, np.array([np.nan, 0.0, 1.0]), np.zeros(3))
    cmd = c.step(0.0, s, Reference(0.0, np.zeros(3)))
    assert cmd.status is Status.INVALID_INPUT and "state.position" in cmd.detail
    assert np.all(np.isfinite(cmd.orientation)) and math.isfinite(cmd.thrust)
