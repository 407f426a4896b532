"""MAVLink adaptation of the offboard session: ticks out; PX4's state in, from PX4 only.

Frames: the session hands over ``map``/FLU attitudes; :func:`offboard.attitude_target_fields`
turns them into FRD -> NED quaternions for SET_ATTITUDE_TARGET. The decisions stay in
:class:`mpc_landing.core.flight.offboard.OffboardSession`; this module only moves messages
and decides *whom to believe*:

- :class:`UdpLink` (``udpin:``/``udp:``/``udpout:``) parses every datagram on its own, so each
  message's source address is known. It locks onto the autopilot's address at the first
  valid HEARTBEAT (system ``target_system``, component ``target_component``, autopilot PX4,
  correctly signed when signing is on) and from then on accepts and sends only to that
  address: with ``udpin`` nothing at all is sent before the lock, and never to another
  address (pymavlink's ``mavudp`` in server mode sends to every address that ever wrote to
  it). Serial and TCP links (point to point) go through ``mavutil`` (:class:`MavutilLink`).
- :class:`MavlinkSender` ignores and counts messages from other addresses
  (``foreign_address``), other system ids (``foreign_system``), other components of the
  autopilot's system (``other_component``), anything but a HEARTBEAT before the lock
  (``before_lock``), and frames pymavlink could not parse (``bad_data``).
- Signing (``signing_key``): MAVLink 2 signing on the link's pymavlink ``MAVLink`` object
  (the fields ``mavutil.mavfile.setup_signing`` sets, via
  :func:`offboard.configure_signing`): every frame sent is signed, unsigned or badly signed
  frames are refused and counted (``signing.refused``). MAVLink 1 cannot be signed: PX4
  must run MAV_PROTO_VER = 2 (docs/px4_link.md).
"""

from __future__ import annotations

import collections
import math
import socket
import time

from mpc_landing.core.flight.external_vision import OdometryFields, timesync_reply
from mpc_landing.core.flight.offboard import (
    FORCE_DISARM_MAGIC,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_STATE_ACTIVE,
    MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER,
    PX4_MAIN_OFFBOARD,
    Command,
    OffboardSession,
    Tick,
    attitude_target_fields,
    configure_signing,
)

_UINT16_MAX = 65535
UDP_MAX_PACKET = 65535


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free now (the OS picks it from its ephemeral range:
    never PX4 SITL's 14540/14580 unless free and chosen)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as so:
        so.bind(("127.0.0.1", 0))
        return so.getsockname()[1]


def command_long_params(cmd: Command) -> tuple[int, tuple[float, ...]]:
    """(MAV_CMD, params 1..7) of a bridge command."""
    if cmd is Command.SET_MODE_OFFBOARD:
        return MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                     float(PX4_MAIN_OFFBOARD), 0.0, 0.0, 0.0, 0.0, 0.0)
    if cmd is Command.ARM:
        return MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if cmd is Command.DISARM:
        return MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return MAV_CMD_COMPONENT_ARM_DISARM, (0.0, FORCE_DISARM_MAGIC, 0.0, 0.0, 0.0, 0.0, 0.0)


# --- links -------------------------------------------------------------------------------------


