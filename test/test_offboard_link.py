"""The offboard link without ROS: hand-computed SET_ATTITUDE_TARGET fields, and the session
over real UDP loopback (free ports) against the PX4-like peer: arming, the bridge's failsafe
stream then PX4's offboard loss and its restore, the landed disarm, a bridge started in
flight, and who is believed: the autopilot's address locked at its first heartbeat, a
spoofer on another port ignored, foreign system ids ignored, MAVLink 2 signing.
Time is explicit (``t`` advanced by hand); the sockets only carry the bytes."""

import math
import socket

import numpy as np
import pytest

from mpc_landing.core.flight import frames
from mpc_landing.core.flight import offboard as pl
from mpc_landing.core.flight.offboard import OffboardSession
from mpc_landing.core.sim import px4_peer
from mpc_landing.io import mavlink

H = math.sqrt(0.5)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def test_level_nose_east_is_ned_yaw_90():
    # ENU identity = nose east; in NED, east is yaw +90 deg.
    q_ned_frd, thrust, mask = pl.attitude_target_fields(LEVEL, 0.5)
    assert np.allclose(q_ned_frd, [H, 0.0, 0.0, H], atol=1e-12)
    assert thrust == 0.5 and mask == 7


def test_nose_north_is_ned_yaw_0_and_thrust_clamped():
    q_ned_frd, thrust, _ = pl.attitude_target_fields(frames.quat_from_euler(0, 0, math.pi / 2), 1.7)
    assert np.allclose(q_ned_frd, [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    assert thrust == 1.0
    assert pl.attitude_target_fields(LEVEL, -0.2)[1] == 0.0
    with pytest.raises(ValueError):
        pl.attitude_target_fields(LEVEL, float("nan"))


def test_custom_mode_encoding():
    assert pl.custom_mode(6) == 6 << 16
    assert pl.mode_name(pl.custom_mode(4, 6)) == "AUTO.LAND"
    assert pl.decode_custom_mode(pl.custom_mode(4, 6)) == (4, 6)


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


KEY = bytes(range(100, 132))


class Loop:
    """A PX4-like peer and the bridge's session + sender on free UDP ports (the bridge
    ``udpin``, the peer sending to it), stepped together at explicit times."""

    def __init__(self, peer_key=None, bridge_key=None, session=None, peer_system=1):
        self.px4_port, self.comp_port = _free_port(), _free_port()
        self.peer = px4_peer.Px4Peer(self.px4_port, self.comp_port, system_id=peer_system,
                                     signing_key=peer_key, signing_time_s=1.8e9)
        self.link = mavlink.open_link(f"udpin:127.0.0.1:{self.comp_port}", 1, 191)
        if bridge_key is not None:
            mavlink.setup_link_signing(self.link, bridge_key)
        self.tx = mavlink.MavlinkSender(self.link, 1, 1)
        self.s = session or OffboardSession()
        self.t = 0.0
        self.others = []            # more peers (spoofers) polled each step

    def step(self, q=None, thrust=0.6, dt=0.02):
        """One 50 Hz tick: PX4 polls, the bridge reads, (a fresh setpoint,) decides, sends."""
        self.peer.poll(self.t)
        for o in self.others:
            o.poll(self.t)
        self.tx.receive(self.s, self.t)
        if q is not None:
            self.s.setpoint(self.t, q, thrust)
        tick = self.s.tick(self.t)
        self.tx.send(tick, self.t)
        if int(round(self.t / dt)) % 50 == 0:
            self.tx.heartbeat()
        self.t += dt
        return tick

    def run(self, duration, **kw):
        return [self.step(**kw) for _ in range(int(round(duration / 0.02)))]

    def arm(self, q=LEVEL, thrust=0.6, limit=5.0):
        self.s.arm_request(self.t, True)
        t0 = self.t
        while not self.peer.armed and self.t < t0 + limit:
            self.step(q, thrust)
        assert self.peer.armed and self.peer.mode == "OFFBOARD", self.peer.events

    def close(self):
        self.link.close()
        self.peer.close()
        for o in self.others:
            o.close()


@pytest.fixture
def loop():
    lp = Loop()
    yield lp
    lp.close()


def test_loopback_offboard_arm_then_the_bridge_failsafe_then_px4_offboard_loss(loop):
    q = frames.quat_from_euler(0.05, -0.02, 0.3)
    loop.arm(q, 0.55)
    loop.run(0.5, q=q, thrust=0.55)
    assert np.allclose(loop.peer.setpoint[1], frames.quat_map_flu_to_ned_frd(q), atol=1e-6)
    assert abs(loop.peer.setpoint[2] - 0.55) < 1e-6 and loop.peer.landed_state == 2  # IN_AIR
    t_stop = loop.t - 0.02                        # the last fresh setpoint
    loop.run(1.0)                                 # inputs stale: the bridge's level failsafe
    sp = loop.peer.setpoint
    level_q = frames.quat_map_flu_to_ned_frd(frames.quat_from_euler(0.0, 0.0, 0.3))
    assert loop.peer.mode == "OFFBOARD" and np.allclose(sp[1], level_q, atol=1e-6)
    # The hover thrust learnt from the setpoints flown (0.55 x cos tilt), no uav/twist here.
    assert sp[2] == pytest.approx(loop.s.hover_estimate, abs=1e-6)
    assert 0.5 < loop.s.hover_estimate < 0.55
    loop.run(2.5)                                 # the bound, then PX4's COM_OF_LOSS_T
    assert loop.peer.mode == "AUTO.LAND" and loop.peer.armed
    t_loss = [te for te, e in loop.peer.events if "offboard lost" in e][0]
    assert 3.1 <= t_loss - t_stop <= 3.15 + 0.02  # 0.1 stale + 2.0 failsafe + 1.0 loss
    loop.run(1.0)                                 # PX4's mode reaches us in its 1 Hz HEARTBEAT
    st = loop.s.status(loop.t)
    assert st.left_offboard and st.authority == "px4" and st.failsafe == "stale_handover"


def test_loopback_px4_restores_offboard_after_setpoints_resume_unless_the_user_took_over(loop):
    loop.arm()
    mode_requests = loop.s.counts["sent.set_mode_offboard"]
    loop.run(4.0)                                 # stale: failsafe stream, then the loss
    assert loop.peer.mode == "AUTO.LAND"
    t_resume = loop.t
    loop.run(1.5, q=LEVEL, thrust=0.55)           # the controller is back
    t_back = [te for te, e in loop.peer.events if "OFFBOARD restored" in e][0]
    assert 1.0 <= t_back - t_resume <= 1.0 + 0.04  # RESTORE_DELAY_S (+ one poll)
    assert loop.peer.mode == "OFFBOARD" and loop.peer.setpoint[2] == pytest.approx(0.55)
    loop.run(1.0, q=LEVEL, thrust=0.55)           # the next 1 Hz HEARTBEAT
    assert not loop.s.status(loop.t).left_offboard
    assert loop.s.counts["px4_left_offboard"] == 1 and loop.s.counts["offboard_restored"] == 1
    assert loop.s.counts["sent.set_mode_offboard"] == mode_requests   # PX4 restored it
    loop.run(4.0)                                 # lost again ...
    assert loop.peer.mode == "AUTO.LAND"
    loop.peer.user_takeover(loop.t, pl.PX4_MAIN_POSCTL)      # ... and the pilot takes over
    loop.run(3.0, q=LEVEL, thrust=0.55)
    assert loop.peer.mode == "POSCTL" and loop.s.status(loop.t).left_offboard
    assert loop.s.status(loop.t).mode == "POSCTL"


def test_loopback_landed_disarm_and_peer_denies_disarm_in_flight(loop):
    loop.arm()
    loop.run(0.5, q=LEVEL)                        # lifted off: IN_AIR
    assert loop.s.px4_landed_state_name(loop.t) == "IN_AIR"
    # A normal disarm in flight (thrust 0.6) is denied by the peer, as PX4 does.
    loop.link.mav.command_long_send(1, 1, pl.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    loop.run(0.1, q=LEVEL)
    assert loop.peer.armed
    assert loop.s.counts[f"ack.{pl.MAV_CMD_COMPONENT_ARM_DISARM}.{pl.MAV_RESULT_DENIED}"] >= 1
    # Touchdown: arm request false -> low thrust -> PX4's land detector -> normal disarm.
    loop.s.arm_request(loop.t, False)
    t_off = loop.t
    while loop.peer.armed and loop.t < t_off + 4.0:
        loop.step()
    assert not loop.peer.armed and "disarmed" in [e for _, e in loop.peer.events], loop.peer.events
    assert loop.peer.mode == "OFFBOARD"           # no offboard loss: the low thrust kept the signal
    assert 1.0 <= loop.t - t_off <= 1.0 + 0.2 + 0.1   # land detector + EXTENDED_SYS_STATE period
    sent = sum(n for k, n in loop.s.counts.items() if k.startswith("sent."))
    assert loop.peer.counts["COMMAND_LONG"] == sent + 1 and loop.s.counts["sent.kill"] == 0
    loop.run(0.2)
    assert loop.s.tick(loop.t).phase == "idle" and not loop.s.tick(loop.t).send_setpoint
    assert "disarmed (forced)" not in [e for _, e in loop.peer.events]


def test_loopback_bridge_started_in_flight_never_commands(loop):
    """PX4 armed in OFFBOARD in the air; a restarted bridge whose guidance/arm is latched
    false: not one COMMAND_LONG, no low thrust; PX4's own failsafe takes over."""
    loop.peer.in_flight(0.0)
    loop.s.arm_request(0.0, False)
    loop.run(5.0)
    assert loop.peer.counts["COMMAND_LONG"] == 0 and loop.peer.armed
    assert loop.peer.counts["SET_ATTITUDE_TARGET"] == 0
    assert loop.peer.mode == "AUTO.LAND"          # COM_OF_LOSS_T after the last old setpoint
    st = loop.s.status(loop.t)
    assert st.joined_in_flight and st.left_offboard and st.phase == "joined_in_flight"
    # A live guidance (arm true) and the controller's setpoints: PX4 brings OFFBOARD back.
    loop.s.arm_request(loop.t, True)
    loop.run(2.0, q=LEVEL, thrust=0.55)
    assert loop.peer.mode == "OFFBOARD" and loop.peer.counts["COMMAND_LONG"] == 0


def test_loopback_battery_and_landed_state_reach_the_session(loop):
    loop.run(1.5)
    assert loop.s.px4_landed_state_name(loop.t) == "ON_GROUND"
    volts, amps, remaining = loop.s.battery(loop.t)
    assert volts == pytest.approx(16.8, abs=0.01) and remaining == pytest.approx(1.0)
    assert loop.tx.counts["rx.BATTERY_STATUS"] >= 1 and loop.tx.counts["rx.SYS_STATUS"] >= 5


# --- who is believed ------------------------------------------------------------------------------


def test_spoofed_heartbeat_from_another_port_is_ignored_and_gets_nothing(loop):
    loop.run(1.2)                                 # the real PX4's heartbeat: locked
    assert loop.tx.autopilot_address == ("127.0.0.1", loop.px4_port)
    spoofer = px4_peer.Px4Peer(_free_port(), loop.comp_port)  # same sysid, PX4, other port
    spoofer.in_flight(loop.t, pl.PX4_MAIN_AUTO, pl.PX4_SUB_AUTO_LAND)  # "armed, AUTO.LAND"
    loop.others.append(spoofer)
    loop.arm()
    loop.run(3.0, q=LEVEL)
    assert loop.tx.counts["foreign_address"] >= 10            # its heartbeats, states, ...
    assert sum(spoofer.counts.values()) == 0                  # the bridge never sent it a byte
    assert loop.s.px4_mode(loop.t) == "OFFBOARD" and loop.peer.armed


def test_foreign_system_id_is_ignored_and_never_locks():
    lp = Loop(peer_system=7)
    try:
        lp.s.arm_request(0.0, True)
        lp.run(3.0, q=LEVEL)
        assert lp.tx.autopilot_address is None and not lp.s.px4_known(lp.t)
        assert lp.tx.counts["foreign_system"] >= 10
        assert sum(lp.peer.counts.values()) == 0              # udpin: nothing sent before a lock
    finally:
        lp.close()


def test_signed_link_flies_and_an_unsigned_spoofer_is_refused():
    lp = Loop(peer_key=KEY, bridge_key=KEY)
    try:
        spoofer = px4_peer.Px4Peer(_free_port(), lp.comp_port)  # unsigned, speaks first
        lp.others.append(spoofer)
        spoofer.poll(0.0)
        lp.arm()
        lp.run(1.0, q=LEVEL)
        assert lp.tx.autopilot_address == ("127.0.0.1", lp.px4_port)
        assert lp.link.signing_refused >= 2 and sum(spoofer.counts.values()) == 0
        assert lp.peer.counts["unsigned_refused"] == 0 and lp.peer.counts["SET_ATTITUDE_TARGET"] > 50
        assert lp.link.mav.signing.goodsig_count > 10
    finally:
        lp.close()


@pytest.mark.parametrize("peer_key,bridge_key", [(None, KEY), (KEY, None), (KEY, bytes(32 * [7]))])
def test_signing_mismatch_never_flies(peer_key, bridge_key):
    """Bridge signs, PX4 does not (or the reverse, or another key): refused on the signing
    side, never armed."""
    lp = Loop(peer_key=peer_key, bridge_key=bridge_key)
    try:
        lp.s.arm_request(0.0, True)
        lp.run(3.0, q=LEVEL)
        assert not lp.peer.armed and lp.peer.counts["SET_ATTITUDE_TARGET"] == 0
        assert lp.peer.counts["COMMAND_LONG"] == 0
        refused = getattr(lp.link, "signing_refused", 0) + lp.peer.counts["unsigned_refused"]
        assert refused >= 2
    finally:
        lp.close()


def test_auto_land_descends_then_declares_the_landing_after_contact():
    al = px4_peer.AutoLand()
    q, thrust, landed = al.command(0.0, 0.3, -0.5, False, 0.5)   # at the descent speed
    assert not landed and thrust == pytest.approx(0.5) and abs(frames.yaw_from_quat(q) - 0.3) < 1e-12
    _, thrust, landed = al.command(1.0, 0.3, 0.0, True, 0.5)
    assert thrust == px4_peer.LAND_GROUND_THRUST and not landed
    assert not al.command(1.0 + px4_peer.LAND_DETECT_S - 0.01, 0.3, 0.0, True, 0.5)[2]
    assert al.command(1.0 + px4_peer.LAND_DETECT_S, 0.3, 0.0, True, 0.5)[2]
    al.command(2.0, 0.3, 0.0, False, 0.5)                          # a bounce restarts it
    assert not al.command(2.1 + px4_peer.LAND_DETECT_S - 0.01, 0.3, 0.0, True, 0.5)[2]


def test_loopback_a_gcs_mode_command_during_the_failsafe_is_a_user_takeover(loop):
    """PX4's failsafe framework (``FailsafeBase::getSelectedAction``): a change of the
    intended mode while the fallback is active is a user takeover; OFFBOARD never comes back
    by itself, and the bridge keeps reporting that PX4 left OFFBOARD."""
    from pymavlink.dialects.v20 import common as mavlink2
    loop.arm()
    loop.run(4.0)                                 # stale: failsafe stream, then the loss
    assert loop.peer.mode == "AUTO.LAND"
    gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        gcs = mavlink2.MAVLink(px4_peer._UdpFile(gcs_sock, ("127.0.0.1", loop.px4_port)),
                               srcSystem=255, srcComponent=190)
        gcs.command_long_send(1, 1, pl.MAV_CMD_DO_SET_MODE, 0, 1, pl.PX4_MAIN_POSCTL,
                              0, 0, 0, 0, 0)
        loop.run(0.1)
        assert loop.peer.mode == "POSCTL"
        loop.run(3.0, q=LEVEL, thrust=0.55)       # setpoints stream again: no restore
        assert loop.peer.mode == "POSCTL"
        assert not any("OFFBOARD restored" in e for _, e in loop.peer.events)
        st = loop.s.status(loop.t)
        assert st.left_offboard and st.mode == "POSCTL" and st.authority == "px4"
        assert loop.s.counts["offboard_restored"] == 0
    finally:
        gcs_sock.close()


def test_sim_autopilot_restores_offboard_unless_the_user_took_over():
    from mpc_landing.core.sim.autopilot import AUTO_LAND, OFFBOARD, OffboardFailsafe

    def fly(fs, t0, t1, stream):
        t = t0
        while t < t1 - 1e-9:
            if stream:
                fs.setpoint(t)
            fs.update(t, True, 0.0, 0.0, False, 0.5)
            t += 0.02
        return t

    fs = OffboardFailsafe()
    t = fly(fs, 0.0, 1.0, True)
    t = fly(fs, t, 2.5, False)
    assert fs.mode == AUTO_LAND
    t_resume = t
    t = fly(fs, t, t + 1.5, True)
    t_back = [te for te, e in fs.events if "OFFBOARD restored" in e][0]
    assert fs.mode == OFFBOARD and 1.0 - 1e-9 <= t_back - t_resume <= 1.0 + 0.02 + 1e-9
    t = fly(fs, t, t + 1.5, False)
    assert fs.mode == AUTO_LAND
    fs.user_takeover(t, "POSCTL")
    fly(fs, t, t + 3.0, True)
    assert fs.mode == AUTO_LAND and fs.user_mode == "POSCTL"
    assert sum("OFFBOARD restored" in e for _, e in fs.events) == 1
