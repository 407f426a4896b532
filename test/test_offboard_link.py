"""px4_link without ROS: hand-computed SET_ATTITUDE_TARGET fields, the session's sequences,
and a real-UDP loopback against the PX4-like peer."""

import math
import socket

import numpy as np
import pytest

from mpc_landing.core.flight import frames
from mpc_landing.core.flight import offboard as pl
from mpc_landing.core.flight.offboard import Command, OffboardSession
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


def _hb(s, t, armed, main, sub=0):
    s.px4_heartbeat(t, (128 if armed else 0) | 1, pl.custom_mode(main, sub))


def _run(s, t0, t1, dt=0.02, stream=True, thrust=0.5, px4=None):
    """Tick from t0 to t1 feeding setpoints; px4(t) may update the heartbeat; returns ticks."""
    out = []
    t = t0
    while t < t1 - 1e-9:
        if stream:
            s.setpoint(t, LEVEL, thrust)
        if px4 is not None:
            px4(t)
        out.append((t, s.tick(t)))
        t += dt
    return out


def test_no_mode_or_arm_without_arm_request():
    s = OffboardSession()
    _hb(s, 0.0, False, 3)
    ticks = _run(s, 0.0, 3.0, px4=lambda t: _hb(s, t, False, 3))
    assert all(k.command is None for _, k in ticks)
    assert not any(k.send_setpoint for _, k in ticks)


def test_no_mode_request_before_one_second_of_streaming_then_arm_after_offboard():
    s = OffboardSession()
    state = {"main": 3, "armed": False}
    s.arm_request(0.0, True)
    ticks = _run(s, 0.0, 1.5, px4=lambda t: _hb(s, t, state["armed"], state["main"]))
    cmds = [(t, k.command) for t, k in ticks if k.command is not None]
    assert all(k.send_setpoint for _, k in ticks)
    assert cmds and cmds[0][1] is Command.SET_MODE_OFFBOARD and cmds[0][0] >= 1.0 - 1e-9
    assert all(c is Command.SET_MODE_OFFBOARD for _, c in cmds)  # never arm before OFFBOARD
    state["main"] = 6
    ticks = _run(s, 1.5, 2.0, px4=lambda t: _hb(s, t, state["armed"], state["main"]))
    assert [k.command for _, k in ticks if k.command] [0] is Command.ARM
    state["armed"] = True
    ticks = _run(s, 2.0, 2.5, px4=lambda t: _hb(s, t, state["armed"], state["main"]))
    assert all(k.command is None for _, k in ticks)
    assert ticks[-1][1].phase == "offboard_armed"


def test_stale_setpoint_stops_streaming_and_restarts_the_one_second():
    s = OffboardSession()
    s.arm_request(0.0, True)
    _run(s, 0.0, 0.9, px4=lambda t: _hb(s, t, False, 3))
    ticks = _run(s, 0.9, 1.5, stream=False, px4=lambda t: _hb(s, t, False, 3))
    late = [k for t, k in ticks if t > 0.9 + 0.1 + 1e-6]
    assert late and not any(k.send_setpoint or k.command for k in late)
    ticks = _run(s, 1.5, 2.4, px4=lambda t: _hb(s, t, False, 3))
    assert all(k.command is None for _, k in ticks)  # the stream restarted at 1.5 s


def test_disarm_sends_low_thrust_then_normal_disarm_and_kill_is_forced():
    s = OffboardSession()
    s.setpoint(0.0, frames.quat_from_euler(0, 0, 0.7), 0.5)
    _hb(s, 0.0, True, 6)
    s.arm_request(0.0, True)
    s.arm_request(0.1, False)
    ticks = _run(s, 0.1, 2.0, stream=False, px4=lambda t: _hb(s, t, True, 6))
    assert all(k.send_setpoint and k.thrust <= 0.09 for _, k in ticks)
    assert abs(frames.yaw_from_quat(ticks[0][1].q_map_flu) - 0.7) < 1e-9
    cmds = [(t, k.command) for t, k in ticks if k.command]
    assert cmds and all(c is Command.DISARM for _, c in cmds) and cmds[0][0] >= 1.1 - 1e-9
    assert mavlink.command_long_params(Command.DISARM)[1][1] == 0.0
    s.kill(2.0)
    k = s.tick(2.0)
    assert k.command is Command.KILL and not k.send_setpoint
    assert mavlink.command_long_params(Command.KILL)[1][1] == 21196.0


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


