"""The SIH stand-ins (core.sim.sih): geodesy, frames, MAVLink encoding, pad and touchdown.

No PX4 needed: HIL_STATE_QUATERNION is built and decoded with pymavlink as PX4 would send
it; ODOMETRY is encoded and decoded back with pymavlink.
"""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.sim import sih
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.sih_params import SihBridgeParams

R = sih.EARTH_RADIUS_M


def _roundtrip(msg):
    """Encode with pymavlink's wire format and decode again, as the node receives it."""
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = msg.pack(enc)
    dec = mav.MAVLink(None)
    out = dec.parse_buffer(buf)
    assert out and len(out) == 1
    return out[0]


def _hil(origin, n, e, d, q_ned_frd=(1.0, 0.0, 0.0, 0.0), v_ned=(0.0, 0.0, 0.0)):
    lat, lon = origin.reproject(n, e)
    alt_mm = int(round((origin._ref()[2] - d) * 1e3))
    msg = mav.MAVLink_hil_state_quaternion_message(
        0, list(q_ned_frd), 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)),
        alt_mm, *(int(round(v * 100)) for v in v_ned), 0, 0, 0, 0, 0)
    return _roundtrip(msg)


# --- geodesy ----------------------------------------------------------------------------------

def test_projection_small_offsets_are_arc_lengths():
    o = sih.GeoOrigin(float32=False)
    lat0, lon0 = o.lat0_deg, o.lon0_deg
    n, e = o.project(lat0 + 1e-4, lon0)           # 1e-4 deg due north: R * 1e-4 rad
    assert n == pytest.approx(R * math.radians(1e-4), rel=1e-9)
    assert e == pytest.approx(0.0, abs=1e-9)
    n, e = o.project(lat0, lon0 + 1e-4)           # due east: shrinks with cos(lat)
    assert e == pytest.approx(R * math.radians(1e-4) * math.cos(math.radians(lat0)), rel=1e-6)
    assert abs(n) < 1e-3                          # the meridians converge: a tiny northing
    assert o.project(lat0, lon0) == (0.0, 0.0)


def test_projection_is_azimuthal_equidistant():
    """The distance from the origin is the great-circle distance (haversine), 1 km out."""
    o = sih.GeoOrigin(float32=False)
    lat, lon = 47.4056, 8.5561
    n, e = o.project(lat, lon)
    p1, p2 = math.radians(o.lat0_deg), math.radians(lat)
    dl = math.radians(lon - o.lon0_deg)
    hav = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    great_circle = 2 * R * math.asin(math.sqrt(hav))
    assert math.hypot(n, e) == pytest.approx(great_circle, rel=1e-9)
    assert math.degrees(math.atan2(e, n)) == pytest.approx(45.0, abs=15)   # north-east


@pytest.mark.parametrize("n,e", [(0.0, 0.0), (3.2, -1.7), (-250.0, 400.0)])
def test_reproject_inverts_project(n, e):
    o = sih.GeoOrigin()
    lat, lon = o.reproject(n, e)
    n2, e2 = o.project(lat, lon)
    assert (n2, e2) == pytest.approx((n, e), abs=1e-6)


def test_reference_is_the_float32_parameter():
    """SIH_LOC_LAT0 is a float32 parameter: 47.397742 is stored as 47.39774322...; the
    0.8 cm northing between the two references is what PX4 sees."""
    o32, o64 = sih.GeoOrigin(), sih.GeoOrigin(float32=False)
    n32, _ = o32.project(o64.lat0_deg, o64.lon0_deg)
    d_lat = float(np.float32(o64.lat0_deg)) - o64.lat0_deg
    assert n32 == pytest.approx(-R * math.radians(d_lat), rel=1e-6)
    assert 1e-3 < abs(n32) < 0.5


def test_origin_refuses_bad_values():
    with pytest.raises(ValueError, match="lat0_deg"):
        sih.GeoOrigin(lat0_deg=float("nan"))
    with pytest.raises(ValueError, match="lat0_deg"):
        sih.GeoOrigin(lat0_deg=91.0)


# --- HIL_STATE_QUATERNION -> map ---------------------------------------------------------------

