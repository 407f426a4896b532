"""Tests of the scenario files: loading, validation messages, overrides, determinism."""

import math

import numpy as np
import pytest
import yaml

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.core.sim.platform_paths import build_trajectory
from mpc_landing.core.sim.scenarios import (
    LAB_PLANT,
    Scenario,
    list_scenarios,
    load_scenario,
    scenario_from_mapping,
)
from mpc_landing.core.sim.simulator import Simulator

SHIPPED = ["circle_0p5", "default", "figure8_0p8", "line_1p0", "random_walk", "stop_and_go"]


def test_the_six_scenarios_are_shipped():
    assert set(SHIPPED) <= set(list_scenarios())


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_scenario_loads_with_lab_imperfections(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.plant.thrust_scale == 0.98 and sc.plant.tilt_bias_deg == (0.5, 0.5)
    assert sc.mocap.pos_noise_std_m == 0.0015 and sc.mocap.rate_hz == 100.0
    assert 0.02 <= sc.link.delay_s <= 0.03
    assert (sc.arena.half_x_m, sc.arena.half_y_m, sc.arena.ceiling_m) == (5.0, 5.0, 3.0)
    # The UAV starts 1.5-3 m from the robot, so detection needs the patrol.
    pad0 = build_trajectory(sc.platform, sc.seed).position(0.0)
    d = math.dist(sc.uav.start_position[:2], pad0[:2])
    assert 1.5 <= d <= 3.0, f"{name}: UAV starts {d:.2f} m from the robot"


def test_default_is_the_slow_paper_like_robot():
    sc = load_scenario("default")
    traj = build_trajectory(sc.platform, sc.seed)
    speeds = [np.linalg.norm(traj.velocity(t)) for t in np.arange(0.0, sc.time_limit_s, 0.1)]
    assert 0.2 <= max(speeds) <= 0.3


@pytest.mark.parametrize("name, speed", [("circle_0p5", 0.5), ("line_1p0", 1.0),
                                         ("figure8_0p8", 0.8)])
def test_named_speeds(name, speed):
    sc = load_scenario(name)
    traj = build_trajectory(sc.platform, sc.seed)
    speeds = [np.linalg.norm(traj.velocity(t)) for t in np.arange(0.0, sc.time_limit_s, 0.1)]
    assert max(speeds) == pytest.approx(speed, rel=1e-6)


def test_load_by_path_and_unknown_name(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(load_scenario("circle_0p5").to_dict()))
    assert load_scenario(str(path)) == load_scenario("circle_0p5")
    with pytest.raises(ConfigError, match="no such shipped scenario.*default"):
        load_scenario("nope")


def write(tmp_path, data):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def good():
    return load_scenario("circle_0p5").to_dict()


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["platform"]["trajectory"].update(spede=1.0),
     r"bad.yaml: platform.trajectory.spede: unknown key \(allowed: .*speed"),
    (lambda d: d["platform"]["trajectory"].update(speed=-1),
     r"platform.trajectory.speed: -1 is outside the allowed range \(0, 3\]"),
    (lambda d: d.update(time_limit_s="long"), r"time_limit_s: expected a number, got 'long'"),
    (lambda d: d["mocap"].update(y_up=3), r"mocap.y_up: expected true or false"),
    (lambda d: d["platform"]["trajectory"].update(type="spiral"),
     r"platform.trajectory.type: expected one of static, line"),
    (lambda d: d["plant"].update(mass=0.0), r"plant.mass: 0 is outside"),
    (lambda d: d["plant"].update(inertia=[1e-3, 1e-3]), r"plant.inertia: expected 3 values"),
    (lambda d: d.update(colour="red"), r"colour: unknown key"),
    (lambda d: d["link"].update(delay_s=-0.01), r"link.delay_s: -0.01 is outside"),
    (lambda d: d["uav"].update(start="roof"), r"uav.start: expected one of ground, pad, air"),
    (lambda d: d.update(seed=1.5), r"seed: expected an integer"),
    (lambda d: d["platform"]["trajectory"].update(radius_m=4.9),
     r"platform.trajectory: the pad leaves the arena at t = 0.00 s"),
    (lambda d: d["uav"].update(start_position=[6.0, 0.0, 0.0]),
     r"uav.start_position: \(6, 0\) is outside the arena"),
])
def test_bad_files_are_rejected_naming_the_key(tmp_path, edit, message):
    data = good()
    edit(data)
    with pytest.raises(ConfigError, match=message):
        load_scenario(write(tmp_path, data))


