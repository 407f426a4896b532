"""Guidance state machine of the paper's §IV, with PX4-precland-style safety knobs.

Frames touched: ``map`` only. Inputs are the UAV pose/twist [m, m/s; map] and the target
estimate (pad centre, top surface) [m, m/s, m/s^2; map]; the output reference r(k) =
[x_r, y_r, z_r, vx_r, vy_r, vz_r] is in ``map`` [m, m/s], with an acceleration
feed-forward [m/s^2; map] and ``yaw = None`` (hold the current heading).

Modes (``types.Mode``) and their switching conditions:

- IDLE: disarmed, reference = current pose, until :meth:`Guidance.start`.
- TAKEOFF (paper §IV-1): climb at ``vz_track`` to ``z_track`` over the take-off point
  (x(0), y(0)); -> PATROL once within ``takeoff_tolerance`` for ``takeoff_hold``. When the
  autopilot's state is known the climb starts only once it reports armed *and* OFFBOARD
  (until then the reference stays on the vehicle; ``takeoff_timeout`` -> ABORT, named).
  Without an autopilot report (the simulated topic link) the climb starts once the
  controller streams setpoints (a fresh thrust); ``takeoff_timeout`` bounds that wait and,
  from the climb's start, the climb.
- PATROL (paper §IV-2): Archimedean spiral in the XY plane whose radius grows to
  ``patrol_radius_max`` and shrinks back (variable amplitude), with the angular speed
  reduced so the reference speed stays under ``patrol_speed_max`` (variable frequency);
  the reference velocity is the spiral's analytic derivative. With ``patrol_pitch_auto``
  the turns are a camera footprint apart (:func:`footprint_radius` at ``z_track``, less
  ``patrol_overlap``); the extent (fence, ``patrol_radius_max``) is the arena's (in
  simulation the scenario's, :func:`mission.guidance_params`). After a target loss it
  first searches around the platform's *predicted* position for ``search_timeout``
  (PX4 PLD_BTOUT), the search region widening with the prediction's age
  (``search_widen_speed``) and kept inside the fence, then restarts the spiral there.
  -> TRACKING on detection.
- TRACKING (paper §IV-3): reference = estimated platform position/velocity/acceleration
  at ``z_track``; a loss is flown on the prediction while the target is at most
  ``lost_timeout`` old, then -> PATROL (the paper's rule: a search, counted); centred within
  ``hacc_rad`` for ``track_settle_time`` -> LANDING. Tracked without a gap for
  ``search_reset_time``, the search count restarts (PLD_MAX_SRCH counts the attempts of
  one loss episode). In TRACKING and LANDING the reference carries a tilt bound
  (``view_tilt_bound``, :meth:`Guidance._view_tilt`) that keeps the pad inside a body
  camera's cone.
- LANDING (paper §IV-4): descend in the platform frame only while the landing gate is
  open: platform speed under ``vx_max``/``vy_max`` (the paper's x_rdb_max, y_rdb_max),
  horizontal error within ``hacc_rad`` (PLD_HACC_RAD), and, beyond the paper, the
  relative horizontal velocity and the error predicted ``gate_horizon`` ahead both small;
  otherwise hold the current height (the paper's "wait"), high enough that the footprint
  covers the error; while the platform is too fast (``platform_speed_max``, now or
  ``gate_horizon`` ahead) for ``gate_climb_after``, or out of view, climb back to
  ``z_track`` above it and wait there: the gate closes the descent, it never ends the
  mission. Below ``flare_height`` the descent slows to ``flare_speed``. Lost target: flown
  on the prediction (descent paused) up to ``lost_timeout``, then -> PATROL; below
  ``final_approach_height`` (PLD_FAPPR_ALT) the descent continues on the predicted
  platform for up to ``final_approach_timeout``. Touchdown is decided by the land detector
  (:mod:`land_detector`) in the platform frame: height above the pad top minus gear
  height, relative vertical and horizontal speed, for ``touchdown_ticks`` (ground
  contact; the height command then steps to the push depth), then the commanded thrust
  at or below ``land_thrust_max`` for ``maybe_landed_time`` (maybe landed) and
  ``landed_time`` more (landed) -> motors off -> LANDED.
- ABORT (safe end): after ``max_searches`` losses (PLD_MAX_SRCH), a patrol or take-off
  timeout, or the geofence (see below): hold position for ``abort_hold_time``, descend
  slowly in place, motors off on the land detector's confirmation on the floor or the
  pad (mode stays ABORT, disarmed).
- FAILSAFE_HOLD: the same hold and descent in place, after a loss of information with
  the position trusted: the UAV state trusted again after a loss, a start while the
  vehicle is airborne (:meth:`Guidance.join_in_flight`), the autopilot leaving OFFBOARD.
  Never back to TRACKING or LANDING; the autopilot back in OFFBOARD (PX4's failsafe
  framework restores it) is recognised (``events``): the hold moves to where the vehicle
  is and the landing in place starts from there.
- FAILSAFE_DESCEND: the UAV state is stale (``pose_timeout``), or the controller says it
  is not trusted (``trust``: frozen, implausible, jumped), or the measured gear height is
  ``implausible_depth`` below the floor or the pad: the controller flies level and
  descends on its own; the reference holds the last trusted position. Motors off only
  when the velocity is trusted (trust VELOCITY_ONLY) and the unknown-surface detector
  confirms (standstill under ``unknown_surface_speed`` at a thrust at or below
  ``unknown_surface_thrust_max`` for ``unknown_surface_time``). Trust back for
  ``failsafe_recover_time`` (doubled at each further loss of the flight: hysteresis; the
  reference meanwhile holds the last trusted position) -> FAILSAFE_HOLD, unless the
  position was lost (then FAILSAFE_DESCEND to the ground).

No single signal switches the motors off: the land detector needs the height *and* the
relative velocity *and* a low commanded thrust held through its stages; without a height
(unknown surface) a standstill at a thrust that cannot hold the vehicle in the air, held
for a second. The autopilot's own disarm (its landing, a kill) ends the mission too.

Geofence: in TAKEOFF to LANDING, ABORT when the UAV is outside the box by more than
``geofence_breach_margin`` or when its stopping point (reaction ``geofence_reaction_time``
then ``geofence_brake_accel``) is; the reference velocity towards a face is bounded to
what stops inside that margin.

Every switch is hysteretic: detection needs ``acquire_ticks`` consecutive detected ticks,
a loss ``lost_ticks`` consecutive undetected ones, and a mode must be held ``min_dwell``
before a non-safety switch. All references are clipped to the geofence box. Time comes
only from the ``t`` arguments; ``dt`` is the difference of consecutive update times.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mpc_landing.core.flight.estimator import extrapolate
from mpc_landing.core.flight.filters import FirstOrderLowPass
from mpc_landing.core.flight.guidance_config import MAX_STEP, GuidanceConfig
from mpc_landing.core.flight.input_guards import Freshness
from mpc_landing.core.flight.land_detector import (
    LandDetector,
    LandStage,
    surface_contact,
    unknown_surface_contact,
)
from mpc_landing.core.flight.patrol import Spiral
from mpc_landing.core.flight.types import (
    FLYING_MODES,
    LIFTOFF_M,
    SAFE_END_MODES,
    AutopilotState,
    Mode,
    PoseSample,
    Reference,
    StateTrust,
    TargetEstimate,
    Trust,
    TwistSample,
)

#: A vehicle within this of its height at the take-off request [m] never left the ground.
TAKEOFF_NEVER_LEFT_M = 0.05

#: Modes in which the geofence applies (the safety modes hold inside it by construction).
MISSION_MODES = frozenset({Mode.TAKEOFF, Mode.PATROL, Mode.TRACKING, Mode.LANDING})


@dataclass(frozen=True)
class Transition:
    """One mode switch: time [s], from, to, and why."""

    t: float
    from_mode: Mode
    to_mode: Mode
    reason: str


@dataclass(frozen=True)
class GuidanceOutput:
    """One guidance tick: reference r(k) [map], mode, motor arm request, status text."""

    t: float
    reference: Reference
    mode: Mode
    armed: bool
    reason: str


def clip_to_geofence(ref: Reference, lo, hi) -> Reference:
    """``ref`` with its position clipped to the box [lo, hi] [m; map].

    On an axis where the position sits on (or beyond) a face, velocity and acceleration
    components pointing further out are zeroed, so the controller is not asked to push
    through the fence.
    """
    return _clipped(ref.t, _floats(ref.position), _floats(ref.velocity),
                    _floats(ref.acceleration), ref.yaw, _floats(lo), _floats(hi))


def _floats(x) -> list:
    """Array-like ``x`` as a flat list of Python floats."""
    return np.asarray(x, dtype=float).reshape(-1).tolist()


def _all_finite(*vectors) -> bool:
    for vec in vectors:
        for x in vec:
            if not math.isfinite(x):
                return False
    return True


def _clipped(t: float, p: list, v: list, a: list, yaw, lo: list, hi: list) -> Reference:
    """:func:`clip_to_geofence` on lists of floats (per axis, as np.clip and the masks)."""
    pc, vc, ac = [], [], []
    for x, vi, ai, lo_i, h in zip(p, v, a, lo, hi):
        at_hi = x >= h
        at_lo = x <= lo_i
        pc.append(lo_i if x < lo_i else (h if x > h else x))
        vc.append(0.0 if (at_hi and vi > 0) or (at_lo and vi < 0) else vi)
        ac.append(0.0 if (at_hi and ai > 0) or (at_lo and ai < 0) else ai)
    return Reference(t, np.array(pc), np.array(vc), np.array(ac), yaw)


def _approach(value: float, target: float, max_step: float) -> float:
    """``value`` moved towards ``target`` by at most ``max_step``."""
    if abs(target - value) <= max_step:
        return target
    return value + math.copysign(max_step, target - value)


def _valid_target(target: TargetEstimate) -> bool:
    return (bool(target.detected)
            and _all_finite(_floats(target.position), _floats(target.velocity),
                            _floats(target.acceleration)))


def footprint_radius(cfg: GuidanceConfig, z: float) -> float:
    """Radius [m] of the camera footprint on the pad top seen from height ``z`` [m; map]:
    (z - ground_z - pad_top_height) tan(half-angle), a body camera giving up
    ``patrol_tilt_margin_deg`` for its own tilt; 0 when the camera is not above the pad."""
    h = z - cfg.ground_z - cfg.pad_top_height
    half = cfg.camera_half_angle_deg - (cfg.patrol_tilt_margin_deg if cfg.camera_axis == "body"
                                        else 0.0)
    if h <= 0.0 or half <= 0.0:
        return 0.0
    return h * math.tan(math.radians(half))


#: Margin [m] added to the horizontal error for the height that keeps the pad in view.
VIEW_PAD_MARGIN_M = 0.1

def predicted_offset(ex: float, ey: float, rvx: float, rvy: float, ta, h: float,
                     accel_weight: float) -> float:
    """Horizontal distance [m] of the UAV from the pad ``h`` [s] ahead: the offset (ex, ey)
    [m; map] carried by the relative velocity (rvx, rvy) [m/s; map], less ``accel_weight``
    times the pad's drift under its acceleration ``ta`` [m/s^2; map] (1: the UAV does not
    follow it; 0: it does). Shared by the landing gate and the touchdown gate."""
    w = 0.5 * accel_weight     # 1: exactly the unweighted prediction's rounding
    return math.hypot(ex + rvx * h - w * float(ta[0]) * h * h,
                      ey + rvy * h - w * float(ta[1]) * h * h)


PATROL_TRANSIT = "transit"
PATROL_SPIRAL = "spiral"
PATROL_SEARCH = "search"


class Guidance:
    """The mission state machine; ``update`` once per 50 Hz tick."""

    def __init__(self, cfg: GuidanceConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else GuidanceConfig()
        c = self.cfg
        self.transitions: list[Transition] = []
        self.mode = Mode.IDLE
        self.armed = False
        self.search_count = 0
        #: Time [s] the motors were switched off (touchdown or end of ABORT), or None.
        self.disarmed_at: float | None = None
        self._start_t: float | None = None
        self._land_request: str | None = None      # why, until the next update acts on it
        self._t: float | None = None
        self._t_entry = 0.0
        self._last_p = np.zeros(3)
        self._detect_in_row = 0
        self._lost_in_row = 0
        self._last_good: TargetEstimate | None = None
        self._last_ref: Reference | None = None
        self._lo = np.asarray(c.geofence_min, dtype=float)
        self._hi = np.asarray(c.geofence_max, dtype=float)
        # The same bounds as float lists for the per-tick checks [m; map].
        self._lo_f = self._lo.tolist()
        self._hi_f = self._hi.tolist()
        self._breach_lo = (self._lo - c.geofence_breach_margin).tolist()
        self._breach_hi = (self._hi + c.geofence_breach_margin).tolist()
        # The target of the current tick and whether it is usable (see _target_now).
        self._tick_target: TargetEstimate | None = None
        self._tick_target_ok = False
        # take-off
        self._home = np.zeros(2)
        self._z_cmd = 0.0
        self._hold_since: float | None = None
        self._climb_since: float | None = None    # the take-off climb started at [s]
        self._climb_z0 = 0.0                      # [m] and from this height
        self._lifted = False                      # the vehicle has left that height
        self._takeoff_z = 0.0                       # UAV height at the take-off request [m]
        # patrol
        #: Radius of the camera footprint on the pad top at z_track [m] (patrol_tilt_margin_deg
        #: given up for a body camera's tilt), and the spiral pitch it gives [m] (None: the
        #: configured radial speeds decide).
        self.footprint_radius = footprint_radius(c, c.z_track)
        self.patrol_pitch = (2.0 * self.footprint_radius * (1.0 - c.patrol_overlap)
                             if c.patrol_pitch_auto and self.footprint_radius > 0.0 else None)
        self._spiral = Spiral(c.patrol_angular_speed, c.patrol_radial_speed,
                              c.patrol_radius_min, c.patrol_radius_max, c.patrol_speed_max,
                              c.patrol_alternate, pitch=self.patrol_pitch)
        self._search_spiral = Spiral(c.patrol_angular_speed, c.search_radial_speed, 0.0,
                                     c.search_radius, c.reference_speed_max,
                                     pitch=self.patrol_pitch)
        self._phase = PATROL_SPIRAL
        self._center = np.zeros(2)
        self._xy_cmd = np.zeros(2)
        self._transit_goal = np.zeros(2)
        self._search_since = 0.0
        self._pending_search = False
        # tracking / landing
        self._settle_since: float | None = None
        self._h_cmd = 0.0
        self._gate_open = False
        self._gate_pass = 0
        self._td_open = False       # touchdown gate (final approach) open
        # Time held by the touchdown gate in this LANDING [s], and the last tick it judged.
        self._td_held_s = 0.0
        self._td_judged_t: float | None = None
        self._td_holding = False    # the touchdown gate's last verdict was: hold
        # Since when the platform has been gentle (slow, smooth: the gentle flare), or None.
        self._pad_slow_since: float | None = None
        # The low-pass on the platform speed and acceleration magnitudes it is judged on
        # (gentle_filter_s), or None for the raw estimates.
        self._pad_gentle_lp = (FirstOrderLowPass(c.gentle_filter_s) if c.gentle_filter_s > 0.0
                               else None)
        # land detectors: known surface (pad, floor) and unknown height
        self._land = LandDetector(c.touchdown_ticks, c.maybe_landed_time, c.landed_time)
        self._land_unknown = LandDetector(c.touchdown_ticks, c.unknown_surface_time,
                                          c.landed_time)
        # abort / failsafe
        self._abort_xy = np.zeros(2)
        self._abort_since = 0.0
        self._hold_z = 0.0
        # inputs of the tick besides the state (see update)
        self._thrust: float | None = None
        self._trust: StateTrust | None = None
        self._autopilot: AutopilotState | None = None
        self._ap_armed_seen = False
        self._ap_ready_seen = False       # armed and OFFBOARD reported together once
        self._ap_offboard_lost = False    # OFFBOARD left in flight (until it is back)
        self._tracked_since: float | None = None   # detected without a gap since [s]
        self._gate_closed_since: float | None = None
        #: (t [s], text) of what happened besides mode switches (search count restarted,
        #: the autopilot back in OFFBOARD...), for the operator and the logs.
        self.events: list[tuple[float, str]] = []
        #: The position was found wrong this flight: never trusted again before a landing.
        self.position_lost = False
        #: Entries into FAILSAFE_DESCEND this flight, and since when the state is trusted
        #: again in it [s] (the hysteresis of failsafe_recover_time).
        self.failsafe_losses = 0
        self._trusted_again: float | None = None
        self._pose_fresh = Freshness(c.pose_timeout, 0.0, stall_grace=True)
        #: Why the motors went off (or the mission ended), for the operator.
        self.end_reason = ""
        self._handlers = {
            Mode.IDLE: self._idle,
            Mode.TAKEOFF: self._takeoff,
            Mode.PATROL: self._patrol,
            Mode.TRACKING: self._tracking,
            Mode.LANDING: self._landing,
            Mode.LANDED: self._landed,
            Mode.ABORT: self._abort,
            Mode.FAILSAFE_HOLD: self._failsafe_hold,
            Mode.FAILSAFE_DESCEND: self._failsafe_descend,
        }

    # --- public ---------------------------------------------------------------------------

    def start(self, t: float) -> None:
        """Take-off request at time ``t`` [s]; acted on by the next :meth:`update` in IDLE."""
        if not math.isfinite(t):
            raise ValueError(f"Guidance.start: non-finite time {t!r}")
        if self._start_t is None:
            self._start_t = float(t)

    def request_land(self, t: float, who: str = "the operator") -> str:
        """Land now, where the vehicle is (the hardware profile's Ctrl-C, an operator's
        ``guidance/land``): a mission mode goes to ABORT at the next :meth:`update` (hold,
        descend in place, motors off on the land detector's confirmation); a pending
        take-off is cancelled. Returns what will happen, for the caller to report."""
        if not math.isfinite(t):
            raise ValueError(f"Guidance.request_land: non-finite time {t!r}")
        if self.mode is Mode.IDLE:
            self._start_t = None
            return "not flying: take-off cancelled"
        if self.mode in MISSION_MODES:
            self._land_request = f"land requested by {who}"
            return f"landing in place from {self.mode.value}"
        return f"already {self.mode.value}: landing as that mode does"

    @property
    def finished(self) -> bool:
        """The mission is over: LANDED, or a safe-end mode with the motors off."""
        return self.mode == Mode.LANDED or (self.mode in SAFE_END_MODES and not self.armed)

    def join_in_flight(self, t: float, reason: str, p=None) -> None:
        """Take over a vehicle that is already flying (a guidance started or restarted in
        the air): FAILSAFE_HOLD, motors on, never a disarm; acted on at once.

        p: the UAV position [m; map] to hold (default: the last one seen).
        """
        if self.mode is not Mode.IDLE:
            return
        p = np.asarray(p if p is not None else self._last_p, dtype=float)
        self.armed = True
        self._switch(float(t), Mode.FAILSAFE_HOLD, f"joined in flight: {reason}", p)

    def state_lost(self, t: float, reason: str) -> GuidanceOutput:
        """No usable UAV state this tick (the node's stale rule): in flight, FAILSAFE_DESCEND
        (the controller flies level and descends on its own); the last reference held."""
        t = float(t)
        self._trusted_again = None
        if self.armed and self.mode in FLYING_MODES and self.mode is not Mode.FAILSAFE_DESCEND:
            self._switch(t, Mode.FAILSAFE_DESCEND, f"UAV state lost: {reason}", self._last_p)
        ref = self._last_ref if self._last_ref is not None else Reference(t, self._last_p.copy())
        ref = Reference(t, ref.position, np.zeros(3), np.zeros(3), ref.yaw)
        self._last_ref = ref
        return GuidanceOutput(t, ref, self.mode, self.armed, f"no UAV state: {reason}")

    def update(self, t: float, uav_pose: PoseSample, uav_twist: TwistSample,
               target: TargetEstimate, thrust: float | None = None,
               trust: StateTrust | None = None,
               autopilot: AutopilotState | None = None) -> GuidanceOutput:
        """One tick at time ``t`` [s]; returns the reference and the mode.

        thrust: the controller's latest commanded collective thrust [0..1], None when none
        is fresh (then no landing is ever confirmed); trust: the controller's verdict on the
        UAV state (None: not known, only the stale rule applies); autopilot: what the
        autopilot reports (None: not known).

        Raises ValueError when ``t`` goes backwards or the UAV pose/twist is not finite.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"Guidance.update: non-finite time {t!r}")
        if self._t is not None and t < self._t:
            raise ValueError(f"Guidance.update: time went backwards ({t!r} < {self._t!r})")
        dt = 0.0 if self._t is None else min(t - self._t, MAX_STEP)
        self._t = t
        p = np.asarray(uav_pose.position, dtype=float)
        v = np.asarray(uav_twist.linear, dtype=float)
        if p.shape != (3,) or v.shape != (3,) or not _all_finite(p.tolist(), v.tolist()):
            raise ValueError(f"Guidance.update: bad UAV state position={p.tolist()} "
                             f"velocity={v.tolist()}")
        self._thrust = (float(thrust) if thrust is not None and math.isfinite(float(thrust))
                        else None)
        self._trust = trust
        if autopilot is not None:
            self._autopilot = autopilot

        valid = _valid_target(target)
        self._tick_target, self._tick_target_ok = target, valid
        if valid:
            self._detect_in_row += 1
            self._lost_in_row = 0
            self._last_good = target
            if self._tracked_since is None:
                self._tracked_since = t
        else:
            self._detect_in_row = 0
            self._lost_in_row += 1
            self._tracked_since = None
        self._restart_search_count(t)

        # By the stamps (the older of pose and twist), with the grace after a stall of its
        # own (a busy CPU): the state gets pose_timeout from when it runs again.
        stamp = min(float(uav_pose.t), float(uav_twist.t))
        self._pose_fresh.arrived(stamp, stamp)
        stale = self._pose_fresh.age(t)
        if self.mode is Mode.IDLE:
            evidence = self._airborne_evidence(p, v, stale)
            if evidence:
                self.join_in_flight(t, evidence, p)
        self._last_p = p.copy()
        if self.armed and self.mode in FLYING_MODES and self._autopilot is not None:
            self._follow_autopilot(t, p)
        if stale > self.cfg.pose_timeout and self.mode is not Mode.IDLE:
            return self.state_lost(t, f"UAV state {stale:.3f} s old "
                                      f"(limit {self.cfg.pose_timeout:g} s)")

        if self.armed and self.mode in FLYING_MODES:
            self._judge_trust(t, p)
        if self.mode in MISSION_MODES:
            self._geofence(t, p, v)
        if self._land_request is not None:
            if self.mode in MISSION_MODES:
                self._switch(t, Mode.ABORT, self._land_request, p)
            self._land_request = None

        handler = self._handlers
        # A handler may switch mode; the new mode's handler then produces this tick's
        # reference so that no tick is emitted from a mode that was just left.
        for _ in range(3):
            mode = self.mode
            ref, status = handler[mode](t, dt, p, v, target)
            if self.mode == mode:
                break
        ref = self._limit(ref, p)
        self._last_ref = ref
        return GuidanceOutput(t, ref, self.mode, self.armed, status)

    # --- safety inputs --------------------------------------------------------------------

    def _airborne_evidence(self, p: np.ndarray, v: np.ndarray, stale: float) -> str:
        """Why the vehicle is flying though this guidance is IDLE ('' if it is not)."""
        ap = self._autopilot
        if ap is not None:
            return "the autopilot reports armed" if ap.armed else ""
        if self._thrust is not None:
            return f"the controller is streaming setpoints (thrust {self._thrust:.2f})"
        c = self.cfg
        h = float(p[2]) - c.ground_z - c.gear_height
        if stale <= c.pose_timeout and h > c.join_height and abs(float(v[2])) > c.join_speed:
            return f"gear {h:.2f} m above the floor, vz {float(v[2]):+.2f} m/s"
        return ""

    def _follow_autopilot(self, t: float, p: np.ndarray) -> None:
        ap = self._autopilot
        if ap.armed:
            self._ap_armed_seen = True
            if ap.offboard:
                self._ap_ready_seen = True
        if not self._ap_ready_seen:
            return          # the arm request has not reached the autopilot yet
        if not ap.armed:
            if self.mode not in SAFE_END_MODES:
                self._switch(t, Mode.FAILSAFE_HOLD, "autopilot disarmed the motors", p)
            self._motors_off(t, "the autopilot disarmed (its own landing, or a kill)")
        elif not ap.offboard:
            if not self._ap_offboard_lost:
                self._ap_offboard_lost = True
                self.events.append((t, "the autopilot left OFFBOARD"))
            if self.mode not in SAFE_END_MODES:
                self._switch(t, Mode.FAILSAFE_HOLD, "the autopilot left OFFBOARD (its failsafe "
                                                    "or a pilot): the landing is not resumed", p)
        elif self._ap_offboard_lost:
            # PX4's failsafe framework restores OFFBOARD once the condition clears: the
            # companion has authority again. Hold where the vehicle is now (the autopilot
            # flew it meanwhile), then land in place; the landing is not resumed.
            self._ap_offboard_lost = False
            self.events.append((t, "the autopilot is back in OFFBOARD: holding here, then "
                                   "landing in place"))
            if self.mode in (Mode.ABORT, Mode.FAILSAFE_HOLD):
                self._abort_xy = np.clip(p[:2], self._lo[:2], self._hi[:2])
                self._z_cmd = self._hold_z = float(np.clip(p[2], self._lo[2], self._hi[2]))
                self._abort_since = t
                self._reset_land()

    def _restart_search_count(self, t: float) -> None:
        """Tracked without a gap for ``search_reset_time``: the loss episode is over and the
        search attempts count from zero again (PX4 precland counts attempts per episode)."""
        c = self.cfg
        if (c.search_reset_time > 0.0 and self.search_count > 0
                and self.mode in (Mode.TRACKING, Mode.LANDING)
                and self._tracked_since is not None
                and t - self._tracked_since >= c.search_reset_time):
            self.events.append((t, f"tracked for {c.search_reset_time:g} s: search count "
                                   f"{self.search_count} -> 0"))
            self.search_count = 0

    def _judge_trust(self, t: float, p: np.ndarray) -> None:
        c = self.cfg
        tr = self._trust
        if tr is not None and tr.level is Trust.VELOCITY_ONLY:
            self.position_lost = True
        if tr is not None and not tr.trusted:
            self._trusted_again = None
            if self.mode is not Mode.FAILSAFE_DESCEND:
                self._switch(t, Mode.FAILSAFE_DESCEND,
                             f"UAV state {tr.level.value}: {tr.reason}", p)
            return
        depth = self._depth_below_surface(p)
        if depth > c.implausible_depth:
            self.position_lost = True
            if self.mode is not Mode.FAILSAFE_DESCEND:
                self._switch(t, Mode.FAILSAFE_DESCEND,
                             f"UAV position implausible: gear {depth:.2f} m below the surface "
                             f"under it", p)
            return
        if self.mode is Mode.FAILSAFE_DESCEND and not self.position_lost:
            if self._trusted_again is None:
                self._trusted_again = t
            wait = c.failsafe_recover_time * 2.0 ** min(max(self.failsafe_losses - 1, 0), 4)
            if t - self._trusted_again < wait:
                return
            why = tr.reason if tr is not None and tr.reason else "fresh again"
            self._switch(t, Mode.FAILSAFE_HOLD, f"UAV state trusted again ({why}) for "
                                                f"{t - self._trusted_again:.1f} s: hold, then "
                                                f"land in place", p)

    def _depth_below_surface(self, p: np.ndarray) -> float:
        """How far the measured gear is below the floor, or below the pad top when over the
        pad [m] (<= 0 when it is not)."""
        c = self.cfg
        depth = c.ground_z - (float(p[2]) - c.gear_height)
        g = self._tick_target
        if g is not None and self._tick_target_ok:
            tp = np.asarray(g.position, dtype=float)
            if math.hypot(float(p[0] - tp[0]), float(p[1] - tp[1])) < c.touchdown_radius:
                depth = max(depth, float(tp[2]) - (float(p[2]) - c.gear_height))
        return depth

    def _geofence(self, t: float, p: np.ndarray, v: np.ndarray) -> None:
        px, py, pz = p.tolist()
        blo, bhi = self._breach_lo, self._breach_hi
        if (px < blo[0] or py < blo[1] or pz < blo[2]
                or px > bhi[0] or py > bhi[1] or pz > bhi[2]):
            self._switch(t, Mode.ABORT, f"geofence breach at {np.round(p, 2).tolist()}", p)
            return
        stop = self._stopping_point(p, v)
        for i, axis in enumerate("xyz"):
            if (i < 2 and stop[i] < blo[i]) or stop[i] > bhi[i]:
                self._switch(t, Mode.ABORT, f"geofence: stopping point {stop[i]:.2f} m in "
                                            f"{axis} outside the fence (at {float(p[i]):.2f} m, "
                                            f"{float(v[i]):+.2f} m/s)", p)
                return

    def _stopping_point(self, p: np.ndarray, v: np.ndarray) -> list:
        """Where the UAV stops per axis [m; map]: reaction time, then constant braking."""
        c = self.cfg
        a, tr = c.geofence_brake_accel, c.geofence_reaction_time
        return [float(p[i]) + float(v[i]) * tr + float(v[i]) * abs(float(v[i])) / (2.0 * a)
                for i in range(3)]

    def _speed_towards(self, dist: float) -> float:
        """The largest speed [m/s] that stops within ``dist`` [m] (reaction + braking)."""
        c = self.cfg
        a, tr = c.geofence_brake_accel, c.geofence_reaction_time
        if dist <= 0.0:
            return 0.0
        return a * (math.sqrt(tr * tr + 2.0 * dist / a) - tr)

    # --- helpers --------------------------------------------------------------------------

    def _switch(self, t: float, to: Mode, reason: str, p: np.ndarray) -> None:
        if to == self.mode:
            return
        self.transitions.append(Transition(t, self.mode, to, reason))
        self.mode = to
        self._t_entry = t
        if to == Mode.TAKEOFF:
            self.armed = True
            self._home = p[:2].copy()
            self._z_cmd = float(p[2])
            self._takeoff_z = float(p[2])
            self._hold_since = None
            self._climb_since = None
        elif to == Mode.PATROL:
            self._enter_patrol(t, p)
        elif to == Mode.TRACKING:
            self._settle_since = None
            self._pad_slow_since = None
            if self._pad_gentle_lp is not None:
                self._pad_gentle_lp.reset()
            self._z_cmd = self._current_z_cmd(p)
        elif to == Mode.LANDING:
            tgt = self._last_good
            self._h_cmd = float(p[2] - tgt.position[2] - self.cfg.gear_height)
            self._gate_open = False
            self._gate_pass = 0
            self._td_open = False
            self._td_held_s = 0.0
            self._td_judged_t = None
            self._td_holding = False
            self._gate_closed_since = None
            self._reset_land()
        elif to == Mode.LANDED:
            self._motors_off(t, reason)
        elif to in (Mode.ABORT, Mode.FAILSAFE_HOLD):
            # Hold where the vehicle is (inside the fence), at the height it has.
            self._abort_xy = np.clip(p[:2], self._lo[:2], self._hi[:2])
            self._z_cmd = float(np.clip(p[2], self._lo[2], self._hi[2]))
            self._hold_z = self._z_cmd
            self._abort_since = t
            self._reset_land()
        elif to == Mode.FAILSAFE_DESCEND:
            self.failsafe_losses += 1
            self._trusted_again = None
            # The last position that was trusted: the reference holds it (the controller
            # flies its own descent while the state is not trusted).
            last = self._last_ref.position if self._last_ref is not None else p
            self._abort_xy = np.clip(np.asarray(last[:2], dtype=float), self._lo[:2],
                                     self._hi[:2])
            self._hold_z = float(np.clip(last[2], self._lo[2], self._hi[2]))
            self._z_cmd = self._hold_z
            self._abort_since = t
            self._reset_land()

    def _reset_land(self) -> None:
        self._land.reset()
        self._land_unknown.reset()

    def _motors_off(self, t: float, reason: str) -> None:
        if self.armed or self.disarmed_at is None:
            self.disarmed_at = t
        self.armed = False
        self.end_reason = reason

    def _current_z_cmd(self, p: np.ndarray) -> float:
        # Continue from the last reference altitude so a switch does not step z.
        return float(self._last_ref.position[2]) if self._last_ref is not None else float(p[2])

    def _dwell_ok(self, t: float) -> bool:
        return t - self._t_entry >= self.cfg.min_dwell

    @property
    def _acquired(self) -> bool:
        return self._detect_in_row >= self.cfg.acquire_ticks

    @property
    def _lost(self) -> bool:
        return self._lost_in_row >= self.cfg.lost_ticks

    def _climb(self, dt: float) -> tuple[float, float]:
        """z_cmd slewed to z_track at vz_track; returns (z_ref [m], vz_ref [m/s])."""
        before = self._z_cmd
        self._z_cmd = _approach(self._z_cmd, self.cfg.z_track, self.cfg.vz_track * dt)
        if self._z_cmd == self.cfg.z_track:
            return self._z_cmd, 0.0
        return self._z_cmd, math.copysign(self.cfg.vz_track, self.cfg.z_track - before)

    def _target_now(self, t: float, target: TargetEstimate):
        """(p, v, a) [map] of the platform: the estimate if usable, else the prediction."""
        ok = self._tick_target_ok if target is self._tick_target else _valid_target(target)
        if ok:
            return (np.asarray(target.position, dtype=float),
                    np.asarray(target.velocity, dtype=float),
                    np.asarray(target.acceleration, dtype=float))
        return self._predicted(t)

    def _predicted(self, t: float):
        """(p, v, a) [map] extrapolated from the last detected estimate.

        The guidance node only sees the published estimate, so it predicts with the same
        kinematics as the estimator (:func:`estimator.extrapolate`), for at most
        ``search_prediction_max``; past that the platform is assumed to have stopped.
        """
        g = self._last_good
        horizon = min(t, g.t + self.cfg.search_prediction_max)
        pp, vv = extrapolate(g, horizon)
        if horizon < t:
            return pp, np.zeros(3), np.zeros(3)
        return pp, vv, np.asarray(g.acceleration, dtype=float)

    def _target_age(self, t: float, target: TargetEstimate) -> float:
        if math.isfinite(target.age):
            return float(target.age)
        g = self._last_good
        return g.age + (t - g.t)

    def _on_lost(self, t: float, why: str, p: np.ndarray) -> None:
        if self.search_count >= self.cfg.max_searches:
            self._switch(t, Mode.ABORT, f"{why}; search cap reached "
                                        f"({self.search_count}/{self.cfg.max_searches})", p)
            return
        self.search_count += 1
        self._pending_search = True
        self._switch(t, Mode.PATROL, f"{why}; search {self.search_count}/"
                                     f"{self.cfg.max_searches} around the predicted platform", p)

    def _limit(self, ref: Reference, p: np.ndarray) -> Reference:
        vx, vy, vz = _floats(ref.velocity)
        if self.mode in MISSION_MODES:
            # Towards a face of the fence no faster than what stops at the fence itself: the
            # breach margin beyond it is left for the UAV's overshoot of its reference (the
            # stopping-point check judges the UAV's velocity against the breach box; a limit
            # to the breach box aborted search spirals near the fence).
            px, py = float(p[0]), float(p[1])
            blo, bhi = self._lo_f, self._hi_f
            if vx > 0.0:
                vx = min(vx, self._speed_towards(bhi[0] - px))
            elif vx < 0.0:
                vx = max(vx, -self._speed_towards(px - blo[0]))
            if vy > 0.0:
                vy = min(vy, self._speed_towards(bhi[1] - py))
            elif vy < 0.0:
                vy = max(vy, -self._speed_towards(py - blo[1]))
        vmax = self.cfg.reference_speed_max
        # math.hypot and np.hypot agree to an ulp: away from the limit the fast one decides;
        # near it (and for the scaling) numpy's, as always.
        if math.hypot(vx, vy) > 0.999 * vmax:
            vh = float(np.hypot(vx, vy))
            if vh > vmax:
                k = vmax / vh
                vx, vy = vx * k, vy * k
        out = _clipped(ref.t, _floats(ref.position), [vx, vy, vz], _floats(ref.acceleration),
                       ref.yaw, self._lo_f, self._hi_f)
        tilt = self._view_tilt(p)
        return out if tilt is None else dataclasses.replace(out, tilt_max=tilt)

    def _may_back_up(self, h_uav: float) -> bool:
        """Below ``final_approach_height``, whether a closed landing gate may climb to keep
        the pad in view: the touchdown gate is on and the land detector has seen no more
        than a first contact (GROUND_CONTACT, which it also sees in the last 2 cm above the
        pad). A pad that brakes or turns under the hold leaves the few-centimetre footprint
        of a camera that low within a tenth of a second; held there, the UAV loses it and
        the search starts over from the tracking height (braking_corners: four such cycles
        to the time limit). A pad that brakes with the gear a centimetre above it, held
        there (and pressed on: the first contact's push), ran 10-20 cm under the gear and
        took it at 0.5-0.6 m/s (braking_corners, 4 of 91 runs): climbing away and judging
        the next drop afresh lands it centred. A first contact with the gear at most
        ``contact_gap`` above the pad (``h_uav`` [m]) is on it, and from MAYBE_LANDED on the
        detector is nearly sure: the UAV stays down."""
        return self.cfg.touchdown_gate_height > 0.0 and (
            self._land.stage < LandStage.GROUND_CONTACT or self._first_contact_aloft(h_uav))

    def _first_contact_aloft(self, h_uav: float) -> bool:
        """The land detector's first contact (GROUND_CONTACT, seen from touchdown_height)
        with the gear ``h_uav`` [m] still more than ``contact_gap`` above the pad top: not
        on it yet, so a closed landing gate climbs away rather than pressing on (PX4 SIH's
        vehicle, stopped on the ground under the moving pad, is at or below the gap)."""
        return self._land.stage is LandStage.GROUND_CONTACT and h_uav > self.cfg.contact_gap

    def _view_height(self, err: float) -> float:
        """Camera height above the pad [m] at which a level camera's cone (less
        ``view_margin_deg``) reaches ``err`` [m] plus ``VIEW_PAD_MARGIN_M``."""
        c = self.cfg
        half = math.radians(max(c.camera_half_angle_deg - c.view_margin_deg, 1.0))
        return (err + VIEW_PAD_MARGIN_M) / math.tan(half)

    def _view_tilt(self, p: np.ndarray) -> float | None:
        """The tilt bound [rad] that keeps the pad inside a body camera's cone with
        ``view_margin_deg``, in TRACKING and LANDING (None: no bound).

        The line of sight to the pad is atan(e / h) off the vertical (e: horizontal distance
        to the estimated or predicted pad, h: height above it); a tilt of at most
        half-angle - margin - atan(e / h) keeps it inside the cone whichever way the vehicle
        tilts. A bound below ``view_tilt_min_deg`` is none: the pad is then out of view
        whatever the tilt (close above it, or far off) and catching up brings it back.
        """
        c = self.cfg
        if (not c.view_tilt_bound or c.camera_axis != "body" or self._last_good is None
                or self.mode not in (Mode.TRACKING, Mode.LANDING)):
            return None
        tp, _, _ = self._target_now(self._t, self._tick_target)
        h = max(float(p[2] - tp[2]), 1e-3)
        e = math.hypot(float(p[0] - tp[0]), float(p[1] - tp[1]))
        bound = math.radians(c.camera_half_angle_deg - c.view_margin_deg) - math.atan2(e, h)
        if bound < math.radians(c.view_tilt_min_deg):
            # The pad is outside the cone a tilt bound could keep it in (close above it, or
            # far off): catching up with full authority is what brings it back.
            return None
        return bound

    # --- modes ----------------------------------------------------------------------------

    def _hold_here(self, t: float, p: np.ndarray) -> Reference:
        return Reference(t, p.copy())

    def _idle(self, t, dt, p, v, target):
        if self._start_t is not None and t >= self._start_t:
            self._switch(t, Mode.TAKEOFF, "take-off requested", p)
            return self._hold_here(t, p), "take-off requested"
        return self._hold_here(t, p), "idle, disarmed"

    def _takeoff(self, t, dt, p, v, target):
        c = self.cfg
        ap = self._autopilot
        if ap is None and self._climb_since is None and self._thrust is None:
            # No autopilot report to wait for (the simulated topic link): the climb starts
            # once the controller streams setpoints. Until then nothing flies the vehicle, so
            # a climbing reference would only run away from it, and the take-off clock
            # would run out while, e.g., a controller process is still starting.
            self._z_cmd = float(p[2])
            self._hold_since = None
            if t - self._t_entry > c.takeoff_timeout:
                why = (f"the controller sent no setpoint within {c.takeoff_timeout:g} s of "
                       f"the take-off request")
                self._switch(t, Mode.ABORT, why, p)
                # No setpoint ever reached the vehicle and it has not moved: it is where it
                # stood at the request, on the ground. Nothing to land: motors off now (the
                # land detector could never confirm, it needs the controller's thrust).
                if (abs(float(p[2]) - self._takeoff_z) <= TAKEOFF_NEVER_LEFT_M
                        and float(np.linalg.norm(v)) <= c.join_speed):
                    self._motors_off(t, f"take-off cancelled, never left the ground: {why}")
            return (Reference(t, np.array([self._home[0], self._home[1], float(p[2])])),
                    "waiting for the controller's setpoints")
        if ap is not None and not self._ap_ready_seen:
            # The arm request has not been acted on yet: no climb before the autopilot
            # reports armed in OFFBOARD (else the reference runs away from a vehicle on the
            # ground and the controller winds up).
            self._z_cmd = float(p[2])
            self._hold_since = None
            if t - self._t_entry > c.takeoff_timeout:
                self._switch(t, Mode.ABORT, f"the autopilot did not report armed in OFFBOARD "
                                            f"within {c.takeoff_timeout:g} s", p)
            return (Reference(t, np.array([self._home[0], self._home[1], float(p[2])])),
                    f"waiting for the autopilot (armed {ap.armed}, OFFBOARD {ap.offboard})")
        if self._climb_since is None:
            self._climb_since, self._climb_z0, self._lifted = t, float(p[2]), False
        if not self._lifted and p[2] > self._climb_z0 + LIFTOFF_M:
            # Lift-off: the climb goes on from where the vehicle is. The lead the reference
            # took while the motors spooled up and the ground held the vehicle would
            # throw it up (a catch-up faster than vz_track).
            self._lifted = True
            self._z_cmd = min(self._z_cmd, float(p[2]))
        z_ref, vz_ref = self._climb(dt)
        cap = float(p[2]) + c.descent_lead
        if z_ref > cap:
            # The climb never runs more than descent_lead ahead of the vehicle: held on
            # the ground (the autopilot's spool-up, a stuck leg) the reference stands and
            # waits for it instead of pulling the thrust up for a jump at lift-off; held
            # in the air (a weak vehicle), it waits for the vehicle.
            self._z_cmd = z_ref = cap
            vz_ref = 0.0
        ref = Reference(t, np.array([self._home[0], self._home[1], z_ref]),
                        np.array([0.0, 0.0, vz_ref]))
        if abs(p[2] - c.z_track) <= c.takeoff_tolerance:
            if self._hold_since is None:
                self._hold_since = t
            if t - self._hold_since >= c.takeoff_hold and self._dwell_ok(t):
                self._switch(t, Mode.PATROL, f"reached z_track {c.z_track:g} m", p)
                return ref, "z_track reached"
        else:
            self._hold_since = None
        if t - self._climb_since > c.takeoff_timeout:
            self._switch(t, Mode.ABORT, f"take-off not finished {c.takeoff_timeout:g} s after "
                                        f"the climb started", p)
        return ref, f"climbing to z_track {c.z_track:g} m"

    def _enter_patrol(self, t: float, p: np.ndarray) -> None:
        c = self.cfg
        self._z_cmd = self._current_z_cmd(p)
        start = (self._last_ref.position[:2].copy() if self._last_ref is not None
                 else p[:2].copy())
        self._xy_cmd = start
        if self._pending_search and self._last_good is not None:
            self._pending_search = False
            self._phase = PATROL_SEARCH
            self._search_since = t
            centre, _, _ = self._predicted(t)
            self._search_spiral.restart(start - centre[:2])
            return
        self._pending_search = False
        self._center = (np.asarray(c.patrol_center, dtype=float) if c.patrol_center
                        else self._home.copy())
        self._begin_spiral(start)

    def _spiral_centre_in_fence(self, centre) -> np.ndarray:
        """``centre`` [m; map] moved (per axis) so that a spiral of ``patrol_radius_max``
        around it stays inside the fence; the fence's middle on an axis too short for it."""
        r = self.cfg.patrol_radius_max
        out = np.array(centre[:2], dtype=float)
        for i in range(2):
            lo_i, hi_i = self._lo_f[i] + r, self._hi_f[i] - r
            out[i] = (min(max(float(out[i]), lo_i), hi_i) if lo_i <= hi_i
                      else 0.5 * (self._lo_f[i] + self._hi_f[i]))
        return out

    def _begin_spiral(self, start: np.ndarray) -> None:
        offset = start - self._center
        rho = float(np.hypot(*offset))
        self._spiral.restart(offset)
        if rho > self.cfg.patrol_radius_max + 0.05:
            # Far from the spiral: fly straight to its nearest point first.
            self._phase = PATROL_TRANSIT
            self._transit_goal = self._center + offset / rho * self.cfg.patrol_radius_max
        else:
            self._phase = PATROL_SPIRAL

    def _patrol(self, t, dt, p, v, target):
        c = self.cfg
        if self._acquired and self._dwell_ok(t):
            self._switch(t, Mode.TRACKING, "target detected", p)
            return self._last_ref, "target detected"
        if t - self._t_entry > c.patrol_timeout:
            self._switch(t, Mode.ABORT, f"no target after {c.patrol_timeout:g} s of patrol", p)
            return self._last_ref, "patrol timeout"
        z_ref, vz_ref = self._climb(dt)
        acc = np.zeros(3)
        if self._phase == PATROL_SEARCH:
            centre, cvel, _ = self._predicted(t)
            centre = np.array(centre, dtype=float)
            if c.search_widen_speed > 0.0 and self._last_good is not None:
                # The region the platform can be in grows with the prediction's age (up to
                # half the patrol's reach), its centre kept so that it stays in the fence.
                age = t - float(self._last_good.t)
                r_max = min(c.search_radius + c.search_widen_speed * age,
                            max(0.5 * c.patrol_radius_max, c.search_radius))
                self._search_spiral.r_max = r_max
                for i in range(2):
                    lo_i, hi_i = self._lo_f[i] + r_max, self._hi_f[i] - r_max
                    if lo_i < hi_i:
                        centre[i] = min(max(float(centre[i]), lo_i), hi_i)
            centre = np.clip(centre, self._lo, self._hi)
            off, sv, sa = self._search_spiral.step(dt)
            self._xy_cmd = centre[:2] + off
            vel = np.array([cvel[0] + sv[0], cvel[1] + sv[1], vz_ref])
            acc[:2] = sa
            status = (f"searching around the predicted platform ({t - self._search_since:.1f}/"
                      f"{c.search_timeout:g} s, search {self.search_count}/{c.max_searches})")
            if t - self._search_since >= c.search_timeout:
                # Restart the patrol spiral where the platform was last predicted, its
                # centre moved so that the whole spiral stays inside the fence (a spiral
                # around a corner ran along the fence at full speed and the stopping
                # point aborted the mission).
                self._center = self._spiral_centre_in_fence(centre[:2])
                self._begin_spiral(self._xy_cmd.copy())
                status = "search timed out: spiral restarted around the prediction"
        elif self._phase == PATROL_TRANSIT:
            d = self._transit_goal - self._xy_cmd
            dist = float(np.hypot(*d))
            step = c.patrol_speed_max * dt
            if dist <= step:
                self._xy_cmd = self._transit_goal.copy()
                self._phase = PATROL_SPIRAL
                vel = np.array([0.0, 0.0, vz_ref])
            else:
                self._xy_cmd = self._xy_cmd + d / dist * step
                vxy = d / dist * c.patrol_speed_max
                vel = np.array([vxy[0], vxy[1], vz_ref])
            status = "patrol: transit to the spiral"
        else:
            off, sv, sa = self._spiral.step(dt)
            self._xy_cmd = self._center + off
            vel = np.array([sv[0], sv[1], vz_ref])
            acc[:2] = sa
            status = f"patrol spiral r = {self._spiral.r:.2f} m"
        ref = Reference(t, np.array([self._xy_cmd[0], self._xy_cmd[1], z_ref]), vel, acc)
        return ref, status

    def _tracking(self, t, dt, p, v, target):
        c = self.cfg
        if self._lost and self._dwell_ok(t):
            age = self._target_age(t, target)
            if age > c.lost_timeout:
                self._on_lost(t, f"target lost in TRACKING ({age:.2f} s without a "
                                 f"measurement)", p)
                return self._last_ref, "target lost"
        tp, tv, ta = self._target_now(t, target)
        self._note_pad_speed(t, tv, ta)
        z_ref, vz_ref = self._climb(dt)
        ref = Reference(t, np.array([tp[0], tp[1], z_ref]), np.array([tv[0], tv[1], vz_ref]),
                        np.array([ta[0], ta[1], 0.0]))
        err = math.hypot(p[0] - tp[0], p[1] - tp[1])
        if not self._lost and err <= c.hacc_rad:
            if self._settle_since is None:
                self._settle_since = t
            if t - self._settle_since >= c.track_settle_time and self._dwell_ok(t):
                self._switch(t, Mode.LANDING, f"centred within {c.hacc_rad:g} m for "
                                              f"{c.track_settle_time:g} s", p)
                return ref, "start landing"
        else:
            self._settle_since = None
        status = "tracking" if not self._lost else "tracking on prediction (target lost)"
        return ref, f"{status}, horizontal error {err:.2f} m"

    def _gate(self, p, v, tp, tv, ta) -> str:
        """'' if descending is allowed now, else the reason it is not."""
        c = self.cfg
        k = c.gate_hysteresis if self._gate_open else 1.0
        if abs(tv[0]) > c.vx_max * k:
            return f"platform too fast: |vx| {abs(tv[0]):.2f} > {c.vx_max * k:.2f} m/s"
        if abs(tv[1]) > c.vy_max * k:
            return f"platform too fast: |vy| {abs(tv[1]):.2f} > {c.vy_max * k:.2f} m/s"
        # The platform's speed now and gate_horizon ahead (a platform speeding up closes the
        # gate before it is too fast), without hysteresis: the estimate is smooth, and an
        # open gate must close before the platform is faster than the limit.
        h = c.gate_horizon
        speed = max(math.hypot(float(tv[0]), float(tv[1])),
                    math.hypot(float(tv[0] + ta[0] * h), float(tv[1] + ta[1] * h)))
        if speed > c.platform_speed_max:
            return f"platform too fast: {speed:.2f} > {c.platform_speed_max:.2f} m/s"
        # Per component on floats (thresholds only, so math.hypot is as good as numpy's).
        ex, ey = float(p[0] - tp[0]), float(p[1] - tp[1])
        err = math.hypot(ex, ey)
        if err > c.hacc_rad * k:
            return f"horizontal error {err:.2f} > {c.hacc_rad * k:.2f} m"
        rvx, rvy = float(v[0] - tv[0]), float(v[1] - tv[1])
        vrel = math.hypot(rvx, rvy)
        if vrel > c.rel_speed_max * k:
            return (f"relative speed {vrel:.2f} > "
                    f"{c.rel_speed_max * k:.2f} m/s")
        h = c.gate_horizon
        e_pred = predicted_offset(ex, ey, rvx, rvy, ta, h, c.gate_accel_weight)
        if e_pred > c.hacc_rad * k:
            return (f"predicted error in {h:g} s {e_pred:.2f} > "
                    f"{c.hacc_rad * k:.2f} m")
        return ""

    def _feedforward(self, dh: float, dt: float, full: float) -> float:
        """The vertical feed-forward [m/s] of a height command that moved by ``dh`` [m] this
        tick: over a gentle platform its rate; else ``full`` (the climb or descent speed,
        whatever the step: bouncier, but what the turning platforms were tuned with)."""
        if not self._gentle():
            return full
        return dh / dt if dt > 0.0 else 0.0

    def _climb_to(self, target: float, h_uav: float, dt: float) -> float:
        """Raise the height command [m of gear above the pad] towards ``target`` at vz_track,
        from the UAV's height ``h_uav`` when the command is below it (a climb never starts
        from a push's command under the gear); the vertical feed-forward [m/s] it adds. The
        caller climbs only while the command is below ``target``."""
        c = self.cfg
        base = max(self._h_cmd, min(h_uav, target))
        new = min(target, base + c.vz_track * dt)
        self._h_cmd = new
        return self._feedforward(new - base, dt, c.vz_track)

    def _note_pad_speed(self, t: float, tv, ta) -> None:
        """Since when the platform has been slower than gentle_pad_speed and accelerating
        less than gentle_pad_accel (or None)."""
        c = self.cfg
        speed, accel = math.hypot(float(tv[0]), float(tv[1])), math.hypot(float(ta[0]),
                                                                         float(ta[1]))
        if self._pad_gentle_lp is not None:
            # Low-passed magnitudes: a turning pad's centripetal acceleration stays whole
            # (a vector average would shrink it); the estimate's noise is averaged out.
            speed, accel = self._pad_gentle_lp.update(t, [speed, accel])
        if speed < c.gentle_pad_speed and accel < c.gentle_pad_accel:
            if self._pad_slow_since is None:
                self._pad_slow_since = t
        else:
            self._pad_slow_since = None

    def _gentle(self) -> bool:
        """The gentle touchdown is on (gentle_flare_speed > 0) and the platform has been
        gentle (slow, smooth) for gentle_window."""
        c = self.cfg
        return (c.gentle_flare_speed > 0.0 and self._pad_slow_since is not None
                and self._t is not None and self._t - self._pad_slow_since >= c.gentle_window)

    def _flare_speed(self, h_uav: float) -> float:
        """The flare's speed at gear height ``h_uav`` [m]: flare_speed, or below
        gentle_height over a gentle platform gentle_flare_speed."""
        c = self.cfg
        if h_uav < c.gentle_height and self._gentle():
            return c.gentle_flare_speed
        return c.flare_speed

    def _touchdown_gate(self, p, v, tp, tv, ta, h_uav: float) -> str:
        """'' if the final descent may go on, else why not (and the gate's state updated).

        Judged from ``touchdown_gate_height`` down: the horizontal error the flare would
        touch down with, predicted over the time to contact at ``flare_speed`` from the
        error, the relative velocity and the pad's acceleration (which the UAV follows with
        a lag), and the relative speed. Once open it stays open unless the prediction grows
        beyond ``gate_hysteresis`` times the limits.
        """
        c = self.cfg
        # Judged from the gate's height down, and while holding also above it up to
        # descent_lead (the hold backs up to keep the pad in view).
        judged = (h_uav <= c.touchdown_gate_height + 1e-3
                  or (self._td_holding and h_uav <= c.touchdown_gate_height + c.descent_lead))
        if c.touchdown_gate_height <= 0.0 or not judged:
            if h_uav > c.touchdown_gate_height + c.descent_lead:
                # Climbed away: judged afresh next time, its patience kept (the time held
                # in this LANDING counts on: a fast circle's steady error never passes the
                # gate's own limits, and restarting them made it wait to the time limit).
                self._td_open = False
            self._td_holding = False
            self._td_judged_t = None
            return ""
        # The patience counts the time actually held, summed over this LANDING's attempts;
        # not the time since the gate first judged, which also grew while the UAV climbed,
        # waited or tracked elsewhere: a second attempt 10 s later met limits 6x wide and
        # touched down 9-16 cm off (twisty_random).
        if self._td_holding and self._td_judged_t is not None:
            self._td_held_s += self._t - self._td_judged_t
        self._td_judged_t = self._t
        k = c.gate_hysteresis if self._td_open else 1.0
        if c.touchdown_gate_patience > 0.0:
            grow = 1.0 + self._td_held_s / c.touchdown_gate_patience
            if c.touchdown_gate_patience_max > 0.0:
                grow = min(grow, c.touchdown_gate_patience_max)
            k *= grow
        ex, ey = float(p[0] - tp[0]), float(p[1] - tp[1])
        rvx, rvy = float(v[0] - tv[0]), float(v[1] - tv[1])
        t_c = max(h_uav, 0.0) / c.flare_speed
        e_pred = predicted_offset(ex, ey, rvx, rvy, ta, t_c, c.gate_accel_weight)
        vrel = math.hypot(rvx, rvy)
        why = ""
        if vrel > c.touchdown_gate_speed * k:
            why = f"relative speed {vrel:.2f} > {c.touchdown_gate_speed * k:.2f} m/s"
        elif e_pred > c.touchdown_gate_error * k:
            why = (f"predicted touchdown error {e_pred:.3f} > "
                   f"{c.touchdown_gate_error * k:.3f} m")
        self._td_open = not why
        self._td_holding = bool(why)
        return why

    def _landing(self, t, dt, p, v, target):
        c = self.cfg
        tp, tv, ta = self._target_now(t, target)
        h_uav = float(p[2] - tp[2] - c.gear_height)  # gear above the pad top [m]
        self._note_pad_speed(t, tv, ta)
        on_prediction = False
        out_of_view = False        # lost, and not in the final approach: wait, climb
        if self._lost:
            age = self._target_age(t, target)
            low = h_uav < c.final_approach_height
            # Once in ground contact the pad is under the gear: the detector finishes.
            touching = self._land.stage >= LandStage.GROUND_CONTACT
            # The final descent goes on on the prediction only once committed (the
            # touchdown gate open, or none): a UAV holding above a pad that turned or
            # braked away from under it backs up to where the camera sees more.
            committed = not self._td_holding
            if low and touching:
                on_prediction = True
            elif low and age <= c.final_approach_timeout and committed:
                on_prediction = True
            elif low and age <= c.lost_timeout:
                # Too long without the pad to finish on the prediction, not long enough
                # for a search: back up to where the camera sees more.
                on_prediction = out_of_view = True
            elif low:
                self._on_lost(t, f"target lost for {age:.2f} s below the final-approach "
                                 f"height {c.final_approach_height:g} m", p)
                return self._last_ref, "target lost in final approach"
            elif self._dwell_ok(t) and age > c.lost_timeout:
                self._on_lost(t, f"target lost in LANDING above the final-approach height "
                                 f"({age:.2f} s without a measurement)", p)
                return self._last_ref, "target lost"
            else:
                on_prediction = out_of_view = True
        stage, surface, detail = self._touchdown(t, p, v, (tp, tv))
        if stage is LandStage.LANDED:
            self._switch(t, Mode.LANDED, f"touchdown on the {surface}: {detail}", p)
            return self._hold_here(t, p), "motors off"
        pressing = self._land.stage >= LandStage.GROUND_CONTACT
        why_not = self._gate(p, v, tp, tv, ta)
        if out_of_view:
            why_not = why_not or "the pad is out of view (flying on the prediction)"
        if pressing and not (why_not and self._first_contact_aloft(h_uav)):
            # In contact: press the gear onto the pad so the thrust comes down. Not while
            # the landing gate is closed at a first contact with the gear still above the
            # pad (it brakes or turns under the gear): the UAV climbs away instead
            # (_may_back_up).
            if c.touchdown_push_rate > 0.0 and self._gentle():
                self._h_cmd = max(-c.touchdown_push,
                                  min(self._h_cmd, h_uav) - c.touchdown_push_rate * dt)
            else:
                self._h_cmd = -c.touchdown_push
        if why_not:
            if self._gate_open:
                # Gate closes at once (safety first) and holds the height reached.
                self._gate_open = False
                self._h_cmd = h_uav
            self._gate_pass = 0
        else:
            self._gate_pass += 1
            if self._gate_pass >= c.gate_open_ticks:
                self._gate_open = True

        vz_ref = float(tv[2])
        if self._gate_open:
            self._gate_closed_since = None
        elif self._gate_closed_since is None:
            self._gate_closed_since = t
        climbing = False
        if (not self._gate_open and c.gate_climb_after > 0.0
                and (out_of_view or (why_not.startswith("platform too fast")
                                     and t - self._gate_closed_since >= c.gate_climb_after))):
            # Wait, don't abort: while the platform is too fast for the gate, or out of
            # view, back up to the tracking height above it, where the camera sees the most,
            # until the gate opens again (other closures hold the height reached).
            h_track = c.z_track - float(tp[2]) - c.gear_height
            if self._h_cmd < h_track:
                vz_ref += self._climb_to(h_track, h_uav, dt)
                climbing = True
        elif (not self._gate_open and c.gate_climb_after > 0.0
              and (h_uav >= c.final_approach_height or self._may_back_up(h_uav))):
            # Keep the pad in view while waiting: high enough that the footprint covers
            # the horizontal error plus a margin (a pad that brakes under a low UAV leaves
            # its footprint at once). In the final approach only with the touchdown gate on
            # and no more than a first contact (_may_back_up).
            err = math.hypot(float(p[0] - tp[0]), float(p[1] - tp[1]))
            h_view = min(self._view_height(err) - c.gear_height,
                         c.z_track - float(tp[2]) - c.gear_height)
            if self._h_cmd < h_view:
                vz_ref += self._climb_to(h_view, h_uav, dt)
                climbing = True
        td_wait = ""
        if self._gate_open and self._land.stage < LandStage.GROUND_CONTACT:
            td_wait = self._touchdown_gate(p, v, tp, tv, ta, h_uav)
        if self._gate_open and td_wait:
            # The flare would end off the pad's centre (it turns or brakes under the UAV):
            # hold the touchdown gate's height above the pad until the touchdown it leads
            # to is predicted good.
            # At the gate's height, or higher while the error needs it to keep the pad in
            # the camera's view (a pad turning away under a low UAV leaves a small
            # footprint at once); below it (the gate closed again during the drop) back up:
            # the next attempt is a whole judged drop, with the pad in view.
            err = math.hypot(float(p[0] - tp[0]), float(p[1] - tp[1]))
            h_gate = max(c.touchdown_gate_height,
                         min(self._view_height(err) - c.gear_height,
                             c.touchdown_gate_height + c.descent_lead - 0.02))
            # The command's own rate as the feed-forward (a centimetre's correction is no
            # 0.5 m/s climb).
            if self._h_cmd < h_gate:
                vz_ref += self._climb_to(h_gate, h_uav, dt)
            elif self._h_cmd > h_gate:
                fs = self._flare_speed(h_uav)
                new = max(h_gate, self._h_cmd - fs * dt)
                vz_ref += self._feedforward(new - self._h_cmd, dt, -fs)
                self._h_cmd = new
            status = f"holding at {h_uav:.2f} m above the pad: {td_wait}"
        elif self._gate_open:
            speed = self._flare_speed(h_uav) if h_uav < c.flare_height else c.descent_speed
            if self._h_cmd > -c.touchdown_push:
                vz_ref -= speed
            # Ramp the height command down, never below the push depth, and never more
            # than descent_lead below the UAV (anti-windup when the vehicle lags); above the
            # touchdown gate never below its height until the gate has judged.
            lead = c.flare_lead if h_uav < c.flare_height else c.descent_lead
            lower = max(-c.touchdown_push, h_uav - lead)
            if c.touchdown_gate_height > 0.0 and not self._td_open:
                lower = max(lower, min(c.touchdown_gate_height, self._h_cmd))
            if not pressing:
                self._h_cmd = max(self._h_cmd - speed * dt, min(self._h_cmd, lower))
            status = "flare" if h_uav < c.flare_height else "descending"
        elif why_not:
            status = (f"{'climbing to wait' if climbing else 'waiting'} at {h_uav:.2f} m: "
                      f"{why_not}")
        else:
            status = (f"waiting at {h_uav:.2f} m: gate opening "
                      f"({self._gate_pass}/{c.gate_open_ticks})")
        if on_prediction:
            status += " (on the predicted platform)"
        z_ref = float(tp[2]) + c.gear_height + self._h_cmd
        ref = Reference(t, np.array([tp[0], tp[1], z_ref]), np.array([tv[0], tv[1], vz_ref]),
                        np.array([ta[0], ta[1], 0.0]))
        return ref, status

    def _landed(self, t, dt, p, v, target):
        return self._hold_here(t, p), "landed, motors off"

    # --- touchdown ----------------------------------------------------------------------

    def _touchdown(self, t: float, p: np.ndarray, v: np.ndarray, pad) -> tuple:
        """Both land detectors for this tick: (stage, surface name, detail).

        pad: (position, velocity) of the pad top [m, m/s; map] when it is known, else None.
        Known surfaces: the pad (relative height, vertical and horizontal speed, inside the
        touchdown radius) and the floor; either confirms with the thrust at or below
        ``land_thrust_max``. Unknown surface: standstill at or below
        ``unknown_surface_thrust_max`` for ``unknown_surface_time``.
        """
        c = self.cfg
        z_gear = float(p[2]) - c.gear_height
        vxy = math.hypot(float(v[0]), float(v[1]))
        floor = surface_contact(z_gear - c.ground_z, float(v[2]), vxy, None,
                                c.touchdown_height, c.touchdown_vz, c.touchdown_vxy)
        surface, h, vz_rel, problem = "floor", z_gear - c.ground_z, float(v[2]), floor
        if pad is not None:
            tp, tv = (np.asarray(x, dtype=float) for x in pad)
            err = math.hypot(float(p[0] - tp[0]), float(p[1] - tp[1]))
            h_pad = z_gear - float(tp[2])
            vxy_rel = math.hypot(float(v[0] - tv[0]), float(v[1] - tv[1]))
            on_pad = surface_contact(h_pad, float(v[2] - tv[2]), vxy_rel, err,
                                     c.touchdown_height, c.touchdown_vz, c.touchdown_vxy,
                                     c.touchdown_radius)
            if not on_pad or floor:
                surface, h, vz_rel, problem = "platform", h_pad, float(v[2] - tv[2]), on_pad
        stage = self._land.update(t, problem, self._thrust, c.land_thrust_max)
        unknown = self._land_unknown.update(t, unknown_surface_contact(v, c.unknown_surface_speed),
                                            self._thrust, c.unknown_surface_thrust_max)
        thrust = "unknown" if self._thrust is None else f"{self._thrust:.2f}"
        if stage is LandStage.LANDED:
            return stage, surface, (f"height {h:.3f} m, relative vz {vz_rel:.2f} m/s, thrust "
                                    f"{thrust} (<= {c.land_thrust_max:g} for "
                                    f"{c.maybe_landed_time + c.landed_time:g} s)")
        if unknown is LandStage.LANDED:
            return unknown, "surface under it (height unknown)", (
                f"standstill, thrust {thrust} (<= {c.unknown_surface_thrust_max:g} for "
                f"{c.unknown_surface_time + c.landed_time:g} s), measured gear height "
                f"{h:.2f} m above the {surface}")
        return max(stage, unknown), surface, self._land.why_not

    def _land_in_place(self, t, dt, p, v, what: str):
        """Hold ``abort_hold_time`` at the entry point, then descend in place; motors off
        on the land detector's confirmation (floor, the pad if known, or unknown surface)."""
        c = self.cfg
        if not self.armed:
            return self._hold_here(t, p), f"{what}: on the ground, motors off"
        vz_ref = 0.0
        status = f"{what}: holding position"
        if t - self._abort_since >= c.abort_hold_time:
            floor = max(c.ground_z + c.gear_height - c.touchdown_push, float(p[2]) - c.descent_lead)
            new = max(self._z_cmd - c.abort_descent_speed * dt, floor)
            if new < self._z_cmd:
                vz_ref = -c.abort_descent_speed
                self._z_cmd = new
            status = f"{what}: descending to land in place"
            pad = None
            if self._last_good is not None:
                # The pad where it is estimated (or predicted), at the height it was last
                # seen at: a ground robot does not change height, a prediction might.
                tp, tv, _ = self._target_now(t, self._tick_target)
                tp = np.array([tp[0], tp[1], float(self._last_good.position[2])])
                pad = (tp, np.array([tv[0], tv[1], 0.0]))
            stage, surface, detail = self._touchdown(t, p, v, pad)
            if stage is LandStage.LANDED:
                self._motors_off(t, f"{what}: landed on the {surface} ({detail})")
                return self._hold_here(t, p), f"{what}: ground contact, motors off"
            if self._land.stage >= LandStage.GROUND_CONTACT:
                self._z_cmd = floor
                status = f"{what}: ground contact ({detail})"
        ref = Reference(t, np.array([self._abort_xy[0], self._abort_xy[1], self._z_cmd]),
                        np.array([0.0, 0.0, vz_ref]))
        return ref, status

    def _abort(self, t, dt, p, v, target):
        return self._land_in_place(t, dt, p, v, "abort")

    def _failsafe_hold(self, t, dt, p, v, target):
        return self._land_in_place(t, dt, p, v, "failsafe hold")

    def _failsafe_descend(self, t, dt, p, v, target):
        c = self.cfg
        ref = Reference(t, np.array([self._abort_xy[0], self._abort_xy[1], self._hold_z]))
        if not self.armed:
            return self._hold_here(t, p), "failsafe descent: on the ground, motors off"
        tr = self._trust
        if tr is None or tr.level is not Trust.VELOCITY_ONLY:
            why = tr.reason if tr is not None and tr.reason else "no trusted UAV state"
            return ref, f"failsafe descent: the controller flies level and descends ({why})"
        # Velocity trusted, position not: only the unknown-surface detector can confirm.
        stage = self._land_unknown.update(t, unknown_surface_contact(v, c.unknown_surface_speed),
                                          self._thrust, c.unknown_surface_thrust_max)
        if stage is LandStage.LANDED:
            thrust = "unknown" if self._thrust is None else f"{self._thrust:.2f}"
            self._motors_off(t, f"failsafe descent: landed without position (standstill, "
                                f"thrust {thrust} <= {c.unknown_surface_thrust_max:g} for "
                                f"{c.unknown_surface_time + c.landed_time:g} s)")
            return self._hold_here(t, p), "failsafe descent: ground contact, motors off"
        return ref, (f"failsafe descent on velocity only ({tr.reason}); land detector: "
                     f"{self._land_unknown.why_not}")
