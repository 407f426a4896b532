"""The ROS-free mission: the default scenario lands, determinism, the success definition."""

import math

import numpy as np
import pytest

from mpc_landing.core.evaluation.batch import summarize, wilson_interval
from mpc_landing.core.evaluation.mission import (
    MissionConfig,
    MissionRunner,
    run_mission,
)
from mpc_landing.core.flight.types import Mode
from mpc_landing.core.sim.scenarios import load_scenario


@pytest.fixture(scope="module")
def default_run():
    return run_mission("default", "mpc", log=True)


def test_default_mission_lands_on_the_pad(default_run):
    res, runner = default_run
    assert res.landed and res.failure == ""
    assert res.touchdown_error_m < 0.07                    # measured 5.1 cm
    assert res.mission_time_s < 65.0                       # the paper's mission: ~65 s
    assert res.relative_touchdown_speed_mps < 0.5
    modes = [m for _, m in res.modes]
    # With the robust flight default the pad leaves the camera cone once, 0.5 s after the
    # first detection (the 25 deg bank towards it), and is found again in the same search.
    assert modes[:4] == ["IDLE", "TAKEOFF", "PATROL", "TRACKING"]
    assert modes[-2:] == ["LANDING", "LANDED"] and modes.count("LANDING") == 1
    truth = runner.sim.truth()
    assert truth.contact == "pad" and not truth.armed       # resting on the pad, motors off
    td = truth.first_touchdown
    assert td.surface == "pad" and math.degrees(td.tilt) < 10.0


def test_motors_off_only_at_touchdown(default_run):
    res, runner = default_run
    log = runner.log
    # the UAV is above the pad top + gear until LANDED
    modes = np.array(log.mode)
    z_rel = np.array(log.uav)[:, 2] - np.array(log.platform)[:, 2]
    flying = np.isin(modes, ["PATROL", "TRACKING"])
    assert z_rel[flying].min() > 0.5


def test_same_seed_same_run_and_seed_changes_it():
    sc = load_scenario("circle_0p5")
    a, _ = run_mission(sc, "mpc", seed=7)
    b, _ = run_mission(sc, "mpc", seed=7)
    c, _ = run_mission(sc, "mpc", seed=8)
    assert a.touchdown_error_m == b.touchdown_error_m and a.modes == b.modes
    assert a.touchdown_error_m != c.touchdown_error_m


def test_paper_tuning_does_not_land_safely():
    """The paper's printed MPC against this simulator's PX4-like inner loop."""
    res, _ = run_mission("default", "mpc_paper")
    assert not res.landed
    assert res.max_tilt_deg > 40.0


def test_undetectable_platform_ends_in_abort_not_landed():
    sc = load_scenario("default").with_overrides(**{"detection.range_m": 0.1, "time_limit_s": 200.0})
    res, runner = run_mission(sc, "mpc")
    assert not res.landed and res.failure == "never_detected"
    assert Mode.ABORT.value in [m for _, m in res.modes]
    assert not runner.sim.truth().armed


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-3)
    lo, hi = wilson_interval(50, 50)
    assert lo == pytest.approx(0.9287, abs=1e-3) and hi == 1.0
    lo, hi = wilson_interval(49, 50)
    assert lo == pytest.approx(0.8950, abs=1e-3) and hi == pytest.approx(0.9965, abs=1e-3)


def test_summarize_counts_failures(default_run):
    res, _ = default_run
    bad = res.__class__(**{**res.__dict__, "landed": False, "failure": "ground_contact",
                           "touchdown_error_m": None})
    s = summarize([res, res, bad])["default"]
    assert s["runs"] == 3 and s["success_rate"] == pytest.approx(2 / 3, abs=1e-4)
    assert s["failures"] == {"ground_contact": 1}
    assert s["touchdown_error_m"]["median"] == pytest.approx(res.touchdown_error_m, abs=1e-4)


def test_shipped_params_are_what_the_runner_uses():
    cfg = MissionConfig.shipped()
    assert cfg.guidance.z_track == 2.0 and cfg.estimator.model == "ca"
    runner = MissionRunner(load_scenario("default"), "mpc", cfg)
    assert runner.controller.settings.name == "default"


