"""The PX4 offboard link without ROS: the bridge's decisions, message fields, a PX4-like peer.

Frames touched: setpoints come in as ``map``/FLU attitudes (the ROS side) and leave as
FRD -> NED quaternions (the PX4 side) through :mod:`mpc_landing.core.flight.frames`, the only
place conversions live. NED/FRD names carry ``_ned``/``_frd`` suffixes.

- :class:`OffboardSession`: what the bridge sends at each 50 Hz tick, with explicit time.
  It never arms or switches mode without an arm request, streams only fresh setpoints (so
  PX4's COM_OF_LOSS_T failsafe takes over when the inputs stop), requests OFFBOARD only
  after 1 s of streaming and arms only once PX4 reports OFFBOARD (the arm result is the
  proof that PX4 receives the setpoints, see /work/shared/PX4.md).
- :func:`attitude_target_fields`: the SET_ATTITUDE_TARGET fields of a setpoint.
- :class:`Px4Peer`: a minimal PX4-like MAVLink endpoint on UDP for tests and the sim's
  MAVLink mode, stepped with ``poll(now)``.
"""

from __future__ import annotations

import collections
import enum
import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.schema import param, validate

# MAVLink constants (common.xml), as numbers so this module needs no dialect at import.
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
#: param2 of COMPONENT_ARM_DISARM that forces a disarm in flight (a motor kill).
FORCE_DISARM_MAGIC = 21196.0
#: type_mask of SET_ATTITUDE_TARGET: ignore the three body rates (attitude + thrust).
TYPE_MASK_ATTITUDE_THRUST = 7

# PX4 custom modes (src/modules/commander/px4_custom_mode.h).
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_LAND = 6
_MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
               7: "STABILIZED", 8: "RATTITUDE"}
_AUTO_SUB_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
#: PX4 "maybe landed" needs thrust <= MPC_MANTHR_MIN + 0.01 in attitude offboard.
LAND_THRUST_MAX = 0.09


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT custom_mode of a PX4 main/sub mode: ``main << 16 | sub << 24``."""
    return (int(main) << 16) | (int(sub) << 24)


def decode_custom_mode(custom: int) -> tuple[int, int]:
    """(main, sub) of a PX4 HEARTBEAT custom_mode."""
    return (int(custom) >> 16) & 0xFF, (int(custom) >> 24) & 0xFF


def mode_name(custom: int) -> str:
    """Human name of a PX4 custom_mode, e.g. ``OFFBOARD`` or ``AUTO.LAND``."""
    main, sub = decode_custom_mode(custom)
    name = _MAIN_NAMES.get(main, f"MAIN{main}")
    if main == PX4_MAIN_AUTO:
        name += "." + _AUTO_SUB_NAMES.get(sub, f"SUB{sub}")
    return name


def attitude_target_fields(q_map_flu, thrust: float) -> tuple[list[float], float, int]:
    """SET_ATTITUDE_TARGET fields of a ROS setpoint.

    q_map_flu: (4,) (w, x, y, z) attitude FLU -> map; thrust: normalised 0..1 [-].
    Returns (q_ned_frd as a (w, x, y, z) list, thrust clamped to 0..1, type_mask = 7).
    ValueError on a non-finite quaternion or thrust.
    """
    if not math.isfinite(float(thrust)):
        raise ValueError(f"thrust {thrust} is not finite")
    q_ned_frd = frames.quat_map_flu_to_ned_frd(frames.quat_normalize(q_map_flu))
    return ([float(v) for v in q_ned_frd], min(max(float(thrust), 0.0), 1.0),
            TYPE_MASK_ATTITUDE_THRUST)


# --- the bridge's decisions ------------------------------------------------------------------


class Command(str, enum.Enum):
    """A COMMAND_LONG the bridge may send."""

    SET_MODE_OFFBOARD = "set_mode_offboard"
    ARM = "arm"
    DISARM = "disarm"
    KILL = "kill"


@dataclass(frozen=True)
class SessionSettings:
    """The offboard session's timing (``px4_bridge`` node parameters of the same names);
    each field declared with its unit and range (:func:`schema.param`)."""

    stale_timeout_s: float = param(0.1, "s", "max setpoint age that is still streamed",
                                   "[0.005, 1]")
    stream_before_mode_s: float = param(1.0, "s", "streaming time before OFFBOARD is requested "
                                        "(PX4 needs a setpoint stream first)", "[0.5, 10]")
    retry_period_s: float = param(0.5, "s", "period of command retries", "[0.05, 10]")
    low_thrust: float = param(0.05, "-", "normalised thrust (0..1) commanded before a normal "
                              "disarm, at most 0.09 so that PX4's land detector sees a landing",
                              f"[0, {LAND_THRUST_MAX}]")
    low_thrust_before_disarm_s: float = param(1.0, "s", "low thrust time before the first "
                                              "disarm command", "[0.1, 10]")
    disarm_timeout_s: float = param(5.0, "s", "give up the low-thrust disarm after this long "
                                    "and stop streaming", "[0.5, 60]")
    state_timeout_s: float = param(3.0, "s", "PX4 state older than this (no HEARTBEAT) is "
                                   "unknown", "[1, 30]")

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class Tick:
    """What to send now. send_setpoint: stream SET_ATTITUDE_TARGET with q_map_flu (4,)
    (w, x, y, z; FLU -> map) and thrust [0..1]; command: a COMMAND_LONG or None;
    phase: the session's phase (for diagnostics)."""

    send_setpoint: bool
    q_map_flu: np.ndarray | None
    thrust: float | None
    command: Command | None
    phase: str