def test_one_way_line_leaving_the_arena_is_rejected():
    data = good()
    data["platform"]["trajectory"] = {"type": "line", "start": [-4.0, 0.0], "speed": 1.0,
                                      "length_m": None}
    msg = r"platform.trajectory: the pad leaves the arena at t = 9"
    with pytest.raises(ConfigError, match=msg):
        scenario_from_mapping(data)


def test_polyline_lengths_are_checked():
    data = good()
    data["platform"]["trajectory"] = {"type": "polyline", "waypoints": [[0, 0], [1, 0], [1, 1]],
                                      "speeds": [0.5, 0.5, 0.5]}
    with pytest.raises(ConfigError, match=r"platform.trajectory.speeds: expected 1 or 2 values"):
        scenario_from_mapping(data)


def test_lab_plant_is_the_default_under_a_partial_plant_section():
    sc = scenario_from_mapping({"plant": {"hover_thrust": 0.45}})
    assert sc.plant.hover_thrust == 0.45
    assert sc.plant.thrust_scale == LAB_PLANT["thrust_scale"]
    assert Scenario().plant.tilt_bias_deg == (0.5, 0.5)
    ideal = scenario_from_mapping({"plant": {"thrust_scale": 1.0, "tilt_bias_deg": [0.0, 0.0]}})
    assert ideal.plant.thrust_scale == 1.0


def test_with_overrides_and_round_trip():
    sc = load_scenario("line_1p0")
    assert scenario_from_mapping(sc.to_dict()) == sc
    sc2 = sc.with_overrides({"platform.trajectory.speed": 0.7}, seed=11, link__delay_s=0.04)
    assert (sc2.platform.trajectory.speed, sc2.seed, sc2.link.delay_s) == (0.7, 11, 0.04)
    assert sc.platform.trajectory.speed == 1.0                 # frozen original unchanged
    with pytest.raises(ConfigError, match="platform.trajectory.speed: 9 is outside"):
        sc.with_overrides(platform__trajectory__speed=9)
    with pytest.raises(ConfigError, match="link.delay: unknown key"):
        sc.with_overrides(link__delay=0.1)
    sc3 = sc.with_overrides(platform__trajectory={"type": "circle", "radius_m": 1.0})
    assert sc3.platform.trajectory.type == "circle"


def run(sc, duration=1.0):
    """A short flight with a fixed setpoint stream; returns mocap arrays and the final truth."""
    sim = Simulator(sc)
    sp = AttitudeThrustSetpoint(0.0, np.array([1.0, 0.0, 0.0, 0.0]), 0.52)
    samples = []
    for _ in range(int(round(duration / 0.02))):
        sim.send_setpoint(sim.t, sp)
        sim.advance(0.02)
        samples += sim.mocap_samples()
    pos = np.array([s.position for _, s in samples])
    return pos, sim.truth()


def test_same_seed_same_run_different_seed_different_noise():
    sc = load_scenario("random_walk").with_overrides(
        uav__start="air", uav__start_position=[0.0, 0.0, 1.5], disturbance__gust_std=0.2,
        link__dropout_prob=0.1)
    a, ta = run(sc)
    b, tb = run(sc)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ta.uav.position, tb.uav.position)
    assert ta.dropped == tb.dropped
    c, tc = run(sc.with_overrides(seed=sc.seed + 1))
    assert a.shape == c.shape
    assert np.max(np.abs(a - c)) > 1e-4
    assert not np.array_equal(ta.uav.position, tc.uav.position)