class UdpLink:
    """MAVLink 2 over one UDP socket; ``mav`` is the pymavlink encoder/parser.

    mode ``in`` (``udpin:``/``udp:``): bound to (host, port), sends only to the locked
    address. mode ``out`` (``udpout:``): sends to (host, port) from an ephemeral port and
    accepts, once locked, only the locked address. No SO_REUSEADDR: a second bridge on the
    same port fails to start instead of sharing the autopilot's stream.
    """

    def __init__(self, mode: str, host: str, port: int, source_system: int,
                 source_component: int):
        from pymavlink.dialects.v20 import common as mavlink2

        if mode not in ("in", "out"):
            raise ValueError(f"UDP link mode {mode!r} is not 'in' or 'out'")
        self.mode = mode
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        if mode == "in":
            self.sock.bind((host, int(port)))
            self.dest: tuple[str, int] | None = None
        else:
            self.dest = (socket.gethostbyname(host), int(port))
        self.locked: tuple[str, int] | None = None
        self.mav = mavlink2.MAVLink(self, srcSystem=int(source_system),
                                    srcComponent=int(source_component))
        self.mav.robust_parsing = True
        self.unsent = 0

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def write(self, buf) -> None:
        """pymavlink's output: one datagram to the destination, or nothing before a lock."""
        if self.dest is None:
            self.unsent += 1
            return
        try:
            self.sock.sendto(bytes(buf), self.dest)
        except OSError:
            self.unsent += 1

    def lock(self, address: tuple[str, int] | None) -> None:
        """Accept (and, ``udpin``, send to) ``address`` only from now on."""
        self.locked = address
        if self.mode == "in":
            self.dest = address

    def recv(self, max_datagrams: int = 200) -> list[tuple[object, tuple[str, int]]]:
        """Every message of up to ``max_datagrams`` pending datagrams, with its source."""
        out = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(UDP_MAX_PACKET)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue     # ICMP port unreachable from an earlier send: nobody there yet
            for msg in self.mav.parse_buffer(data) or []:
                out.append((msg, addr))
            # A datagram holds whole frames: never let a partial one join the next sender's.
            self.mav.buf, self.mav.buf_index = bytearray(), 0
            self.mav.expected_length = 8
        return out

    def close(self) -> None:
        self.sock.close()


class MavutilLink:
    """A point-to-point ``mavutil`` connection (serial, TCP): no addresses to tell apart."""

    def __init__(self, conn):
        self.conn = conn
        self.mav = conn.mav
        self.locked = None
        self.unsent = 0

    def lock(self, address) -> None:
        self.locked = address if address is not None else ("point-to-point", 0)

    def recv(self, max_datagrams: int = 200) -> list[tuple[object, None]]:
        out = []
        for _ in range(max_datagrams):
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            out.append((msg, None))
        return out

    def close(self) -> None:
        self.conn.close()


def open_link(url: str, source_system: int, source_component: int):
    """A link for a px4_bridge ``url``: :class:`UdpLink` for ``udpin:``/``udp:``/``udpout:``
    ``host:port``, :class:`MavutilLink` for TCP and serial. OSError/ValueError if it cannot
    be opened."""
    kind, _, rest = url.partition(":")
    if kind in ("udpin", "udp", "udpout"):
        host, _, port = rest.rpartition(":")
        return UdpLink("out" if kind == "udpout" else "in", host, int(port), source_system,
                       source_component)
    from pymavlink import mavutil

    return MavutilLink(mavutil.mavlink_connection(url, source_system=source_system,
                                                  source_component=source_component))


def setup_link_signing(link, key: bytes, link_id: int = 0) -> None:
    """Sign everything ``link`` sends with ``key`` and refuse unsigned or badly signed
    frames, counted in ``link.signing_refused`` (seeded from the wall clock, as pymavlink)."""
    link.signing_refused = 0

    def refused(_msg_id: int) -> None:
        link.signing_refused += 1

    if isinstance(link, MavutilLink):
        link.conn.setup_signing(key, sign_outgoing=True, link_id=link_id,
                                allow_unsigned_callback=lambda _mav, msg_id: refused(msg_id)
                                or False)
    else:
        configure_signing(link.mav, key, link_id, time.time(), on_unsigned=refused)


# --- the sender ------------------------------------------------------------------------------


def _mv(value: int, unknown: int = _UINT16_MAX) -> float:
    return math.nan if value == unknown else value / 1000.0


