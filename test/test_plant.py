"""Tests of the simulated quadrotor: dynamics against analytic references, mixing, inner loop."""

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.core.sim.attitude_loop import AttitudeController
from mpc_landing.core.sim.quadrotor import (
    MOTOR_LAYOUT,
    QuadrotorPlant,
    QuadState,
    hover_state,
    mixer_matrix,
)
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def fly(plant, sp, duration, dt=0.005):
    """Step ``plant`` with ``sp`` for ``duration``; returns the states after each dt."""
    out = []
    t = plant.t
    for k in range(int(round(duration / dt))):
        plant.step(t, dt, sp if k == 0 else None, True)
        t = plant.t
        out.append(plant.state)
    return out


def settling_time(times, values, target, band=0.05):
    """Last time the response is outside +-band*|target| of the target."""
    outside = np.nonzero(np.abs(np.asarray(values) - target) > band * abs(target))[0]
    return 0.0 if outside.size == 0 else float(times[outside[-1]])


# --- parameters --------------------------------------------------------------------------

def test_params_defaults_are_the_cited_values():
    p = QuadrotorParams()
    assert p.mass == 0.538 and p.gravity == 9.81
    assert p.inertia == (2.237568e-3, 2.985236e-3, 4.80374e-3)
    assert p.max_total_thrust == pytest.approx(0.538 * 9.81 / 0.5)
    # Hover at 405 rad/s, full thrust at sqrt(2) times that.
    assert p.hover_motor_speed == pytest.approx(404.9, abs=0.1)
    assert p.max_motor_speed == pytest.approx(p.hover_motor_speed * math.sqrt(2.0))


@pytest.mark.parametrize("kwargs, key", [
    ({"mass": -1.0}, "mass"),
    ({"hover_thrust": 1.2}, "hover_thrust"),
    ({"inertia": (1e-3, 1e-3)}, "inertia"),
    ({"inertia": (1e-3, -1e-3, 2e-3)}, "inertia[1]"),
    ({"dt_internal": 0.005}, "dt_internal"),
    ({"drag": (0.1, -0.1, 0.1)}, "drag[1]"),
    ({"tilt_bias_deg": (20.0, 0.0)}, "tilt_bias_deg[0]"),
    ({"motor_tau": "fast"}, "motor_tau"),
])
def test_params_validation_names_the_key(kwargs, key):
    with pytest.raises(ConfigError, match=rf"^{re.escape(key)}"):
        QuadrotorParams(**kwargs)


# --- mixing, eq. (11) --------------------------------------------------------------------

def test_mixer_matrix_hand_values():
    p = QuadrotorParams()
    ka = 0.1785 * math.sqrt(0.5)          # 0.126218 m, X-frame lever arm
    kc = 2.423e-7 / 8.048e-6              # 0.030107 m
    m = mixer_matrix(p)
    np.testing.assert_allclose(m, [[1, 1, 1, 1], [ka, -ka, -ka, ka], [-ka, -ka, ka, ka],
                                   [kc, -kc, kc, -kc]], rtol=1e-12)
    u, tx, ty, tz = m @ np.array([1.0, 2.0, 3.0, 4.0])
    assert u == pytest.approx(10.0)
    assert tx == pytest.approx(0.0, abs=1e-15)            # ka (1 - 2 - 3 + 4)
    assert ty == pytest.approx(4.0 * 0.126218, rel=1e-5)  # ka (-1 - 2 + 3 + 4)
    assert tz == pytest.approx(-2.0 * 0.030107, rel=1e-4)  # kc (1 - 2 + 3 - 4)


def test_mixer_matches_motor_geometry():
    """Torques of eq. (11) equal r x F of each rotor at its FLU position, plus drag torque."""
    p = QuadrotorParams()
    m = mixer_matrix(p)
    ka, kc = p.lever_arm, p.k_tau / p.k_f
    for i, (x, y, spin) in enumerate(MOTOR_LAYOUT):
        f = np.zeros(4)
        f[i] = 1.0
        torque = np.cross([x * ka, y * ka, 0.0], [0.0, 0.0, 1.0]) + [0.0, 0.0, spin * kc]
        np.testing.assert_allclose(m[1:, i], torque, atol=1e-15)