def test_hil_state_position_velocity_frames():
    o = sih.GeoOrigin()
    msg = _hil(o, 1.5, -2.25, -3.0, v_ned=(0.5, -0.25, -1.0))
    tr = sih.hil_state_to_truth(msg, 7.0, o, map_offset=(10.0, 20.0, 0.0))
    # NED (1.5, -2.25, -3) -> ENU (-2.25, 1.5, 3), plus the offset; 1e-7 deg ~ 1.1 cm, mm alt
    assert tr.position == pytest.approx([7.75, 21.5, 3.0], abs=0.012)
    assert tr.velocity == pytest.approx([-0.25, 0.5, 1.0], abs=1e-9)
    assert tr.t == 7.0


def test_hil_state_attitude_nose_north_level_is_yaw_90_in_map():
    o = sih.GeoOrigin()
    tr = sih.hil_state_to_truth(_hil(o, 0, 0, 0), 0.0, o)
    roll, pitch, yaw = frames.euler_from_quat(tr.q_map_flu)
    assert (roll, pitch) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert yaw == pytest.approx(math.pi / 2, abs=1e-6)       # north = map +y
    assert tr.tilt == pytest.approx(0.0, abs=1e-6)


def test_hil_state_attitude_roll_right_keeps_its_sign_in_flu():
    """Nose east, rolled 20 deg right wing down (FRD roll +20): in map/FLU nose +x and roll
    +20 deg too (about x forward, +20 lifts y-left: right wing down); tilt 20 deg."""
    o = sih.GeoOrigin()
    q_ned = frames.quat_from_euler(math.radians(20), 0.0, math.radians(90))   # NED ZYX
    tr = sih.hil_state_to_truth(_hil(o, 0, 0, 0, q_ned_frd=q_ned), 0.0, o)
    roll, pitch, yaw = frames.euler_from_quat(tr.q_map_flu)
    assert yaw == pytest.approx(0.0, abs=1e-6)
    assert roll == pytest.approx(math.radians(20), abs=1e-6)
    assert pitch == pytest.approx(0.0, abs=1e-6)
    assert tr.tilt == pytest.approx(math.radians(20), abs=1e-6)


def test_hil_state_refuses_a_zero_quaternion():
    o = sih.GeoOrigin()
    with pytest.raises(ValueError, match="attitude_quaternion"):
        sih.hil_state_to_truth(_hil(o, 0, 0, 0, q_ned_frd=(0, 0, 0, 0)), 0.0, o)


# --- ODOMETRY, SET_MESSAGE_INTERVAL --------------------------------------------------------------

def test_odometry_decodes_to_ned_frd_vision():
    q_map = frames.quat_from_euler(0.1, -0.2, 0.3)
    fields = sih.odometry_fields([1.0, 2.0, 3.0], q_map, 123456)
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=154)
    msg = _roundtrip(enc.odometry_encode(**fields))
    assert msg.get_type() == "ODOMETRY"
    assert msg.frame_id == mav.MAV_FRAME_LOCAL_NED
    assert msg.child_frame_id == mav.MAV_FRAME_BODY_FRD
    assert msg.estimator_type == mav.MAV_ESTIMATOR_TYPE_VISION
    assert (msg.x, msg.y, msg.z) == pytest.approx((2.0, 1.0, -3.0))
    assert msg.time_usec == 123456
    # back to map/FLU: the same attitude (up to sign), float32 on the wire
    q_back = frames.quat_ned_frd_to_map_flu(np.array(msg.q))
    assert abs(float(np.dot(q_back, q_map))) == pytest.approx(1.0, abs=1e-6)
    assert math.isnan(msg.pose_covariance[0]) and math.isnan(msg.velocity_covariance[0])
    assert math.isnan(msg.vx) and math.isnan(msg.rollspeed)


def test_message_interval_params():
    p = sih.message_interval_params(sih.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 100.0)
    assert p[0] == 115 and p[1] == pytest.approx(10000.0)
    assert sih.MAV_CMD_SET_MESSAGE_INTERVAL == 511
    with pytest.raises(ValueError, match="rate_hz"):
        sih.message_interval_params(115, 0.0)


# --- pad and touchdown -------------------------------------------------------------------------

def _fly(standin, o, samples):
    """Feed (t, n, e, d, v_ned) samples; the truth list."""
    return [standin.truth(_hil(o, n, e, d, v_ned=v), t) for t, n, e, d, v in samples]


