"""The companion's timing model: delivery delay and jitter in order, receipt stamps, stalls
that deliver a backlog; and the velocity the mocap bridge makes of such samples."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.filters import FilteredDifferentiator
from mpc_landing.core.flight.types import PoseSample
from mpc_landing.core.sim.timing import BACKLOG_SPACING_S, Delivery, TimingConfig, stall_windows

Q = np.array([1.0, 0.0, 0.0, 0.0])


def _feed(delivery, n=300, period=0.01, tick=0.02):
    """Samples every ``period`` of a body moving at 1 m/s in x, read every ``tick``:
    [(tick time, stamp, true time)]."""
    out, k = [], 0
    for j in range(1, int(n * period / tick) + 1):
        t = j * tick
        while k * period <= t + 1e-9 and k < n:
            delivery.push("uav", PoseSample(k * period, np.array([k * period, 0, 1.0]), Q))
            k += 1
        out += [(t, p.t, p.position[0]) for _, p in delivery.pop(t)]
    return out


def test_source_stamps_with_no_delay_are_delivered_as_taken():
    rows = _feed(Delivery(TimingConfig()))
    assert len(rows) == 300
    assert all(stamp == true for _, stamp, true in rows)
    assert all(0.0 <= t - stamp < 0.02 + 1e-9 for t, stamp, _ in rows)


def test_receipt_stamps_carry_the_delivery_delay_and_stay_in_order():
    cfg = TimingConfig(mocap_stamp="receipt", mocap_delay_s=0.01, mocap_jitter_s=0.03)
    rows = _feed(Delivery(cfg, rng=np.random.default_rng(1)))
    stamps = np.array([s for _, s, _ in rows])
    late = stamps - np.array([x for _, _, x in rows])
    assert 296 <= len(rows) < 300                  # the last few still in flight
    assert np.all(np.diff(stamps) >= BACKLOG_SPACING_S - 1e-12)   # FIFO, strictly later
    assert late.min() >= 0.01 - 1e-12 and late.max() <= 0.04 + 0.02
    # Uniform [0, 30 ms] on top of 10 ms: the mean 25 ms, a FIFO only delays.
    assert late.mean() == pytest.approx(0.025, abs=0.004)


def test_a_stall_delivers_its_backlog_at_its_end():
    cfg = TimingConfig()
    d = Delivery(cfg, windows=[(1.0, 1.3)])
    rows = _feed(d)
    assert d.stalled(1.1) and not d.stalled(1.3) and not d.stalled(0.99)
    at_end = [r for r in rows if abs(r[0] - 1.3) < 1e-9]
    # Everything taken in [1.0, 1.3) (30 samples) and the one at 1.3 arrive at 1.3.
    assert len(at_end) == 31 and not [r for r in rows if 1.0 < r[0] < 1.3 - 1e-9]
    assert d.backlogged == 30


def test_random_stalls_follow_their_rate_and_bad_values_are_named():
    cfg = TimingConfig(stall_rate_hz=0.5, stall_s=0.2)
    w = stall_windows(cfg, 2000.0, np.random.default_rng(3))
    assert len(w) == pytest.approx(0.5 * 2000.0 / (1.0 + 0.5 * 0.2), rel=0.1)
    assert all(b - a == pytest.approx(0.2) for a, b in w)
    with pytest.raises(ConfigError, match="mocap_stamp"):
        TimingConfig(mocap_stamp="camera")
    with pytest.raises(ConfigError, match="stall_s"):
        TimingConfig(stall_rate_hz=1.0)


def test_a_backlog_stamped_on_receipt_does_not_blow_up_the_velocity():
    """Ten samples of a body at rest (1.5 mm noise) read off the socket 0.1 ms apart: at an
    uneven interval the differentiator's input is held over the difference's own interval,
    so the 2 mm / 0.1 ms differences are short impulses (their integral is the position's
    change), not steps interpolated over the next sample's interval. Evenly spaced samples
    are interpolated as before (bit for bit: the paper's differentiator)."""
    rng = np.random.default_rng(0)
    diff = FilteredDifferentiator(10.0, max_dt=0.5, hold_uneven=True)
    t, peak = 0.0, 0.0
    for k in range(400):
        t += 0.01 if k % 20 else 0.2                   # every 20th: a 0.2 s stall ...
        n = 10 if k % 20 == 0 and k else 1             # ... then a backlog of 10
        for j in range(n):
            v = diff.update(t + j * BACKLOG_SPACING_S, rng.normal(0.0, 0.0015, 3))
            peak = max(peak, float(np.abs(v).max()))
    assert peak < 0.4          # measured 0.22; 6.7 with the input always interpolated
    assert math.isfinite(peak)


def test_a_backlog_stamped_on_receipt_is_refused_and_the_stream_resumes():
    """100 Hz, 1 m/s, a 0.2 s stall, the backlog read off 0.1 ms apart and stamped so: the
    bridge refuses the backlog (its head a whole stall behind its stamp), outputs nothing
    from it, and resumes on the first sample that arrives on its own; no velocity of the
    backlog's tens of metres per second."""
    from mpc_landing.core.flight.mocap import MocapProcessor

    proc = MocapProcessor()
    outs, k, stamp = [], 0, 0.0
    while k < 300:
        t = k * 0.01
        if 1.0 <= t < 1.2:                        # stalled: queued
            k += 1
            continue
        if abs(t - 1.2) < 1e-9:                   # the backlog: 20 queued + this one
            for j in range(21):
                kk = 100 + j
                stamp = 1.2 + j * 1e-4
                res = proc.push(stamp, np.array([kk * 0.01, 0.0, 1.0]), Q, t_now=stamp)
                assert res.output is None
            k += 1
            continue
        stamp = t
        res = proc.push(stamp, np.array([t, 0.0, 1.0]), Q, t_now=stamp)
        if res.output is not None:
            outs.append(res.output)
        k += 1
    assert proc.rejected["backlog"] == 21
    # The velocity filter restarts after the gap (velocity_max_dt) and has settled 0.1 s on.
    assert max(abs(o.twist.linear[0] - 1.0) for o in outs if o.pose.t > 1.35) < 0.01
    assert max(abs(o.twist.linear[0]) for o in outs) < 1.2
    # Every output's position is where the body was at its stamp.
    assert max(abs(o.pose.position[0] - o.pose.t) for o in outs) < 1e-9


def test_the_first_velocity_is_a_difference_over_a_baseline_not_two_close_samples():
    """A body at rest, 4 mm of noise, the first two samples 5 ms apart (receipt jitter): the
    mocap bridge's velocity starts on a difference over 50 ms (half a cutoff period), not
    on those two (up to 1-2 m/s of noise)."""
    from mpc_landing.core.flight.mocap import MocapProcessor

    worst = 0.0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        proc = MocapProcessor()
        for t in (0.0, 0.005, 0.02, 0.04, 0.06, 0.08, 0.1):
            res = proc.push(t, np.array([0.0, 0.0, 0.05]) + rng.normal(0.0, 0.004, 3), Q,
                            t_now=t)
            if res.output is not None:
                worst = max(worst, float(np.abs(res.output.twist.linear).max()))
    assert worst < 0.4                 # measured 0.24; 1.7 started on the first difference


def test_evenly_spaced_samples_are_differentiated_as_before():
    """The hold only applies at uneven intervals: on a 100 Hz grid the output is the
    first-order-hold filter's, checked against the low-pass fed the differences directly."""
    from mpc_landing.core.flight.filters import SecondOrderLowPass

    rng = np.random.default_rng(4)
    diff, lpf = FilteredDifferentiator(10.0, hold_uneven=True), SecondOrderLowPass(10.0)
    x_prev = None
    for k in range(200):
        t, x = k * 0.01, rng.normal(0.0, 0.002, 3)
        out = diff.update(t, x)
        if x_prev is not None:
            ref = lpf.update(t, (x - x_prev) / 0.01)
            np.testing.assert_allclose(out, ref, atol=1e-12)
        x_prev = x


def _receipt_velocity_error(hold_uneven: bool, jitter_s: float = 0.02) -> float:
    """RMS along-track error [m/s] of the mocap bridge's velocity for a body at 1 m/s, 100
    Hz, 1.5 mm of noise, stamped on receipt after a uniform [0, jitter_s] delay (a FIFO),
    read at 50 Hz ticks."""
    from mpc_landing.core.flight.mocap import MocapProcessor

    rng = np.random.default_rng(0)
    proc = MocapProcessor()
    proc._diff.hold_uneven = hold_uneven
    d = Delivery(TimingConfig(mocap_stamp="receipt", mocap_jitter_s=jitter_s), rng=rng)
    err, k = [], 0
    for j in range(1, 1500):
        t = j * 0.02
        while k * 0.01 <= t + 1e-9:
            p = np.array([k * 0.01, 0.0, 1.0]) + rng.normal(0.0, 0.0015, 3)
            d.push("uav", PoseSample(k * 0.01, p, Q))
            k += 1
        for _, pose in d.pop(t):
            res = proc.push(pose.t, pose.position, Q, t_now=t)
            if res.output is not None and t > 1.0:
                err.append(res.output.twist.linear[0] - 1.0)
    return float(np.sqrt(np.mean(np.square(err))))


def test_receipt_jitter_velocity_is_held_at_uneven_intervals():
    """20 ms of receipt jitter at 1 m/s: holding each difference over its own uneven
    interval halves the bridge's velocity error against interpolating it."""
    held, interpolated = _receipt_velocity_error(True), _receipt_velocity_error(False)
    print(f"velocity rms along track: held {held:.3f}, interpolated {interpolated:.3f} m/s")
    assert held < 0.22 and interpolated > 1.5 * held
    assert _receipt_velocity_error(True, jitter_s=0.0) < 0.06     # on time: noise only
