"""The hardware profile's pre-flight gate (ROS-free): every problem named, and the gate
passes only after the conditions held for HEALTHY_FOR_S in a row."""

import pytest

from mpc_landing.cli import hardware
from mpc_landing.core.flight.offboard import Px4Status

GROUNDED = Px4Status(known=True, armed=False, mode="POSCTL", landed_state="ON_GROUND")


def _inputs(rate_hz=100.0, age_s=0.01, pad=True, px4=GROUNDED, mode="IDLE", n=100):
    now = 50.0
    last = now - age_s
    uav = tuple(last - k / rate_hz for k in reversed(range(n))) if rate_hz else ()
    return hardware.GateInputs(uav, uav if pad else (), now, px4, mode)


def test_a_healthy_vehicle_has_no_problem_and_the_rate_is_measured():
    assert hardware.preflight_problems(_inputs()) == []
    assert hardware.preflight_problems(_inputs(pad=False)) == []   # the camera finds it later
    assert hardware.mocap_rate_hz(_inputs(rate_hz=120.0).uav_stamps) == pytest.approx(120.0)


@pytest.mark.parametrize("kwargs,fragment", [
    ({"rate_hz": 0}, "no UAV pose"),
    ({"rate_hz": 20.0}, "UAV pose at 20.0 Hz, below 30 Hz"),
    ({"age_s": 0.5}, "UAV pose 0.50 s old"),
    ({"px4": None}, "no PX4 heartbeat"),
    ({"px4": Px4Status(known=False)}, "no PX4 heartbeat"),
    ({"px4": Px4Status(known=True, armed=True, mode="OFFBOARD", landed_state="IN_AIR")},
     "PX4 is armed (OFFBOARD)"),
    ({"px4": Px4Status(known=True, armed=False, landed_state="IN_AIR")},
     "landed state is IN_AIR"),
    ({"mode": "FAILSAFE_HOLD"}, "guidance is FAILSAFE_HOLD, not IDLE"),
    ({"mode": None}, "guidance is silent"),
])
def test_each_problem_is_named(kwargs, fragment):
    problems = hardware.preflight_problems(_inputs(**kwargs))
    assert any(fragment in p for p in problems), problems


def test_the_gate_needs_the_conditions_to_hold_in_a_row():
    # The times are the test's own (the gate takes the caller's steady clock); no clock is read.
    gate = hardware.Gate(healthy_for_s=1.0)
    assert not gate.update(_inputs(), t_steady=0.0)
    assert not gate.update(_inputs(), t_steady=0.9)
    assert not gate.update(_inputs(age_s=1.0), t_steady=1.0)         # a stall restarts it
    assert gate.problems and "old" in gate.problems[0]
    assert not gate.update(_inputs(), t_steady=1.1)
    assert not gate.update(_inputs(), t_steady=2.0)
    assert gate.update(_inputs(), t_steady=2.1)
    assert gate.problems == []
