"""The PX4 offboard link without ROS: the bridge's decisions, message fields, PX4's state.

Frames touched: setpoints come in as ``map``/FLU attitudes (the ROS side) and leave as
FRD -> NED quaternions (the PX4 side) through :mod:`mpc_landing.core.flight.frames`, the only
place conversions live. NED/FRD names carry ``_ned``/``_frd`` suffixes; the only vertical
velocity here, ``vz``, is [m/s; map, up positive].

- :class:`OffboardSession`: what the bridge sends at each 50 Hz tick, with explicit time.
  It never arms or switches mode without an arm request; requests OFFBOARD only after 1 s
  of streaming and arms only once PX4 reports OFFBOARD (the arm result is the proof that
  PX4 receives the setpoints, see docs/px4_facts.md). Setpoints are stale when the newest
  *arrived* more than ``stale_timeout_s`` ago or is older than the measured latency allows
  (:class:`input_guards.Freshness`). On stale setpoints in flight it streams its own level
  failsafe setpoint (the hover thrust learnt from the controller's setpoints, a descent
  while ``uav/twist`` is fresh) for ``failsafe_stream_s`` (never less than 0.5 s, the last
  0.5 s at most at hover), then stops, so PX4's COM_OF_LOSS_T failsafe takes over from a
  level, non-climbing setpoint rather than the last tilt. It
  disarms only after the companion's touchdown confirmation (the arm request going false
  while this session watched) AND PX4's landed state (EXTENDED_SYS_STATE ON_GROUND); a
  forced disarm only on :meth:`OffboardSession.kill`. A session that first sees PX4 armed
  and not on the ground has *joined in flight*: it never commands a mode, arm, low thrust
  or disarm until it has seen a touchdown confirmation of its own or PX4 disarmed.
  Docs: ``docs/px4_link.md``.
- :class:`Px4Status`: what the companion knows of the autopilot (armed, mode, landed state,
  who has authority, the bridge's phase and failsafe), as ``px4/state`` carries it (JSON).
- :func:`attitude_target_fields`: the SET_ATTITUDE_TARGET fields of a setpoint.
"""

from __future__ import annotations

import collections
import enum
import json
import math
from dataclasses import asdict, dataclass, fields

import numpy as np

# MAVLink constants (common.xml) from pymavlink's generated dialect (~40 ms to import; the
# MAVLink adapter and the PX4-like peer import it anyway). Re-exported under these names.
from pymavlink.dialects.v20.common import (  # noqa: F401 (re-exported)
    ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
    ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
    ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING,
    MAV_LANDED_STATE_ON_GROUND,
    MAV_LANDED_STATE_TAKEOFF,
    MAV_LANDED_STATE_UNDEFINED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MAV_TYPE_QUADROTOR,
)

from mpc_landing.core.flight import frames
from mpc_landing.core.flight.input_guards import Freshness
from mpc_landing.core.flight.schema import param, validate

#: MAV_LANDED_STATE (EXTENDED_SYS_STATE.landed_state) -> short name.
LANDED_STATE_NAMES = {MAV_LANDED_STATE_UNDEFINED: "UNDEFINED",
                      MAV_LANDED_STATE_ON_GROUND: "ON_GROUND", MAV_LANDED_STATE_IN_AIR: "IN_AIR",
                      MAV_LANDED_STATE_TAKEOFF: "TAKEOFF", MAV_LANDED_STATE_LANDING: "LANDING"}
#: type_mask of SET_ATTITUDE_TARGET: ignore the three body rates (attitude + thrust).
TYPE_MASK_ATTITUDE_THRUST = (ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                             | ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                             | ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)

# PX4-specific values (not in common.xml), kept here with their PX4 source; test_offboard_constants
# checks them against pymavlink's mavutil copies where it has them.
#: param2 of COMPONENT_ARM_DISARM that forces a disarm in flight (a motor kill): PX4
#: src/modules/commander/Commander.cpp (``param2 == 21196``), also in MAVLink's
#: MAV_CMD_COMPONENT_ARM_DISARM description.
FORCE_DISARM_MAGIC = 21196.0
# PX4 custom modes: src/modules/commander/px4_custom_mode.h (PX4_CUSTOM_MAIN_MODE_*,
# PX4_CUSTOM_SUB_MODE_AUTO_*).
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_LAND = 6
_MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
               7: "STABILIZED", 8: "RATTITUDE"}
