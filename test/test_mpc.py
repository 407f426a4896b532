"""The MPC step and closed loops: eq. (31), KKT, bounds, the paper vs the flight default."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.model import zoh
from mpc_landing.core.flight.mpc import MPCSettings, PositionMPC, Status, load_settings
from mpc_landing.core.flight.state_monitor import DISTURBANCE_Z_MAX
from mpc_landing.core.flight.types import Reference, VehicleState
from mpc_landing.core.sim.linear_plant import (
    LinearPlant,
    LinearPlantParams,
    run_closed_loop,
)

PAPER = load_settings("paper")
DEFAULT = load_settings("default")
LAG_PLANT = LinearPlantParams(tau_s=0.165, delay_s=0.08)   # PX4-like inner loop + link delay


def state(p=(0.0, 0.0, 1.0), v=(0.0, 0.0, 0.0), yaw=0.0, t=0.0):
    return VehicleState(t, np.array(p, float), np.array(v, float), frames.quat_from_euler(0, 0, yaw))


def ref(p, v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), t=0.0, yaw=None):
    return Reference(t, np.array(p, float), np.array(v, float), np.array(a, float), yaw)


def test_paper_config_is_the_printed_tuning():
    assert (PAPER.n_p, PAPER.n_c, PAPER.model, PAPER.ts_s) == (10, 10, "paper", 0.02)
    assert PAPER.w_y == (8.0, 8.0, 6.0, 2.0, 2.0, 2.0)
    assert PAPER.w_du == (0.8, 0.5, 0.1, 0.1)
    c = PositionMPC(PAPER)
    np.testing.assert_allclose(c.u_hi, [0.5 * 0.538 * 9.81, math.radians(45), math.radians(45), math.pi])
    np.testing.assert_allclose(c.u_lo, -c.u_hi)


def test_default_yaml_equals_dataclass_defaults():
    """The node's declared defaults (from MPCSettings) are the shipped flight default."""
    assert DEFAULT == dataclasses.replace(MPCSettings(), name="default")


@pytest.mark.parametrize("solver", ["proxsuite", "daqp"])
def test_qp_equals_eq31_when_no_constraint_is_active(solver):
    for cfg in (PAPER, DEFAULT):
        qp = PositionMPC(dataclasses.replace(cfg, solver=solver))
        closed = PositionMPC(dataclasses.replace(cfg, solver="unconstrained"))
        s, r = state(v=(0.05, -0.02, 0.0)), ref((0.03, -0.02, 1.01), (0.01, 0.0, 0.0))
        a, b = qp.step(0.0, s, r), closed.step(0.0, s, r)
        assert a.ok and a.active_constraints == 0
        np.testing.assert_allclose(a.u, b.u, atol=1e-6)
        np.testing.assert_allclose(qp._z_prev, closed._z_prev, atol=1e-6)


def test_closed_form_is_eq31_literally():
    """dU = -(Phi' Wy^2 Phi + Wdu^2)^-1 Phi' Wy^2 (F x - r), built here from the matrices."""
    c = PositionMPC(dataclasses.replace(PAPER, solver="unconstrained"))
    x = np.array([0.01, -0.02, 0.99, 0.0, 0.01, 0.0])   # small: nothing clips
    r = np.tile([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], 10)
    xa = np.concatenate([x, np.zeros(3), np.zeros(4)])
    q = np.kron(np.eye(10), np.diag(np.square(PAPER.w_y)))
    s = np.kron(np.eye(10), np.diag(np.square(PAPER.w_du)))
    du = -np.linalg.solve(c.Phi.T @ q @ c.Phi + s, c.Phi.T @ q @ (c.F @ xa - r))
    cmd = c.step(0.0, state(p=x[:3], v=x[3:]), ref((0.0, 0.0, 1.0)))
    np.testing.assert_allclose(cmd.u[:3], du[:3], atol=1e-12)


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
def test_active_constraints_respect_bounds_and_kkt(cfg):
    cp = PositionMPC(dataclasses.replace(cfg, solver="proxsuite"))
    cd = PositionMPC(dataclasses.replace(cfg, solver="daqp"))
    s, r = state(), ref((3.0, -2.0, 2.5))
    a, b = cp.step(0.0, s, r), cd.step(0.0, s, r)
    assert a.ok and b.ok and a.active_constraints > 0
    z = cp._z_prev
    assert np.all(z <= cp.ub + 1e-9) and np.all(z >= cp.lb - 1e-9)
    np.testing.assert_allclose(cp._z_prev, cd._z_prev, atol=1e-6)     # backends agree
    # KKT of min 1/2 z'Hz + g'z, lb <= z <= ub: grad >= 0 at lb, <= 0 at ub, 0 inside.
    d = np.zeros(cp.nd)
    w = np.concatenate([cp._rotate_state(np.concatenate([s.position, s.velocity,
                                                          np.zeros(cp.nx - 6)]), 0.0),
                        d, np.zeros(4), r.position, r.velocity, r.acceleration])
    grad = cp.H @ z + cp._g @ w
    scale = np.abs(grad).max()
    at_lo, at_hi = z <= cp.lb + 1e-7, z >= cp.ub - 1e-7
    free = ~(at_lo | at_hi)
    assert np.all(np.abs(grad[free]) <= 1e-6 * scale)
    assert np.all(grad[at_lo] >= -1e-6 * scale) and np.all(grad[at_hi] <= 1e-6 * scale)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-20, 20), min_size=3, max_size=3),
       st.lists(st.floats(-5, 5), min_size=3, max_size=3),
       st.floats(-math.pi, math.pi), st.sampled_from(["proxsuite", "daqp", "unconstrained"]))
