"""Mocap into PX4: ODOMETRY fields (hand-computed frames, pymavlink encode -> decode), the
forwarder's pairing and rate, TIMESYNC replies, and both over UDP loopback against the
PX4-like peer (explicit time)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2
from test_offboard_link import Loop

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.external_vision import (
    OdometrySettings,
    VisionForwarder,
    odometry_fields,
    timesync_reply,
)
from mpc_landing.core.flight.offboard import OffboardSession

H = math.sqrt(0.5)


def _roundtrip(fields):
    """Encode with pymavlink as the bridge sends it, decode as PX4 would parse it."""
    enc = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    msg = enc.odometry_encode(*fields.send_args())
    buf = msg.pack(enc)
    dec = mavlink2.MAVLink(None)
    out = dec.parse_char(bytearray(buf))
    assert out is not None and out.get_type() == "ODOMETRY"
    return out


def test_known_rotation_nose_north_yawed_and_rolled():
    # map/ENU: at (1, 2, 3), nose north (yaw +90 deg in ENU), rolled +0.2 rad about its
    # forward axis (FLU: y left turns towards z up, the right wing goes down).
    q_map_flu = frames.quat_from_euler(0.2, 0.0, math.pi / 2)
    f = odometry_fields(12.5, [1.0, 2.0, 3.0], q_map_flu, [0.0, 1.0, 0.0], OdometrySettings())
    # Position: ENU (1, 2, 3) -> NED (2, 1, -3).
    assert (f.x, f.y, f.z) == (2.0, 1.0, -3.0)
    # Attitude: nose north in NED is yaw 0; right wing down is FRD roll +0.2 as well (the x
    # axis is shared, y and z both flip): q = (cos 0.1, sin 0.1, 0, 0).
    assert np.allclose(f.q, [math.cos(0.1), math.sin(0.1), 0.0, 0.0], atol=1e-12)
    # Cross-check the quaternion against a hand-built rotation matrix R_ned_frd.
    r_map_flu = frames.rotmat_from_quat(q_map_flu)
    p_ned_enu = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])   # ENU -> NED
    p_flu_frd = np.diag([1, -1, -1])                           # FRD -> FLU
    r_ned_frd = p_ned_enu @ r_map_flu @ p_flu_frd
    assert np.allclose(frames.rotmat_from_quat(np.array(f.q)), r_ned_frd, atol=1e-12)
    # Velocity: 1 m/s north is straight ahead of a nose-north vehicle; the roll tilts only
    # the body y/z axes: v_frd = R_ned_frd^T (1, 0, 0) = (1, 0, 0).
    assert np.allclose((f.vx, f.vy, f.vz), [1.0, 0.0, 0.0], atol=1e-12)
    assert f.time_usec == 12_500_000
    assert f.frame_id == mavlink2.MAV_FRAME_LOCAL_NED == 1
    assert f.child_frame_id == mavlink2.MAV_FRAME_BODY_FRD == 12
    assert f.estimator_type == mavlink2.MAV_ESTIMATOR_TYPE_VISION == 2


def test_velocity_in_body_frd_level_nose_east():
    # Level, nose east (ENU identity): moving north (map +y) is moving left: FRD y = -1;
    # climbing (map +z) is FRD z = -1.
    f = odometry_fields(0.0, [0, 0, 0], [1, 0, 0, 0], [0.0, 1.0, 0.5], OdometrySettings())
    assert np.allclose(f.q, [H, 0.0, 0.0, H], atol=1e-12)      # NED yaw +90 deg
    assert np.allclose((f.vx, f.vy, f.vz), [0.0, -1.0, -0.5], atol=1e-12)


def test_covariance_from_parameters_or_nan_for_ekf2_noise():
    cfg = OdometrySettings(position_std_m=0.01, attitude_std_rad=0.05, velocity_std_mps=0.1)
    f = odometry_fields(1.0, [0, 0, 1], [1, 0, 0, 0], [0, 0, 0], cfg)
    pc, vc = f.pose_covariance, f.velocity_covariance
    assert len(pc) == len(vc) == 21
    # PX4 reads [0], [6], [11] (x, y, z) and [15], [18], [20] (roll, pitch, yaw).
    assert [pc[i] for i in (0, 6, 11)] == pytest.approx([1e-4] * 3)
    assert [pc[i] for i in (15, 18, 20)] == pytest.approx([0.0025] * 3)
    assert sum(pc) == pytest.approx(3e-4 + 3 * 0.0025)          # nothing off the diagonal
    assert [vc[i] for i in (0, 6, 11)] == pytest.approx([0.01] * 3)
    nan = odometry_fields(1.0, [0, 0, 1], [1, 0, 0, 0], [0, 0, 0],
                          OdometrySettings(use_px4_noise=True))
    assert math.isnan(nan.pose_covariance[0]) and math.isnan(nan.velocity_covariance[0])
    no_vel = odometry_fields(1.0, [0, 0, 1], [1, 0, 0, 0], None, cfg)
    assert all(math.isnan(v) for v in (no_vel.vx, no_vel.vy, no_vel.vz))
    assert math.isnan(no_vel.velocity_covariance[0])
    with pytest.raises(ValueError, match="position"):
        odometry_fields(1.0, [0, math.nan, 1], [1, 0, 0, 0], None, cfg)


def test_pymavlink_encode_decode_keeps_every_field():
    q = frames.quat_from_euler(0.1, -0.2, 0.7)
    f = odometry_fields(1234.567891, [0.5, -1.5, 2.0], q, [0.3, -0.2, 0.1],
                        OdometrySettings(use_px4_noise=True))
    m = _roundtrip(f)
    assert m.time_usec == 1_234_567_891
    assert (m.frame_id, m.child_frame_id, m.estimator_type, m.quality) == (1, 12, 2, 100)
    assert np.allclose([m.x, m.y, m.z], [-1.5, 0.5, -2.0], atol=1e-6)
    assert np.allclose(m.q, f.q, atol=1e-6)
    assert np.allclose([m.vx, m.vy, m.vz], [f.vx, f.vy, f.vz], atol=1e-6)
    assert math.isnan(m.rollspeed) and math.isnan(m.pose_covariance[0])
    # The decoded attitude is the inverse conversion of the one sent.
    assert np.allclose(frames.quat_ned_frd_to_map_flu(np.array(m.q)), frames.quat_normalize(q),
                       atol=1e-6)


def test_timesync_reply_answers_requests_only():
    assert timesync_reply(0, 987_654_321, 5_000_000_000) == (5_000_000_000, 987_654_321)
    assert timesync_reply(42, 987_654_321, 5_000_000_000) is None


def test_forwarder_pairs_the_twist_of_the_same_stamp_and_never_resends():
    fw = VisionForwarder()
    q = [1.0, 0.0, 0.0, 0.0]
    assert fw.pose(0.02, [0, 0, 1], q) == []              # waits for its twist
    out = fw.twist(0.02, [0.0, 1.0, 0.0])
    assert len(out) == 1 and out[0].vy == pytest.approx(-1.0)
    assert fw.pose(0.02, [0, 0, 1], q) == []              # same stamp again: never resent
    assert fw.pose(0.01, [0, 0, 1], q) == []              # older
    assert fw.counts["not_newer"] == 2
    fw.twist(0.04, [0.0, 0.0, 0.0])                       # twist first this time
    out = fw.pose(0.04, [0, 0, 1], q)
    assert len(out) == 1 and out[0].vy == 0.0
    assert fw.pose(0.06, [0, 0, 1], q) == []              # its twist never comes ...
    out = fw.pose(0.08, [0, 0, 1], q)                     # ... so it goes with the next
    assert [o.time_usec for o in out] == [60_000] and math.isnan(out[0].vx)
    assert fw.counts["without_velocity"] == 1
    assert VisionForwarder(OdometrySettings(enabled=False)).pose(1.0, [0, 0, 1], q) == []


@pytest.mark.parametrize("rate_hz, expected", [(50.0, 50), (30.0, 30), (40.0, 40)])
def test_forwarder_rate_on_a_grid_of_stamps(rate_hz, expected):
    fw = VisionForwarder(OdometrySettings(rate_hz=rate_hz, send_velocity=False))
    sent = sum(len(fw.pose(0.02 * k, [0, 0, 1], [1, 0, 0, 0])) for k in range(50))
    assert sent == expected       # one second of 50 Hz poses, 0 .. 0.98 s


def test_rate_below_30_hz_refused():
    from mpc_landing.core.flight.config import ConfigError
    with pytest.raises(ConfigError, match="rate_hz"):
        OdometrySettings(rate_hz=20.0)


def test_loopback_odometry_and_timesync_reach_the_peer():
    loop = Loop(session=OffboardSession())
    try:
        offset = 100.0                     # the companion's clock leads PX4's by 100 s
        fw = VisionForwarder()
        for k in range(10):
            t_px4 = 0.02 * k
            loop.peer.poll(t_px4)          # PX4: heartbeat, TIMESYNC request at 10 Hz
            # The bridge reads at once (its receive timer) on its own clock.
            loop.tx.receive(loop.s, t_px4 + 0.002 + offset)
            for f in fw.pose(t_px4 + offset, [1.0, 2.0, 3.0], [1, 0, 0, 0]) + \
                    fw.twist(t_px4 + offset, [0.0, 0.0, 0.0]):
                loop.tx.send_odometry(f)
            loop.peer.poll(t_px4 + 0.004)
        assert loop.tx.counts["timesync_answered"] == 2
        assert len(loop.peer.timesync) == 2
        for _, rtt, off in loop.peer.timesync:
            assert rtt == pytest.approx(0.004, abs=1e-6)
            assert off == pytest.approx(offset, abs=1e-6)   # the 2 ms each way cancel
        _, m = loop.peer.odometry
        assert m.time_usec == int(round((0.18 + offset) * 1e6))
        assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -3.0))
        assert (m.frame_id, m.child_frame_id, m.estimator_type) == (1, 12, 2)
        assert loop.tx.counts["tx.ODOMETRY"] == 10
    finally:
        loop.close()
