"""Guidance parameters: the paper's switching thresholds and PX4 precland's safety knobs.

Frames: heights and positions [m; map], speeds [m/s; map], times [s]. Validated at
construction, so a guidance that exists is configured within range.
"""

from __future__ import annotations

from dataclasses import dataclass

from mpc_landing.core.flight.config import (
    ConfigError,
    check_int,
    check_positive,
    check_range,
    check_vector,
)

#: Integration steps are capped at this [s] so a stalled caller cannot make a ramp jump.
MAX_STEP = 0.1


@dataclass(frozen=True)
class GuidanceConfig:
    """Guidance parameters (``guidance`` node). Every value SI; origin in brackets.

    Take-off
      z_track: tracking/patrol altitude [m; map] [paper's z_track, not printed; with the
        printed 63 s -> 65 s descent it is ~1 m].
      vz_track: climb/return-to-altitude speed [m/s] [paper's v_z_track, not printed;
        below PX4 MPC_TKO_SPEED 1.5 m/s for an indoor arena].
      takeoff_tolerance: |z - z_track| [m] counted as "reached" [choice].
      takeoff_hold: time within tolerance [s] before PATROL [choice; hysteresis].
      takeoff_timeout: take-off not finished after this [s] -> ABORT [choice; paper
        reaches z_track 5 s after take-off].
    Patrol
      patrol_center: spiral centre (x, y) [m; map]; empty = the take-off point [choice].
      patrol_angular_speed: nominal spiral angular speed [rad/s] [choice].
      patrol_radial_speed: radius growth/shrink rate [m/s] [choice: spiral pitch
        2 pi 0.05/0.6 = 0.52 m, less than the camera footprint diameter at 1 m].
      patrol_radius_min, patrol_radius_max: spiral radius bounds [m] [choice].
      patrol_speed_max: bound on the patrol reference speed [m/s] [choice].
      patrol_alternate: reverse the sense of rotation at every bounce of the radius [-]
        [choice: beyond the paper; see Spiral].
      patrol_timeout: time in one PATROL visit [s] before ABORT [choice: battery].
    Detection hysteresis and dwell
      acquire_ticks: consecutive detected updates to accept a detection [-] [choice].
      lost_ticks: consecutive undetected updates to declare a loss [-] [choice].
      min_dwell: minimum time in a mode before a non-safety switch [s] [choice].
    Tracking and landing gate
      track_settle_time: centred within hacc_rad this long [s] before LANDING [choice].
      hacc_rad: horizontal acceptance radius [m] [PX4 PLD_HACC_RAD = 0.2].
      vx_max, vy_max: platform speed limits per axis [m/s; map] for descending [paper's
        x_rdb_max, y_rdb_max, not printed].
      rel_speed_max: relative horizontal speed UAV - platform allowed [m/s] [DESIGN §9].
      gate_horizon: horizon of the predicted relative error [s] [DESIGN §9; ~the MPC
        horizon np Ts = 0.2 s plus the ~0.3 s attitude-loop lag].
      gate_open_ticks: consecutive passing updates to open the gate [-] [hysteresis].
      gate_hysteresis: factor (>= 1) on the gate thresholds while it is open [-].
    Descent
      descent_speed: descent speed [m/s] [PX4 MPC_LAND_SPEED = 0.7].
      flare_height: height above the pad below which the descent slows [m] [choice].
      flare_speed: final descent speed [m/s] [PX4 MPC_LAND_CRWL = 0.3].
      descent_lead: how far the height command may run ahead of the UAV [m]
        [anti-windup choice].
      final_approach_height: height above the pad [m] below which a brief loss does not
        abort [PX4 PLD_FAPPR_ALT = 0.1, raised: the camera cone's footprint under 0.3 m
        is smaller than the pad's motion between frames].
      final_approach_timeout: how long (target age) the descent may continue on the
        prediction below final_approach_height [s] [PX4 precland uses 0.5 s beacon age
        there; 1.0 s gives the estimator's 0.5 s plus margin].
    Touchdown (platform frame, DESIGN §9)
      gear_height: body origin to the bottom of the landing gear [m] [AR.Drone 2.0, ~5 cm;
        measure on the vehicle].
      touchdown_height: gear height above the pad top counted as contact [m] [choice].
      touchdown_vz: relative vertical speed counted as "stopped" [m/s] [choice; PX4
        LNDMC_Z_VEL_MAX = 0.5 in world frame].
      touchdown_radius: horizontal error allowed at touchdown [m] [choice: pad radius].
      touchdown_ticks: consecutive contact updates for the land detector's first stage
        (ground contact) [-] [choice].
      touchdown_push: how far below contact the height command goes, so the controller
        presses the gear onto the pad [m] [choice].
      touchdown_vxy: relative horizontal speed counted as "stopped" [m/s] [PX4
        LNDMC_XY_VEL_MAX = 1.5 in world frame; relative to the pad here].
      land_thrust_max: commanded thrust [0..1] at or below which a vehicle in contact
        rests on the surface (second stage, maybe landed) [0.8 x hover 0.5: in free air it
        would sink at 2 m/s^2; PX4 uses MPC_MANTHR_MIN + 0.01 in its maybe-landed stage].
      maybe_landed_time: contact with low thrust held this long -> maybe landed [s] [PX4
        MAYBE_LAND_DETECTOR_TRIGGER_TIME 0.25 s; shorter on a moving pad].
      landed_time: maybe landed held this long -> landed, motors off [s] [PX4
        LAND_DETECTOR_TRIGGER_TIME 0.3 s; shorter on a moving pad].
      unknown_surface_speed: vertical standstill speed for a contact on a surface of
        unknown height (position untrusted, or something under the vehicle that is neither
        floor nor pad) [m/s] [choice].
      unknown_surface_thrust_max: commanded thrust [0..1] at or below which a standing
        vehicle of unknown height rests on something [0.6 x hover: only a surface can hold
        it still at that thrust].
      unknown_surface_time: that standstill at that thrust held this long -> maybe landed
        [s] [choice: 1 s, several times the time a free vehicle needs to move].
    Re-acquisition and safe end
      search_timeout: time searching around the predicted platform before the spiral
        restarts [s] [PX4 PLD_BTOUT = 5].
      search_radius: radius of the search spiral around the prediction [m] [choice].
      search_radial_speed: its growth rate [m/s] [choice].
      search_prediction_max: the platform is extrapolated at most this long past its
        last estimate [s] [choice: a turning robot invalidates longer predictions].
      max_searches: searches allowed before ABORT [-] [PX4 PLD_MAX_SRCH = 3].
      abort_hold_time: hover time at the start of ABORT [s] [choice].
      abort_descent_speed: descent speed to the ground in ABORT [m/s] [PX4 MPC_LAND_CRWL].
      ground_z: floor height [m; map] [arena].
    Geofence and limits
      geofence_min, geofence_max: (x, y, z) corners of the arena box [m; map] [arena].
      geofence_breach_margin: UAV outside the box by more than this [m] -> ABORT [choice].
      geofence_brake_accel: deceleration assumed for the stopping point [m/s^2] [less than
        half of g tan 35 deg, the tilt limit].
      geofence_reaction_time: time before the braking starts [s] [the MPC's input delay and
        attitude lag, 0.08 + 0.165 s].
      reference_speed_max: bound on the horizontal reference speed [m/s] [choice].
      pose_timeout: UAV pose older than this [s] -> FAILSAFE_DESCEND (the controller flies
        level and descends on its own) [DESIGN §8].
    Failsafe and restart
      implausible_depth: the gear measured this far below the floor (or below the pad top
        while over the pad) means the position is wrong -> FAILSAFE_DESCEND [m] [choice].
      join_height: a guidance that starts (or restarts) with the gear this far above the
        floor [m], the vehicle also moving vertically faster than join_speed, joins the
        flight in FAILSAFE_HOLD instead of starting IDLE [choice]; the autopilot's armed
        state and fresh controller setpoints, when known, decide first.
      join_speed: the vertical speed of that rule [m/s] [choice].
    """

    z_track: float = 1.0
    vz_track: float = 0.5
    takeoff_tolerance: float = 0.1
    takeoff_hold: float = 1.0
    takeoff_timeout: float = 15.0
    patrol_center: tuple[float, ...] = ()
    patrol_angular_speed: float = 0.6
    patrol_radial_speed: float = 0.05
    patrol_radius_min: float = 0.0
    patrol_radius_max: float = 1.5
    patrol_speed_max: float = 0.8
    patrol_alternate: bool = True
    patrol_timeout: float = 120.0
    acquire_ticks: int = 3
    lost_ticks: int = 3
    min_dwell: float = 0.5
    track_settle_time: float = 1.0
    hacc_rad: float = 0.2
    vx_max: float = 1.0
    vy_max: float = 1.0
    rel_speed_max: float = 0.3
    gate_horizon: float = 0.5
    gate_open_ticks: int = 3
    gate_hysteresis: float = 1.25
    descent_speed: float = 0.7
    flare_height: float = 0.4
    flare_speed: float = 0.3
    descent_lead: float = 0.3
    final_approach_height: float = 0.3
    final_approach_timeout: float = 1.0
    gear_height: float = 0.05
    touchdown_height: float = 0.05
    touchdown_vz: float = 0.15
    touchdown_radius: float = 0.25
    touchdown_ticks: int = 5
    touchdown_push: float = 0.1
    touchdown_vxy: float = 0.5
    land_thrust_max: float = 0.4
    maybe_landed_time: float = 0.1
    landed_time: float = 0.1
    unknown_surface_speed: float = 0.1
    unknown_surface_thrust_max: float = 0.3
    unknown_surface_time: float = 1.0
    search_timeout: float = 5.0
    search_radius: float = 0.5
    search_radial_speed: float = 0.1
    search_prediction_max: float = 3.0
    max_searches: int = 3
    abort_hold_time: float = 2.0
    abort_descent_speed: float = 0.3
    ground_z: float = 0.0
    geofence_min: tuple[float, ...] = (-4.0, -4.0, -0.2)
    geofence_max: tuple[float, ...] = (4.0, 4.0, 3.0)
    geofence_breach_margin: float = 0.5
    geofence_brake_accel: float = 3.0
    geofence_reaction_time: float = 0.25
    reference_speed_max: float = 2.0
    pose_timeout: float = 0.2
    implausible_depth: float = 0.15
    join_height: float = 0.15
    join_speed: float = 0.2

    def __post_init__(self) -> None:
        for name in ("z_track", "vz_track", "takeoff_tolerance", "takeoff_timeout",
                     "patrol_angular_speed", "patrol_radial_speed", "patrol_radius_max",
                     "patrol_speed_max", "patrol_timeout", "hacc_rad", "vx_max", "vy_max",
                     "rel_speed_max", "descent_speed", "flare_speed", "descent_lead",
                     "touchdown_height", "touchdown_vz", "touchdown_radius",
                     "search_timeout", "search_radius", "search_radial_speed",
                     "abort_descent_speed", "reference_speed_max", "pose_timeout",
                     "touchdown_vxy", "unknown_surface_speed", "geofence_brake_accel",
                     "implausible_depth", "join_height", "join_speed"):
            check_positive(name, getattr(self, name))
        for name in ("land_thrust_max", "unknown_surface_thrust_max"):
            check_range(name, getattr(self, name), 0.0, 1.0, lo_open=True)
        for name in ("maybe_landed_time", "landed_time", "unknown_surface_time",
                     "geofence_reaction_time"):
            check_range(name, getattr(self, name), 0.0, 10.0)
        for name in ("takeoff_hold", "min_dwell", "track_settle_time", "gate_horizon",
                     "flare_height", "final_approach_height", "final_approach_timeout",
                     "gear_height", "touchdown_push", "search_prediction_max",
                     "abort_hold_time", "geofence_breach_margin", "patrol_radius_min"):
            check_range(name, getattr(self, name), 0.0)
        check_range("ground_z", self.ground_z)
        check_range("gate_hysteresis", self.gate_hysteresis, 1.0, 3.0)
        for name in ("acquire_ticks", "lost_ticks", "gate_open_ticks", "touchdown_ticks"):
            check_int(name, getattr(self, name), 1)
        check_int("max_searches", self.max_searches, 0)
        if not isinstance(self.patrol_alternate, bool):
            raise ConfigError(f"patrol_alternate: expected true/false, got {self.patrol_alternate!r}")
        center = check_vector("patrol_center", self.patrol_center)
        if len(center) not in (0, 2):
            raise ConfigError(f"patrol_center: expected [] or [x, y], got {len(center)} values")
        lo = check_vector("geofence_min", self.geofence_min, 3)
        hi = check_vector("geofence_max", self.geofence_max, 3)
        for i, axis in enumerate("xyz"):
            if lo[i] >= hi[i]:
                raise ConfigError(f"geofence_min: {axis} = {lo[i]:g} must be < geofence_max "
                                  f"{axis} = {hi[i]:g}")
        check_range("z_track", self.z_track, max(lo[2], self.ground_z), hi[2], lo_open=True)
        check_range("patrol_radius_min", self.patrol_radius_min, 0.0, self.patrol_radius_max)
        check_range("patrol_radial_speed", self.patrol_radial_speed, 0.0,
                    self.patrol_speed_max, lo_open=True, hi_open=True)
        check_range("search_radial_speed", self.search_radial_speed, 0.0,
                    self.reference_speed_max, lo_open=True, hi_open=True)
        check_range("flare_speed", self.flare_speed, 0.0, self.descent_speed, lo_open=True)