def test_commands_always_bounded_and_finite(p, v, yaw, solver):
    c = PositionMPC(dataclasses.replace(DEFAULT, solver=solver))
    for k in range(3):
        cmd = c.step(0.02 * k, state(p=p, v=v, yaw=yaw, t=0.02 * k), ref((0.0, 0.0, 1.0), t=0.02 * k))
        assert np.all(np.isfinite(cmd.orientation)) and math.isfinite(cmd.thrust)
        assert 0.0 <= cmd.thrust <= 1.0
        assert math.isclose(np.linalg.norm(cmd.orientation), 1.0, abs_tol=1e-9)
        roll, pitch, _ = frames.euler_from_quat(cmd.orientation)
        tilt = math.degrees(math.acos(math.cos(roll) * math.cos(pitch)))
        assert tilt <= DEFAULT.tilt_max_deg + 1e-6
        assert abs(cmd.u[0]) <= 0.5 * 0.538 * 9.81 + 1e-9


def _step_run(cfg, plant_params, target=(2.0, 0.0, 1.0), yaw=0.0, duration=8.0):
    c = PositionMPC(cfg)
    plant = LinearPlant(plant_params, position=(0.0, 0.0, 1.0), yaw=yaw)
    return run_closed_loop(c, plant, lambda t: ref(target, yaw=yaw), duration), c


def test_paper_closed_loop_on_eq17_settles_a_2m_step():
    log, c = _step_run(PAPER, LinearPlantParams())
    x = log.position[:, 0]
    err = np.abs(x - 2.0)
    settled = np.where(err > 0.01)[0][-1] * 0.02 + 0.02
    assert settled < 3.0                        # measured 2.38 s
    assert np.all(err[-100:] < 0.01) and abs(x[-1] - 2.0) < 1e-4
    assert x.max() - 2.0 < 0.005                # no overshoot on the model it was designed for
    assert np.all(log.u <= c.u_hi[None] + 1e-9) and np.all(log.u[:, :3] >= c.u_lo[None, :3] - 1e-9)
    assert np.abs(log.position[:, 1]).max() < 1e-9 and np.abs(log.position[:, 2] - 1.0).max() < 1e-6


def test_heading_90_deg_gives_the_rotated_result():
    yaw = math.pi / 2
    a, _ = _step_run(PAPER, LinearPlantParams(), target=(2.0, 0.0, 1.0))
    b, _ = _step_run(PAPER, LinearPlantParams(), target=(0.0, 2.0, 1.0), yaw=yaw)
    rotated = np.array([frames.rotate_z(p, yaw) for p in a.position])
    np.testing.assert_allclose(b.position, rotated, atol=1e-6)
    np.testing.assert_allclose(b.u[:, :3], a.u[:, :3], atol=1e-6)   # same heading-frame inputs
    np.testing.assert_allclose(b.u[:, 3], yaw)


