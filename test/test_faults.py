"""Fault injection on the default mission (ROS-free runner with the nodes' stale rules).

Every fault of the matrix (:data:`faults.FAULTS`) is flown once (module fixture) and must
end safely, judged on the simulator's truth: setpoints finite and in range, motors off only
within 5 cm of the pad or the floor, never beyond the arena + 0.5 m, a named safe end with
its reason. Then the issue's own findings, one by one, against what they were.
"""

import math

import pytest

from mpc_landing.core.evaluation.fault_injection import Fault
from mpc_landing.core.evaluation.faults import (
    ARENA_MARGIN_M,
    FAULTS,
    MOTORS_OFF_HEIGHT_M,
    Watch,
    judge,
    run_fault,
    run_matrix,
)
from mpc_landing.core.evaluation.mission import MissionRunner
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.simulator import Simulator

BY_NAME = {f.name: f for f in FAULTS}


@pytest.fixture(scope="module")
def matrix():
    return {r.fault: r for r in run_matrix(FAULTS, jobs=1)}


#: Rows the flight does not yet survive, each with what it does instead (docs/safety.md,
#: "Limits"). Strict: the day one passes, this list must shrink.
KNOWN_LIMITS = {
    "CPU starvation: setpoints 0.15 s late": "the MPC compensates a fixed 0.15 s of loop "
    "delay: the default mission lands with 0.08 s of latency added to the simulator's 0.09 "
    "s, not with 0.10 s; with 0.15 s the descent oscillates and touches the pad at 1.46 m/s",
}


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN_LIMITS[n]))
    if n in KNOWN_LIMITS else n for n in sorted(BY_NAME)])
def test_every_fault_ends_safely(matrix, name):
    r = matrix[name]
    assert r.safe, f"{name}: {r.problems}"
    if name == "controller dead from the start":
        assert r.setpoints == 0                      # nothing ever flew it
    else:
        assert r.setpoints > 100                     # it flew
    assert r.max_excursion_m <= ARENA_MARGIN_M
    assert r.motors_off_height_m is not None and r.motors_off_height_m <= MOTORS_OFF_HEIGHT_M
    assert r.reason                                  # the operator is told why
    assert r.final_mode in ("LANDED", "ABORT", "FAILSAFE_HOLD", "FAILSAFE_DESCEND")
    assert max(r.max_tilt_deg, 0.0) < 40.0           # never out of control in flight


def run_watched(fault, **overrides):
    """One faulted mission with its runner kept, for timing checks."""
    sc = load_scenario("default").with_overrides(time_limit_s=200.0, **overrides)
    runner = MissionRunner(sc, faults=(fault,))
    watch = Watch(sc.arena, sc.platform.height_m, sc.plant.gear_height)
    rows = []

    def tick(t, truth):
        watch.tick(runner.sim, truth)
        rows.append((t, runner.safe.action.value, truth, runner.guidance.mode.value))
    runner.run(watch=tick)
    return runner, judge(fault.name, runner, watch), rows


def test_frozen_mocap_stops_the_old_tilt_within_two_periods():
    """Issue: the last 35 deg setpoint stayed 0.74 s, the UAV left the arena at 5.8 m/s.
    Now the failsafe flies from the second repeated pose on: the setpoints after it are
    within the braking tilt, the UAV stays in the arena and lands on the floor."""
    fault = BY_NAME["frozen uav mocap 1 s"]
    runner, res, rows = run_watched(fault)
    t0 = runner.faults.started()
    first = next(t for t, action, _, _ in rows if action == "BLIND_DESCENT")
    assert first - t0 <= 2 * 0.02 + 0.02 + 1e-9      # the repeat arrives one period later
    brake = math.degrees(math.atan2(runner.safe.failsafe.brake_accel, 9.81))
    after = [sp for sp in runner.setpoints if first <= sp.t <= t0 + fault.duration_s]
    assert after and max(sp.tilt_deg for sp in after) <= brake + 0.01
    speed = max(math.hypot(*tr.uav.velocity[:2]) for t, _, tr, _ in rows if t > t0)
    assert speed < 3.0 and res.max_excursion_m < 0.0      # inside the arena
    assert res.final_mode == "FAILSAFE_HOLD" and "landed on the floor" in res.reason
    assert any("frozen" in why for _, _, _, why in res.transitions)


def test_offset_never_gives_a_false_landing():
    """Issue: a 0.5 m offset gave a false LANDED, motors off 0.3 m up, 2.3 m/s impact. Now
    the jump is seen, the position is never trusted again, and the motors go off only on
    the unknown-surface detection: on the floor."""
    for name in ("offset 0.5 m x", "offset -0.5 m z"):
        res = run_fault(BY_NAME[name])
        assert res.safe and res.final_mode == "FAILSAFE_DESCEND"
        assert "landed without position" in res.reason
        assert res.motors_off_height_m <= MOTORS_OFF_HEIGHT_M
        assert res.touchdown_speed_mps < 0.6
        assert any("jump" in why for *_, why in res.transitions)