_AUTO_SUB_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}
#: PX4 "maybe landed" needs thrust <= MPC_MANTHR_MIN + 0.01 in attitude offboard.
LAND_THRUST_MAX = 0.09
#: A disarm needs an ON_GROUND report at most this old [s] (EXTENDED_SYS_STATE comes at 5 Hz).
LANDED_REPORT_MAX_AGE_S = 1.0
#: The bridge's failsafe thrust per (m/s) of vertical speed error, relative to hover
#: [1/(m/s)], and its bounds relative to hover (never a free fall, never a climb-out).
FAILSAFE_VZ_GAIN = 0.3
FAILSAFE_THRUST_RANGE = (0.5, 1.2)
#: The failsafe's hover thrust is learnt from the controller's setpoints in flight: the
#: vertical component thrust * cos(tilt), a running mean with this weight per setpoint
#: [-] (about 2 s at 50 Hz), kept within HOVER_ESTIMATE_RANGE x ``hover_thrust`` (the
#: parameter may be another vehicle's: a 0.5 on a vehicle that hovers at 0.35 climbs).
HOVER_ESTIMATE_GAIN = 0.01
HOVER_ESTIMATE_RANGE = (0.6, 1.4)
#: The last stretch of the failsafe stream before the handover [s]: the thrust is at most
#: the hover estimate, so the setpoint PX4 then holds for COM_OF_LOSS_T never climbs.
HANDOVER_SETTLE_S = 0.5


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


def failsafe_thrust(hover_thrust: float, vz: float | None, descent_mps: float) -> float:
    """The bridge's failsafe collective thrust [0..1] with a level attitude.

    Without a vertical velocity (``vz`` None) it is ``hover_thrust``: level hover, the best
    an open loop can do. With ``vz`` [m/s; map, up positive] it holds a descent of
    ``descent_mps`` [m/s, >= 0]: hover * (1 + FAILSAFE_VZ_GAIN * (-descent - vz)), kept within
    FAILSAFE_THRUST_RANGE x hover.
    """
    if vz is None:
        return float(hover_thrust)
    k = 1.0 + FAILSAFE_VZ_GAIN * (-abs(float(descent_mps)) - float(vz))
    lo, hi = FAILSAFE_THRUST_RANGE
    return min(max(k, lo), hi) * float(hover_thrust)


# --- what the companion knows of PX4 --------------------------------------------------------


class Authority(str, enum.Enum):
    """Who flies the vehicle, as seen from the companion."""

    UNKNOWN = "unknown"      #: no HEARTBEAT from PX4 within state_timeout_s
    NONE = "none"            #: PX4 disarmed
    COMPANION = "companion"  #: PX4 armed in OFFBOARD: it flies the bridge's setpoints
    PX4 = "px4"              #: PX4 armed in another mode (its failsafe, the pilot)


