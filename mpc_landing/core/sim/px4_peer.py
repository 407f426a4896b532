"""A PX4-like MAVLink endpoint for tests and the sim's MAVLink mode (not flight code).

Frames: setpoints arrive as FRD -> NED quaternions (the PX4 side), as PX4 receives them.
:class:`Px4Peer` listens on UDP like PX4 SITL's offboard link (heartbeat, modes, arming,
command acks, SET_ATTITUDE_TARGET, landed state, battery, the offboard-loss failsafe and its
restore, optional MAVLink 2 signing); :class:`AutoLand` and :func:`auto_land_command`
emulate PX4's AUTO.LAND without a position estimate.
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
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_QUADROTOR,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_MAIN_POSCTL,
    PX4_SUB_AUTO_LAND,
    configure_signing,
    custom_mode,
    decode_custom_mode,
    mode_name,
)

#: PX4's land detector: thrust at or below LAND_THRUST_MAX this long [s] (with ground
#: contact, when the simulator says so) before the landed state is ON_GROUND (about 1 s in
#: three stages, src/modules/land_detector/MulticopterLandDetector.cpp).
LAND_DETECTOR_S = 1.0
#: COM_DISARM_LAND: PX4 disarms by itself this long after landing was detected [s].
DISARM_LAND_S = 2.0
#: The failsafe framework brings the user's OFFBOARD back this long after the setpoints
#: resumed [s] (seen in SIH: AUTO.LAND -> OFFBOARD about 1 s after streaming restarted).
RESTORE_DELAY_S = 1.0
#: Stream periods [s]: HEARTBEAT 1 Hz, EXTENDED_SYS_STATE and SYS_STATUS 5 Hz, BATTERY_STATUS
#: 1 Hz (what PX4 streams to an onboard link, docs/px4_facts.md).
HEARTBEAT_PERIOD_S, STATE_PERIOD_S, BATTERY_PERIOD_S = 1.0, 0.2, 1.0
#: PX4 sends TIMESYNC requests at 10 Hz on an onboard link [s]
#: (src/modules/mavlink/mavlink_main.cpp, the timesync stream); it uses only round trips
#: under 10 ms (src/lib/timesync/Timesync.hpp, MAX_RTT_SAMPLE).
TIMESYNC_PERIOD_S, TIMESYNC_MAX_RTT_S = 0.1, 0.010
#: A 4S battery: full and empty voltages [V] and the hover endurance [s] (remaining falls
#: linearly with armed time; only for the state topics, the plant does not sag).
BATTERY_FULL_V, BATTERY_EMPTY_V, BATTERY_ENDURANCE_S = 16.8, 14.0, 900.0
BATTERY_CELLS = 4
_UINT16_MAX = 65535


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
    sends HEARTBEAT, EXTENDED_SYS_STATE, SYS_STATUS and BATTERY_STATUS, and applies the
    offboard-loss failsafe and its restore. ``setpoint`` is the latest accepted (t, q_ned_frd
    (4,) (w, x, y, z; FRD -> NED), thrust [0..1]) while in OFFBOARD; ``events`` lists what
    happened, for tests and the sim's log.

    PX4's rules modelled (sources in the PX4-Autopilot tree):

    - Offboard loss (no setpoint for ``of_loss_t``, COM_OF_LOSS_T,
      ``HealthAndArmingChecks/checks/offboardCheck.cpp``) while armed in OFFBOARD: AUTO.LAND
      (COM_OBL_RC_ACT without RC and position, seen in SITL). The user's intended mode stays
      OFFBOARD: the loss is a *mode fallback* (``commander/failsafe/failsafe.cpp``,
      ``Failsafe::checkModeFallback``: recomputed at every update from
      ``offboard_control_signal_lost`` while the user's intended mode needs the offboard
      signal) whose action is removed when its condition clears
      (``failsafe/framework.cpp``, ``FailsafeBase::removeAction``, WhenConditionClears), so
      once setpoints stream again PX4 is back in OFFBOARD, here after ``restore_delay_s`` of
      regained signal (about 1 s in SIH, docs/px4_facts.md), unless the user took over: in
      ``FailsafeBase::update`` a change of the user's intended mode while a failsafe action
      is active (``want_user_takeover_mode_switch`` in ``getSelectedAction``: any mode
      command, a GCS's DO_SET_MODE or an RC mode switch) or RC stick movement
      (``rc_sticks_takeover_request``, intended mode POSCTL) is a *user takeover*; the
      fallback no longer decides and the new intended mode stays (:meth:`user_takeover`,
      or a DO_SET_MODE to another mode here). Read in UM-iRaL/PX4-Autopilot-2026 (PX4 main
      of 2026-03-02, commit 02e73e3b6f48).
    - Landed state (EXTENDED_SYS_STATE): ON_GROUND while disarmed and, once armed, until
      the vehicle lifts off (ground contact lost, or thrust above LAND_THRUST_MAX when the
      simulator says nothing about contact); ON_GROUND again after LAND_DETECTOR_S at
      thrust <= LAND_THRUST_MAX without contact lost; a normal disarm is accepted only then
      ("Disarming denied: not landed"), a forced one (21196) always; DISARM_LAND_S after a
      landing PX4 disarms by itself (COM_DISARM_LAND).
    - Signing (``signing_key``): every frame sent is MAVLink 2 and signed (PX4 with
      MAV_SIGN_CFG and MAV_PROTO_VER = 2, ``src/modules/mavlink/mavlink_sign_control.cpp``);
      unsigned or badly signed frames are refused and counted (``unsigned_refused``).
      Without a key it answers in MAVLink 1 until the peer speaks 2, as PX4 does.
    """

    def __init__(self, listen_port: int, remote_port: int, host: str = "127.0.0.1",
                 system_id: int = 1, component_id: int = 1, of_loss_t: float = 1.0,
                 restore_delay_s: float = RESTORE_DELAY_S, signing_key: bytes | None = None,
                 signing_time_s: float = 0.0):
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
        self.restore_delay_s = float(restore_delay_s)
        self.armed = False
        self.custom_mode = custom_mode(PX4_MAIN_POSCTL)
        self.user_mode = self.custom_mode     # the user's intended mode (PX4's user_intended_mode)
        self.failsafe: str | None = None      # "offboard_loss" while the fallback is active
        self.setpoint: tuple[float, np.ndarray, float] | None = None
        self.on_ground = True                 # the land detector's verdict
        self.battery_remaining = 1.0          # [0..1]
        self._contact: bool | None = None     # the simulator's ground contact, if it says
        self._flew = False
        self._landed_since: float | None = None
        self._last_signal_t: float | None = None
        self._signal_since: float | None = None
        self._low_thrust_since: float | None = None
        self._last_thrust: float | None = None
        self._armed_t: float | None = None
        self._next = {"hb": None, "state": None, "battery": None, "timesync": None}
        #: TIMESYNC round trips answered by the companion: (now [s], rtt [s], offset [s] =
        #: companion clock - own clock), those under TIMESYNC_MAX_RTT_S only, as PX4.
        self.timesync: list[tuple[float, float, float]] = []
        #: The newest ODOMETRY received: (now [s], the pymavlink message).
        self.odometry: tuple[float, object] | None = None
        self._v1 = signing_key is None  # MAVLink 1 until the peer speaks 2, as PX4 does
        self.events: list[tuple[float, str]] = []
        self.counts: collections.Counter = collections.Counter()
        if signing_key is not None:
            configure_signing(self.mav, signing_key, 0, signing_time_s,
                              on_unsigned=lambda _id: self.counts.update(["unsigned_refused"]))

    @property
    def mode(self) -> str:
        return mode_name(self.custom_mode)

    @property
    def offboard(self) -> bool:
        return decode_custom_mode(self.custom_mode)[0] == PX4_MAIN_OFFBOARD

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE of EXTENDED_SYS_STATE."""
        return MAV_LANDED_STATE_ON_GROUND if self.on_ground else MAV_LANDED_STATE_IN_AIR

    def close(self) -> None:
        self.sock.close()

    def _event(self, now: float, text: str) -> None:
        self.events.append((now, text))

    def _send(self, msg) -> None:
        self.mav.send(msg, force_mavlink1=self._v1)

    def _due(self, key: str, now: float, period: float) -> bool:
        if self._next[key] is None or now >= self._next[key]:
            self._next[key] = now + period
            return True
        return False

    def poll(self, now: float) -> None:
        """Handle every pending datagram, then streams, land detector and failsafe at
        ``now`` [s]."""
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
                if msg.get_type() == "BAD_DATA":
                    self.counts["bad_frame"] += 1
                    continue
                self._handle(msg, now)
        self._land_detector(now)
        self._offboard_failsafe(now)
        self._stream(now)

    def _stream(self, now: float) -> None:
        m = self._mavlink
        if self._due("hb", now, HEARTBEAT_PERIOD_S):
            base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            self._send(m.MAVLink_heartbeat_message(
                MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base, self.custom_mode,
                MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY, 3))
        if self._due("state", now, STATE_PERIOD_S):
            self._send(m.MAVLink_extended_sys_state_message(0, self.landed_state))
            volts, amps, pct = self._battery(now)
            self._send(m.MAVLink_sys_status_message(0, 0, 0, 0, int(volts * 1000),
                                                    int(amps * 100), pct, 0, 0, 0, 0, 0, 0))
        if self._due("timesync", now, TIMESYNC_PERIOD_S):
            self._send(m.MAVLink_timesync_message(0, int(round(now * 1e9))))
        if self._due("battery", now, BATTERY_PERIOD_S):
            volts, amps, pct = self._battery(now)
            cells = [int(volts * 1000 / BATTERY_CELLS)] * BATTERY_CELLS
            cells += [_UINT16_MAX] * (10 - BATTERY_CELLS)
            self._send(m.MAVLink_battery_status_message(0, 0, 0, 2500, cells, int(amps * 100),
                                                        -1, -1, pct))

    def _battery(self, now: float) -> tuple[float, float, int]:
        """(voltage [V], current [A], remaining [%]) of the modelled battery."""
        remaining = self.battery_remaining
        if self.armed and self._armed_t is not None:
            remaining = max(0.0, remaining - (now - self._armed_t) / BATTERY_ENDURANCE_S)
        volts = BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * remaining
        return volts, (12.0 if self.armed else 0.3), int(round(100 * remaining))

    def ground_contact(self, now: float, in_contact: bool | None) -> None:
        """The simulator's ground contact (None: unknown), for the land detector."""
        self._contact = None if in_contact is None else bool(in_contact)

    def user_takeover(self, now: float, main: int, sub: int = 0) -> None:
        """The pilot switches mode on the RC: the intended mode changes, any fallback ends
        and PX4 will not bring OFFBOARD back."""
        self.custom_mode = self.user_mode = custom_mode(main, sub)
        self.failsafe = None
        self.setpoint = None
        self._event(now, f"user takeover: {self.mode}")

    def in_flight(self, now: float, main: int = PX4_MAIN_OFFBOARD, sub: int = 0) -> None:
        """Start as if PX4 had been armed and airborne in ``main``/``sub`` for a while (a
        bridge started in flight); in OFFBOARD the setpoint stream counts as just received."""
        self.armed, self.on_ground, self._flew, self._armed_t = True, False, True, now
        self.custom_mode = self.user_mode = custom_mode(main, sub)
        if main == PX4_MAIN_OFFBOARD:
            self._last_signal_t = self._signal_since = now
        self._event(now, f"in flight: armed in {self.mode}")

    def land_complete(self, now: float) -> None:
        """The land detector's verdict in AUTO.LAND (the sim's MAVLink mode decides it):
        landed and disarmed."""
        self.on_ground = True
        if self.armed:
            self._disarm(now, "landed: disarmed")

    def _disarm(self, now: float, why: str) -> None:
        if self._armed_t is not None:
            self.battery_remaining = self._battery(now)[2] / 100.0
        self.armed = False
        self.setpoint = None
        self.failsafe = None
        self._armed_t = None
        self._landed_since = None
        self._flew = False
        self._event(now, why)

    def _signal(self, now: float) -> bool:
        return self._last_signal_t is not None and now - self._last_signal_t <= self.of_loss_t

    def _land_detector(self, now: float) -> None:
        if not self.armed:
            self.on_ground = True
            return
        airborne_evidence = (self._contact is False if self._contact is not None else
                             self._last_thrust is not None and self._last_thrust > LAND_THRUST_MAX)
        if self.on_ground and airborne_evidence:
            self.on_ground = False
            self._flew = True
            self._landed_since = None
        elif (not self.on_ground and self._contact is not False
              and self._low_thrust_since is not None
              and now - self._low_thrust_since >= LAND_DETECTOR_S):
            self.on_ground = True
            self._landed_since = now
            self._event(now, "land detector: landed")
        if self.on_ground and self._flew and self._landed_since is not None \
                and now - self._landed_since >= DISARM_LAND_S:
            self._disarm(now, "landed: auto-disarmed (COM_DISARM_LAND)")

    def _offboard_failsafe(self, now: float) -> None:
        if not self.armed:
            return
        if self.offboard and not self._signal(now):
            self.custom_mode = custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
            self.failsafe = "offboard_loss"
            self.setpoint = None
            self._low_thrust_since = None
            self._last_thrust = None
            self._event(now, "offboard lost: AUTO.LAND")
        elif (self.failsafe == "offboard_loss"
              and decode_custom_mode(self.user_mode)[0] == PX4_MAIN_OFFBOARD
              and self._signal(now) and self._signal_since is not None
              and now - self._signal_since >= self.restore_delay_s):
            self.custom_mode = self.user_mode
            self.failsafe = None
            self._event(now, "offboard regained: OFFBOARD restored")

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
            if self._last_signal_t is None or now - self._last_signal_t > self.of_loss_t:
                self._signal_since = now
            self._last_signal_t = now
            if not self.offboard:
                return
            thrust = float(msg.thrust)
            self.setpoint = (now, np.array(msg.q, dtype=float), thrust)
            self._last_thrust = thrust
            if thrust <= LAND_THRUST_MAX:
                if self._low_thrust_since is None:
                    self._low_thrust_since = now
            else:
                self._low_thrust_since = None
        elif kind == "COMMAND_LONG" and self._targets_me(msg):
            self._command(msg, now)
        elif kind == "ODOMETRY":
            self.odometry = (now, msg)
        elif kind == "TIMESYNC" and msg.tc1 != 0:
            # A reply to our request (PX4's MavlinkTimesync::handle_message, tc1 > 0).
            now_ns = int(round(now * 1e9))
            rtt = (now_ns - int(msg.ts1)) * 1e-9
            if 0.0 <= rtt <= TIMESYNC_MAX_RTT_S:
                offset = (int(msg.tc1) - (int(msg.ts1) + now_ns) / 2.0) * 1e-9
                self.timesync.append((now, rtt, offset))
            else:
                self.counts["timesync_high_rtt"] += 1

    def _ack(self, msg, result: int) -> None:
        self._send(self._mavlink.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _command(self, msg, now: float) -> None:
        if msg.command == MAV_CMD_DO_SET_MODE:
            main, sub = int(msg.param2), int(msg.param3)
            ok = not self.armed or main != PX4_MAIN_OFFBOARD or self._signal(now)
            if ok:
                self.custom_mode = self.user_mode = custom_mode(main, sub)
                self.failsafe = None
                self._event(now, f"mode {self.mode}")
            self._ack(msg, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        elif msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                ok = self.armed or (self.offboard and self._signal(now))
                if ok and not self.armed:
                    self.armed = True
                    self.on_ground = True
                    self._flew = False
                    self._armed_t = now
                    self._low_thrust_since = None
                    self._last_thrust = None
                    self._event(now, "armed")
            else:
                forced = abs(msg.param2 - FORCE_DISARM_MAGIC) < 0.5
                ok = not self.armed or forced or self.on_ground
                if ok and self.armed:
                    self._disarm(now, "disarmed (forced)" if forced else "disarmed")
            self._ack(msg, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        else:
            self._ack(msg, 3)  # MAV_RESULT_UNSUPPORTED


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
