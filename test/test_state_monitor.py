"""The state monitor: its predictor against analytic motion, and each verdict rule."""

import math

import numpy as np
import pytest

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.predictor import Predictor
from mpc_landing.core.flight.state_monitor import FailsafeSettings, StateMonitor
from mpc_landing.core.flight.types import Trust, VehicleState

DT = 0.02
HOVER = 0.5
LEVEL = frames.quat_from_euler(0.0, 0.0, 0.0)


class Flight:
    """A vehicle that does exactly what it is commanded (constant thrust and attitude),
    sampled at 50 Hz with seeded noise, and the monitor watching it."""

    def __init__(self, thrust=HOVER, q=LEVEL, noise=0.0015, cfg=None, p0=(0.0, 0.0, 1.0),
                 v0=(0.0, 0.0, 0.0)):
        self.cfg = cfg or FailsafeSettings(input_delay_s=0.0)
        self.mon = StateMonitor(self.cfg, HOVER)
        self.thrust, self.q = thrust, np.asarray(q, dtype=float)
        self.rng = np.random.default_rng(4)
        self.noise = noise
        self.t = 0.0
        self.p = np.array(p0, dtype=float)
        self.v = np.array(v0, dtype=float)
        bx, by, bz = (2 * (self.q[1] * self.q[3] + self.q[0] * self.q[2]),
                      2 * (self.q[2] * self.q[3] - self.q[0] * self.q[1]),
                      1 - 2 * (self.q[1] ** 2 + self.q[2] ** 2))
        g = 9.81 * thrust / HOVER
        self.a = np.array([g * bx, g * by, g * bz - 9.81])
        self.a_h0 = (g * bx, g * by)

    def sample(self, offset=(0.0, 0.0, 0.0), frozen=None):
        pos = self.p + self.rng.normal(0.0, self.noise, 3) + np.asarray(offset)
        if frozen is not None:
            pos = frozen
        return VehicleState(self.t, pos, self.v.copy(), self.q)

    def step(self, **kw):
        """Command, judge the sample at t, then move the vehicle to t + DT."""
        self.mon.command(self.t, self.q, self.thrust)
        s = kw.pop("state", None) or self.sample(**kw)
        verdict = self.mon.assess(self.t, s)
        self.p = self.p + self.v * DT + 0.5 * self.a * DT * DT
        self.v = self.v + self.a * DT
        self.t += DT
        return verdict, s