@dataclass(frozen=True)
class Px4Status:
    """PX4's state and the bridge's, as ``px4/state`` publishes it (JSON, on change).

    known: a HEARTBEAT came within state_timeout_s; armed, mode (e.g. ``OFFBOARD``,
    ``AUTO.LAND``, ``UNKNOWN``); landed_state: EXTENDED_SYS_STATE's (ON_GROUND, IN_AIR,
    TAKEOFF, LANDING, UNDEFINED) or UNKNOWN; authority: an :class:`Authority` value;
    left_offboard: PX4 is armed and left OFFBOARD (failsafe, RC takeover) after this session
    saw it there, or it was armed in another mode when the session joined in flight: the
    companion's authority has ended until PX4 is back in OFFBOARD; joined_in_flight: the
    bridge started while PX4 was armed and not on the ground; phase: the bridge's phase;
    failsafe: the bridge's last-line state, "" when none (``stale_level``: streaming its
    level setpoint, ``stale_handover``: stopped, PX4's own failsafe decides,
    ``disarm_timeout``: PX4 did not disarm after the touchdown, ``kill``: forced disarm).
    """

    known: bool = False
    armed: bool = False
    mode: str = "UNKNOWN"
    landed_state: str = "UNKNOWN"
    authority: str = Authority.UNKNOWN.value
    left_offboard: bool = False
    joined_in_flight: bool = False
    phase: str = "idle"
    failsafe: str = ""

    @property
    def companion_has_authority(self) -> bool:
        """True while PX4 is armed in OFFBOARD, flying the companion's setpoints."""
        return self.authority == Authority.COMPANION.value

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Px4Status":
        """Parse ``px4/state``; ValueError naming the problem (not JSON, unknown key)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"px4/state is not JSON: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError("px4/state is not a JSON object")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"px4/state: unknown keys {unknown}")
        return cls(**data)


# --- the bridge's decisions ------------------------------------------------------------------


class Command(str, enum.Enum):
    """A COMMAND_LONG the bridge may send."""

    SET_MODE_OFFBOARD = "set_mode_offboard"
    ARM = "arm"
    DISARM = "disarm"
    KILL = "kill"


@dataclass(frozen=True)
class SessionSettings:
    """The offboard session's timing and failsafe stream (``px4_bridge`` node parameters of
    the same names); each field declared with its unit and range (:func:`schema.param`)."""

    stale_timeout_s: float = param(0.1, "s", "setpoints are streamed while the newest arrived "
                                   "at most this long ago (node clock; 0.1 s = 5 periods at 50 "
                                   "Hz) and is not older than the measured latency allows "
                                   "(input_guards.Freshness); the same for uav/twist",
                                   "[0.005, 1]")
    max_latency_s: float = param(0.25, "s", "a setpoint (or uav/twist) older than this when "
                                 "it arrived is stale although it just came (a backlog); the "
                                 "measured pipeline latency is ~30 ms (README); 0 = judge by "
                                 "the stamp alone (sim time)", "[0, 2]")
    stream_before_mode_s: float = param(1.0, "s", "streaming time before OFFBOARD is requested "
                                        "(PX4 needs a setpoint stream first)", "[0.5, 10]")
    retry_period_s: float = param(0.5, "s", "period of command retries", "[0.05, 10]")
    low_thrust: float = param(0.05, "-", "normalised thrust (0..1) commanded after the "
                              "touchdown confirmation, at most 0.09 so that PX4's land detector "
                              "sees a landing", f"[0, {LAND_THRUST_MAX}]")
    low_thrust_before_disarm_s: float = param(1.0, "s", "low thrust time before the first "
                                              "disarm command", "[0.1, 10]")
    disarm_timeout_s: float = param(5.0, "s", "PX4 not disarmed this long after the touchdown "
                                    "confirmation: stop streaming (PX4's own failsafe lands "
                                    "and disarms)", "[0.5, 60]")
    state_timeout_s: float = param(3.0, "s", "PX4 state older than this (no HEARTBEAT / "
                                   "EXTENDED_SYS_STATE) is unknown", "[1, 30]")
    hover_thrust: float = param(0.5, "-", "normalised hover thrust (0..1) the bridge's level "
                                "failsafe setpoint starts from; in flight it is learnt from "
                                "the controller's setpoints (thrust x cos tilt, ~2 s mean, "
                                "within 0.6..1.4 x this value). PX4 does not apply "
                                "MPC_THR_HOVER to attitude setpoints", "[0.05, 0.95]")
    failsafe_stream_s: float = param(2.0, "s", "stale setpoints in flight: stream the level "
                                     "failsafe setpoint this long (its last 0.5 s at most at "
                                     "hover), then stop and let PX4's offboard-loss failsafe "
                                     "act on that level setpoint; never stops at once: PX4 "
                                     "would hold the last, possibly tilted, setpoint",
                                     "[0.5, 30]")
    failsafe_descent_mps: float = param(0.3, "m/s", "descent rate the failsafe setpoint holds "
                                        "while a fresh vertical velocity is known", "[0, 2]")

    def __post_init__(self):
        validate(self)


@dataclass(frozen=True)
class Tick:
    """What to send now. send_setpoint: stream SET_ATTITUDE_TARGET with q_map_flu (4,)
    (w, x, y, z; FLU -> map) and thrust [0..1]; command: a COMMAND_LONG or None;
    phase: the session's phase (for diagnostics and ``px4/state``)."""

    send_setpoint: bool
    q_map_flu: np.ndarray | None
    thrust: float | None
    command: Command | None
    phase: str