def _circle(t, radius=1.0, speed=1.0):
    w = speed / radius
    c, s = math.cos(w * t), math.sin(w * t)
    return ref((radius * c, radius * s, 1.0), (-speed * s, speed * c, 0.0),
               (-speed * w * c, -speed * w * s, 0.0), t=t)


@pytest.mark.parametrize("cfg,plant,bound", [(PAPER, LinearPlantParams(), 0.12), (DEFAULT, LAG_PLANT, 0.13)],
                         ids=["paper", "default"])
def test_circle_1mps_steady_error(cfg, plant, bound):
    """Each on the plant its model describes (the flight default: the simulator's). Measured:
    paper 10.8 cm (a constant reference over the horizon lags the target), flight default
    11.6 cm against 80 ms of delay and a 0.165 s attitude lag (constant-acceleration preview,
    reference led by the delay; 4.2 cm with the former, faster tuning that limit-cycled
    against PX4 SIH's loop: the robust default trades tracking bandwidth for stability up to
    2x the lag and delay, see test_robustness.py)."""
    plant = LinearPlant(plant, position=(1.0, 0.0, 1.0))
    log = run_closed_loop(PositionMPC(cfg), plant, _circle, 20.0)
    err = np.linalg.norm(log.position[-250:, :2] - log.reference[-250:, :2], axis=1)
    assert err.max() - err.min() < 0.01         # steady, not oscillating
    assert err.mean() < bound
    if cfg is PAPER:
        assert err.mean() > 0.08                # the printed design does lag by ~0.1 s


def _oscillation(x, target):
    tail = x[-150:] - target
    return tail.max() - tail.min()


ISSUE_PLANT = LinearPlantParams(tau_s=0.13, delay_s=0.03)   # the issue's "~0.5 s, 30 ms" loop


@pytest.mark.parametrize("plant", [LAG_PLANT, ISSUE_PLANT], ids=["fitted", "issue_30ms"])
def test_flight_default_settles_against_lag_and_delay(plant):
    """A 0.5 m step on loops faster than the default's model: no overshoot, the approach
    monotone (no oscillation), within 5 % in 2.8 / 2.5 s (measured)."""
    log, c = _step_run(DEFAULT, plant, target=(0.5, 0.0, 1.0), duration=8.0)
    x = log.position[:, 0]
    assert x.max() - 0.5 < 0.005 * 0.5          # < 0.5 % overshoot
    assert np.all(np.diff(x) > -1e-4)           # never moves back: no oscillation
    assert _oscillation(x, 0.5) < 0.003
    assert abs(x[-1] - 0.5) < 0.002
    assert np.degrees(log.tilt.max()) <= DEFAULT.tilt_max_deg + 1e-6
    t_settle = (np.where(np.abs(x - 0.5) > 0.025)[0][-1] + 1) * 0.02
    assert t_settle < 3.0                       # 5 % band


@pytest.mark.parametrize("plant", [LAG_PLANT, ISSUE_PLANT], ids=["fitted", "issue_30ms"])
def test_paper_tuning_oscillates_against_lag_and_delay(plant):
    """The documented difference: the printed tuning limit-cycles at +-45 deg (measured
    +-3.7 cm on the issue's 30 ms plant, +-0.8 m on the fitted one)."""
    log, _ = _step_run(PAPER, plant, target=(0.5, 0.0, 1.0), duration=6.0)
    x = log.position[:, 0]
    assert _oscillation(x, 0.5) > 0.02
    assert np.degrees(np.abs(log.u[-150:, 2]).max()) > 40.0


@pytest.mark.parametrize("observer", [True, False])
def test_offset_free_with_observer(observer):
    cfg = dataclasses.replace(DEFAULT, observer=dataclasses.replace(DEFAULT.observer, enabled=observer))
    plant = dataclasses.replace(LAG_PLANT, thrust_scale=1.15, disturbance=(0.5, 0.0, 0.0))
    log, _ = _step_run(cfg, plant, target=(0.0, 0.0, 1.0), duration=12.0)
    err = np.linalg.norm(log.position[-100:] - np.array([0.0, 0.0, 1.0]), axis=1)
    if observer:
        assert err.max() < 0.01
    else:
        assert err.min() > 0.03