def test_predictor_integrates_the_commanded_acceleration_exactly():
    """Vertical: thrust 1.1 x hover, level: a = 0.1 g, p = a t^2 / 2 after 1 s."""
    mon = StateMonitor(FailsafeSettings(input_delay_s=0.0), HOVER)
    mon.command(0.0, LEVEL, 1.1 * HOVER)
    pr = Predictor(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pr.advance(1.0, mon.accel, 1.0, 0.165, 0.0)
    assert pr.v[2] == pytest.approx(0.981, rel=1e-9)
    assert pr.p[2] == pytest.approx(0.4905, rel=1e-9)
    # Horizontal: a 10 deg pitch reaches the vehicle through the first-order lag tau.
    q = frames.quat_from_euler(0.0, math.radians(10.0), 0.0)
    mon.command(1.0, q, HOVER / math.cos(math.radians(10.0)))
    pr = Predictor(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pr.advance(1.0 + 0.165, mon.accel, 1.0, 0.165, 0.0)
    a_target = 9.81 * math.tan(math.radians(10.0))
    assert pr.a_h[0] == pytest.approx(a_target * (1 - math.exp(-1.0)), rel=1e-3)


def test_noisy_hover_and_a_constant_climb_stay_trusted():
    for thrust in (HOVER, 1.1 * HOVER):
        f = Flight(thrust=thrust)
        for _ in range(500):
            verdict, _ = f.step()
            assert verdict.level is Trust.TRUSTED, verdict.reason
        assert f.mon.max_innovation_sigmas < 4.0


def test_frozen_in_flight_is_caught_at_the_first_repeat():
    f = Flight(v0=(2.0, 0.0, 0.0))
    for _ in range(50):
        f.step()
    _, last = f.step()
    verdict, _ = f.step(frozen=last.position.copy())
    assert verdict.level is Trust.NONE and "frozen: 2 bit-identical" in verdict.reason
    assert f.mon.counts["frozen"] == 1


def test_a_vehicle_standing_on_the_ground_may_repeat_its_pose():
    """Noise-free mocap at rest on the ground (thrust well below hover: pressed down or
    idle) repeats the pose bit for bit: that is not frozen data."""
    f = Flight(thrust=0.05, noise=0.0)
    f.a = np.zeros(3)                       # held by the ground
    pos = f.p.copy()
    for _ in range(200):
        verdict, _ = f.step(frozen=pos)
        assert verdict.level is Trust.TRUSTED


def test_noise_free_take_off_from_rest_publishes_until_the_thrust_should_have_lifted_it():
    """Issue 8: a vehicle standing still repeats its pose exactly while its motors spool up
    (thrust past 0.8 x hover on the ground). Not frozen until the thrust above hover should
    have lifted it frozen_rise_m (5 mm); then a stream that still repeats is frozen."""
    f = Flight(thrust=0.05, noise=0.0, p0=(0.0, 0.0, 0.0))
    f.a = np.zeros(3)                       # held by the ground
    pos = f.p.copy()
    for k in range(100):                    # spool-up: 0.05 -> 1.0 x hover, in 2 s
        f.thrust = HOVER * min(1.0, 0.1 + 0.01 * k)
        verdict, _ = f.step(frozen=pos)
        assert verdict.level is Trust.TRUSTED, (k, verdict.reason)
    # Take-off thrust (1.1 x hover: 0.981 m/s^2 up) but the stream still repeats the pose:
    # 5 mm after sqrt(2 * 0.005 / 0.981) = 0.10 s.
    f.thrust = 1.1 * HOVER
    t_up = f.t
    while f.t < t_up + 0.5:
        verdict, _ = f.step(frozen=pos)
        if verdict.level is Trust.NONE:
            break
    assert verdict.level is Trust.NONE and "frozen" in verdict.reason
    assert 0.08 <= f.t - t_up <= 0.16


def test_frozen_in_a_slow_hover_after_take_off_is_caught():
    """Once the vehicle has moved since the arming, a repeated pose at hover thrust is
    frozen at the first repeat, even when it barely moves (< 0.1 m/s)."""
    f = Flight(p0=(0.0, 0.0, 0.0), v0=(0.0, 0.0, 0.3))    # climbing out
    for _ in range(25):
        f.step()
    f.v = np.array([0.02, 0.0, 0.0])
    f.a = np.zeros(3)
    for _ in range(25):                                     # a slow, noisy hover
        verdict, last = f.step()
        assert verdict.level is Trust.TRUSTED, verdict.reason
    verdict, _ = f.step(frozen=last.position.copy())
    assert verdict.level is Trust.NONE and "frozen" in verdict.reason


def test_stale_then_recovery_on_the_prediction():
    f = Flight(v0=(0.5, 0.0, 0.0))
    for _ in range(50):
        f.step()
    # 0.3 s without samples: the verdict is NONE once the newest is older than the timeout.
    last = None
    for k in range(15):
        f.mon.command(f.t, f.q, f.thrust)
        verdict = f.mon.assess(f.t, last or f.mon.last_sample)
        f.p, f.v, f.t = f.p + f.v * DT + 0.5 * f.a * DT * DT, f.v + f.a * DT, f.t + DT
        if 0.02 * (k + 1) > f.cfg.stale_timeout_s + 1e-9:
            assert verdict.level is Trust.NONE and "stale" in verdict.reason
        else:
            assert verdict.level is Trust.TRUSTED
    # Back, where the commands put it: trusted after recovery_samples smooth samples.
    levels = [f.step()[0].level for _ in range(f.cfg.recovery_samples)]
    assert levels[:-1] == [Trust.NONE] * (f.cfg.recovery_samples - 1)
    assert levels[-1] is Trust.TRUSTED


def test_jump_that_stays_is_velocity_only_for_the_rest_of_the_flight():
    f = Flight(v0=(0.3, 0.0, 0.0))
    for _ in range(50):
        f.step()
    verdict, _ = f.step(offset=(0.5, 0.0, 0.0))
    assert verdict.level is Trust.TRUSTED          # one sample: the next one decides
    verdict, _ = f.step(offset=(0.5, 0.0, 0.0))
    assert verdict.level is Trust.NONE and "jump" in verdict.reason
    for _ in range(f.cfg.recovery_samples):
        verdict, _ = f.step(offset=(0.5, 0.0, 0.0))
    assert verdict.level is Trust.VELOCITY_ONLY and "jumped and stays" in verdict.reason
    # Even if the offset goes away again: the position is not trusted before a landing.
    for _ in range(3 * f.cfg.recovery_samples):
        verdict, _ = f.step()
    assert verdict.level is Trust.VELOCITY_ONLY and f.mon.position_lost


def test_small_jump_within_the_mocap_bridge_speed_limit_is_caught():
    """5 cm in one 20 ms sample (2.5 m/s implied: the bridge lets it through)."""
    f = Flight()
    for _ in range(50):
        f.step()
    verdict, _ = f.step(offset=(0.05, 0.0, 0.0))
    assert verdict.level is Trust.TRUSTED
    verdict, _ = f.step(offset=(0.05, 0.0, 0.0))   # it stays: confirmed, one sample later
    assert verdict.level is Trust.NONE and "stepped 0.0" in verdict.reason
    assert float(verdict.reason.split("stepped ")[1].split(" m")[0]) >= 0.045
    assert "(gate 0.02 m;" in verdict.reason
    assert f.mon.unconfirmed_steps == 0


def test_a_one_sample_outlier_of_a_noisy_mocap_is_dropped_not_a_jump():
    """3 cm off in one sample and back in the next (a noisy camera's outlier): the next
    sample, judged from the last good one, is on the prediction, so nothing was lost; the
    outlier is counted and not used."""
    f = Flight(v0=(0.3, 0.0, 0.0))
    for _ in range(50):
        f.step()
    verdict, _ = f.step(offset=(0.03, 0.0, 0.0))
    assert verdict.level is Trust.TRUSTED
    for _ in range(20):
        verdict, _ = f.step()
        assert verdict.level is Trust.TRUSTED
    assert f.mon.unconfirmed_steps == 1 and f.mon.counts["jump"] == 0
    # Two outliers in a row are a jump (what stays for two samples is not noise).
    f.step(offset=(0.03, 0.0, 0.0))
    verdict, _ = f.step(offset=(0.03, 0.0, 0.0))
    assert verdict.level is Trust.NONE and f.mon.counts["jump"] == 1


def test_an_outlier_in_the_last_good_sample_is_no_jump():
    """The last good sample 1.5 cm low on x (noise at the top of a 3 mm camera's range),
    the next two 0.8 cm high: both step 2.3 cm from it, beyond the 2 cm gate, yet both sit
    on the filtered prediction, which barely followed the outlier. Not a jump (it was, in
    eval, seven failsafes in one flight); a real 2.3 cm jump that stays still is."""
    f = Flight(v0=(0.3, 0.0, 0.0), noise=0.0)
    for _ in range(50):
        f.step()
    assert f.step(offset=(-0.015, 0.0, 0.0))[0].level is Trust.TRUSTED
    for _ in range(2):
        assert f.step(offset=(0.008, 0.0, 0.0))[0].level is Trust.TRUSTED
    for _ in range(20):
        assert f.step()[0].level is Trust.TRUSTED
    assert f.mon.counts["jump"] == 0 and f.mon.unconfirmed_steps == 1
    jump = Flight(v0=(0.3, 0.0, 0.0), noise=0.0)
    for _ in range(50):
        jump.step()
    jump.step(offset=(0.023, 0.0, 0.0))
    verdict, _ = jump.step(offset=(0.023, 0.0, 0.0))
    assert verdict.level is Trust.NONE and jump.mon.counts["jump"] == 1


def test_a_vehicle_that_does_not_follow_its_commands_is_not_trusted():
    """Commanded hover, but thrown sideways at 25 m/s^2 (an impact): within 0.1 s the move
    per sample leaves the prediction's by more than the step gate (NONE); the smooth
    samples off the prediction then give VELOCITY_ONLY, never TRUSTED again. A 1 m/s^2 push
    is absorbed by the tracking filter (the MPC's disturbance observer handles it)."""
    f = Flight()
    f.a = np.array([25.0, 0.0, 0.0])
    levels = [f.step()[0].level for _ in range(30)]
    first = levels.index(Trust.NONE)
    assert first < 5 and Trust.VELOCITY_ONLY in levels
    assert Trust.TRUSTED not in levels[first:] and f.mon.position_lost
    push = Flight()
    push.a = np.array([1.0, 0.0, 0.0])
    assert all(push.step()[0].level is Trust.TRUSTED for _ in range(250))


def test_settings_are_checked_by_name():
    with pytest.raises(ConfigError, match="frozen_samples"):
        FailsafeSettings(frozen_samples=1)
    with pytest.raises(ConfigError, match="idle_thrust"):
        FailsafeSettings(idle_thrust=0.5)



def test_an_unconfirmed_sample_is_forgotten_when_the_predictor_restarts():
    """A suspect sample, then the predictor restarts (the vehicle back on the ground, a new
    flight): the next airborne sample must not be judged against the old prediction (seen
    in CI: a suspect kept from before the lift-off read as a 1.7 m jump)."""
    f = Flight(v0=(0.3, 0.0, 0.0))
    for _ in range(50):
        f.step()
    f.step(offset=(0.03, 0.0, 0.0))            # unconfirmed
    assert f.mon._suspect is not None
    f.mon.predictor = None                      # a restart: the next sample seeds a new one
    f.p = f.p + np.array([0.0, 0.0, 1.7])       # far from where the old prediction was
    for _ in range(20):
        verdict, _ = f.step()
        assert verdict.level is Trust.TRUSTED, verdict.reason
    assert f.mon.counts["jump"] == 0


def _receipt_stamped_flight(noise, jitter_s, n, seed=5):
    """From rest, 3 s at 0.5 m/s^2 forward (a 2.9 deg pitch, commanded), then straight on
    at 1.5 m/s; sampled every period with ``noise`` [m] and stamped on receipt: the true
    time plus a delay uniform in [0, jitter_s], never before the sample ahead of it (a
    FIFO). Yields (verdict, flight) per sample."""
    pitch = math.atan(0.5 / 9.81)
    f = Flight(noise=noise, q=frames.quat_from_euler(0.0, pitch, 0.0),
               thrust=HOVER / math.cos(pitch),
               cfg=FailsafeSettings(input_delay_s=0.0, drag_per_s=0.0))
    f.rng = np.random.default_rng(seed)
    stamp = -1.0
    for k in range(n):
        if k == 150:
            f.q, f.thrust, f.a = LEVEL, HOVER, np.zeros(3)
        stamp = max(f.t + f.rng.uniform(0.0, jitter_s), stamp + 1e-4)
        pos = f.p + f.rng.normal(0.0, noise, 3)
        yield f.step(state=VehicleState(stamp, pos, f.v.copy(), f.q))[0], f


@pytest.mark.parametrize("noise,jitter_s", [(0.004, 0.0), (0.002, 0.03)])
def test_a_noisy_or_receipt_stamped_mocap_is_no_jump_and_a_jump_still_is(noise, jitter_s):
    """A minute of a 4 mm mocap, or of a 2 mm one stamped on receipt with 30 ms of delay
    jitter (at 1.5 m/s, steps 4 cm off): trusted throughout (a fixed 2 cm gate reads both
    as jumps). The gate learnt from them still catches a 10 cm jump that stays."""
    levels = []
    for verdict, f in _receipt_stamped_flight(noise, jitter_s, 3000):
        levels.append(verdict.level)
    assert levels.count(Trust.TRUSTED) == 3000 and f.mon.counts["jump"] == 0
    assert f.mon.noise.position_sd == pytest.approx(noise, rel=0.3)
    for _ in range(2):
        verdict, _ = f.step(offset=(0.1, 0.0, 0.0))
    assert verdict.level is Trust.NONE and "jump" in verdict.reason
