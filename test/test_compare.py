"""Section VI-A in the simulator: the paper's ordering with the flight default, and what
the printed tuning does (asserted, so the difference stays documented)."""

import pytest

from mpc_landing.core.evaluation.compare import run_compare


@pytest.fixture(scope="module")
def compared():
    return run_compare()[0]


def test_mpc_finishes_first_with_least_overshoot(compared):
    mpc, pid, lqr = compared["mpc"], compared["pid"], compared["lqr"]
    assert mpc["completion_time_s"] is not None
    assert mpc["completion_time_s"] < pid["completion_time_s"] < lqr["completion_time_s"]
    assert mpc["overshoot_m"] < pid["overshoot_m"] and mpc["overshoot_m"] < lqr["overshoot_m"]
    assert mpc["overshoot_m"] < 0.03


def test_paper_ranking_with_backstepping(compared):
    """Section VI-A: backstepping has the shortest delay (finishes first), the MPC a
    slightly slower response but the smallest overshoot and the least aggressive input."""
    bs, mpc = compared["backstepping"], compared["mpc"]
    assert bs["completion_time_s"] is not None
    assert bs["completion_time_s"] < mpc["completion_time_s"]
    assert mpc["overshoot_m"] < bs["overshoot_m"]
    assert mpc["effort"]["sum_abs_du_tilt_rad"] < bs["effort"]["sum_abs_du_tilt_rad"]
    assert mpc["effort"]["thrust_variance"] < bs["effort"]["thrust_variance"]


def test_mpc_moves_its_inputs_least(compared):
    e = {k: v["effort"] for k, v in compared.items()}
    assert e["mpc"]["sum_abs_du_tilt_rad"] < e["pid"]["sum_abs_du_tilt_rad"]
    assert e["mpc"]["sum_abs_du_tilt_rad"] < e["lqr"]["sum_abs_du_tilt_rad"]
    assert e["mpc"]["sum_abs_du_thrust_n"] < e["pid"]["sum_abs_du_thrust_n"]
    assert e["mpc"]["sum_abs_du_thrust_n"] < e["lqr"]["sum_abs_du_thrust_n"]


def test_printed_tuning_limit_cycles_and_never_finishes(compared):
    paper = compared["mpc_paper"]
    assert paper["completion_time_s"] is None
    assert paper["max_tilt_deg"] > 40.0