def test_flight_default_step_in_the_full_simulator():
    """A 1 m step from hover on the nonlinear plant (PX4-like attitude loop, motor lag, drag,
    link delay, mocap noise). Measured with the robust flight default: 2.6 s to the 5 % band
    (1.7 s and 27 deg with the former, faster one)."""
    from mpc_landing.core.evaluation.compare import fly_waypoints

    tr = fly_waypoints("mpc", time_limit_s=6.0, waypoints=((0.0, 0.0, 1.0), (1.0, 0.0, 1.0)),
                       stop_when_done=False)
    t = np.array(tr["t"])
    pos = np.array(tr["position"])
    start = t[np.argmax(np.array(tr["reference"])[:, 0] > 0.5)]
    x = pos[:, 0]
    assert x.max() - 1.0 < 0.03                               # < 3 % overshoot
    outside = np.where(np.abs(x - 1.0) > 0.05)[0]
    assert t[outside[-1] + 1] - start < 3.0                   # 5 % band
    tail = x[-100:]
    # No limit cycle: the last 2 s only creep the last 2 cm towards the goal.
    assert np.all(np.diff(tail) > -0.003) and abs(x[-1] - 1.0) < 0.01
    assert np.abs(pos[:, 2] - 1.0).max() < 0.015              # altitude held while tilting
    assert max(tr["tilt_deg"]) < 35.0


def test_scenario_camera_and_arena_reach_the_nodes():
    """detection.axis and min_range_m reach the camera; the arena sets the guidance's fence
    and patrol region; the camera cone and pad height the guidance's footprint."""
    from mpc_landing.core.evaluation.mission import (
        camera_config,
        camera_params,
        guidance_config,
    )

    sc = load_scenario("default").with_overrides({"detection.axis": "world",
                                                  "detection.min_range_m": 0.4,
                                                  "arena.half_x_m": 7.0, "arena.half_y_m": 6.0})
    cam = camera_config(sc)
    assert cam.axis == "world" and cam.min_range == 0.4
    assert camera_params(sc)["camera.axis"] == "world"
    g = guidance_config(sc, MissionConfig.shipped().guidance)
    assert g.geofence_min == (-6.0, -5.0, -0.2) and g.geofence_max == (6.0, 5.0, 3.0)
    assert g.patrol_radius_max == 4.5 and g.patrol_center == (0.0, 0.0)
    assert g.camera_axis == "world" and g.camera_half_angle_deg == 35.0
    assert g.pad_top_height == sc.platform.height_m
    # The shipped 10 m arena gives the shipped fence (guidance.yaml): the figures are kept.
    shipped = MissionConfig.shipped().guidance
    g0 = guidance_config(load_scenario("default"), shipped)
    assert (g0.geofence_min, g0.geofence_max, g0.patrol_radius_max) == (
        shipped.geofence_min, shipped.geofence_max, shipped.patrol_radius_max)
    # A gimballed camera flies differently from a body-fixed one (it used to be ignored).
    r_body, _ = run_mission(load_scenario("default"), "mpc")
    r_world, _ = run_mission(load_scenario("default").with_overrides(
        {"detection.axis": "world"}), "mpc")
    assert r_body.landed and r_world.landed
    assert r_body.transitions != r_world.transitions


def test_failure_causes_are_named():
    from mpc_landing.core.evaluation.mission import FAILURE_CAUSES, failure_cause

    class Td:
        def __init__(self, surface):
            self.surface = surface

    ab = lambda why: ((1.0, "PATROL", "ABORT", why),)  # noqa: E731
    assert failure_cause(70.0, None, None, False, False, 1.0, ()) == "tilt"
    assert failure_cause(10.0, Td("floor"), "floor", False, True, None,
                         ab("no target after 120 s of patrol")) == "never_detected"
    assert failure_cause(10.0, Td("floor"), "floor", False, True, 3.0,
                         ab("target lost; search cap reached (3/3)")) == "search_exhausted"
    assert failure_cause(10.0, Td("floor"), "floor", False, True, 3.0,
                         ab("geofence breach at [5, 0, 1]")) == "geofence"
    assert failure_cause(10.0, None, None, False, False, 3.0, ()) == "time_limit"
    assert failure_cause(10.0, Td("floor"), "floor", False, False, 3.0, ()) == "ground_contact"
    assert failure_cause(10.0, Td("pad"), "floor", True, True, 3.0, ()) == "off_pad"
    assert failure_cause(10.0, Td("pad"), "pad", True, True, 3.0, ()) == ""
    assert failure_cause(10.0, Td("floor"), "floor", False, True, 3.0,
                         ((2.0, "LANDING", "FAILSAFE_HOLD", "left OFFBOARD"),)) == "failsafe"
    assert set(FAILURE_CAUSES) >= {"tilt", "never_detected", "search_exhausted", "geofence",
                                   "time_limit", "ground_contact", "off_pad"}