class OffboardSession:
    """The bridge's decision logic; every method takes the time ``t``/``now`` [s]."""

    def __init__(self, settings: SessionSettings | None = None):
        self.settings = settings or SessionSettings()
        self._sp: tuple[float, np.ndarray, float] | None = None
        self._arm_request = False
        self._kill = False
        self._stream_since: float | None = None
        self._last_sent_t: float | None = None
        self._px4: tuple[float, bool, int] | None = None  # (t, armed, custom_mode)
        self._last_cmd: dict[Command, float] = {}
        self._last_arm_cmd: Command | None = None
        self._left_offboard = False
        self._was_offboard = False
        self._disarm_since: float | None = None
        self._disarm_yaw = 0.0
        self.counts: collections.Counter = collections.Counter()

    # --- inputs --------------------------------------------------------------------------

    def setpoint(self, t: float, q_map_flu, thrust: float) -> None:
        """A paired setpoint stamped ``t`` [s]; ValueError (counted) if not finite."""
        q = np.asarray(q_map_flu, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not math.isfinite(float(thrust)):
            self.counts["rejected_setpoint"] += 1
            raise ValueError("setpoint is not a finite (4,) quaternion and thrust")
        if self._sp is not None and t < self._sp[0]:
            self.counts["rejected_setpoint"] += 1
            raise ValueError("setpoint stamp went backwards")
        self._sp = (float(t), frames.quat_normalize(q), float(thrust))

    def arm_request(self, t: float, armed: bool) -> None:
        """``guidance/arm``: True asks for OFFBOARD + armed, False for a landed disarm."""
        armed = bool(armed)
        if armed and not self._arm_request:
            self._left_offboard = False
            self._was_offboard = False
            self._disarm_since = None
            if self._kill and self.px4_disarmed(t):
                self._kill = False
        if not armed and self._arm_request and self._disarm_since is None:
            self._disarm_since = float(t)
            if self._sp is not None:
                self._disarm_yaw = frames.yaw_from_quat(self._sp[1])
        self._arm_request = armed

    def kill(self, t: float) -> None:
        """Explicit motor kill: forced disarm (param2 21196) until PX4 reports disarmed."""
        self._kill = True
        self.counts["kill_requests"] += 1

    def px4_heartbeat(self, t: float, base_mode: int, custom: int) -> None:
        """PX4's HEARTBEAT: armed from base_mode, the mode from custom_mode."""
        armed = bool(int(base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)
        self._px4 = (float(t), armed, int(custom))

    def command_ack(self, t: float, command: int, result: int) -> None:
        """COMMAND_ACK from PX4: counted per command and result.

        An accepted arm/disarm updates the armed flag at once (the HEARTBEAT comes only at
        1 Hz): the arm result is the proof, and a disarm request right after arming must
        not find the session still believing PX4 disarmed.
        """
        self.counts[f"ack.{int(command)}.{'accepted' if result == MAV_RESULT_ACCEPTED else result}"] += 1
        if (int(command) == MAV_CMD_COMPONENT_ARM_DISARM and result == MAV_RESULT_ACCEPTED
                and self._px4 is not None and self._last_arm_cmd is not None):
            self._px4 = (self._px4[0], self._last_arm_cmd is Command.ARM, self._px4[2])

    # --- state ---------------------------------------------------------------------------

    def px4_known(self, now: float) -> bool:
        return self._px4 is not None and now - self._px4[0] <= self.settings.state_timeout_s

    def px4_armed(self, now: float) -> bool:
        return self.px4_known(now) and self._px4[1]

    def px4_disarmed(self, now: float) -> bool:
        return self.px4_known(now) and not self._px4[1]

    def px4_offboard(self, now: float) -> bool:
        return self.px4_known(now) and decode_custom_mode(self._px4[2])[0] == PX4_MAIN_OFFBOARD

    def px4_mode(self, now: float) -> str:
        return mode_name(self._px4[2]) if self.px4_known(now) else "UNKNOWN"

    def fresh(self, now: float) -> bool:
        return self._sp is not None and 0.0 <= now - self._sp[0] <= self.settings.stale_timeout_s

    def _due(self, cmd: Command, now: float) -> bool:
        last = self._last_cmd.get(cmd)
        if last is None or now - last >= self.settings.retry_period_s:
            self._last_cmd[cmd] = now
            if cmd is not Command.SET_MODE_OFFBOARD:
                self._last_arm_cmd = cmd
            self.counts[f"sent.{cmd.value}"] += 1
            return True
        return False

    # --- the tick ------------------------------------------------------------------------

    def tick(self, now: float) -> Tick:
        """Decide what to send at ``now`` [s]."""
        s = self.settings
        if self._kill:
            if self.px4_disarmed(now):
                return Tick(False, None, None, None, "killed")
            return Tick(False, None, None, Command.KILL if self._due(Command.KILL, now) else None,
                        "kill")
        if self._arm_request:
            return self._tick_armed(now)
        if self._disarm_since is not None and not self.px4_disarmed(now):
            elapsed = now - self._disarm_since
            if elapsed > s.disarm_timeout_s:
                self.counts["disarm_timeout"] += 1
                self._disarm_since = None
                return Tick(False, None, None, None, "disarm_timeout")
            q = frames.quat_from_euler(0.0, 0.0, self._disarm_yaw)
            cmd = None
            if elapsed >= s.low_thrust_before_disarm_s and self.px4_known(now):
                cmd = Command.DISARM if self._due(Command.DISARM, now) else None
            self._note_sent(now)
            return Tick(True, q, s.low_thrust, cmd, "disarming")
        self._disarm_since = None
        self._stream_since = None
        return Tick(False, None, None, None, "idle")

    def _note_sent(self, now: float) -> None:
        if (self._stream_since is None or self._last_sent_t is None
                or now - self._last_sent_t > self.settings.stale_timeout_s):
            self._stream_since = now
        self._last_sent_t = now
        self.counts["setpoints_sent"] += 1

    def _tick_armed(self, now: float) -> Tick:
        s = self.settings
        if not self.fresh(now):
            self._stream_since = None
            self.counts["stale_ticks"] += 1
            return Tick(False, None, None, None, "stale")
        self._note_sent(now)
        _, q, thrust = self._sp
        cmd = None
        offboard = self.px4_offboard(now)
        if offboard:
            self._was_offboard = True
        elif self._was_offboard and self.px4_known(now):
            # PX4 left OFFBOARD on its own (failsafe, pilot): do not fight it.
            self._left_offboard = True
        phase = "streaming"
        if self.px4_known(now) and not self._left_offboard:
            if not offboard:
                if now - self._stream_since >= s.stream_before_mode_s:
                    phase = "requesting_offboard"
                    if self._due(Command.SET_MODE_OFFBOARD, now):
                        cmd = Command.SET_MODE_OFFBOARD
            elif not self.px4_armed(now):
                phase = "arming"
                if self._due(Command.ARM, now):
                    cmd = Command.ARM
            else:
                phase = "offboard_armed"
        elif self._left_offboard:
            phase = "px4_left_offboard"
        return Tick(True, q, thrust, cmd, phase)


# --- a minimal PX4 on the wire ----------------------------------------------------------------


# --- what PX4 flies on its own (the sim's MAVLink mode) --------------------------------------