class MavlinkSender:
    """Sends a session's ticks over ``link`` and feeds it what the autopilot says.

    ``link``: a :class:`UdpLink`, a :class:`MavutilLink`, or a bare ``mavutil`` connection
    (wrapped). ``counts`` holds what was ignored and why; ``events`` the lock.
    """

    def __init__(self, link, target_system: int, target_component: int):
        if hasattr(link, "recv_match"):
            link = MavutilLink(link)
        self.link = link
        self.conn = link                      # the old name
        self.target_system = int(target_system)
        self.target_component = int(target_component)
        self.counts: collections.Counter = collections.Counter()
        self.events: list[tuple[float, str]] = []

    @property
    def autopilot_address(self):
        """The address locked onto at the first valid HEARTBEAT, or None."""
        return self.link.locked

    def heartbeat(self) -> None:
        self.link.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, MAV_STATE_ACTIVE)

    def send(self, tick: Tick, now: float) -> None:
        mav = self.link.mav
        if tick.send_setpoint:
            q_ned_frd, thrust, mask = attitude_target_fields(tick.q_map_flu, tick.thrust)
            mav.set_attitude_target_send(
                int(now * 1000) & 0xFFFFFFFF, self.target_system, self.target_component,
                mask, q_ned_frd, 0.0, 0.0, 0.0, thrust)
        if tick.command is not None:
            mav_cmd, p = command_long_params(tick.command)
            mav.command_long_send(self.target_system, self.target_component, mav_cmd, 0, *p)

    def send_odometry(self, fields: OdometryFields) -> None:
        """One ODOMETRY (mocap as external vision for EKF2), to the locked autopilot."""
        self.link.mav.odometry_send(*fields.send_args())
        self.counts["tx.ODOMETRY"] += 1

    def receive(self, session: OffboardSession, now: float, max_messages: int = 200) -> int:
        """Feed PX4's HEARTBEAT, COMMAND_ACK, EXTENDED_SYS_STATE, SYS_STATUS and
        BATTERY_STATUS (non-blocking) into ``session``, and answer PX4's TIMESYNC at once
        with ``now`` [s, the clock of the ODOMETRY stamps]; returns the messages read."""
        msgs = self.link.recv(max_messages)
        for msg, addr in msgs:
            self._dispatch(session, now, msg, addr)
        return len(msgs)

    def _dispatch(self, session: OffboardSession, now: float, msg, addr) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            if "signature" not in str(getattr(msg, "reason", "")):
                self.counts["bad_data"] += 1      # refused signatures are counted by the link
            return
        locked = self.link.locked
        if locked is not None and addr is not None and addr != locked:
            self.counts["foreign_address"] += 1
            return
        if msg.get_srcSystem() != self.target_system:
            self.counts["foreign_system"] += 1
            return
        if msg.get_srcComponent() != self.target_component:
            self.counts["other_component"] += 1
            return
        if kind == "HEARTBEAT":
            if msg.autopilot != MAV_AUTOPILOT_PX4 or msg.type in (MAV_TYPE_GCS,
                                                                  MAV_TYPE_ONBOARD_CONTROLLER):
                self.counts["not_an_autopilot"] += 1
                return
            if locked is None:
                self.link.lock(addr)
                self.counts["locked"] += 1
                self.events.append((now, f"locked onto the autopilot {self.target_system}/"
                                         f"{self.target_component} at {addr or 'the link'}"))
            session.px4_heartbeat(now, msg.base_mode, msg.custom_mode)
            return
        if locked is None:
            self.counts["before_lock"] += 1
            return
        self.counts[f"rx.{kind}"] += 1
        if kind == "COMMAND_ACK":
            own = (self.link.mav.srcSystem, self.link.mav.srcComponent)
            ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
            if ts not in (0, own[0]) or tc not in (0, own[1]):
                self.counts["ack_for_another"] += 1
                return
            session.command_ack(now, msg.command, msg.result)
        elif kind == "TIMESYNC":
            reply = timesync_reply(msg.tc1, msg.ts1, int(round(now * 1e9)))
            if reply is not None:
                self.link.mav.timesync_send(*reply)
                self.counts["timesync_answered"] += 1
        elif kind == "EXTENDED_SYS_STATE":
            session.px4_landed_state(now, msg.landed_state)
        elif kind == "SYS_STATUS":
            session.px4_battery(now, _mv(msg.voltage_battery),
                                math.nan if msg.current_battery == -1 else msg.current_battery / 100.0,
                                math.nan if msg.battery_remaining == -1 else msg.battery_remaining / 100.0)
        elif kind == "BATTERY_STATUS" and msg.id == 0:
            cells = [v for v in msg.voltages if v != _UINT16_MAX]
            session.px4_battery(now, sum(cells) / 1000.0 if cells else math.nan,
                                math.nan if msg.current_battery == -1 else msg.current_battery / 100.0,
                                math.nan if msg.battery_remaining == -1 else msg.battery_remaining / 100.0)