def test_delay_compensation_predicts_the_plant():
    """With the true delay in the model, the forward prediction equals the plant's state."""
    cfg = dataclasses.replace(DEFAULT, input_delay_s=0.03, observer=dataclasses.replace(
        DEFAULT.observer, enabled=False))
    c = PositionMPC(cfg)
    plant = LinearPlant(LinearPlantParams(tau_s=DEFAULT.tau_attitude_s, delay_s=0.03),
                        position=(0.0, 0.0, 1.0))
    # fly a few steps so there is a command history, then compare prediction to reality
    run_closed_loop(c, plant, lambda t: ref((0.3, 0.2, 1.0)), 0.4)
    s = plant.state()
    x = np.concatenate([s.position, s.velocity, frames.euler_from_quat(s.orientation)[:2]])
    pred = c._predict_delay(plant.t, s.t, x, np.zeros(c.nd))
    # the plant, continued with the commands already sent, over the same 30 ms
    plant.step(0.03)
    truth = np.concatenate([plant.position, plant.velocity, [plant.roll, plant.pitch]])
    horizontal = [0, 1, 2, 3, 4, 6, 7]
    np.testing.assert_allclose(pred[horizontal], truth[horizontal], atol=3e-4)
    # vz differs by the tilt-thrust coupling the linear model leaves out (cos of the lagging
    # tilt), ~2 mm/s here
    assert abs(pred[5] - truth[5]) < 3e-3
    assert np.linalg.norm(pred[:6] - x[:6]) > 1e-3   # the prediction did move the state


@pytest.mark.parametrize("field,value,message", [
    ("n_c", 0, "n_c"), ("n_p", 5, "n_p"), ("n_c", 2.5, "n_c"),
    ("w_y", (8.0, 8.0, -6.0, 2.0, 2.0, 2.0), r"w_y\[2\]"),
    ("w_y", (8.0, 8.0), "w_y"), ("w_du", (0.8, 0.0, 0.1, 0.1), r"w_du\[1\]"),
    ("angle_max_deg", (45.0, 45.0, -180.0), r"angle_max_deg\[2\]"),
    ("angle_min_deg", (50.0, -45.0, -180.0), r"angle_min_deg\[0\]"),
    ("angle_max_deg", (45.0, 95.0, 180.0), r"angle_max_deg\[1\].*\(0, 89\]"),
    ("thrust_max_g", 1.5, "thrust_max_g"), ("thrust_min_g", 0.1, "thrust_min_g"),
    ("ts_s", 0.0, "ts_s"), ("mass_kg", float("nan"), "mass_kg"),
    ("model", "nonlinear", "model"), ("solver", "osqp", "solver"), ("preview", "jerk", "preview"),
    ("hover_thrust", 1.2, "hover_thrust"), ("tilt_max_deg", 95.0, "tilt_max_deg"),
    ("input_delay_s", -0.1, "input_delay_s"), ("angle_step_max_deg", (0.0, 1.0, 1.0), r"angle_step_max_deg\[0\]"),
    ("angle_step_max_deg", (2.0, 2.0, 10.0), "set both move limits"),
])
def test_every_bad_setting_is_rejected_by_name(field, value, message):
    with pytest.raises(ConfigError, match=message):
        dataclasses.replace(DEFAULT, **{field: value})


def test_unknown_and_nested_keys_are_named():
    with pytest.raises(ConfigError, match="mpc.n_pp: unknown key"):
        from_mapping(MPCSettings, {"n_pp": 3}, "mpc.")
    with pytest.raises(ConfigError, match="mpc.observer.q_state"):
        from_mapping(MPCSettings, {"observer": {"q_state": -1.0}}, "mpc.")
    with pytest.raises(ConfigError, match="mpc.observer.gain: unknown key"):
        from_mapping(MPCSettings, {"observer": {"gain": 1.0}}, "mpc.")


