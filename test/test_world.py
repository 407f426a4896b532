"""Tests of the world: platform trajectories, contact, and the composite Simulator."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.types import AttitudeThrustSetpoint, InvalidSetpoint
from mpc_landing.core.sim.contact import ContactModel
from mpc_landing.core.sim.platform_paths import (
    CircleTrajectory,
    Figure8Trajectory,
    LineTrajectory,
    PolylineTrajectory,
    RandomWalkTrajectory,
    StaticTrajectory,
    build_trajectory,
)
from mpc_landing.core.sim.quadrotor import QuadrotorPlant, QuadState
from mpc_landing.core.sim.quadrotor_params import QuadrotorParams
from mpc_landing.core.sim.scenarios import (
    list_scenarios,
    load_scenario,
    scenario_from_mapping,
)
from mpc_landing.core.sim.simulator import Simulator

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def make_trajectories():
    rng = np.random.default_rng([5, 1])
    return {
        "static": StaticTrajectory((1.0, -1.0), 0.3),
        "line_shuttle": LineTrajectory((-3.0, -2.0), 0.2, 1.0, 0.5, length=6.0, pause=1.0),
        "line_open": LineTrajectory((-4.0, 0.0), 0.0, 0.3, 0.5, length=None, delay=2.0),
        "circle": CircleTrajectory((0.5, 0.0), 2.0, 0.6, 0.5, clockwise=True, start_angle=1.0),
        "figure8": Figure8Trajectory((0.0, 0.0), 3.0, 0.8, 0.5, heading=0.4),
        "polyline": PolylineTrajectory([(-3, -3), (3, -3), (3, 3)], [0.6, 0.9, 0.7],
                                       [1.0, 2.0, 0.5],
                                       0.5, loop=True),
        "random": RandomWalkTrajectory(rng, (0.0, 0.0), (3.0, 3.0), 0.2, 0.8, 0.5,
                                       math.radians(30), 2.0),
    }


# --- trajectories ------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(make_trajectories()))
def test_trajectory_derivatives_match(name):
    traj = make_trajectories()[name]
    h = 1e-5
    ts = np.random.default_rng(0).uniform(0.0, 60.0, 400)
    acc_bad = 0
    for t in ts:
        p0, p1 = traj.position(t - h), traj.position(t + h)
        v0, v1 = traj.velocity(t - h), traj.velocity(t + h)
        np.testing.assert_allclose((p1 - p0) / (2 * h), traj.velocity(t), atol=2e-5,
                                   err_msg=f"{name} velocity at t={t}")
        # Acceleration may jump at profile switches: a sample straddling one is allowed.
        if np.max(np.abs((v1 - v0) / (2 * h) - traj.acceleration(t))) > 1e-3:
            acc_bad += 1
    assert acc_bad <= 2, f"{name}: {acc_bad} acceleration mismatches"


@pytest.mark.parametrize("name", list(make_trajectories()))
def test_trajectory_starts_at_rest_and_respects_limits(name):
    traj = make_trajectories()[name]
    np.testing.assert_allclose(traj.velocity(0.0), 0.0, atol=1e-12)
    speed_limit = {"line_shuttle": 1.0, "line_open": 0.3, "circle": 0.6, "figure8": 0.8,
                   "polyline": 0.9, "random": 0.8, "static": 0.0}[name]
    ts = np.arange(0.0, 120.0, 0.05)
    for t in ts:
        v = traj.velocity(t)
        assert np.linalg.norm(v) <= speed_limit + 1e-9
        if name in ("line_shuttle", "polyline", "random"):
            assert np.linalg.norm(traj.acceleration(t)) <= 0.5 + 1e-9


def test_circle_and_figure8_geometry():
    c = CircleTrajectory((0.5, 0.0), 2.0, 0.6, 0.5)
    for t in np.linspace(0.0, 50.0, 101):
        assert np.linalg.norm(c.position(t)[:2] - [0.5, 0.0]) == pytest.approx(2.0, abs=1e-12)
    assert np.linalg.norm(c.velocity(10.0)) == pytest.approx(0.6)
    f8 = Figure8Trajectory((0.0, 0.0), 3.0, 0.8, 0.5)
    speeds = [np.linalg.norm(f8.velocity(t)) for t in np.linspace(2.0, 60.0, 300)]
    np.testing.assert_allclose(speeds, 0.8, atol=1e-6)
    xy = np.array([f8.position(t)[:2] for t in np.linspace(0.0, 60.0, 2000)])
    assert xy[:, 0].max() == pytest.approx(3.0, abs=1e-3)
    assert xy[:, 1].max() == pytest.approx(1.5, abs=1e-3)


def test_line_shuttle_turns_around_and_stays_on_segment():
    tr = LineTrajectory((-3.5, -2.0), 0.0, 1.0, 0.5, length=7.0, pause=1.0)
    xs = np.array([tr.position(t)[0] for t in np.arange(0.0, 120.0, 0.01)])
    assert xs.min() >= -3.5 - 1e-12 and xs.max() <= 3.5 + 1e-12
    leg = 7.0 / 1.0 + 1.0 / 0.5                # cruise time + accel/decel time
    assert tr.position(leg)[0] == pytest.approx(3.5)
    assert tr.yaw(leg + 0.5) == pytest.approx(math.pi / 2.0)   # halfway through the turn
    assert abs(tr.yaw(leg + 1.5)) == pytest.approx(math.pi)


def test_polyline_visits_waypoints_and_stops():
    tr = PolylineTrajectory([(0, 0), (2, 0), (2, 2)], [1.0, 0.5], [0.0, 3.0, 0.0], 0.5)
    t_leg0 = 2.0 / 1.0 + 1.0 / 0.5
    np.testing.assert_allclose(tr.position(t_leg0)[:2], [2.0, 0.0], atol=1e-12)
    for dt in (0.1, 1.5, 2.9):       # the 3 s stop at waypoint 1
        np.testing.assert_allclose(tr.velocity(t_leg0 + dt), 0.0)
        np.testing.assert_allclose(tr.position(t_leg0 + dt)[:2], [2.0, 0.0], atol=1e-12)
    assert tr.yaw(t_leg0 + 3.0) == pytest.approx(math.pi / 2.0)
    np.testing.assert_allclose(tr.position(1000.0)[:2], [2.0, 2.0], atol=1e-12)


def test_random_walk_is_seeded_and_bounded():
    def path(seed):
        tr = RandomWalkTrajectory(np.random.default_rng([seed, 1]), (0.0, 0.0), (3.0, 3.0),
                                  0.2, 0.8, 0.5, math.radians(45), 1.5)
        return np.array([tr.position(t)[:2] for t in np.arange(0.0, 600.0, 0.1)])
    a, b, c = path(1), path(1), path(2)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0.5
    for seed in range(8):
        xy = path(seed)
        assert np.max(np.abs(xy)) < 3.0 + 0.8, f"seed {seed} wanders to {np.max(np.abs(xy)):.2f} m"


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_trajectories_stay_in_the_arena(name):
    sc = load_scenario(name)
    traj = build_trajectory(sc.platform, sc.seed)
    half = sc.platform.size_m / 2.0
    for t in np.arange(0.0, sc.time_limit_s + 1e-9, 0.02):
        x, y, z = traj.position(t)
        assert abs(x) + half <= sc.arena.half_x_m and abs(y) + half <= sc.arena.half_y_m
        assert z == sc.platform.height_m


# --- contact -----------------------------------------------------------------------------

def run_contact(traj, state0, duration, params=None, pad_size=0.5, pad_height=0.3,
                surface0=None, record=None):
    """Disarmed plant + contact, stepped at the internal rate; returns (plant, contact)."""
    p = params or QuadrotorParams()
    traj.height = pad_height
    plant = QuadrotorPlant(p, state0)
    contact = ContactModel(p, traj, pad_size, pad_height, surface0)
    h = p.dt_internal
    t = plant.t
    for _ in range(int(round(duration / h))):
        plant.step(t, h, None, False)
        t = plant.t
        contact.resolve(t, h, plant)
        if record is not None:
            record.append((t, plant.state, traj.state(t)))
    return plant, contact


def test_touchdown_event_values_on_a_static_pad():
    p = QuadrotorParams(drag=(0.0, 0.0, 0.0))
    drop = 0.5                                     # gear 0.5 m above the pad top
    s0 = QuadState(t=0.0, position=np.array([1.1, -0.95, 0.3 + p.gear_height + drop]))
    plant, contact = run_contact(StaticTrajectory((1.0, -1.0), math.pi / 2), s0, 1.0, p)
    (ev,) = contact.touchdowns
    assert ev.surface == "pad"
    t_fall = math.sqrt(2.0 * drop / 9.81)
    assert ev.t == pytest.approx(t_fall, abs=p.dt_internal)
    assert ev.relative_velocity[2] == pytest.approx(-9.81 * t_fall, abs=0.02)
    np.testing.assert_allclose(ev.relative_velocity[:2], 0.0, atol=1e-12)
    np.testing.assert_allclose(ev.horizontal_offset, [0.1, 0.05], atol=1e-12)
    np.testing.assert_allclose(ev.offset_pad, [0.05, -0.1], atol=1e-12)  # pad turned 90 deg
    assert ev.tilt == pytest.approx(0.0, abs=1e-12)
    assert contact.surface == "pad"
    assert plant.state.position[2] == pytest.approx(0.3 + p.gear_height, abs=1e-12)


def test_uav_dropped_on_a_moving_pad_rests_and_is_carried():
    traj = CircleTrajectory((0.0, 0.0), 2.0, 1.0, 0.5)
    t0 = 5.0
    x, y, vx, vy = traj.xy(t0)[:4]
    s0 = QuadState(t=t0, position=np.array([x + 0.1, y - 0.05, 1.0]),
                   velocity=np.array([vx, vy, 0.0]),
                   orientation=frames.quat_from_euler(0.1, -0.05, 0.0))
    rec = []
    plant, contact = run_contact(traj, s0, 6.0, record=rec)
    assert contact.surface == "pad" and len(contact.touchdowns) == 1
    assert contact.touchdowns[0].tilt == pytest.approx(math.acos(math.cos(0.1) * math.cos(0.05)),
                                                       abs=1e-3)
    # After it settled (last 4 s): at pad height + gear, velocity = pad velocity at the
    # UAV's point, fixed offset and heading relative to the pad, level.
    offsets, yaw_offsets = [], []
    for t, s, pad in rec:
        if t < t0 + 2.0:
            continue
        assert s.position[2] == pytest.approx(0.3 + 0.05, abs=1e-9)
        c, sn = math.cos(pad.yaw), math.sin(pad.yaw)
        d = s.position[:2] - pad.position[:2]
        offsets.append([c * d[0] + sn * d[1], -sn * d[0] + c * d[1]])
        yaw_offsets.append(frames.wrap_angle(s.euler[2] - pad.yaw))
        rate = 0.5  # pad yaw rate: speed / radius
        v_point = pad.velocity[:2] + rate * np.array([-d[1], d[0]])
        np.testing.assert_allclose(s.velocity[:2], v_point, atol=2e-3)
        assert s.tilt < 1e-6
    offsets = np.array(offsets)
    assert np.ptp(offsets, axis=0).max() < 1e-9
    assert np.ptp(yaw_offsets) < 1e-9
    assert np.linalg.norm(offsets[0]) < 0.15


def test_no_tunnelling_fast_descent_onto_fast_pad():
    """UAV descending at 1 m/s meets a pad cruising at 1.5 m/s: it lands on the pad."""
    traj = LineTrajectory((-4.0, 0.0), 0.0, 1.5, 1.0, length=None)
    t0 = 2.0
    x = traj.xy(t0)[0]
    p = QuadrotorParams(drag=(0.0, 0.0, 0.0))
    s0 = QuadState(t=t0, position=np.array([x, 0.0, 0.3 + p.gear_height + 0.02]),
                   velocity=np.array([1.5, 0.0, -1.0]))
    rec = []
    plant, contact = run_contact(traj, s0, 2.0, p, record=rec)
    (ev,) = contact.touchdowns
    assert ev.surface == "pad"
    assert ev.relative_velocity[2] < -1.0
    assert min(s.position[2] for _, s, _ in rec) >= 0.3 + p.gear_height - 1e-12
    assert contact.surface == "pad"
    np.testing.assert_allclose(plant.state.velocity, [1.5, 0.0, 0.0], atol=1e-9)


def test_missing_the_pad_lands_on_the_ground():
    traj = StaticTrajectory((0.0, 0.0))
    s0 = QuadState(t=0.0, position=np.array([0.6, 0.0, 1.0]))      # beyond 0.25 + 0.12
    plant, contact = run_contact(traj, s0, 1.0)
    (ev,) = contact.touchdowns
    assert ev.surface == "ground" and contact.surface == "ground"
    np.testing.assert_allclose(ev.horizontal_offset, [0.6, 0.0], atol=1e-12)
    assert plant.state.position[2] == pytest.approx(0.05, abs=1e-12)


def test_resting_on_the_ground_is_not_an_event_and_friction_holds():
    traj = LineTrajectory((-2.0, 0.0), 0.0, 1.0, 0.5, length=None)
    s0 = QuadState(t=0.0, position=np.array([0.0, 0.0, 0.05]), velocity=np.array([0.3, 0.0, 0.0]))
    plant, contact = run_contact(traj, s0, 5.0, surface0="ground")
    assert contact.touchdowns == []
    assert contact.surface == "ground"
    # The robot drives past the resting UAV (pad side faces are not modelled) without
    # disturbing it; friction stopped the sliding UAV after 0.3^2 / (2 * 0.8 g) m.
    np.testing.assert_allclose(plant.state.velocity, 0.0, atol=1e-12)
    assert plant.state.position[0] == pytest.approx(0.3 ** 2 / (2 * 0.8 * 9.81), abs=2e-3)


# --- simulator ---------------------------------------------------------------------------

def scenario(**sections):
    base = {"name": "t", "seed": 3, "time_limit_s": 30.0,
            "mocap": {"pos_noise_std_m": 0.0, "att_noise_std_deg": 0.0},
            "link": {"delay_s": 0.03, "jitter_s": 0.0},
            "plant": {"thrust_scale": 1.0, "tilt_bias_deg": [0.0, 0.0]}}
    for k, v in sections.items():
        base[k] = {**base.get(k, {}), **v} if isinstance(v, dict) else v
    return scenario_from_mapping(base)


def test_link_delay_applies_setpoints_late_and_in_order():
    sim = Simulator(scenario(uav={"start": "air", "start_position": [0.0, 0.0, 1.5]}))
    sp = AttitudeThrustSetpoint(0.0, frames.quat_from_euler(0.05, 0.0, 0.0), 0.55)
    sim.send_setpoint(0.0, sp)
    sim.advance(0.028)
    assert sim.truth().setpoint is not sp          # still the start's hover setpoint
    assert sim.truth().setpoint.thrust == 0.5
    sim.advance(0.004)
    assert sim.truth().setpoint is sp
    tr = sim.truth()
    assert (tr.sent, tr.dropped, tr.applied) == (1, 0, 1)


def test_link_jitter_keeps_order_and_dropout_counts():
    sim = Simulator(scenario(link={"delay_s": 0.02, "jitter_s": 0.05, "dropout_prob": 0.3},
                             uav={"start": "air", "start_position": [0.0, 0.0, 2.5]}))
    sps = []
    for k in range(1000):
        sp = AttitudeThrustSetpoint(sim.t, LEVEL, 0.5)
        sps.append(sp)
        sim.send_setpoint(sim.t, sp)
        sim.advance(0.02)
    tr = sim.truth()
    assert tr.sent == 1000
    assert tr.dropped == pytest.approx(300, abs=50)        # binomial, 3.5 sigma
    stamps = [q[2].t for q in sim._queue]
    assert stamps == sorted(stamps)


def test_send_setpoint_rejects_non_finite():
    sim = Simulator(scenario())
    with pytest.raises(ValueError, match="orientation"):
        sim.send_setpoint(0.0, AttitudeThrustSetpoint(0.0, np.array([1.0, np.inf, 0, 0]), 0.5))
    with pytest.raises(ValueError, match="thrust"):
        sim.send_setpoint(0.0, AttitudeThrustSetpoint(0.0, LEVEL, math.nan))
    with pytest.raises(ValueError, match="dt"):
        sim.advance(-0.1)


def test_arm_and_take_off_from_the_ground_then_land_and_disarm():
    sim = Simulator(scenario(platform={"trajectory": {"type": "static", "position": [2.0, 2.0]}}))
    assert sim.truth().contact == "ground" and not sim.truth().armed
    sim.set_armed(True)
    sim.advance(0.02)
    assert not sim.truth().armed           # still in the link
    sim.advance(0.02)
    assert sim.truth().armed
    for _ in range(50):
        sim.send_setpoint(sim.t, AttitudeThrustSetpoint(sim.t, LEVEL, 0.6))
        sim.advance(0.02)
    tr = sim.truth()
    assert tr.contact is None and tr.uav.position[2] > 0.3
    sim.set_armed(False)
    sim.advance(2.0)
    tr = sim.truth()
    assert tr.contact == "ground" and not tr.armed
    assert tr.first_touchdown.surface == "ground"
    assert tr.uav.position[2] == pytest.approx(0.05, abs=1e-12)


def test_start_on_the_pad_rides_with_the_robot():
    sim = Simulator(scenario(uav={"start": "pad"}, platform={
        "trajectory": {"type": "circle", "radius_m": 2.0, "speed": 0.5}}))
    sim.advance(10.0)
    tr = sim.truth()
    assert tr.contact == "pad" and tr.touchdowns == ()
    # Stuck from the first step, when the pad had moved a*h^2/2 = 1e-6 m.
    np.testing.assert_allclose(tr.uav.position[:2], tr.platform.position[:2], atol=1e-5)
    assert tr.uav.position[2] == pytest.approx(0.35, abs=1e-9)


def test_mocap_rate_noise_and_bodies():
    sim = Simulator(scenario(mocap={"pos_noise_std_m": 0.0015, "att_noise_std_deg": 0.2}))
    sim.mocap_samples()                                  # the t = 0 sample
    sim.advance(5.0)
    samples = sim.mocap_samples()
    uav = [s for b, s in samples if b == "uav"]
    pad = [s for b, s in samples if b == "platform"]
    assert len(uav) == len(pad) == 500
    np.testing.assert_allclose(np.diff([s.t for s in uav]), 0.01, atol=1e-9)
    pos = np.array([s.position for s in uav])
    truth = sim.truth().uav.position                      # at rest on the ground
    err = pos - truth
    assert np.std(err, axis=0) == pytest.approx([0.0015] * 3, rel=0.15)
    assert np.abs(np.mean(err, axis=0)).max() < 0.0003
    ang = [2.0 * math.degrees(math.acos(min(1.0, abs(s.orientation[0])))) for s in uav]
    assert np.sqrt(np.mean(np.square(ang))) == pytest.approx(0.2 * math.sqrt(3), rel=0.15)
    assert sim.mocap_samples() == []


def test_mocap_y_up_frame_converts_back_with_frames():
    sim = Simulator(scenario(mocap={"y_up": True},
                             uav={"start": "air", "start_position": [1.0, 2.0, 1.5],
                                  "start_yaw_deg": 30.0}))
    sim.mocap_samples()
    sim.advance(0.01)
    (body, s), (_, pad) = sim.mocap_samples()
    assert body == "uav"
    assert s.position[1] == pytest.approx(1.5)             # Y up
    p_map, q_map = frames.yup_to_zup(s.position, s.orientation)
    tr = sim.truth()
    np.testing.assert_allclose(p_map, tr.uav.position, atol=1e-12)
    np.testing.assert_allclose(q_map, tr.uav.orientation, atol=1e-12)
    p_pad, _ = frames.yup_to_zup(pad.position, pad.orientation)
    np.testing.assert_allclose(p_pad, tr.platform.position, atol=1e-12)


def test_constant_disturbance_accelerates_the_uav():
    sim = Simulator(scenario(uav={"start": "air", "start_position": [0.0, 0.0, 1.5]},
                             plant={"drag": [0.0, 0.0, 0.0]},
                             disturbance={"accel": [0.5, 0.0, 0.0]}))
    sim.advance(1.0)
    assert sim.truth().uav.velocity[0] == pytest.approx(0.5, rel=1e-3)


def test_offboard_failsafe_lands_without_setpoints_and_restores_offboard():
    """PX4.md: no setpoint for COM_OF_LOSS_T (1 s) -> AUTO.LAND (a level descent, disarm
    after its land detection); setpoints streaming again -> OFFBOARD about 1 s later."""
    from mpc_landing.core.sim.autopilot import AUTO_LAND, OFFBOARD
    from mpc_landing.core.sim.px4_peer import AUTO_LAND_SPEED

    def hover_sp(t):
        return AttitudeThrustSetpoint(t, frames.quat_from_euler(0.0, 0.0, 0.0), 0.5)

    sim = Simulator(scenario(uav={"start": "air", "start_position": [0.0, 0.0, 2.0]}),
                    offboard_failsafe=True)
    sim.set_armed(True, 0.0)
    t = 0.0
    for _ in range(50):                              # 1 s of setpoints
        sim.send_setpoint(t, hover_sp(t))
        sim.advance(0.02)
        t += 0.02
    assert sim.truth().autopilot_mode == OFFBOARD
    sim.advance(0.9)                                 # 0.9 s + link delay: still OFFBOARD
    assert sim.truth().autopilot_mode == OFFBOARD
    sim.advance(0.2)
    tr = sim.truth()
    assert tr.autopilot_mode == AUTO_LAND and "offboard lost" in tr.autopilot_events[-1][1]
    sim.advance(1.5)
    assert sim.truth().uav.velocity[2] == pytest.approx(-AUTO_LAND_SPEED, abs=0.1)
    # Setpoints back: OFFBOARD after RESTORE_T of streaming, the companion flies again.
    t = sim.t
    for _ in range(60):
        sim.send_setpoint(t, hover_sp(t))
        sim.advance(0.02)
        t += 0.02
    tr = sim.truth()
    assert tr.autopilot_mode == OFFBOARD and "OFFBOARD restored" in tr.autopilot_events[-1][1]
    assert tr.armed and tr.contact is None
    # Lost again for good: lands and disarms on its own.
    sim.advance(8.0)
    tr = sim.truth()
    assert not tr.armed and tr.contact is not None       # at rest (the pad is under it here)
    assert tr.autopilot_events[-1][1] == "AUTO.LAND: landed, disarmed"
    assert tr.first_touchdown.relative_speed < AUTO_LAND_SPEED + 0.15


def test_refused_setpoints_name_the_field_by_type_not_by_message():
    sim = Simulator(scenario())
    q = np.array([1.0, 0.0, 0.0, 0.0])
    cases = [((math.nan, AttitudeThrustSetpoint(0.0, q, 0.5)), "t"),
             ((0.0, "not a setpoint"), "type"),
             ((0.0, AttitudeThrustSetpoint(0.0, np.zeros(4), 0.5)), "orientation"),
             ((0.0, AttitudeThrustSetpoint(0.0, q * math.nan, 0.5)), "orientation"),
             ((0.0, AttitudeThrustSetpoint(0.0, q, math.inf)), "thrust")]
    for args, field in cases:
        with pytest.raises(InvalidSetpoint) as info:
            sim.send_setpoint(*args)
        assert info.value.field == field and isinstance(info.value, ValueError)
    sim.send_setpoint(0.0, AttitudeThrustSetpoint(0.0, q, 0.5))        # a good one passes