_NOTHING = (False, None, None, None)


class OffboardSession:
    """The bridge's decision logic; every method takes the time ``t``/``now`` [s].

    ``events`` lists ``(t, text)`` of what the operator must see (joined in flight, PX4 left
    or is back in OFFBOARD, failsafe entered or left, disarm refused); the node logs them.
    """

    def __init__(self, settings: SessionSettings | None = None):
        self.settings = settings or SessionSettings()
        self._sp: tuple[float, np.ndarray, float] | None = None
        self._vz: tuple[float, float] | None = None            # (t, vz [m/s; map])
        st = self.settings
        self._sp_fresh = Freshness(st.stale_timeout_s, st.max_latency_s)   # by arrival
        self._vz_fresh = Freshness(st.stale_timeout_s, st.max_latency_s)
        self._hover = st.hover_thrust     # hover thrust learnt from the setpoints [0..1]
        self._arm_request = False
        self._kill = False
        self._stream_since: float | None = None
        self._last_sent_t: float | None = None
        self._px4: tuple[float, bool, int] | None = None  # (t, armed, custom_mode)
        self._landed: tuple[float, int] | None = None     # (t, MAV_LANDED_STATE)
        self._battery: tuple[float, float, float, float] | None = None  # t, V, A, 0..1
        self._last_cmd: dict[Command, float] = {}
        self._last_arm_cmd: Command | None = None
        self._contact_made = False        # PX4's state was known once: joined decided
        self.joined_in_flight = False
        self._was_offboard = False        # PX4 seen armed in OFFBOARD in this flight
        self._armed_seen = False          # PX4 seen armed under the current arm request
        self._left_offboard = False
        self._disarm_since: float | None = None
        self._disarm_yaw = 0.0
        self._failsafe = ""
        self._phase = "idle"
        self.counts: collections.Counter = collections.Counter()
        self.events: list[tuple[float, str]] = []

    # --- inputs --------------------------------------------------------------------------

    def setpoint(self, t: float, q_map_flu, thrust: float, now: float | None = None) -> None:
        """A paired setpoint stamped ``t`` [s] arriving at ``now`` [s] (None: at ``t``);
        ValueError (counted) if not finite."""
        q = np.asarray(q_map_flu, dtype=float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or not math.isfinite(float(thrust)):
            self.counts["rejected_setpoint"] += 1
            raise ValueError("setpoint is not a finite (4,) quaternion and thrust")
        if self._sp is not None and t < self._sp[0]:
            self.counts["rejected_setpoint"] += 1
            raise ValueError("setpoint stamp went backwards")
        self._sp = (float(t), frames.quat_normalize(q), float(thrust))
        arrival = float(t) if now is None else float(now)
        self._sp_fresh.arrived(float(t), arrival)
        self._learn_hover(arrival, self._sp[1], float(thrust))

    def _learn_hover(self, now: float, q, thrust: float) -> None:
        """The hover thrust from a setpoint flown in OFFBOARD in the air: thrust x cos(tilt)
        (body z's vertical component), a running mean within HOVER_ESTIMATE_RANGE."""
        if not (self.px4_armed(now) and self.px4_offboard(now)) or self.px4_landed(now):
            return
        w, x, y, z = q
        vertical = float(thrust) * (1.0 - 2.0 * (x * x + y * y))
        lo, hi = HOVER_ESTIMATE_RANGE
        h = self._hover + HOVER_ESTIMATE_GAIN * (vertical - self._hover)
        self._hover = min(max(h, lo * self.settings.hover_thrust), hi * self.settings.hover_thrust)

    @property
    def hover_estimate(self) -> float:
        """The hover thrust the failsafe setpoint uses [0..1] (learnt, or the parameter)."""
        return self._hover

    def vertical_velocity(self, t: float, vz: float, now: float | None = None) -> None:
        """The UAV's vertical velocity ``vz`` [m/s; map, up positive] measured at ``t`` [s]
        (``uav/twist``), arriving at ``now`` [s] (None: at ``t``): lets the failsafe setpoint
        hold a descent rate. Non-finite: ignored and counted."""
        if not math.isfinite(float(vz)) or not math.isfinite(float(t)):
            self.counts["rejected_velocity"] += 1
            return
        self._vz = (float(t), float(vz))
        self._vz_fresh.arrived(float(t), float(t) if now is None else float(now))

    def arm_request(self, t: float, armed: bool) -> None:
        """``guidance/arm``: True asks for OFFBOARD + armed. A change from True to False
        seen by this session is the companion's touchdown confirmation; a False the session
        never saw True before (e.g. latched by a restarted guidance) is not."""
        armed = bool(armed)
        if armed and not self._arm_request:
            self._disarm_since = None
            self._armed_seen = False
            if self.px4_disarmed(t):
                self._left_offboard = False
                self._was_offboard = False
                self._failsafe = ""
                if self._kill:
                    self._kill = False
        if not armed and self._arm_request and self._disarm_since is None:
            self._disarm_since = float(t)
            self.counts["touchdown_confirmations"] += 1
            if self._sp is not None:
                self._disarm_yaw = frames.yaw_from_quat(self._sp[1])
        self._arm_request = armed

    def kill(self, t: float) -> None:
        """Explicit motor kill: forced disarm (param2 21196) until PX4 reports disarmed."""
        self._kill = True
        self.counts["kill_requests"] += 1
        self._event(t, "kill requested: forced disarm until PX4 reports disarmed")

    def px4_heartbeat(self, t: float, base_mode: int, custom: int) -> None:
        """PX4's HEARTBEAT: armed from base_mode, the mode from custom_mode."""
        armed = bool(int(base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)
        self._px4 = (float(t), armed, int(custom))

    def px4_landed_state(self, t: float, landed_state: int) -> None:
        """EXTENDED_SYS_STATE.landed_state (MAV_LANDED_STATE) at ``t`` [s]."""
        self._landed = (float(t), int(landed_state))

    def px4_battery(self, t: float, voltage_v: float, current_a: float,
                    remaining: float) -> None:
        """SYS_STATUS / BATTERY_STATUS: voltage [V], current [A], remaining [0..1]; NaN where
        PX4 does not know."""
        self._battery = (float(t), float(voltage_v), float(current_a), float(remaining))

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

    def px4_landed_state_name(self, now: float) -> str:
        if self._landed is None or now - self._landed[0] > self.settings.state_timeout_s:
            return "UNKNOWN"
        return LANDED_STATE_NAMES.get(self._landed[1], f"STATE{self._landed[1]}")

    def px4_landed(self, now: float) -> bool:
        """PX4's land detector says ON_GROUND, reported within LANDED_REPORT_MAX_AGE_S."""
        return (self._landed is not None and self._landed[1] == MAV_LANDED_STATE_ON_GROUND
                and 0.0 <= now - self._landed[0] <= LANDED_REPORT_MAX_AGE_S)

    @property
    def last_battery(self) -> tuple[float, float, float, float] | None:
        """The last battery report: (t [s], voltage [V], current [A], remaining [0..1])."""
        return self._battery

    def battery(self, now: float) -> tuple[float, float, float] | None:
        """(voltage [V], current [A], remaining [0..1]) if fresh, else None."""
        if self._battery is None or now - self._battery[0] > self.settings.state_timeout_s:
            return None
        return self._battery[1:]

    def authority(self, now: float) -> Authority:
        if not self.px4_known(now):
            return Authority.UNKNOWN
        if not self.px4_armed(now):
            return Authority.NONE
        return Authority.COMPANION if self.px4_offboard(now) else Authority.PX4

    def fresh(self, now: float) -> bool:
        """The newest setpoint arrived within stale_timeout_s and is not older than the
        measured latency allows (:class:`input_guards.Freshness`)."""
        return self._sp is not None and self._sp_fresh.fresh(now)

    def setpoint_age(self, now: float) -> float:
        """Effective age of the newest setpoint [s] (inf before the first)."""
        return self._sp_fresh.age(now)

    @property
    def setpoint_latency_s(self) -> float | None:
        """The running stamp-to-arrival latency of the setpoints [s] (None before one)."""
        return self._sp_fresh.latency_s

    def _fresh_vz(self, now: float) -> float | None:
        if self._vz is None or not self._vz_fresh.fresh(now):
            return None
        return self._vz[1]

    def status(self, now: float) -> Px4Status:
        """The snapshot ``px4/state`` carries (phase = that of the last tick)."""
        return Px4Status(known=self.px4_known(now), armed=self.px4_armed(now),
                         mode=self.px4_mode(now), landed_state=self.px4_landed_state_name(now),
                         authority=self.authority(now).value,
                         left_offboard=self._left_offboard and self.px4_armed(now),
                         joined_in_flight=self.joined_in_flight, phase=self._phase,
                         failsafe=self._failsafe)

    def _event(self, t: float, text: str) -> None:
        self.events.append((float(t), text))

    def _due(self, cmd: Command, now: float) -> bool:
        last = self._last_cmd.get(cmd)
        if last is None or now - last >= self.settings.retry_period_s:
            self._last_cmd[cmd] = now
            if cmd is not Command.SET_MODE_OFFBOARD:
                self._last_arm_cmd = cmd
            self.counts[f"sent.{cmd.value}"] += 1
            return True
        return False

    def _track_px4(self, now: float) -> None:
        """Joined-in-flight, left-OFFBOARD and back-in-OFFBOARD, from PX4's state."""
        if not self.px4_known(now):
            return
        armed, offboard = self.px4_armed(now), self.px4_offboard(now)
        if not self._contact_made:
            self._contact_made = True
            if armed and not self.px4_landed(now):
                self.joined_in_flight = True
                self._left_offboard = not offboard
                self._was_offboard = offboard
                self.counts["joined_in_flight"] += 1
                self._event(now, f"joined in flight: PX4 armed in {self.px4_mode(now)}, "
                                 f"landed state {self.px4_landed_state_name(now)}; no mode, "
                                 "arm or disarm command until a touchdown of its own")
        if not armed:
            if self.joined_in_flight:
                self.joined_in_flight = False
                self._event(now, "PX4 disarmed: the joined-in-flight state ends")
            return
        if offboard:
            if self._left_offboard:
                self._left_offboard = False
                self.counts["offboard_restored"] += 1
                self._event(now, "PX4 back in OFFBOARD: the companion has authority again")
            self._was_offboard = True
        elif self._was_offboard and not self._left_offboard:
            self._left_offboard = True
            self.counts["px4_left_offboard"] += 1
            self._event(now, f"PX4 left OFFBOARD for {self.px4_mode(now)}: the companion's "
                             "authority has ended")

    def _set_failsafe(self, now: float, state: str) -> None:
        if state != self._failsafe:
            if state:
                self.counts[f"failsafe.{state}"] += 1
                self._event(now, f"failsafe: {state}")
            else:
                self._event(now, f"failsafe {self._failsafe} cleared")
            self._failsafe = state

    # --- the tick ------------------------------------------------------------------------

    def tick(self, now: float) -> Tick:
        """Decide what to send at ``now`` [s]."""
        self._track_px4(now)
        tick = self._decide(now)
        self._phase = tick.phase
        return tick

    def _decide(self, now: float) -> Tick:
        if self._kill:
            self._set_failsafe(now, "kill")
            if self.px4_disarmed(now):
                return Tick(*_NOTHING, "killed")
            return Tick(False, None, None, Command.KILL if self._due(Command.KILL, now) else None,
                        "kill")
        if self._arm_request:
            return self._tick_armed(now)
        if self._disarm_since is not None:
            return self._tick_disarming(now)
        self._stream_since = None
        if self.joined_in_flight:
            return Tick(*_NOTHING, "joined_in_flight")
        return Tick(*_NOTHING, "idle")

    def _note_sent(self, now: float) -> None:
        if (self._stream_since is None or self._last_sent_t is None
                or now - self._last_sent_t > self.settings.stale_timeout_s):
            self._stream_since = now
        self._last_sent_t = now
        self.counts["setpoints_sent"] += 1

    def _tick_disarming(self, now: float) -> Tick:
        """After the touchdown confirmation: level at low thrust while PX4 flies OFFBOARD,
        a normal disarm only once PX4 reports ON_GROUND."""
        s = self.settings
        if self.px4_disarmed(now):
            self._disarm_since = None
            self._stream_since = None
            if self._failsafe == "disarm_timeout":
                self._set_failsafe(now, "")
            return Tick(*_NOTHING, "idle")
        elapsed = now - self._disarm_since
        if elapsed > s.disarm_timeout_s:
            self.counts["disarm_timeout"] += 1
            self._disarm_since = None
            self._stream_since = None
            self._set_failsafe(now, "disarm_timeout")
            self._event(now, f"PX4 not disarmed {s.disarm_timeout_s:g} s after the touchdown "
                             f"(landed state {self.px4_landed_state_name(now)}): streaming "
                             "stopped, PX4's own failsafe lands and disarms")
            return Tick(*_NOTHING, "disarm_timeout")
        if self.px4_armed(now) and not self.px4_offboard(now):
            # PX4 flies on its own (failsafe, pilot): a stream would only bring OFFBOARD back.
            return Tick(*_NOTHING, "touchdown_px4_has_authority")
        q = frames.quat_from_euler(0.0, 0.0, self._disarm_yaw)
        cmd, phase = None, "waiting_for_px4_landed"
        if elapsed >= s.low_thrust_before_disarm_s and self.px4_known(now) and self.px4_landed(now):
            phase = "disarming"
            cmd = Command.DISARM if self._due(Command.DISARM, now) else None
        self._note_sent(now)
        return Tick(True, q, s.low_thrust, cmd, phase)

    def _tick_armed(self, now: float) -> Tick:
        s = self.settings
        if not self.fresh(now):
            return self._tick_stale(now)
        if self._failsafe.startswith("stale"):
            self._set_failsafe(now, "")
        self._note_sent(now)
        _, q, thrust = self._sp
        cmd = None
        phase = "streaming"
        if self.px4_known(now):
            if self._left_offboard:
                phase = "px4_left_offboard"
            elif self.joined_in_flight:
                phase = "joined_in_flight"   # never a mode or arm command: PX4 flies already
            elif not self.px4_offboard(now):
                if now - self._stream_since >= s.stream_before_mode_s:
                    phase = "requesting_offboard"
                    if self._due(Command.SET_MODE_OFFBOARD, now):
                        cmd = Command.SET_MODE_OFFBOARD
            elif not self.px4_armed(now):
                if self._armed_seen:
                    return self._disarmed_by_px4(now)
                phase = "arming"
                if self._due(Command.ARM, now):
                    cmd = Command.ARM
            else:
                phase = "offboard_armed"
        if self.px4_known(now) and self.px4_armed(now):
            self._armed_seen = True
        return Tick(True, q, thrust, cmd, phase)

    def _disarmed_by_px4(self, now: float) -> Tick:
        """PX4 disarmed on its own (its land detector, a failsafe landing, a pilot) while
        the arm request that armed it still stands: the request is over. Nothing is sent,
        and nothing re-arms PX4 until a new request (guidance/arm False, then True): a
        latched True of a dead or old guidance is not a new start."""
        if self._failsafe != "disarmed_by_px4":
            self.counts["disarmed_by_px4"] += 1
            self._set_failsafe(now, "disarmed_by_px4")
            self._event(now, "PX4 disarmed while armed by this companion: no re-arm until "
                             "a new arm request")
        self._stream_since = None
        return Tick(*_NOTHING, "disarmed_by_px4")

    def _tick_stale(self, now: float) -> Tick:
        """The stale chain: in flight, a level failsafe setpoint for failsafe_stream_s, then
        nothing (PX4's COM_OF_LOSS_T failsafe); before flight, nothing."""
        s = self.settings
        self.counts["stale_ticks"] += 1
        flying = self._px4 is not None and self._px4[1]     # last known: armed
        if self._sp is None or not flying:
            self._stream_since = None
            return Tick(*_NOTHING, "stale")
        if self.px4_known(now) and not self.px4_offboard(now):
            # PX4 flies on its own already: a stream would bring OFFBOARD back to a
            # companion without setpoints.
            self._stream_since = None
            self._set_failsafe(now, "stale_handover")
            return Tick(*_NOTHING, "stale_px4_has_authority")
        age = self._sp_fresh.age(now)
        end = s.stale_timeout_s + s.failsafe_stream_s
        if age <= end:
            self._set_failsafe(now, "stale_level")
            self.counts["failsafe_setpoints"] += 1
            q = frames.quat_from_euler(0.0, 0.0, frames.yaw_from_quat(self._sp[1]))
            thrust = failsafe_thrust(self._hover, self._fresh_vz(now), s.failsafe_descent_mps)
            if age > end - HANDOVER_SETTLE_S:
                # PX4 holds the last setpoint for COM_OF_LOSS_T after the handover: level,
                # and never a climb.
                thrust = min(thrust, self._hover)
            self._note_sent(now)
            return Tick(True, q, thrust, None, "failsafe_level")
        self._stream_since = None
        self._set_failsafe(now, "stale_handover")
        return Tick(*_NOTHING, "failsafe_handover")


# --- MAVLink 2 signing (pymavlink's MAVLink object, configured as mavfile.setup_signing does) --

#: Length of a MAVLink 2 signing key [bytes].
SIGNING_KEY_BYTES = 32
#: The signing timestamp counts 10 us units since 2015-01-01 00:00 UTC.
_SIGNING_EPOCH_S = 1420070400


def load_signing_key(path: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from ``path``: the raw 32 bytes, or 64 hex digits
    (surrounding whitespace allowed). ValueError naming the file and the problem."""
    try:
        data = open(path, "rb").read()
    except OSError as exc:
        raise ValueError(f"signing key file '{path}': {exc.strerror or exc}") from None
    if len(data) == SIGNING_KEY_BYTES:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != SIGNING_KEY_BYTES:
            raise ValueError(f"signing key file '{path}': expected {SIGNING_KEY_BYTES} raw bytes "
                             f"or {2 * SIGNING_KEY_BYTES} hex digits, got {len(data)} bytes")
    if key == bytes(SIGNING_KEY_BYTES):
        raise ValueError(f"signing key file '{path}': an all-zero key disables signing")
    return key


def configure_signing(mav, key: bytes, link_id: int, unix_time_s: float, on_unsigned=None) -> None:
    """Turn MAVLink 2 signing on for a pymavlink ``MAVLink`` object ``mav``: sign every
    outgoing MAVLink 2 frame with ``key`` and accept only correctly signed incoming frames.

    The same fields ``mavutil.mavfile.setup_signing`` sets; ``unix_time_s`` seeds the
    signing timestamp (explicit time), ``on_unsigned(msg_id)`` is called for every refused
    unsigned or badly signed frame (pymavlink's allow_unsigned callback, always False here).
    """
    def refuse(_mav, msg_id: int) -> bool:
        if on_unsigned is not None:
            on_unsigned(int(msg_id))
        return False

    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = int(link_id) & 0xFF
    mav.signing.timestamp = int(max(unix_time_s - _SIGNING_EPOCH_S, 0.0) * 100_000)
    mav.signing.allow_unsigned_callback = refuse