def test_pad_waits_for_take_off_then_follows_the_scenario():
    sc = load_scenario("default")          # line from (-1.5, -1) at 30 deg, 0.25 m/s
    s = sih.SihStandIn(sc, platform_speed=0.5)
    o = s.origin
    assert s.map_offset[:2] == pytest.approx([0.5, 0.5])      # the scenario's UAV start
    p0 = s.pad(100.0).position
    assert p0 == pytest.approx([-1.5, -1.0, 0.0])             # height 0: no pad body in SIH
    _fly(s, o, [(100.0, 0, 0, 0, (0, 0, 0)), (105.0, 0, 0, -0.5, (0, 0, -1))])
    assert s.t_takeoff == 105.0 and s.airborne
    pad = s.pad(107.0)                      # 2 s after take-off at 0.5 m/s (accel 0.3)
    moved = np.linalg.norm(pad.position[:2] - p0[:2])
    assert 0.2 < moved < 1.0
    heading = math.atan2(*(pad.position[:2] - p0[:2])[::-1])
    assert heading == pytest.approx(math.radians(30.0), abs=1e-6)


def test_touchdown_on_the_pad_is_judged_against_the_truth():
    sc = load_scenario("default")          # the pad moves from t = 0 at up to 0.25 m/s
    s = sih.SihStandIn(sc, wait_for_takeoff=False)
    o = s.origin
    s.pad(0.0)                              # the pad clock starts now
    pad = s.pad(1.51)                       # where and how fast it is at the touchdown
    # UAV spawns at map (0.5, 0.5): come down over that point, 3 cm east of it.
    target_e = pad.position[0] - 0.5 + 0.03
    target_n = pad.position[1] - 0.5
    # (the first airborne sample is far from the spawn: the dequantiser resets there)
    descent = [(1.0 + 0.01 * k, target_n, target_e, -0.2 + 0.004 * k, (0, 0, 0.4))
               for k in range(51)]
    _fly(s, o, [(0.0, 0, 0, 0, (0, 0, 0))] + descent + [(1.51, target_n, target_e, 0.0,
                                                          (0, 0, 0))])
    assert len(s.touchdowns) == 1
    ev = s.touchdowns[0]
    assert ev.surface == "pad"
    assert np.linalg.norm(ev.horizontal_offset) == pytest.approx(0.03, abs=0.015)
    assert ev.relative_velocity[2] == pytest.approx(-0.4, abs=1e-6)   # down in map
    assert ev.relative_velocity[:2] == pytest.approx(-pad.velocity[:2], abs=1e-6)
    assert np.linalg.norm(pad.velocity) == pytest.approx(0.25, abs=1e-6)
    assert ev.relative_speed == pytest.approx(math.hypot(0.4, 0.25), abs=1e-3)


def test_touchdown_off_the_pad_is_ground():
    s = sih.SihStandIn(load_scenario("default"), wait_for_takeoff=False)
    o = s.origin
    _fly(s, o, [(0.0, 0, 0, 0, (0, 0, 0)), (1.0, 0, 0, -1.0, (0, 0, 0)),
                (2.0, 0, 0, 0.0, (0, 0, 0.3))])
    assert [e.surface for e in s.touchdowns] == ["ground"]
    assert np.linalg.norm(s.touchdowns[0].horizontal_offset) > 1.0


def test_mocap_noise_breaks_bit_identical_rest_samples():
    s = sih.SihStandIn(load_scenario("default"), noise=(0.001, 0.1),
                       rng=np.random.default_rng(3))
    o = s.origin
    tr = s.truth(_hil(o, 0, 0, 0), 0.0)
    ps = np.array([s.mocap(tr)[0] for _ in range(2000)])
    assert ps.std(axis=0) == pytest.approx([0.001] * 3, rel=0.1)
    assert len({tuple(p) for p in ps}) == len(ps)
    s0 = sih.SihStandIn(load_scenario("default"))
    p, q = s0.mocap(tr)
    assert p == pytest.approx(tr.position) and q == pytest.approx(tr.q_map_flu)


def test_platform_speed_checks():
    with pytest.raises(ValueError, match="platform_speed"):
        sih.SihStandIn(load_scenario("default"), platform_speed=9.0)
    with pytest.raises(ConfigError, match="platform_speed"):
        SihBridgeParams(platform_speed=-0.5)
    assert SihBridgeParams().platform_speed == -1.0


