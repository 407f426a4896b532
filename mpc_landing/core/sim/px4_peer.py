"""A PX4-like MAVLink endpoint for tests and the sim's MAVLink mode (not flight code).

Frames: setpoints arrive as FRD -> NED quaternions (the PX4 side), as PX4 receives them.
:class:`Px4Peer` listens on UDP like PX4 SITL's offboard link (heartbeat, modes, arming,
command acks, SET_ATTITUDE_TARGET, offboard-loss failsafe); :class:`AutoLand` and
:func:`auto_land_command` emulate PX4's AUTO.LAND without a position estimate.
"""

from __future__ import annotations

import collections
import socket

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.offboard import (
    FORCE_DISARM_MAGIC,
    LAND_THRUST_MAX,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_QUADROTOR,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_AUTO_LAND,
    custom_mode,
    decode_custom_mode,
    mode_name,
)


class _UdpFile:
    """The ``write`` pymavlink's encoder needs: datagrams to a fixed destination."""

    def __init__(self, sock: socket.socket, dest: tuple[str, int]):
        self.sock, self.dest = sock, dest

    def write(self, data: bytes) -> None:
        try:
            self.sock.sendto(bytes(data), self.dest)
        except OSError:
            pass  # nobody listening yet: PX4 keeps sending too


class Px4Peer:
    """PX4's side of the offboard link, as far as the bridge needs it.

    Listens on UDP ``(host, listen_port)`` and sends to ``(host, remote_port)``, like PX4
    SITL (14580 in, 14540 out). ``poll(now)`` [s] reads every pending datagram, handles it,
    sends the 1 Hz HEARTBEAT and applies the offboard-loss failsafe. ``setpoint`` is the
    latest accepted (t, q_ned_frd (4,) (w, x, y, z; FRD -> NED), thrust [0..1]) while in
    OFFBOARD; ``events`` lists what happened, for tests and the sim's log.
    """

    def __init__(self, listen_port: int, remote_port: int, host: str = "127.0.0.1",
                 system_id: int = 1, component_id: int = 1, of_loss_t: float = 1.0):
        from pymavlink.dialects.v20 import common as mavlink2

        self._mavlink = mavlink2
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, int(listen_port)))
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(_UdpFile(self.sock, (host, int(remote_port))),
                                    srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.system_id, self.component_id = int(system_id), int(component_id)
        self.of_loss_t = float(of_loss_t)
        self.armed = False
        self.custom_mode = custom_mode(3)  # POSCTL
        self.setpoint: tuple[float, np.ndarray, float] | None = None
        self._last_signal_t: float | None = None
        self._low_thrust_since: float | None = None
        self._last_hb: float | None = None
        self._v1 = True  # answer in MAVLink 1 until the peer speaks 2, as PX4 does
        self.events: list[tuple[float, str]] = []
        self.counts: collections.Counter = collections.Counter()

    @property
    def mode(self) -> str:
        return mode_name(self.custom_mode)

    @property
    def offboard(self) -> bool:
        return decode_custom_mode(self.custom_mode)[0] == PX4_MAIN_OFFBOARD

    def close(self) -> None:
        self.sock.close()

    def _event(self, now: float, text: str) -> None:
        self.events.append((now, text))

    def _send(self, msg) -> None:
        self.mav.send(msg, force_mavlink1=self._v1)

    def poll(self, now: float) -> None:
        """Handle every pending datagram, then heartbeat and failsafe at ``now`` [s]."""
        for _ in range(1000):
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if data[:1] == b"\xfd":
                self._v1 = False
            try:
                msgs = self.mav.parse_buffer(data) or []
            except self._mavlink.MAVError:
                self.counts["bad_frame"] += 1
                continue
            for msg in msgs:
                self._handle(msg, now)
        if self._last_hb is None or now - self._last_hb >= 1.0:
            self._last_hb = now
            base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            self._send(self._mavlink.MAVLink_heartbeat_message(
                MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, self.custom_mode,
                MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY, 3))
        if self.armed and self.offboard and not self._signal(now):
            self.custom_mode = custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
            self.setpoint = None
            self._low_thrust_since = None
            self._event(now, "offboard lost: AUTO.LAND")

    def land_complete(self, now: float) -> None:
        """The land detector's verdict (the sim's MAVLink mode decides it): disarm."""
        if self.armed:
            self.armed = False
            self.setpoint = None
            self._event(now, "landed: disarmed")

    def _signal(self, now: float) -> bool:
        return self._last_signal_t is not None and now - self._last_signal_t <= self.of_loss_t

    def _targets_me(self, msg) -> bool:
        return (msg.target_system in (0, self.system_id)
                and msg.target_component in (0, self.component_id))

    def _handle(self, msg, now: float) -> None:
        kind = msg.get_type()
        self.counts[kind] += 1
        if kind == "SET_ATTITUDE_TARGET":
            if not self._targets_me(msg):
                self.counts["setpoint_wrong_target"] += 1
                return
            self._last_signal_t = now
            if not self.offboard:
                return
            thrust = float(msg.thrust)
            self.setpoint = (now, np.array(msg.q, dtype=float), thrust)
            if thrust <= LAND_THRUST_MAX:
                if self._low_thrust_since is None:
                    self._low_thrust_since = now
            else:
                self._low_thrust_since = None
        elif kind == "COMMAND_LONG" and self._targets_me(msg):
            self._command(msg, now)

    def _ack(self, command: int, result: int) -> None:
        self._send(self._mavlink.MAVLink_command_ack_message(command, result, 0, 0, 0, 0))

    def _command(self, msg, now: float) -> None:
        if msg.command == MAV_CMD_DO_SET_MODE:
            main, sub = int(msg.param2), int(msg.param3)
            ok = not self.armed or main != PX4_MAIN_OFFBOARD or self._signal(now)
            if ok:
                self.custom_mode = custom_mode(main, sub)
                self._event(now, f"mode {self.mode}")
            self._ack(msg.command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        elif msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                ok = self.armed or (self.offboard and self._signal(now))
                if ok and not self.armed:
                    self.armed = True
                    self._low_thrust_since = None
                    self._event(now, "armed")
            else:
                forced = abs(msg.param2 - FORCE_DISARM_MAGIC) < 0.5
                landed = self._low_thrust_since is not None and now - self._low_thrust_since >= 1.0
                ok = not self.armed or forced or landed
                if ok and self.armed:
                    self.armed = False
                    self._event(now, "disarmed (forced)" if forced else "disarmed")
            self._ack(msg.command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        else:
            self._ack(msg.command, 3)  # MAV_RESULT_UNSUPPORTED


#: AUTO.LAND descent speed [m/s] (PX4's MPC_LAND_SPEED is 0.7; a little gentler here).
AUTO_LAND_SPEED = 0.5


#: Thrust per (m/s) of vertical speed error, relative to hover [1/(m/s)].
AUTO_LAND_GAIN = 0.3


def auto_land_command(yaw: float, vz: float, hover_thrust: float,
                      speed: float = AUTO_LAND_SPEED) -> tuple[np.ndarray, float]:
    """What a PX4-like AUTO.LAND commands its own attitude loop: level at ``yaw`` [rad] and a
    collective thrust that holds a descent of ``speed`` [m/s, > 0] from the vertical velocity
    ``vz`` [m/s, map, up positive]: hover * (1 + gain * (-speed - vz)), kept within
    0.5..1.2 x hover [0..1]. Returns (q_map_flu (4,) (w, x, y, z), thrust)."""
    thrust = hover_thrust * (1.0 + AUTO_LAND_GAIN * (-abs(speed) - float(vz)))
    thrust = min(max(thrust, 0.5 * hover_thrust), 1.2 * hover_thrust)
    return frames.quat_from_euler(0.0, 0.0, float(yaw)), min(max(thrust, 0.0), 1.0)


#: AUTO.LAND: contact held this long [s, wall] before the autopilot disarms (PX4's land
#: detector takes about 1 s in three stages), and the thrust commanded meanwhile [0..1].
LAND_DETECT_S = 0.5


LAND_GROUND_THRUST = 0.05


class AutoLand:
    """PX4's AUTO.LAND as the sim's MAVLink mode flies it: the descent of
    :func:`auto_land_command` in the air; on contact, low thrust, and after ``LAND_DETECT_S``
    of uninterrupted contact the landing is complete (the caller disarms the peer).

    Explicit time: ``now`` [s] on the autopilot's (wall) clock.
    """

    def __init__(self) -> None:
        self._contact_since: float | None = None

    def command(self, now: float, yaw: float, vz: float, in_contact: bool,
                hover_thrust: float) -> tuple[np.ndarray, float, bool]:
        """(q_map_flu (w, x, y, z), thrust 0..1, landed) for this instant."""
        q, thrust = auto_land_command(yaw, vz, hover_thrust)
        if not in_contact:
            self._contact_since = None
            return q, thrust, False
        if self._contact_since is None:
            self._contact_since = now
        return q, LAND_GROUND_THRUST, now - self._contact_since >= LAND_DETECT_S