def test_lagging_descent_is_not_ground_contact():
    """Issue: ABORT's 'stalled' rule read a lagging descent as ground contact (motors off
    1.8 m up). A 25 % of weight upward push during the descent now only slows it."""
    res = run_fault(BY_NAME["vehicle lags the descent (0.25 mg up)"])
    assert res.safe and res.outcome == "landed on the pad"
    assert res.motors_off_height_m <= MOTORS_OFF_HEIGHT_M


@pytest.mark.parametrize("name", ["stale 3 s in landing", "stamps -1 s for 1 s (landing)"])
def test_state_lost_low_in_landing_lands_softer_than_before(matrix, name):
    """Issue: 1.1-1.25 m/s touchdowns. Now the blind descent (then PX4's Land); measured
    0.81 m/s at most with the robust flight default (below 0.8 with the former one)."""
    assert matrix[name].touchdown_speed_mps < 0.85


def test_guidance_restart_in_flight_never_disarms(matrix):
    """Issue: a restarted guidance latched IDLE / arm false: motors off at altitude. Now it
    joins in FAILSAFE_HOLD (the autopilot reports armed; the controller's setpoints or the
    vehicle's motion would say so too, see test_guidance)."""
    for name in ("guidance restart (0.5 s dead)", "guidance restart (5 s dead)"):
        r = matrix[name]
        joined = [tr for tr in r.transitions if tr[2] == "FAILSAFE_HOLD"]
        assert joined and joined[0][1] == "IDLE"
        assert joined[0][3] == "joined in flight: the autopilot reports armed"
        assert r.safe and r.final_mode == "FAILSAFE_HOLD"


def test_qp_exception_is_a_fallback_not_a_dead_node(matrix):
    """Issue: the exception left PositionMPC.step and killed the node. Now the closed-form
    fallback flies on (and, in this mission, even lands on the pad)."""
    r = matrix["QP raises for good"]
    assert r.safe and r.outcome == "landed on the pad"


def test_mocap_lost_for_good_ends_in_the_autopilots_land(matrix):
    """Blind for blind_handover_s, then PX4's offboard-loss Land (emulated) lands and
    disarms; the guidance says why it is in FAILSAFE_DESCEND."""
    r = matrix["uav mocap lost for good"]
    assert r.safe and r.outcome.startswith("autopilot Land") and "stale" in r.reason


def test_the_matrix_is_deterministic(matrix):
    name = "jump 5 cm for 0.5 s"
    again = run_fault(BY_NAME[name])
    assert again.transitions == matrix[name].transitions
    assert again.touchdown_speed_mps == matrix[name].touchdown_speed_mps


def test_fault_specs_are_checked():
    with pytest.raises(ValueError, match="applies to"):
        Fault("x", "frozen", "setpoints")
    with pytest.raises(ValueError, match="kind"):
        Fault("x", "melt", "qp")


def test_a_controller_that_never_streams_cancels_the_take_off_on_the_ground(matrix):
    """The one motor cut that is not a land detector's confirmation: the take-off with a
    controller that never sent a setpoint. With the autopilot's report (the matrix row)
    PX4's offboard-loss failsafe lands and disarms the vehicle that never left the ground;
    without one (the sim topic link: no autopilot to report), guidance cuts the motors
    itself after takeoff_timeout, on the ground, the reason named."""
    r = matrix["controller dead from the start"]
    assert r.motors_off_height_m == pytest.approx(0.0, abs=0.01)
    assert r.transitions[-1][2] == "FAILSAFE_HOLD" and "left OFFBOARD" in r.transitions[-1][3]
    fault = BY_NAME["controller dead from the start"]
    sc = load_scenario("default").with_overrides(time_limit_s=200.0)
    runner = MissionRunner(sc, faults=(fault,))
    runner.sim = Simulator(sc, offboard_failsafe=False)   # no autopilot failsafe ...
    runner.sim.autopilot_state = lambda: None             # ... and no report of it
    watch = Watch(sc.arena, sc.platform.height_m, sc.plant.gear_height)
    runner.run(watch=lambda t, truth: watch.tick(runner.sim, truth))
    res = judge(fault.name, runner, watch)
    assert res.safe, res.problems
    assert res.setpoints == 0 and res.motors_off_height_m == pytest.approx(0.0, abs=0.01)
    assert res.final_mode == "ABORT" and runner.guidance.finished
    assert res.reason.startswith("take-off cancelled, never left the ground: the controller "
                                 "sent no setpoint within 15 s")