# --- stamps ------------------------------------------------------------------------------------

def test_sample_clock_removes_arrival_jitter():
    """Samples every 10 ms of PX4 time arriving 2-60 ms late (bursts): the stamps are 10 ms
    apart within 10 ms (2 ms on average; the arrivals: over 30 ms off), never after their
    arrival."""
    rng = np.random.default_rng(1)
    clock = sih.SampleClock()
    src = np.arange(500) * 0.01
    delay = 0.002 + rng.exponential(0.01, 500)
    delay[100:110] += np.linspace(0.05, 0.0, 10)           # a 50 ms stall, then a burst
    arrival = np.maximum.accumulate(src + 100.0 + delay)
    stamps = np.array([clock.stamp(s, a) for s, a in zip(src, arrival)])
    assert np.all(stamps <= arrival + 1e-12)
    assert np.all(np.diff(stamps) >= 0.0)
    d = np.diff(stamps[50:])
    assert np.abs(d - 0.01).max() < 0.01                  # arrival diffs: up to ~60 ms
    assert np.abs(d - 0.01).mean() < 0.002
    assert np.abs(np.diff(arrival[50:]) - 0.01).max() > 0.03
    assert clock.resets == 0


def test_sample_clock_follows_a_slow_source_and_re_anchors_after_a_stall():
    clock = sih.SampleClock()
    # PX4 at 0.97x real time: the delay grows 3 % per second; the offset follows it,
    # 0.03 / (100 * 0.02) = 15 ms behind.
    ts = [clock.stamp(0.97 * k * 0.01, 5.0 + k * 0.01) for k in range(1000)]
    assert 5.0 + 999 * 0.01 - ts[-1] == pytest.approx(0.015, abs=0.003)
    # a 1 s stall of PX4's clock relative to the wall: re-anchored, not 1 s stale
    t = clock.stamp(0.97 * 9.99 + 0.01, 5.0 + 9.99 + 1.0)
    assert clock.resets == 1 and t == pytest.approx(5.0 + 9.99 + 1.0)


def test_hard_ground_lifts_the_sinking_sih_body_to_the_floor():
    s = sih.SihStandIn(load_scenario("default"))
    o = s.origin
    tr = s.truth(_hil(o, 0, 0, 0.12, v_ned=(0, 0, 0.3)), 0.0)   # 12 cm below, sinking
    assert tr.position[2] == 0.0 and tr.velocity[2] == 0.0 and s.below_ground == 1
    soft = sih.SihStandIn(load_scenario("default"), hard_ground=False)
    assert soft.truth(_hil(o, 0, 0, 0.12), 0.0).position[2] == pytest.approx(-0.12, abs=1e-3)


def test_dequantiser_takes_the_1e7_deg_steps_out():
    """A 1 m/s diagonal climb sampled at 100 Hz with positions rounded to 1.1 cm and
    velocities to 1 cm/s (HIL_STATE_QUATERNION's resolution): raw 100 Hz differences are
    off by ~0.5 m/s, the filtered ones by a few cm/s; the position error under 2 mm."""
    f = sih.Dequantiser()
    t = np.arange(400) * 0.01
    p_true = np.stack([0.6 * t, 0.6 * t + 0.3 * np.sin(t), 0.5 * t], axis=1)
    v_true = np.stack([0.6 + 0 * t, 0.6 + 0.3 * np.cos(t), 0.5 + 0 * t], axis=1)
    q = 0.0111
    p_raw = np.round(p_true / q) * q
    v_raw = np.round(v_true * 100) / 100
    p_f = np.array([f(tk, pk, vk) for tk, pk, vk in zip(t, p_raw, v_raw)])
    err = np.abs(p_f - p_true)[100:]
    assert err.max() < 0.002
    v_err_raw = np.abs(np.diff(p_raw, axis=0) / 0.01 - v_true[1:])[100:].max()
    v_err_f = np.abs(np.diff(p_f, axis=0) / 0.01 - v_true[1:])[100:].max()
    assert v_err_raw > 0.4 and v_err_f < 0.1
    # a 10 cm teleport resets instead of gliding over
    assert f(4.01, p_true[-1] + [0.1, 0, 0], v_true[-1]) == pytest.approx(p_true[-1] + [0.1, 0, 0])