@pytest.mark.parametrize("bad", [
    dict(p=(np.nan, 0.0, 1.0)), dict(v=(0.0, np.inf, 0.0)), dict(rp=(0.0, np.nan, 1.0)),
    dict(rv=(np.inf, 0.0, 0.0)), dict(q=(0.0, 0.0, 0.0, 0.0)), dict(q=(np.nan, 0.0, 0.0, 1.0)),
    dict(t=np.nan), dict(yaw=np.nan), dict(p=(1.0, 2.0)), dict(p=(1e200, 0.0, 1.0)),
])
def test_non_finite_input_gives_bounded_fallback(bad):
    c = PositionMPC(DEFAULT)
    good = c.step(0.0, state(yaw=0.3), ref((0.0, 0.0, 1.0)))
    s = state(p=bad.get("p", (0.0, 0.0, 1.0)), v=bad.get("v", (0.0, 0.0, 0.0)), yaw=0.3)
    if "q" in bad:
        s = dataclasses.replace(s, orientation=np.array(bad["q"]))
    r = ref(bad.get("rp", (0.0, 0.0, 1.0)), bad.get("rv", (0.0, 0.0, 0.0)), yaw=bad.get("yaw"))
    cmd = c.step(bad.get("t", 0.02), s, r)
    assert cmd.status is Status.INVALID_INPUT and cmd.detail
    assert np.all(np.isfinite(cmd.orientation)) and cmd.thrust == DEFAULT.hover_thrust
    _, _, yaw = frames.euler_from_quat(cmd.orientation)
    assert math.isclose(yaw, frames.yaw_from_quat(good.orientation), abs_tol=1e-9)
    # The message names the input that was wrong.
    where = {"p": "state.position", "v": "state.velocity", "rp": "reference.position",
             "rv": "reference.velocity", "q": "state.orientation", "t": "t",
             "yaw": "reference.yaw"}[next(iter(bad))]
    assert cmd.detail.startswith(where), cmd.detail


def test_integer_inputs_are_accepted_as_numbers():
    c = PositionMPC(DEFAULT)
    s = dataclasses.replace(state(), position=np.array([0, 0, 1]))
    cmd = c.step(0.0, s, ref((0.0, 0.0, 1.0)))
    assert cmd.status is Status.OK, cmd.detail


def test_qp_failure_falls_back_to_bounded_closed_form():
    c = PositionMPC(DEFAULT)
    real = c.backend.solve

    def failing(*args, **kwargs):
        res = real(*args, **kwargs)
        return res._replace(success=False, status="PROXQP_MAX_ITER_REACHED")

    c.backend.solve = failing
    cmd = c.step(0.0, state(), ref((5.0, 0.0, 1.0)))
    assert cmd.status is Status.FALLBACK_QP_FAILED and "MAX_ITER" in cmd.detail
    assert np.all(np.abs(cmd.u[:3]) <= c.u_hi[:3] + 1e-9) and 0.0 <= cmd.thrust <= 1.0


def test_move_limits_are_respected():
    cfg = dataclasses.replace(PAPER, thrust_step_max_g=0.05, angle_step_max_deg=(2.0, 2.0, 10.0))
    for solver in ("proxsuite", "daqp"):
        c = PositionMPC(dataclasses.replace(cfg, solver=solver))
        log = run_closed_loop(c, LinearPlant(LinearPlantParams(), position=(0, 0, 1)),
                              lambda t: ref((1.0, 0.0, 1.5)), 1.0)
        du = np.diff(np.vstack([np.zeros(4), log.u[:, :3].tolist() and np.column_stack(
            [log.u[:, :3], np.zeros(len(log.u))])]), axis=0)
        assert np.degrees(np.abs(du[:, 2]).max()) <= 2.0 + 1e-6
        assert np.abs(du[:, 0]).max() <= 0.05 * 0.538 * 9.81 + 1e-6


@pytest.mark.parametrize("cfg", [DEFAULT, PAPER], ids=["default", "paper"])
def test_turning_heading_keeps_position(cfg):
    """The yaw setpoint sweeps 180 deg at 45 deg/s while the vehicle holds a point against a
    steady 0.5 m/s^2 push (flight default; the paper's MPC, with no observer, without it):
    the previous input, command history and disturbance estimate are carried into each new
    heading frame, so the position does not move."""
    push = (0.5, 0.0, 0.0) if cfg is DEFAULT else (0.0, 0.0, 0.0)
    params = dataclasses.replace(LAG_PLANT if cfg is DEFAULT else LinearPlantParams(), disturbance=push)
    plant = LinearPlant(params, position=(0.3, -0.2, 1.0))

    def reference(t):   # the observer has 3 s to learn the push, then the turn
        return ref((0.3, -0.2, 1.0), yaw=math.radians(min(180.0, 45.0 * max(0.0, t - 3.0))))

    log = run_closed_loop(PositionMPC(cfg), plant, reference, 10.0)
    err = np.linalg.norm(log.position - [0.3, -0.2, 1.0], axis=1)
    assert err[150:].max() < 0.008          # measured 6.0 mm during the turn (3.1 mm with
    #                                         the former, faster tuning)
    assert abs(frames.wrap_angle(log.u[-1, 3] - math.pi)) < 1e-9
    assert all(st == "OK" for st in log.status)


