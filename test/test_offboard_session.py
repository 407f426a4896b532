"""The offboard session's safety rules without a wire: disarm only after a touchdown
confirmation AND PX4's landed state, a forced disarm only on kill(), a restarted bridge
that joins in flight without a command, the stale chain (level failsafe setpoint, then
PX4's failsafe), PX4 leaving and re-entering OFFBOARD, and the px4/state snapshot.
Time is explicit everywhere (ticks at 50 Hz from t = 0)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpc_landing.core.flight import frames
from mpc_landing.core.flight import offboard as ob
from mpc_landing.core.flight.offboard import (
    Command,
    OffboardSession,
    Px4Status,
    SessionSettings,
)

DT = 0.02
TILT = frames.quat_from_euler(0.3, -0.2, 0.8)     # a 35 deg-class setpoint, yaw 0.8 rad
ON_GROUND, IN_AIR = ob.MAV_LANDED_STATE_ON_GROUND, ob.MAV_LANDED_STATE_IN_AIR


class Px4:
    """What PX4 reports, fed to a session each tick: armed, main/sub mode, landed state
    (None: no EXTENDED_SYS_STATE at all)."""

    def __init__(self, armed=False, main=3, sub=0, landed=ON_GROUND):
        self.armed, self.main, self.sub, self.landed = armed, main, sub, landed

    def feed(self, s: OffboardSession, t: float) -> None:
        s.px4_heartbeat(t, (128 if self.armed else 0) | 1, ob.custom_mode(self.main, self.sub))
        if self.landed is not None:
            s.px4_landed_state(t, self.landed)


def run(s, px4, t0, t1, sp=None, thrust=0.6, react=None):
    """Tick from t0 to t1, feeding PX4's state and (if ``sp``) a fresh setpoint each tick;
    ``react(tick)`` may change PX4 after each tick."""
    out, k = [], 0
    while t0 + k * DT < t1 - 1e-9:
        t = t0 + k * DT
        if sp is not None:
            s.setpoint(t, sp, thrust)
        if px4 is not None:
            px4.feed(s, t)
        out.append((t, s.tick(t)))
        if react is not None:
            react(out[-1][1])
        k += 1
    return out


def flying_session(**settings):
    """A session that armed PX4 itself and flies in OFFBOARD at t = 3 s: (session, px4, t)."""
    s = OffboardSession(SessionSettings(**settings))
    px4 = Px4()
    s.arm_request(0.0, True)

    def react(tick):
        if tick.command is Command.SET_MODE_OFFBOARD:
            px4.main = 6
        elif tick.command is Command.ARM:
            px4.armed, px4.landed = True, IN_AIR

    run(s, px4, 0.0, 3.0, sp=TILT, react=react)
    px4.feed(s, 3.0)
    assert px4.armed and px4.main == 6 and s.tick(3.0).phase == "offboard_armed"
    return s, px4, 3.0


def commands(ticks):
    return [k.command for _, k in ticks if k.command is not None]


# --- the disarm rule ---------------------------------------------------------------------------


def test_touchdown_confirmation_alone_never_disarms_while_px4_says_in_air():
    s, px4, t = flying_session()
    s.arm_request(t, False)                       # guidance: touchdown
    ticks = run(s, px4, t, t + 4.9)               # PX4: still IN_AIR
    assert all(k.send_setpoint and k.thrust == 0.05 for _, k in ticks)
    assert all(abs(frames.euler_from_quat(k.q_map_flu)[0]) < 1e-12 for _, k in ticks)
    assert abs(frames.yaw_from_quat(ticks[0][1].q_map_flu) - 0.8) < 1e-9
    assert commands(ticks) == [] and ticks[-1][1].phase == "waiting_for_px4_landed"


def test_disarm_after_touchdown_and_px4_landed_is_a_normal_disarm():
    s, px4, t = flying_session()
    s.arm_request(t, False)
    run(s, px4, t, t + 0.5)
    px4.landed = ON_GROUND                        # PX4's land detector, 0.5 s later
    ticks = run(s, px4, t + 0.5, t + 2.0)
    cmds = [(tt, k.command) for tt, k in ticks if k.command]
    assert cmds and all(c is Command.DISARM for _, c in cmds)
    assert cmds[0][0] >= t + 1.0 - 1e-9           # low_thrust_before_disarm_s
    from mpc_landing.io import mavlink
    assert mavlink.command_long_params(Command.DISARM)[1][:2] == (0.0, 0.0)   # not 21196
    px4.armed = False
    assert run(s, px4, t + 2.0, t + 2.1)[-1][1].phase == "idle"


def test_px4_landed_without_a_touchdown_confirmation_never_disarms():
    s, px4, t = flying_session()
    px4.landed = ON_GROUND                        # e.g. PX4's detector fooled on a slow pad
    ticks = run(s, px4, t, t + 5.0, sp=TILT)
    assert commands(ticks) == [] and all(k.thrust == 0.6 for _, k in ticks)


def test_disarm_timeout_hands_over_to_px4_and_says_so():
    s, px4, t = flying_session(disarm_timeout_s=2.0)
    s.arm_request(t, False)
    ticks = run(s, px4, t, t + 3.0)
    late = [k for tt, k in ticks if tt > t + 2.0 + 1e-9]
    assert late and not any(k.send_setpoint or k.command for k in late)
    assert s.status(t + 3.0).failsafe == "disarm_timeout"
    assert any("not disarmed" in e for _, e in s.events)


def test_kill_is_the_only_forced_disarm_and_ends_when_px4_reports_disarmed():
    s, px4, t = flying_session()
    s.kill(t)
    k = s.tick(t)
    assert k.command is Command.KILL and not k.send_setpoint
    from mpc_landing.io import mavlink
    assert mavlink.command_long_params(Command.KILL)[1][1] == 21196.0
    px4.armed = False
    assert run(s, px4, t + 0.02, t + 0.1)[-1][1].phase == "killed"
    assert s.status(t + 0.1).failsafe == "kill"


@settings(max_examples=300, deadline=None)
@given(st.booleans(),
       st.lists(st.tuples(st.sampled_from(["arm_on", "arm_off", "px4_arm", "px4_disarm",
                                           "offboard", "autoland", "posctl", "landed",
                                           "in_air", "no_state", "stale", "fresh"]),
                          st.integers(1, 80)), min_size=1, max_size=10))
def test_no_sequence_of_inputs_gets_a_kill_or_an_unconfirmed_disarm(flying, events):
    """From the ground or from a flight of its own, whatever the arm requests and PX4's
    reports: never a KILL without kill(); a DISARM only with PX4 reporting ON_GROUND after
    this session saw the arm request go True -> False; low thrust only after such a
    confirmation."""
    if flying:
        s, px4, t = flying_session()
        armed_req = True
    else:
        s, px4, t, armed_req = OffboardSession(), Px4(), 0.0, False
    fresh, confirmed = True, False
    reports = []                                  # (t, landed state) PX4 sent
    feed = px4.feed

    def feed_and_note(s_, t_):
        feed(s_, t_)
        if px4.landed is not None:
            reports.append((t_, px4.landed))

    px4.feed = feed_and_note
    for what, n in events:
        if what == "arm_on":
            armed_req = True
            s.arm_request(t, True)
        elif what == "arm_off":
            confirmed = confirmed or armed_req
            armed_req = False
            s.arm_request(t, False)
        elif what in ("px4_arm", "px4_disarm"):
            px4.armed = what == "px4_arm"
        elif what in ("offboard", "autoland", "posctl"):
            px4.main, px4.sub = {"offboard": (6, 0), "autoland": (4, 6), "posctl": (3, 0)}[what]
        elif what in ("landed", "in_air", "no_state"):
            px4.landed = {"landed": ON_GROUND, "in_air": IN_AIR, "no_state": None}[what]
        else:
            fresh = what == "fresh"
        for _ in range(n):
            if fresh:
                s.setpoint(t, TILT, 0.6)
            px4.feed(s, t)
            k = s.tick(t)
            assert k.command is not Command.KILL
            if k.command is Command.DISARM:     # ON_GROUND reported within 1 s
                assert confirmed and reports and reports[-1][1] == ON_GROUND
                assert t - reports[-1][0] <= ob.LANDED_REPORT_MAX_AGE_S + 1e-9
            if k.send_setpoint:
                assert np.all(np.isfinite(k.q_map_flu)) and 0.0 <= k.thrust <= 1.0
                if k.thrust <= ob.LAND_THRUST_MAX:
                    assert confirmed
            t += DT


# --- restart in flight --------------------------------------------------------------------------


@pytest.mark.parametrize("landed", [IN_AIR, None])
def test_bridge_started_in_flight_joins_without_a_command(landed):
    """PX4 armed in OFFBOARD, not on the ground (or no landed state yet); guidance/arm
    latched false by a restarted guidance: no disarm, no low thrust, no command at all."""
    s = OffboardSession()
    px4 = Px4(armed=True, main=6, landed=landed)
    s.arm_request(0.0, False)
    ticks = run(s, px4, 0.0, 10.0)
    assert commands(ticks) == [] and not any(k.send_setpoint for _, k in ticks)
    st_ = s.status(10.0)
    assert st_.joined_in_flight and st_.phase == "joined_in_flight" and st_.authority == "companion"
    assert any("joined in flight" in e for _, e in s.events)


def test_joined_bridge_streams_fresh_setpoints_but_never_requests_mode_or_arm():
    s = OffboardSession()
    px4 = Px4(armed=True, main=4, sub=6, landed=IN_AIR)   # PX4 flies its offboard-loss Land
    s.arm_request(0.0, True)                              # a live guidance, latched true
    ticks = run(s, px4, 0.0, 3.0, sp=TILT)
    assert all(k.send_setpoint and k.thrust == 0.6 for _, k in ticks)
    assert commands(ticks) == []
    assert s.status(3.0).left_offboard and s.status(3.0).authority == "px4"
    px4.main, px4.sub = 6, 0                               # PX4's failsafe restores OFFBOARD
    run(s, px4, 3.0, 3.1, sp=TILT)
    st_ = s.status(3.1)
    assert not st_.left_offboard and st_.authority == "companion" and st_.joined_in_flight
    assert s.counts["offboard_restored"] == 1


def test_joined_bridge_may_disarm_after_its_own_touchdown_confirmation():
    s = OffboardSession()
    px4 = Px4(armed=True, main=6, landed=IN_AIR)
    s.arm_request(0.0, True)
    run(s, px4, 0.0, 1.0, sp=TILT)
    s.arm_request(1.0, False)                              # seen True -> False here
    px4.landed = ON_GROUND
    assert Command.DISARM in commands(run(s, px4, 1.0, 3.0))


def test_bridge_started_with_px4_on_the_ground_is_a_normal_session():
    s = OffboardSession()
    px4 = Px4(armed=False, main=3, landed=ON_GROUND)
    run(s, px4, 0.0, 1.0)
    assert not s.status(1.0).joined_in_flight and s.status(1.0).authority == "none"


# --- the stale chain -----------------------------------------------------------------------------


def test_stale_setpoints_in_flight_stream_a_level_failsafe_then_hand_over_to_px4():
    s, px4, t = flying_session()
    ticks = run(s, px4, t, t + 4.0)               # the controller fell silent at t - 0.02
    last_sp = t - DT
    level = [(tt, k) for tt, k in ticks if k.phase == "failsafe_level"]
    assert level and all(k.send_setpoint for _, k in level)
    assert level[0][0] > last_sp + 0.1 - 1e-6 and level[-1][0] <= last_sp + 0.1 + 2.0 + 1e-6
    assert len(level) >= 99                       # 2 s at 50 Hz
    hover = s.hover_estimate                      # learnt from the 0.6 x cos(tilt) setpoints
    assert 0.5 < hover < 0.6 * math.cos(0.3) * math.cos(0.2)
    for _, k in level:
        roll, pitch, yaw = frames.euler_from_quat(k.q_map_flu)
        assert abs(roll) < 1e-12 and abs(pitch) < 1e-12 and abs(yaw - 0.8) < 1e-9
        assert k.thrust == hover                  # no vertical velocity known: level hover
    before = [k for tt, k in ticks if tt < last_sp + 0.1 - 1e-6]
    assert all(k.send_setpoint and k.thrust == 0.6 for k in before)   # the last one, fresh
    after = [k for tt, k in ticks if tt > last_sp + 2.1 + 1e-6]
    assert after and not any(k.send_setpoint or k.command for k in after)
    assert s.status(t + 4.0).failsafe == "stale_handover"
    assert [e for _, e in s.events if "failsafe" in e][:2] == ["failsafe: stale_level",
                                                               "failsafe: stale_handover"]


def test_failsafe_setpoint_holds_a_descent_with_a_fresh_vertical_velocity():
    s, px4, t = flying_session(failsafe_descent_mps=0.3, hover_thrust=0.5)
    h = s.hover_estimate
    for vz, want in ((-0.3, h), (0.0, h * (1 + 0.3 * -0.3)), (-0.8, h * (1 + 0.3 * 0.5)),
                     (3.0, 0.5 * h), (-5.0, 1.2 * h)):
        s.vertical_velocity(t + 0.2, vz)
        k = s.tick(t + 0.2)
        assert k.phase == "failsafe_level" and k.thrust == pytest.approx(want, abs=1e-12)
    assert s.tick(t + 0.5).thrust == h            # vz 0.3 s old: stale -> hover
    # The last 0.5 s before the handover: never above hover (PX4 then holds it 1 s).
    s.vertical_velocity(t + 1.5, -5.0)
    assert s.tick(t + 1.5).thrust == pytest.approx(1.2 * h)      # braking a fast descent
    s.vertical_velocity(t + 1.85, -5.0)
    k = s.tick(t + 1.85)
    assert k.phase == "failsafe_level" and k.thrust == pytest.approx(h)
    assert ob.failsafe_thrust(0.5, None, 0.3) == 0.5


def test_failsafe_hover_thrust_is_learnt_from_the_setpoints_in_flight():
    """A vehicle that hovers at 0.35 with hover_thrust left at 0.5: the failsafe must not
    stream (and hand PX4) a climb thrust; it hovers at what the controller flew."""
    s, px4, t = flying_session(hover_thrust=0.5)
    level = frames.quat_from_euler(0.0, 0.0, 0.8)
    run(s, px4, t, t + 10.0, sp=level, thrust=0.35)          # 5 time constants
    assert s.hover_estimate == pytest.approx(0.35, abs=0.005)
    k = s.tick(t + 10.0 + 0.2)
    assert k.phase == "failsafe_level" and k.thrust == pytest.approx(s.hover_estimate)
    # Bounded: a setpoint stream far from the parameter (0.1) stops at 0.6 x 0.5.
    run(s, px4, t + 11.0, t + 30.0, sp=level, thrust=0.1)
    assert s.hover_estimate == pytest.approx(0.3)
    # Before arming (ground, no OFFBOARD) nothing is learnt.
    s2 = OffboardSession()
    s2.setpoint(0.0, level, 0.1)
    assert s2.hover_estimate == 0.5


def test_setpoint_freshness_is_judged_at_arrival_with_the_measured_latency():
    """Issue 8: 0.1 s from the stamp at every hop is too tight in real time. Setpoints that
    arrive every period 0.15 s after their stamp (a loaded pipeline) are fresh; a gap of
    more than stale_timeout_s in the arrivals is stale; a sample delayed far beyond the
    usual latency is stale although it just arrived."""
    s, px4, t = flying_session()
    t += 0.2                                      # the flying session's last stamp + 0.22 s
    for k in range(100):                          # 2 s: latency 0.15 s, arriving at 50 Hz
        now = t + k * DT
        s.setpoint(now - 0.15, TILT, 0.6, now=now)
        px4.feed(s, now)
        tick = s.tick(now)
        assert tick.phase == "offboard_armed" and tick.thrust == 0.6, (k, tick.phase)
    assert s.setpoint_latency_s == pytest.approx(0.15, abs=0.01)     # measured, reported
    last = t + 99 * DT
    assert s.fresh(last + 0.099) and not s.fresh(last + 0.101)   # 0.1 s since the arrival
    now = t + 2.0
    # A stall, then the next sample 0.65 s late (a backlog): stale although it just came.
    s.setpoint(now - 0.15, TILT, 0.6, now=now + 0.5)
    assert not s.fresh(now + 0.5)
    px4.feed(s, now + 0.5)
    assert s.tick(now + 0.5).phase == "failsafe_level"
    # Without an arrival time (the ROS-free runner) the rule is the stamp's, as before.
    s3 = OffboardSession()
    s3.setpoint(1.0, TILT, 0.6)
    assert s3.fresh(1.0999) and not s3.fresh(1.1001)


def test_fresh_setpoints_end_the_failsafe():
    s, px4, t = flying_session()
    run(s, px4, t, t + 1.0)
    assert s.status(t + 1.0).failsafe == "stale_level"
    ticks = run(s, px4, t + 1.0, t + 1.2, sp=TILT, thrust=0.55)
    assert all(k.thrust == 0.55 for _, k in ticks) and s.status(t + 1.2).failsafe == ""


def test_no_failsafe_stream_once_px4_flies_on_its_own():
    """PX4 already left OFFBOARD (its failsafe, the pilot): a stream would only bring
    OFFBOARD back to a companion with nothing to fly."""
    s, px4, t = flying_session()
    px4.main, px4.sub = 4, 6
    ticks = run(s, px4, t, t + 1.0)
    assert not any(k.send_setpoint for tt, k in ticks if tt > t - DT + 0.1 + 1e-6)
    assert s.status(t + 1.0).left_offboard and s.counts["px4_left_offboard"] == 1


def test_stale_before_arming_stops_streaming_and_restarts_the_one_second():
    s = OffboardSession()
    px4 = Px4()
    s.arm_request(0.0, True)
    run(s, px4, 0.0, 0.9, sp=TILT)
    ticks = run(s, px4, 0.9, 1.5)
    late = [k for t, k in ticks if t > 0.9 + 0.1 + 1e-6]
    assert late and not any(k.send_setpoint or k.command for k in late)
    ticks = run(s, px4, 1.5, 2.4, sp=TILT)
    assert commands(ticks) == []                  # the stream restarted at 1.5 s


# --- PX4 leaving OFFBOARD and coming back ---------------------------------------------------------


def test_px4_leaving_offboard_ends_the_companions_authority_until_it_is_back():
    s, px4, t = flying_session()
    px4.main = 3                                  # RC takeover to POSCTL
    ticks = run(s, px4, t, t + 2.0, sp=TILT)
    st_ = s.status(t + 2.0)
    assert st_.left_offboard and st_.authority == "px4" and st_.mode == "POSCTL"
    assert commands(ticks) == []                  # never fights the pilot for the mode
    assert ticks[-1][1].phase == "px4_left_offboard"
    px4.main = 6
    run(s, px4, t + 2.0, t + 2.1, sp=TILT)
    assert not s.status(t + 2.1).left_offboard and s.tick(t + 2.1).phase == "offboard_armed"
    texts = [e for _, e in s.events]
    assert any("left OFFBOARD for POSCTL" in e for e in texts)
    assert any("back in OFFBOARD" in e for e in texts)


def test_status_json_round_trip_and_clear_errors():
    s, px4, t = flying_session()
    st_ = s.status(t)
    assert st_ == Px4Status(known=True, armed=True, mode="OFFBOARD", landed_state="IN_AIR",
                            authority="companion", left_offboard=False, joined_in_flight=False,
                            phase="offboard_armed", failsafe="")
    assert Px4Status.from_json(st_.to_json()) == st_ and st_.companion_has_authority
    with pytest.raises(ValueError, match="not JSON"):
        Px4Status.from_json("{")
    with pytest.raises(ValueError, match="unknown keys"):
        Px4Status.from_json('{"armed": true, "bogus": 1}')
    assert OffboardSession().status(0.0).authority == "unknown"


def test_battery_and_landed_state_go_stale():
    s = OffboardSession(SessionSettings(state_timeout_s=3.0))
    s.px4_battery(1.0, 15.2, 12.0, 0.8)
    s.px4_landed_state(1.0, IN_AIR)
    assert s.battery(3.9) == (15.2, 12.0, 0.8) and s.px4_landed_state_name(3.9) == "IN_AIR"
    assert s.battery(4.1) is None and s.px4_landed_state_name(4.1) == "UNKNOWN"


@pytest.mark.parametrize("field,value", [("hover_thrust", 1.2), ("failsafe_stream_s", -1.0),
                                         ("failsafe_stream_s", 0.0),
                                         ("failsafe_descent_mps", math.nan), ("low_thrust", 0.2),
                                         ("stale_timeout_s", 0.0)])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SessionSettings(**{field: value})


# --- signing keys ---------------------------------------------------------------------------------


def test_signing_key_files(tmp_path):
    raw = bytes(range(1, 33))
    (tmp_path / "raw").write_bytes(raw)
    (tmp_path / "hex").write_text(raw.hex() + "\n")
    (tmp_path / "short").write_bytes(b"abc")
    (tmp_path / "zero").write_bytes(bytes(32))
    assert ob.load_signing_key(str(tmp_path / "raw")) == raw
    assert ob.load_signing_key(str(tmp_path / "hex")) == raw
    with pytest.raises(ValueError, match="short.*32 raw bytes"):
        ob.load_signing_key(str(tmp_path / "short"))
    with pytest.raises(ValueError, match="all-zero"):
        ob.load_signing_key(str(tmp_path / "zero"))
    with pytest.raises(ValueError, match="missing"):
        ob.load_signing_key(str(tmp_path / "missing"))


# --- no re-arm after PX4 disarmed --------------------------------------------------------------


def test_px4_disarming_on_its_own_is_never_undone_by_a_standing_arm_request():
    # PX4's land detector (COM_DISARM_LAND) or a failsafe landing disarms the vehicle while
    # guidance/arm is still latched True (a dead guidance, fresh controller setpoints).
    s, px4, t = flying_session()
    px4.armed, px4.landed = False, ON_GROUND
    ticks = run(s, px4, t, t + 5.0, sp=TILT)
    assert commands(ticks) == []
    assert all(not k.send_setpoint and k.phase == "disarmed_by_px4" for _, k in ticks)
    assert s.counts["disarmed_by_px4"] == 1 and s.counts["sent.arm"] == 1   # the first arming
    assert any("no re-arm" in text for _, text in s.events)
    s.arm_request(t + 5.0, True)                  # the same latched value again: no new start
    assert commands(run(s, px4, t + 5.0, t + 6.0, sp=TILT)) == []


def test_a_new_arm_request_after_px4_disarmed_arms_again():
    s, px4, t = flying_session()
    px4.armed, px4.landed = False, ON_GROUND
    run(s, px4, t, t + 1.0, sp=TILT)
    s.arm_request(t + 1.0, False)                 # the operator's new, explicit start
    run(s, px4, t + 1.0, t + 1.2)
    s.arm_request(t + 1.2, True)
    ticks = run(s, px4, t + 1.2, t + 3.0, sp=TILT)
    assert Command.ARM in commands(ticks)