def test_detection_section_maps_to_the_camera_model():
    from mpc_landing.core.flight.mocap import CameraModel

    sc = load_scenario("default").with_overrides(detection__axis="world",
                                                 detection__dropout_prob=0.1)
    cam = sc.detection.camera_config()
    assert (cam.half_angle_deg, cam.max_range) == (35.0, 3.0)
    assert (cam.axis, cam.dropout_probability) == ("world", 0.1)
    CameraModel(cam, rng=Simulator(sc).rng_detection)
    with pytest.raises(ConfigError, match="detection.axis"):
        load_scenario("default").with_overrides(detection__axis="sideways")


# --- speed schedules and the issue-10 scenarios -------------------------------------------

def test_speed_schedule_changes_speed_at_accel_max_without_stopping():
    sc = load_scenario("fast_burst")
    traj = build_trajectory(sc.platform, sc.seed)
    a = sc.platform.accel_max
    speed = lambda t: float(np.linalg.norm(traj.velocity(t)))  # noqa: E731
    assert speed(10.0) == pytest.approx(0.8, abs=1e-9)
    # 0.8 -> 1.9 m/s from t = 12 s at accel_max: 1.1 / 0.6 = 1.83 s.
    assert speed(13.0) == pytest.approx(0.8 + a * 1.0, abs=1e-9)
    assert speed(12.0 + 1.1 / a + 0.01) == pytest.approx(1.9, abs=1e-9)
    assert speed(21.9) == pytest.approx(1.9, abs=1e-9)
    assert speed(22.0 + 1.3 / a + 0.01) == pytest.approx(0.6, abs=1e-9)
    # Arc length is the integral of the speed (the path is continuous).
    ts = np.arange(0.0, 40.0, 0.001)
    sp = np.array([speed(t) for t in ts])
    arc = float(np.sum(0.5 * (sp[1:] + sp[:-1]) * 0.001))
    r = sc.platform.trajectory.radius_m
    s_end = traj.ramp(40.0)[0]
    assert arc == pytest.approx(s_end, rel=1e-4)
    assert min(sp[ts > 1.0]) > 0.5                       # never stops
    assert r == 3.5


@pytest.mark.parametrize("sched, message", [
    ([[5.0, 1.0], [4.0, 0.5]], r"speed_schedule\[1\]: time 4 s must be after 5 s"),
    ([[0.0, 1.0]], r"speed_schedule\[0\]: time 0 s must be after 0 s"),
    ([[3.0, 4.0]], r"speed_schedule\[0\] speed"),
    ("fast", "speed_schedule: expected a list"),
])
def test_bad_speed_schedules_are_rejected_by_name(sched, message):
    sc = load_scenario("circle_0p5")
    with pytest.raises(ConfigError, match=message):
        sc.with_overrides({"platform.trajectory.speed_schedule": sched})


@pytest.mark.parametrize("name", ["fast_burst", "braking_corners", "twisty_random",
                                  "narrow_cone_far", "gimbal_camera"])
def test_issue10_scenarios_load_with_their_features(name):
    sc = load_scenario(name)
    det, traj = sc.detection, sc.platform.trajectory
    if name == "fast_burst":
        assert max(v for _, v in traj.speed_schedule) > 1.6      # above the shipped gate
    elif name == "braking_corners":
        assert sc.platform.accel_max >= 1.5 and traj.type == "polyline"
    elif name == "twisty_random":
        assert traj.turn_rate_max_deg_s >= 90.0 and traj.segment_s <= 1.0
    elif name == "narrow_cone_far":
        assert det.fov_half_angle_deg == 15.0 and sc.arena.half_x_m > 5.0
        pad0 = build_trajectory(sc.platform, sc.seed).position(0.0)
        assert math.dist(sc.uav.start_position[:2], pad0[:2]) > 5.0
    else:
        assert det.axis == "world"