def test_reference_tilt_bound_limits_the_setpoint_tilt():
    """Reference.tilt_max (the guidance's in-view bound) caps the combined tilt for that
    step, below the controller's own tilt_max_deg; none leaves the controller's bound."""
    s = load_settings("default")
    far = (5.0, 0.0, 1.0)                     # a 5 m step saturates the tilt
    free = PositionMPC(s).step(0.0, state(), ref(far))
    assert free.ok
    tilt = lambda c: math.degrees(math.acos(max(-1.0, min(1.0, math.cos(c.u[1])  # noqa: E731
                                                            * math.cos(c.u[2])))))
    # The first step of the robust default (its Δu weights) asks 12.9 deg.
    assert 10.0 < tilt(free) <= s.tilt_max_deg + 1e-9
    bound = math.radians(6.0)
    capped = PositionMPC(s).step(0.0, state(), dataclasses.replace(ref(far), tilt_max=bound))
    assert capped.ok and tilt(capped) == pytest.approx(6.0, abs=1e-6)
    q = capped.orientation
    assert math.degrees(math.acos(1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2))) == pytest.approx(6.0,
                                                                                         abs=1e-6)
    # A bound above the controller's changes nothing.
    loose = PositionMPC(s).step(0.0, state(), dataclasses.replace(ref(far), tilt_max=1.2))
    assert np.allclose(loose.u, free.u)
    for bad in (0.0, -0.1, float("nan"), 2.0):
        cmd = PositionMPC(s).step(0.0, state(), dataclasses.replace(ref(far), tilt_max=bad))
        assert cmd.status is Status.INVALID_INPUT and "tilt_max" in cmd.detail


def _predict_by_segments(c, t, t_meas, x, d):
    """Brute force: the delay window flown segment by segment (one ZOH step per command)."""
    delay = c.settings.input_delay_s
    t_end = t + delay
    t_start = max(t_meas, t - 0.25)
    hist = list(c._history)
    x = x.copy()
    tcur = t_start
    for k, (ti, u) in enumerate(hist):
        on = ti + delay
        off = hist[k + 1][0] + delay if k + 1 < len(hist) else math.inf
        lo, hi = max(on, tcur), min(off, t_end)
        if hi - lo > 1e-6:
            m = c.model
            a, bb = zoh(m.ac, np.hstack([m.bc, m.bdc]), hi - lo)   # exact, not cached
            x = a @ x + bb[:, :m.nu] @ u + bb[:, m.nu:] @ d
            tcur = hi
    return x


def test_delay_prediction_in_one_product_equals_the_segment_by_segment_flight():
    """The composed window (one matrix product, cached per pattern of durations) against
    flying each segment, on jittered real-time stamps; the cache stays bounded."""
    from mpc_landing.core.flight.mpc import WINDOW_CACHE_SIZE

    c = PositionMPC(DEFAULT)
    rng = np.random.default_rng(3)
    t = 1.0
    for _ in range(40):
        t += 0.02 + rng.uniform(-0.004, 0.004)          # a jittered 50 Hz controller
        c._history.append((t, rng.normal(size=c.nu) * np.array([1.0, 0.2, 0.2, 0.0])))
    checked = 0
    for _ in range(WINDOW_CACHE_SIZE + 20):
        x = rng.normal(size=c.nx)
        d = rng.normal(size=c.nd)
        now = t + rng.uniform(0.0, 0.004)
        t_meas = now - rng.uniform(0.002, 0.03)          # the mocap sample's age
        got = c._predict_delay(now, t_meas, x, d)
        want = _predict_by_segments(c, now, t_meas, x, d)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
        assert np.linalg.norm(got - x) > 1e-3
        checked += 1
    assert checked == WINDOW_CACHE_SIZE + 20
    # Every jittered window is new: flown segment by segment, never composed; the record
    # of patterns seen stays bounded.
    assert len(c._windows) == 0 and len(c._seen) == WINDOW_CACHE_SIZE
    # On a regular grid the pattern repeats: composed once, then one product per step.
    c._history.clear()
    for k in range(40):
        c._history.append((2.0 + 0.02 * k, rng.normal(size=c.nu)))
    now = 2.0 + 0.02 * 39
    for _ in range(3):
        x, d = rng.normal(size=c.nx), rng.normal(size=c.nd)
        got = c._predict_delay(now, now - 0.01, x, d)
        np.testing.assert_allclose(got, _predict_by_segments(c, now, now - 0.01, x, d),
                                   rtol=1e-10, atol=1e-12)
    assert len(c._windows) == 1