def test_allocation_inverts_mixer_when_not_saturated():
    p = QuadrotorParams()
    ctrl = AttitudeController(p)
    wrench = np.array([5.0, 0.02, -0.03, 0.004])
    f = np.array(ctrl.allocate(*wrench))
    np.testing.assert_allclose(mixer_matrix(p) @ f, wrench, rtol=1e-12, atol=1e-15)


def test_allocation_keeps_rotors_in_range_and_roll_pitch_first():
    p = QuadrotorParams()
    ctrl = AttitudeController(p)
    fmax = p.max_total_thrust / 4.0
    f = np.array(ctrl.allocate(0.98 * p.max_total_thrust, 0.05, 0.0, 0.05))
    assert np.all(f >= -1e-12) and np.all(f <= fmax + 1e-12)
    # The roll torque survives the saturation, the collective gives way.
    assert (mixer_matrix(p) @ f)[1] == pytest.approx(0.05, rel=1e-9)


# --- open-loop physics -------------------------------------------------------------------

def test_free_fall_matches_analytic():
    p = QuadrotorParams(drag=(0.0, 0.0, 0.0))
    z0 = 10.0
    plant = QuadrotorPlant(p, QuadState(t=0.0, position=np.array([1.0, 2.0, z0])))
    t = 0.0
    for _ in range(50):
        plant.step(t, 0.02, None, armed=False)
        t = plant.t
        z = plant.state.position[2]
        assert z == pytest.approx(z0 - 0.5 * 9.81 * t * t, abs=1e-9)
    s = plant.state
    assert t == pytest.approx(1.0)
    assert s.velocity[2] == pytest.approx(-9.81, abs=1e-9)
    np.testing.assert_allclose(s.position[:2], [1.0, 2.0], atol=1e-12)


def test_hover_balance_holds_altitude():
    p = QuadrotorParams()  # ideal thrust scale, drag on, motor lag on
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 1.5]))
    states = fly(plant, AttitudeThrustSetpoint(0.0, LEVEL, p.hover_thrust), 2.0)
    z = np.array([s.position[2] for s in states])
    assert np.max(np.abs(z - 1.5)) < 0.01
    assert np.max(np.abs(states[-1].position[:2])) < 1e-6


def test_thrust_scale_error_makes_the_vehicle_sink():
    p = QuadrotorParams(thrust_scale=0.98, drag=(0.0, 0.0, 0.0))
    plant = QuadrotorPlant(p, hover_state(QuadrotorParams(), [0.0, 0.0, 1.5]))
    states = fly(plant, AttitudeThrustSetpoint(0.0, LEVEL, p.hover_thrust), 1.0)
    # 2 % less thrust than weight: -0.02 g once the rotors are at the believed hover speed.
    assert states[-1].velocity[2] == pytest.approx(-0.02 * 9.81 * 1.0, rel=0.05)


def test_full_thrust_is_weight_over_hover_thrust():
    p = QuadrotorParams(drag=(0.0, 0.0, 0.0))
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 1.0]))
    fly(plant, AttitudeThrustSetpoint(0.0, LEVEL, 1.0), 0.3)   # let the rotors spin up
    v0 = plant.state.velocity[2]
    fly(plant, None, 0.2)
    accel = (plant.state.velocity[2] - v0) / 0.2
    assert accel == pytest.approx(9.81 / p.hover_thrust - 9.81, rel=1e-3)


def test_disarmed_rotors_spin_down_with_motor_lag():
    p = QuadrotorParams()
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 20.0]))
    w0 = plant.state.motor_speeds[0]
    plant.step(0.0, p.motor_tau, None, armed=False)
    assert plant.state.motor_speeds[0] == pytest.approx(w0 * math.exp(-1.0), rel=1e-9)


# --- inner loop --------------------------------------------------------------------------

@pytest.mark.parametrize("axis", [0, 1])
def test_tilt_step_settles_within_0p6_s(axis):
    """10 deg roll/pitch step from hover: within 5 % in ~0.45 s, the paper's < 0.6 s."""
    p = QuadrotorParams()
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 2.0]))
    angles = [0.0, 0.0, 0.0]
    angles[axis] = math.radians(10.0)
    states = fly(plant, AttitudeThrustSetpoint(0.0, frames.quat_from_euler(*angles), 0.5), 1.5)
    t = np.array([s.t for s in states])
    a = np.degrees([s.euler[axis] for s in states])
    t_settle = settling_time(t, a, 10.0)
    assert 0.35 < t_settle < 0.6, f"settling time {t_settle:.3f} s"
    assert t_settle == pytest.approx(0.455, abs=0.03)
    assert a.max() < 10.5                                  # overshoot < 5 %
    assert a[-1] == pytest.approx(10.0, abs=0.05)
    # Not unrealistically fast: still below 90 % after 0.3 s.
    assert a[int(round(0.3 / 0.005)) - 1] < 9.0