@pytest.fixture
def loopback():
    """A Px4Peer and a companion-side pymavlink connection on free UDP ports, plus an
    OffboardSession with an arm request and its sender: (peer, conn, session, sender)."""
    from pymavlink import mavutil

    px4_port, comp_port = _free_port(), _free_port()
    peer = px4_peer.Px4Peer(px4_port, comp_port)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{comp_port}", source_system=1,
                                      source_component=191)
    s = OffboardSession()
    s.arm_request(0.0, True)
    try:
        yield peer, conn, s, mavlink.MavlinkSender(conn, 1, 1)
    finally:
        conn.close()
        peer.close()


def test_loopback_offboard_arm_and_offboard_loss(loopback):
    peer, conn, s, tx = loopback
    q = frames.quat_from_euler(0.05, -0.02, 0.3)
    t = 0.0
    for _ in range(250):  # 5 s at 50 Hz
        peer.poll(t)
        tx.receive(s, t)
        s.setpoint(t, q, 0.55)
        tx.send(s.tick(t), t)
        if peer.armed:
            break
        t += 0.02
    peer.poll(t + 0.01)
    assert peer.armed and peer.mode == "OFFBOARD", peer.events
    assert any("armed" in e for _, e in peer.events)
    assert peer.setpoint is not None
    assert np.allclose(peer.setpoint[1], frames.quat_map_flu_to_ned_frd(q), atol=1e-6)
    assert abs(peer.setpoint[2] - 0.55) < 1e-6
    t_stop = t
    while t < t_stop + 1.5:  # stop streaming
        t += 0.02
        peer.poll(t)
        tx.receive(s, t)
        tx.send(s.tick(t), t)
    assert peer.mode == "AUTO.LAND" and peer.armed
    t_loss = [te for te, e in peer.events if "offboard lost" in e][0]
    assert 1.0 <= t_loss - t_stop <= 1.15  # COM_OF_LOSS_T + one poll


def test_loopback_landed_disarm_and_peer_denies_disarm_in_flight(loopback):
    peer, conn, s, tx = loopback
    t = 0.0

    def step(stream):
        peer.poll(t)
        tx.receive(s, t)
        if stream:
            s.setpoint(t, LEVEL, 0.6)
        tx.send(s.tick(t), t)

    while not peer.armed and t < 5.0:
        step(True)
        t += 0.02
    assert peer.armed
    # A normal disarm in flight (thrust 0.6) is denied by the peer, as PX4 does.
    conn.mav.command_long_send(1, 1, pl.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
    for _ in range(5):
        t += 0.02
        step(True)
    assert peer.armed
    assert s.counts[f"ack.{pl.MAV_CMD_COMPONENT_ARM_DISARM}.{pl.MAV_RESULT_DENIED}"] >= 1
    # Touchdown (before PX4's next 1 Hz HEARTBEAT: the session knows "armed" from the ack):
    # arm request false -> low thrust, then a normal disarm that PX4 accepts.
    s.arm_request(t, False)
    t_off = t
    while peer.armed and t < t_off + 4.0:
        t += 0.02
        step(False)
    assert not peer.armed and "disarmed" in [e for _, e in peer.events], peer.events
    assert peer.mode == "OFFBOARD"  # no offboard loss: the low thrust kept the signal
    assert 1.0 <= t - t_off <= 2.6
    for _ in range(10):
        t += 0.02
        step(False)
    assert s.tick(t).phase == "idle" and not s.tick(t).send_setpoint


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
