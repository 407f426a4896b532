"""Freshness judged at arrival (issue 8: 0.1 s from the mocap stamp at every hop was too
tight in real time): missed periods tolerated, a steady pipeline latency not held against
each hop, a stall and a backlog still stale; the state monitor's stale rule on the age a
node gives it. Explicit time everywhere (a driven 50 Hz stream)."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight.input_guards import MAX_LATENCY_S, Freshness, InputGuard
from mpc_landing.core.flight.state_monitor import FailsafeSettings, StateMonitor
from mpc_landing.core.flight.types import Trust, VehicleState

DT = 0.02


def test_steady_latency_is_fresh_where_the_stamp_rule_was_stale():
    """A loaded pipeline: every sample arrives 0.12 s after its stamp, at 50 Hz. The old
    rule (0.1 s from the stamp) calls every tick stale; by arrival every tick is fresh."""
    fr = Freshness(0.1)
    old = new = 0
    for k in range(200):
        t_arrive = 1.0 + k * DT
        fr.arrived(t_arrive - 0.12, t_arrive)
        now = t_arrive + 0.015                       # the consumer's timer phase
        old += InputGuard.fresh(t_arrive - 0.12, now, 0.1)
        new += fr.fresh(now)
    assert (old, new) == (0, 200)
    assert fr.latency_s == pytest.approx(0.12, abs=1e-9)
    assert fr.max_seen_latency_s == pytest.approx(0.12, abs=1e-9)


def test_one_or_two_missed_periods_are_tolerated_a_stall_is_not():
    fr = Freshness(0.1)
    fr.arrived(0.0, 0.03)
    # Two missed 50 Hz samples: the next one would have come at 0.09; at 0.09 + jitter
    # still fresh; four missed (0.13) too; after 0.1 s without an arrival: stale.
    # The receiver asks at every one of its ticks.
    for k in range(1, 4):
        assert fr.fresh(0.03 + k * DT)
    assert fr.fresh(0.03 + 4 * DT) and fr.fresh(0.03 + 5 * DT - 1e-6)
    assert not fr.fresh(0.03 + 0.1 + 1e-6)
    for k in range(7, 24):
        fr.age(0.03 + k * DT)
    assert fr.age(0.5) == pytest.approx(0.47)
    assert Freshness(0.1).age(1.0) == math.inf and not Freshness(0.1).fresh(1.0)


def test_the_receivers_own_stall_is_not_the_inputs_fault():
    """The receiver did not run for 0.25 s (a busy CPU): the input, which could not come
    meanwhile, gets a timeout from the moment it runs again; one lost before the stall is
    stale one timeout after it."""
    fr = Freshness(0.1, max_latency_s=0.0, stall_grace=True)
    for k in range(10):
        fr.arrived(k * DT, k * DT)
        assert fr.fresh(k * DT)
    t_resume = 9 * DT + 0.25                          # nothing asked in between
    assert fr.age(t_resume) == 0.0 and fr.fresh(t_resume + 0.05)
    for k in range(1, 6):
        fr.age(t_resume + k * DT)
    assert not fr.fresh(t_resume + 0.1 + 1e-6)         # nothing came after it: stale
    strict = Freshness(0.1, max_latency_s=0.0)         # without the grace: the stamp's rule
    strict.arrived(9 * DT, 9 * DT)
    assert strict.age(t_resume) == pytest.approx(0.25)


def test_a_backlog_sample_is_stale_although_it_just_arrived():
    fr = Freshness(0.1, max_latency_s=0.25)
    fr.arrived(10.0 - 0.2, 10.0)                    # 0.2 s late: within the bound
    assert fr.fresh(10.0) and fr.fresh(10.02) and fr.fresh(10.04)
    for k in range(3, 26):                          # the receiver asks at every tick
        fr.age(10.0 + k * DT)
    fr.arrived(10.5 - 0.6, 10.5)                    # 0.6 s late: a queue after a stall
    assert fr.age(10.5) == pytest.approx(0.35) and not fr.fresh(10.5)
    assert MAX_LATENCY_S == 0.25


def test_without_a_latency_bound_it_is_the_stamp_rule():
    """max_latency_s = 0 (sim time, lockstep): fresh iff now - stamp <= timeout, as the
    nodes judged before, whatever the arrival."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        stamp = rng.uniform(0.0, 10.0)
        arrival = stamp + rng.uniform(0.0, 0.2)
        now = arrival + rng.uniform(0.0, 0.2)
        fr = Freshness(0.1, max_latency_s=0.0)       # asked once: no stall of its own
        fr.arrived(stamp, arrival)
        assert fr.fresh(now) == InputGuard.fresh(stamp, now, 0.1)
    with pytest.raises(ValueError, match="timeout_s"):
        Freshness(0.0)


def test_state_monitor_stale_rule_on_the_age_the_node_gives():
    """The controller node passes the UAV state's age by arrival: a sample 0.15 s old by its
    stamp but just arrived is judged, not declared stale; without an age the stamp rule."""
    def run(age_of):
        mon = StateMonitor(FailsafeSettings(input_delay_s=0.0), 0.5)
        rng = np.random.default_rng(1)
        verdicts = []
        for k in range(100):
            t = k * DT
            mon.command(t, np.array([1.0, 0.0, 0.0, 0.0]), 0.5)
            s = VehicleState(t - 0.15, np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.0015, 3),
                             np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
            verdicts.append(mon.assess(t, s, age_s=age_of(t, s)).level)
        return verdicts
    assert all(v is Trust.TRUSTED for v in run(lambda t, s: 0.005))
    assert all(v is Trust.NONE for v in run(lambda t, s: None)[1:])


def test_autostart_gate_waits_for_a_steady_state_and_the_estimator():
    from mpc_landing.core.flight.input_guards import AutostartGate

    g = AutostartGate(1.0, 0.1)
    assert g.update(0.0, True, None) == "the UAV state steady for 0.00 of 1 s"
    assert g.update(0.98, True, 0.95).startswith("the UAV state steady for 0.98")
    assert g.update(1.0, False, 0.95) == "the UAV state is stale"     # the clock restarts
    assert g.update(1.5, True, 1.45).startswith("the UAV state steady for 0.00")
    assert g.update(2.5, True, None) == "the target estimator (target/detected)"
    assert g.update(2.5, True, 2.3) == "the target estimator (target/detected)"   # 0.2 s old
    assert g.update(2.5, True, 2.45, "guidance/arm") == "a subscriber of guidance/arm"
    assert g.update(2.5, True, 2.45) == ""
    assert AutostartGate(0.0, 0.1).update(7.0, True, 6.99) == ""
    with pytest.raises(ValueError, match="steady_s -1"):
        AutostartGate(-1.0, 0.1)