def test_yaw_step_is_followed_without_tilting():
    p = QuadrotorParams()
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 2.0]))
    states = fly(plant, AttitudeThrustSetpoint(0.0, frames.quat_from_euler(0, 0, math.radians(30)),
                                               0.5), 2.0)
    t = np.array([s.t for s in states])
    yaw = np.degrees([s.euler[2] for s in states])
    assert settling_time(t, yaw, 30.0) < 1.2
    assert yaw[-1] == pytest.approx(30.0, abs=0.2)
    assert max(s.tilt for s in states) < 1e-6


def test_tilt_bias_offsets_the_true_attitude():
    p = QuadrotorParams(tilt_bias_deg=(1.0, -0.5), drag=(0.0, 0.0, 0.0))
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 2.0]))
    states = fly(plant, AttitudeThrustSetpoint(0.0, LEVEL, 0.5), 1.5)
    roll, pitch, _ = states[-1].euler
    assert math.degrees(roll) == pytest.approx(-1.0, abs=0.02)
    assert math.degrees(pitch) == pytest.approx(0.5, abs=0.02)


def test_setpoint_none_keeps_the_last():
    p = QuadrotorParams()
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 2.0]))
    sp = AttitudeThrustSetpoint(0.0, frames.quat_from_euler(0.1, 0.0, 0.0), 0.5)
    fly(plant, sp, 0.1)
    assert plant.setpoint is sp
    fly(plant, None, 1.0)
    assert plant.state.euler[0] == pytest.approx(0.1, abs=0.002)


@pytest.mark.parametrize("sp, key", [
    (AttitudeThrustSetpoint(0.0, np.array([np.nan, 0.0, 0.0, 0.0]), 0.5), "setpoint.orientation"),
    (AttitudeThrustSetpoint(0.0, np.zeros(4), 0.5), "setpoint.orientation"),
    (AttitudeThrustSetpoint(0.0, LEVEL, math.inf), "setpoint.thrust"),
])
def test_non_finite_setpoint_is_rejected(sp, key):
    plant = QuadrotorPlant(QuadrotorParams())
    with pytest.raises(ValueError, match=re.escape(key)):
        plant.step(0.0, 0.02, sp, True)


def test_step_rejects_a_wrong_time_and_bad_force():
    plant = QuadrotorPlant(QuadrotorParams())
    with pytest.raises(ValueError, match="^t:"):
        plant.step(1.0, 0.02, None, False)
    with pytest.raises(ValueError, match="external_force"):
        plant.step(0.0, 0.02, None, False, external_force=(0.0, math.nan, 0.0))


def test_step_subdivides_any_dt():
    p = QuadrotorParams(drag=(0.0, 0.0, 0.0))
    plant = QuadrotorPlant(p, QuadState(t=0.0, position=np.array([0.0, 0.0, 5.0])))
    plant.step(0.0, 0.0053, None, False)
    assert plant.t == pytest.approx(0.0053, abs=1e-15)
    assert plant.state.position[2] == pytest.approx(5.0 - 0.5 * 9.81 * 0.0053 ** 2, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi),
                          st.floats(0.0, 1.0)), min_size=1, max_size=8))
def test_quaternion_stays_unit_under_random_setpoints(sps):
    p = QuadrotorParams()
    plant = QuadrotorPlant(p, hover_state(p, [0.0, 0.0, 50.0]))
    t = 0.0
    for roll, pitch, yaw, thrust in sps:
        plant.step(t, 0.05, AttitudeThrustSetpoint(t, frames.quat_from_euler(roll, pitch, yaw),
                                                   thrust), True)
        t = plant.t
        s = plant.state
        assert abs(np.linalg.norm(s.orientation) - 1.0) < 1e-12
        assert np.all(np.isfinite(s.position)) and np.all(np.isfinite(s.body_rates))
        assert np.all(np.abs(s.body_rates) < 20.0)
