"""The robustness sweep: emulated inner loops, the oscillation measure, closed-loop cells."""

import dataclasses
import math

import numpy as np
import pytest

from mpc_landing.core.evaluation import robustness as rb
from mpc_landing.core.evaluation.identify import step_test_trace
from mpc_landing.core.flight.mpc import load_settings
from mpc_landing.core.sim.scenarios import load_scenario

SC = load_scenario("default")


@pytest.mark.parametrize("tau_s, delay_s", [(0.15, 0.15), (0.33, 0.16), (0.165, 0.08)])
def test_the_emulated_vehicle_identifies_as_the_asked_loop(tau_s, delay_s):
    loop = rb.emulate(tau_s, delay_s, SC)
    sc = rb.apply_inner_loop(SC, loop)
    # Through the scenario's link (mean jitter included), with the lab plant's imperfections.
    fit = step_test_trace(sc.plant, link_delay_s=sc.link.delay_s + 0.5 * sc.link.jitter_s
                          ).identify().joint
    assert fit.tau_s == pytest.approx(tau_s, abs=0.005)
    assert fit.delay_s == pytest.approx(delay_s, abs=0.005)
    assert fit.r2 > 0.99
    # Slower loop = lower attitude gain; the yaw gain is the plant's.
    assert sc.plant.att_p[0] == sc.plant.att_p[1] == pytest.approx(loop.att_p)
    assert sc.plant.att_p[2] == SC.plant.att_p[2]


def test_a_delay_below_the_vehicle_s_own_is_refused():
    with pytest.raises(ValueError, match="below the simulated vehicle's own dead time"):
        rb.emulate(0.165, 0.03, SC)
    with pytest.raises(ValueError, match="cannot be emulated"):
        rb.emulate(2.0, 0.2, SC)


def test_tilt_oscillation_of_a_limit_cycle_and_of_a_manoeuvre():
    t = np.arange(0.0, 10.0, 0.02)
    cycle = np.radians(20.0) * np.sin(2 * math.pi * 2.0 * t)           # 2 Hz, +-20 deg
    # p95 of |20 sin|: 20 sin(0.95 pi / 2) = 19.94 deg continuous, 19.57 deg with the 25
    # samples per period (the 1 s average of a 2 Hz cycle is 0).
    assert rb.tilt_oscillation_deg(t, cycle, cycle) == pytest.approx(19.57, abs=0.05)
    # Only one axis rocking: half the samples are 0, the p95 is the cycle's p90.
    assert rb.tilt_oscillation_deg(t, cycle, 0 * t) == pytest.approx(19.26, abs=0.05)
    # A 1 s ramp to 25 deg and hold (a manoeuvre) leaves 1.9 deg (the moving average's
    # corners), a tenth of the cycle's.
    ramp = np.radians(25.0) * np.clip(t - 3.0, 0.0, 1.0)
    assert rb.tilt_oscillation_deg(t, ramp, ramp) == pytest.approx(1.86, abs=0.05)
    assert rb.tilt_oscillation_deg(t[:10], cycle[:10], cycle[:10]) == 0.0


def test_summary_and_margin_name_the_failed_cells():
    def run(tau, delay, landed):
        return rb.SweepRun(tau, delay, "default", 0, landed, "" if landed else "timeout",
                           20.0, 3.0, 0.02 if landed else None, 0.2 if landed else None)
    runs = [run(0.165, 0.08, True), run(0.33, 0.08, True), run(0.165, 0.16, True),
            run(0.33, 0.16, False)]
    s = rb.summarize(runs)
    assert [c["landed"] for c in s] == [1, 1, 1, 0]
    m = rb.margin(s)
    assert m == {"all_landed": False, "largest_tau_s": 0.33, "largest_delay_s": 0.16,
                 "failed_cells": [(0.33, 0.16)]}
    assert "default:timeout 1" in rb.format_table(s)


def test_the_flight_default_lands_where_the_old_tuning_limit_cycled():
    """PX4 SIH's loop (0.15 s lag, 0.15 s delay): the former default (model 0.165 s /
    0.08 s, W_y xy 8, W_du 30, 35 deg) rocks in a limit cycle and hits the ground; the
    flight default lands gently with a small oscillation."""
    loop = rb.emulate(0.15, 0.15, SC)
    new = rb.fly(SC, loop, seed=0)
    assert new.landed, new
    assert new.oscillation_deg < 6.0
    assert new.touchdown_error_m < 0.1 and new.relative_speed_mps < 0.4
    old = dataclasses.replace(load_settings("default"), tau_attitude_s=0.165,
                              input_delay_s=0.08, w_y=(8.0, 8.0, 6.0, 2.0, 2.0, 2.0),
                              w_du=(0.8, 30.0, 30.0, 0.1), tilt_max_deg=35.0)
    before = rb.fly(SC, loop, seed=0, controller_settings=old)
    # It rocks; with guidance waiting out the gate it may come down in the end, but not
    # gently (measured: 20.8 cm off, 0.72 m/s relative, 13 deg oscillation).
    assert (not before.landed or before.relative_speed_mps > 0.5
            or before.touchdown_error_m > 0.1), before
    assert before.oscillation_deg > 12.0
    assert before.oscillation_deg > 3 * new.oscillation_deg


def test_robustness_command_prints_the_table_and_draws_the_heat_map(tmp_path, capsys):
    from mpc_landing.cli.main import main

    png, js = tmp_path / "rb.png", tmp_path / "rb.json"
    code = main(["robustness", "--scenario", "default", "--seeds", "1", "--cell", "0.33/0.16",
                 "--jobs", "1", "--plot", str(png), "--json", str(js)])
    out = capsys.readouterr().out
    assert "tau [s]" in out and "0.330     0.160" in out
    assert png.stat().st_size > 10_000
    import json
    data = json.loads(js.read_text())
    assert data["cells"][0]["runs"] == 1
    assert code == (0 if data["margin"]["all_landed"] else 1)
    assert main(["robustness", "--cell", "0.15"]) == 2