@pytest.mark.parametrize("model, tau", [("paper", 0.165), ("attitude_lag", 0.165),
                                        ("attitude_lag", 0.005)])
def test_window_predictor_equals_exact_zoh_segments_for_any_durations(model, tau):
    """The tabulated exponential (grid + Taylor remainder) against exact ZOH per segment,
    on random durations, also a 5 ms attitude lag (a stiff generator: finer grid)."""
    from mpc_landing.core.flight.mpc import WindowPredictor

    s = dataclasses.replace(DEFAULT, model=model, tau_attitude_s=tau)
    c = PositionMPC(s)
    m = c.model
    w = WindowPredictor(m, 0.45)
    rng = np.random.default_rng(7)
    for _ in range(50):
        k = int(rng.integers(1, 12))
        durations = rng.uniform(1e-4, 0.4 / k, size=k)
        inputs = [rng.normal(size=m.nu) for _ in range(k)]
        x, d = rng.normal(size=m.nx), rng.normal(size=m.nd)
        want = x.copy()
        for dt, u in zip(durations, inputs):
            a, bb = zoh(m.ac, np.hstack([m.bc, m.bdc]), dt)
            want = a @ want + bb[:, :m.nu] @ u + bb[:, m.nu:] @ d
        np.testing.assert_allclose(w.predict(x, d, list(durations), inputs), want,
                                   rtol=1e-9, atol=1e-11)


def _held_on_the_ground(lift_at_s=None, duration_s=2.0):
    """The flight default stepped at 50 Hz on a vehicle standing still at z = 0.05 m (held
    by the ground) under a reference 0.3 m above it; from ``lift_at_s`` on the measured
    height is 3 cm higher. Returns (thrust, vertical disturbance estimate) per step."""
    mpc = PositionMPC(DEFAULT)
    thrust, dz = [], []
    for k in range(int(round(duration_s / DEFAULT.ts_s))):
        t = k * DEFAULT.ts_s
        z = 0.05 + (0.03 if lift_at_s is not None and t >= lift_at_s else 0.0)
        cmd = mpc.step(t, state((0.0, 0.0, z), t=t), ref((0.0, 0.0, 0.35), t=t))
        assert cmd.ok
        thrust.append(cmd.thrust)
        dz.append(float(cmd.disturbance[2]))
    return np.array(thrust), np.array(dz)


def test_nothing_winds_up_while_the_vehicle_stands_on_the_ground():
    """Standing still under a reference above it, the observer's vertical disturbance stays
    within a model error's bound (the ground's reaction is not learnt as a push down) and
    the thrust settles where the position error and that bound put it: in the second
    second it does not grow."""
    thrust, dz = _held_on_the_ground()
    assert dz.min() >= -DISTURBANCE_Z_MAX and dz.min() == pytest.approx(-DISTURBANCE_Z_MAX)
    assert thrust[50:].max() <= thrust[40:50].max() + 1e-3
    assert thrust.max() < 0.66                 # measured 0.64 (hover 0.5); 0.75, its limit,
    #                                            when the observer learnt on the ground


def test_the_observer_learns_once_the_vehicle_has_lifted():
    """Once the measured height has moved more than LIFTOFF_M (2 cm) from where the
    controller started, the vertical disturbance is learnt again: the same vehicle, still
    not climbing after it has risen 3 cm, is read as pushed down."""
    _, dz = _held_on_the_ground(lift_at_s=0.5)
    assert dz[:25].min() >= -DISTURBANCE_Z_MAX
    assert dz[-1] < -2.0                       # measured -4.9 m/s^2 after 1.5 s
