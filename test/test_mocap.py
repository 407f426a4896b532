"""Mocap processing (rejection, decimation, velocity, Y-up) and the camera cone model."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.mocap import (
    REJECT_BAD_QUATERNION,
    REJECT_FROZEN,
    REJECT_FUTURE,
    REJECT_JUMP,
    REJECT_NON_FINITE,
    REJECT_STALE,
    REJECT_TIME_BACKWARDS,
    CameraConfig,
    CameraModel,
    MocapConfig,
    MocapProcessor,
)
from mpc_landing.core.flight.types import PoseSample

Q_ID = np.array([1.0, 0.0, 0.0, 0.0])


def feed(proc, rate_hz, duration, velocity=(0.0, 0.0, 0.0), p0=(0.0, 0.0, 1.0), t0=0.0):
    """Push a constant-velocity track; returns the outputs."""
    outs = []
    n = int(round(duration * rate_hz))
    for k in range(n):
        t = t0 + k / rate_hz
        p = np.asarray(p0) + np.asarray(velocity) * (t - t0)
        res = proc.push(t, p, Q_ID, t_now=t)
        assert res.accepted, res.detail
        if res.output is not None:
            outs.append(res.output)
    return outs


def test_100hz_input_gives_50hz_output():
    proc = MocapProcessor()
    outs = feed(proc, 100.0, 2.0, velocity=(0.3, 0, 0))
    assert len(outs) == 100
    stamps = np.array([o.pose.t for o in outs])
    np.testing.assert_allclose(np.diff(stamps), 0.02, atol=1e-9)
    assert proc.accepted == 200 and proc.outputs == 100 and proc.rejected_total == 0


def test_240hz_input_averages_50hz_output():
    proc = MocapProcessor()
    outs = feed(proc, 240.0, 10.0, velocity=(0.1, 0, 0))
    assert len(outs) == 500
    gaps = np.diff([o.pose.t for o in outs])
    # Each output is the first sample at/after a 20 ms tick: gaps are 4 or 5 input periods
    # (16.7 or 20.8 ms), never a burst and never a skipped tick.
    periods = np.round(gaps * 240.0)
    assert set(periods.tolist()) == {4.0, 5.0}
    np.testing.assert_allclose(gaps, periods / 240.0, atol=1e-9)
    assert np.mean(gaps) == pytest.approx(0.02, rel=1e-3)


def test_gap_skips_missed_ticks_without_burst():
    proc = MocapProcessor()
    feed(proc, 100.0, 1.0, velocity=(0.1, 0, 0))
    # 0.5 s gap, then resume. The first sample after the gap is refused (it might head a
    # backlog stamped on receipt), the next one is the output of the 1.50 tick; then the
    # grid again.
    assert not proc.push(1.5, np.array([0.15, 0.0, 1.0]), Q_ID, t_now=1.5).accepted
    assert proc.rejected["backlog"] == 1
    outs = feed(proc, 100.0, 0.99, velocity=(0.1, 0, 0), p0=(0.151, 0.0, 1.0), t0=1.51)
    assert outs[0].pose.t == pytest.approx(1.51)
    gaps = np.diff([o.pose.t for o in outs[1:]])
    np.testing.assert_allclose(gaps, 0.02, atol=1e-9)


def test_velocity_from_positions():
    proc = MocapProcessor()
    v = np.array([0.5, -0.2, 0.1])
    outs = feed(proc, 100.0, 1.0, velocity=v)
    np.testing.assert_allclose(outs[-1].twist.linear, v, atol=1e-9)
    assert outs[-1].twist.t == outs[-1].pose.t


def test_velocity_noise_is_attenuated():
    proc = MocapProcessor()
    rng = np.random.default_rng(1)
    outs = []
    for k in range(500):
        t = k / 100.0
        res = proc.push(t, np.array([0.0, 0.0, 1.0]) + rng.normal(0, 5e-4, 3), Q_ID)
        if res.output is not None:
            outs.append(res.output.twist.linear)
    raw_fd_std = math.sqrt(2) * 5e-4 * 100.0  # 0.071 m/s per axis
    assert np.std(np.array(outs[20:])) < 0.6 * raw_fd_std


def good(proc, t, p=(0.0, 0.0, 1.0), q=Q_ID, t_now=None):
    return proc.push(t, np.asarray(p, dtype=float), np.asarray(q, dtype=float), t_now)


@pytest.mark.parametrize("p, q", [
    ((math.nan, 0.0, 1.0), Q_ID),
    ((0.0, math.inf, 1.0), Q_ID),
    ((0.0, 0.0, 1.0), (math.nan, 0.0, 0.0, 0.0)),
])
def test_rejects_non_finite(p, q):
    proc = MocapProcessor()
    res = good(proc, 0.0, p, q)
    assert not res.accepted and res.reason == REJECT_NON_FINITE
    assert proc.rejected[REJECT_NON_FINITE] == 1 and proc.accepted == 0


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 0.0), (1.2, 0.0, 0.0, 0.0), (0.5, 0.5, 0.0, 0.0)])
def test_rejects_zero_or_non_unit_quaternion(q):
    proc = MocapProcessor()
    res = good(proc, 0.0, q=q)
    assert not res.accepted and res.reason == REJECT_BAD_QUATERNION
    assert "norm" in res.detail
    assert proc.rejected[REJECT_BAD_QUATERNION] == 1


def test_slightly_off_unit_quaternion_is_normalised():
    proc = MocapProcessor()
    assert good(proc, 0.0, q=(1.01, 0.0, 0.0, 0.0)).accepted
    np.testing.assert_allclose(proc.last_accepted.orientation, Q_ID)


def test_rejects_backwards_and_repeated_stamps():
    proc = MocapProcessor()
    assert good(proc, 1.0).accepted
    r1 = good(proc, 0.99, p=(0.001, 0, 1))
    r2 = good(proc, 1.0, p=(0.001, 0, 1))
    assert (r1.reason, r2.reason) == (REJECT_TIME_BACKWARDS, REJECT_TIME_BACKWARDS)
    assert proc.rejected[REJECT_TIME_BACKWARDS] == 2


def test_rejects_stale_and_future_samples():
    proc = MocapProcessor(MocapConfig(max_age=0.1, future_tolerance=0.05))
    assert good(proc, 1.0, t_now=1.05).accepted
    assert good(proc, 1.01, t_now=1.2).reason == REJECT_STALE
    assert good(proc, 1.3, t_now=1.2).reason == REJECT_FUTURE
    assert proc.rejected[REJECT_STALE] == 1 and proc.rejected[REJECT_FUTURE] == 1
    assert proc.is_stale(1.2) and not proc.is_stale(1.08)


def test_rejects_frozen_pose_after_n_repeats_of_a_moving_body():
    proc = MocapProcessor(MocapConfig(frozen_count=5))
    for k in range(20):                                  # 0.5 m/s along x, 100 Hz
        assert good(proc, 0.01 * k, p=(0.005 * k, 0.0, 1.0)).accepted
    frozen = (0.005 * 19, 0.0, 1.0)
    results = [good(proc, 0.2 + 0.01 * k, p=frozen) for k in range(8)]  # 8 identical repeats
    accepted = [r.accepted for r in results]
    assert accepted == [True] * 4 + [False] * 4
    assert {r.reason for r in results[4:]} == {REJECT_FROZEN}
    assert proc.rejected[REJECT_FROZEN] == 4
    assert good(proc, 0.3, p=(0.15, 0.0, 1.0)).accepted  # tracking is back


def test_a_body_at_rest_repeats_its_pose_and_is_published():
    """Noise-free or quantised mocap of a vehicle standing on the ground is bit-identical
    sample to sample (issue 8: uav/pose was never published, take-off impossible)."""
    proc = MocapProcessor()                              # frozen_count 20
    outs = [good(proc, 0.01 * k, p=(0.3, -0.2, 0.0)) for k in range(500)]   # 5 s at rest
    assert all(r.accepted for r in outs) and proc.rejected[REJECT_FROZEN] == 0
    assert sum(r.output is not None for r in outs) == 250                   # 50 Hz out
    assert np.allclose(outs[-2].output.twist.linear, 0.0)
    # Quantised to 0.1 mm: a slow creep (< frozen_min_speed) with repeats is at rest too.
    proc = MocapProcessor()
    for k in range(300):
        z = round(0.00001 * k, 4)                        # 1 mm/s, quantised
        assert good(proc, 0.01 * k, p=(0.0, 0.0, z)).accepted


def test_frame_counter_decides_frozen_when_the_source_has_one():
    proc = MocapProcessor()
    p = np.array([0.0, 0.0, 0.0])
    # Identical poses with advancing frames: at rest, accepted (even after motion).
    for k in range(50):
        assert proc.push(0.01 * k, p + [0.01 * k, 0, 0], Q_ID, frame=k).accepted
    for k in range(50, 80):
        assert proc.push(0.01 * k, p + [0.49, 0, 0], Q_ID, frame=k).accepted
    # A frame that does not advance is frozen at once, whatever the pose.
    res = proc.push(0.80, p + [0.5, 0, 0], Q_ID, frame=79)
    assert not res.accepted and res.reason == REJECT_FROZEN and "frame counter" in res.detail
    assert proc.push(0.81, p + [0.5, 0, 0], Q_ID, frame=81).accepted


def test_frozen_check_can_be_disabled():
    proc = MocapProcessor(MocapConfig(frozen_count=0))
    assert all(good(proc, 0.01 * k).accepted for k in range(50))


def test_rejects_impossible_jump_then_reacquires():
    proc = MocapProcessor(MocapConfig(max_speed=10.0, jump_reacquire_count=3))
    assert good(proc, 0.00).accepted
    assert good(proc, 0.01, p=(0.05, 0, 1)).accepted      # 5 m/s: fine
    res = good(proc, 0.02, p=(1.05, 0, 1))                # 100 m/s: marker swap
    assert not res.accepted and res.reason == REJECT_JUMP and "100" in res.detail
    assert not good(proc, 0.03, p=(1.05, 0, 1)).accepted
    # The third consecutive jump is believed: the track restarts there.
    assert good(proc, 0.04, p=(1.05, 0, 1)).accepted
    assert proc.rejected[REJECT_JUMP] == 2
    np.testing.assert_allclose(proc.last_accepted.position, [1.05, 0, 1])


def test_y_up_conversion_hand_values():
    proc = MocapProcessor(MocapConfig(y_up=True))
    # Y-up (x, y, z) -> map (x, -z, y): (1, 2, 3) -> (1, -3, 2).
    h = math.sqrt(0.5)
    res = good(proc, 0.0, p=(1.0, 2.0, 3.0), q=(h, 0.0, h, 0.0))  # 90 deg about Y-up's up
    assert res.accepted
    np.testing.assert_allclose(proc.last_accepted.position, [1.0, -3.0, 2.0], atol=1e-12)
    # A heading change about the mocap up axis is a yaw about map z.
    np.testing.assert_allclose(proc.last_accepted.orientation, [h, 0.0, 0.0, h], atol=1e-12)
    assert frames.yaw_from_quat(proc.last_accepted.orientation) == pytest.approx(math.pi / 2)
    # Moving +1 m/s along Y-up z (towards the viewer) is -1 m/s along map y.
    outs = [good(proc, 0.01 * k, p=(1.0, 2.0, 3.0 + 0.01 * k), q=(h, 0.0, h, 0.0)).output
            for k in range(1, 60)]
    last = [o for o in outs if o is not None][-1]
    np.testing.assert_allclose(last.pose.position, [1.0, -3.58, 2.0], atol=1e-12)
    np.testing.assert_allclose(last.twist.linear, [0.0, -1.0, 0.0], atol=1e-9)


def test_mocap_config_validation_names_the_key():
    with pytest.raises(ConfigError, match="max_speed"):
        MocapConfig(max_speed=-1.0)
    with pytest.raises(ConfigError, match="velocity_cutoff_hz"):
        MocapConfig(velocity_cutoff_hz=60.0)
    with pytest.raises(ConfigError, match="frozen_count"):
        MocapConfig(frozen_count=2.5)
    with pytest.raises(ConfigError, match="max_sped"):
        from_mapping(MocapConfig, {"max_sped": 3.0})


# --- camera ------------------------------------------------------------------------------

def uav_at(p, roll=0.0, pitch=0.0, yaw=0.0):
    return PoseSample(0.0, np.asarray(p, dtype=float), frames.quat_from_euler(roll, pitch, yaw))


def test_camera_sees_pad_straight_below():
    cam = CameraModel(CameraConfig(half_angle_deg=30.0, max_range=3.0))
    d = cam.detect(uav_at((1.0, 2.0, 1.2)), (1.0, 2.0, 0.2))
    assert d.detected and d.reason == ""
    assert d.angle == pytest.approx(0.0, abs=1e-9) and d.distance == pytest.approx(1.0)


@pytest.mark.parametrize("axis", ["body", "world"])
def test_camera_cone_boundary(axis):
    cam = CameraModel(CameraConfig(half_angle_deg=30.0, axis=axis))
    height = 1.0
    edge = height * math.tan(math.radians(30.0))  # 0.57735 m footprint radius
    inside = cam.detect(uav_at((0, 0, height)), (edge * (1 - 1e-6), 0.0, 0.0))
    on_edge = cam.detect(uav_at((0, 0, height)), (0.0, edge, 0.0))
    outside = cam.detect(uav_at((0, 0, height)), (edge * (1 + 1e-6), 0.0, 0.0))
    assert inside.detected and on_edge.detected
    assert not outside.detected and outside.reason == "outside_cone"
    assert on_edge.angle == pytest.approx(math.radians(30.0), abs=1e-9)


def test_camera_range_limits():
    cam = CameraModel(CameraConfig(max_range=3.0, min_range=0.2))
    assert cam.detect(uav_at((0, 0, 2.999)), (0, 0, 0)).detected
    far = cam.detect(uav_at((0, 0, 3.001)), (0, 0, 0))
    assert not far.detected and far.reason == "out_of_range"
    near = cam.detect(uav_at((0, 0, 0.15)), (0, 0, 0))
    assert not near.detected and near.reason == "too_close"
    above = cam.detect(uav_at((0, 0, 1.0)), (0, 0, 2.0))
    assert not above.detected and above.reason == "behind"


def test_camera_body_axis_tilts_with_the_uav():
    # Rolled +40 deg: body -z points to (0, sin 40, -cos 40).
    roll = math.radians(40.0)
    body = CameraModel(CameraConfig(half_angle_deg=30.0, axis="body"))
    world = CameraModel(CameraConfig(half_angle_deg=30.0, axis="world"))
    uav = uav_at((0, 0, 1.0), roll=roll)
    assert not body.detect(uav, (0, 0, 0)).detected            # 40 deg off the body axis
    assert world.detect(uav, (0, 0, 0)).detected               # gimballed: straight down
    along = (0.0, math.tan(roll), 0.0)                          # on the tilted axis
    assert body.detect(uav, along).angle == pytest.approx(0.0, abs=1e-9)
    assert not world.detect(uav, along).detected


def test_camera_offset_in_body_frame():
    cam = CameraModel(CameraConfig(half_angle_deg=10.0, camera_offset=(0.5, 0.0, 0.0)))
    # Yawed 90 deg: the camera 0.5 m forward sits at +y of the body origin.
    d = cam.detect(uav_at((0, 0, 1.0), yaw=math.pi / 2), (0.0, 0.5, 0.0))
    assert d.detected and d.angle == pytest.approx(0.0, abs=1e-9)


def test_camera_dropout_is_seeded():
    def fraction(seed):
        cam = CameraModel(CameraConfig(dropout_probability=0.3), np.random.default_rng(seed))
        res = [cam.detect(uav_at((0, 0, 1.0)), (0, 0, 0)) for _ in range(4000)]
        assert {r.reason for r in res if not r.detected} == {"dropout"}
        return [r.detected for r in res]

    a, b = fraction(7), fraction(7)
    assert a == b
    assert 1.0 - np.mean(a) == pytest.approx(0.3, abs=0.03)
    with pytest.raises(ValueError, match="rng"):
        CameraModel(CameraConfig(dropout_probability=0.1))


def test_camera_config_validation_names_the_key():
    with pytest.raises(ConfigError, match="half_angle_deg"):
        CameraConfig(half_angle_deg=95.0)
    with pytest.raises(ConfigError, match="axis"):
        CameraConfig(axis="sideways")
    with pytest.raises(ConfigError, match="dropout_probability"):
        CameraConfig(dropout_probability=1.5)


def test_marker_radius_keeps_a_pad_in_view_at_close_range():
    """5 cm above a pad whose centre is 8 cm off the axis: 58 deg off-axis, outside a 35 deg
    cone; a 0.1 m marker still reaches into the cone (atan(0.1/0.094) = 47 deg)."""
    from mpc_landing.core.flight.mocap import CameraConfig, CameraModel
    uav = PoseSample(0.0, np.array([0.0, 0.0, 0.35]), np.array([1.0, 0.0, 0.0, 0.0]))
    pad = np.array([0.08, 0.0, 0.30])
    assert not CameraModel(CameraConfig(half_angle_deg=35.0)).detect(uav, pad).detected
    d = CameraModel(CameraConfig(half_angle_deg=35.0, marker_radius_m=0.1)).detect(uav, pad)
    assert d.detected and math.degrees(d.angle) > 35.0
    far = np.array([1.5, 0.0, 0.30])     # 88 deg off-axis: the marker does not help
    assert not CameraModel(CameraConfig(half_angle_deg=35.0, marker_radius_m=0.1)).detect(uav, far).detected
