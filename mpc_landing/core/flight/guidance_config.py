"""Guidance parameters: the paper's switching thresholds and PX4 precland's safety knobs.

Frames: heights and positions [m; map], speeds [m/s; map], times [s]. Validated at
construction, so a guidance that exists is configured within range.
"""

from __future__ import annotations

from dataclasses import dataclass

from mpc_landing.core.flight.config import ConfigError, check_range
from mpc_landing.core.flight.schema import param, validate

#: Integration steps are capped at this [s] so a stalled caller cannot make a ramp jump.
MAX_STEP = 0.1


@dataclass(frozen=True)
class GuidanceConfig:
    """Guidance parameters (``guidance`` node, ``guidance.*``). Every value SI; each field
    is declared with its unit, allowed range and origin in brackets (:func:`schema.param`).
    """

    # --- take-off
    z_track: float = param(1.0, "m; map", "tracking/patrol altitude [paper's z_track, not "
                           "printed; with the printed 63 s -> 65 s descent it is ~1 m]; inside "
                           "the geofence", "(0, 20]")
    vz_track: float = param(0.5, "m/s", "climb/return-to-altitude speed [paper's v_z_track, not "
                            "printed; below PX4 MPC_TKO_SPEED 1.5 m/s for an indoor arena]",
                            "(0, 3]")
    takeoff_tolerance: float = param(0.1, "m", "|z - z_track| counted as reached [choice]",
                                     "(0, 1]")
    takeoff_hold: float = param(1.0, "s", "time within tolerance before PATROL [choice; "
                                "hysteresis]", "[0, 10]")
    takeoff_timeout: float = param(15.0, "s", "take-off not finished after this -> ABORT "
                                   "[choice; the paper reaches z_track 5 s after take-off]",
                                   "(0, 300]")
    # --- patrol
    patrol_center: tuple[float, ...] = param((), "m; map", "spiral centre (x, y); empty = the "
                                             "take-off point [choice]", "[-100, 100]",
                                             sizes=(0, 2))
    patrol_angular_speed: float = param(0.6, "rad/s", "nominal spiral angular speed [choice]",
                                        "(0, 5]")
    patrol_radial_speed: float = param(0.05, "m/s", "spiral radius growth/shrink rate, below "
                                       "patrol_speed_max [choice: spiral pitch 2 pi 0.05/0.6 = "
                                       "0.52 m, less than the camera footprint diameter at 1 m]",
                                       "(0, 2]")
    patrol_radius_min: float = param(0.0, "m", "smallest spiral radius, at most "
                                     "patrol_radius_max [choice]", "[0, 50]")
    patrol_radius_max: float = param(1.5, "m", "largest spiral radius [choice]", "(0, 50]")
    patrol_speed_max: float = param(0.8, "m/s", "bound on the patrol reference speed [choice]",
                                    "(0, 5]")
    patrol_alternate: bool = param(True, "", "reverse the sense of rotation at every bounce of "
                                   "the radius [choice: beyond the paper; see Spiral]")
    patrol_timeout: float = param(120.0, "s", "time in one PATROL visit before ABORT [choice: "
                                  "battery]", "(0, 3600]")
    patrol_pitch_auto: bool = param(False, "", "spiral pitch from the camera footprint at "
                                    "z_track (camera_half_angle_deg, pad_top_height, "
                                    "patrol_overlap) instead of patrol_radial_speed; the "
                                    "search spiral too [choice]")
    patrol_overlap: float = param(0.2, "-", "share of the footprint diameter that neighbouring "
                                  "spiral turns overlap: pitch = 2 r_footprint (1 - overlap) "
                                  "[choice: margin for the platform's motion during a turn]",
                                  "[0, 0.9]")
    patrol_tilt_margin_deg: float = param(3.0, "deg", "cone half-angle given up for the "
                                          "patrol's own tilt (a body camera) in the footprint "
                                          "[the spiral's accelerations tilt ~2-5 deg]",
                                          "[0, 45]")
    # --- camera (patrol footprint, in-view tilt bound)
    camera_half_angle_deg: float = param(35.0, "deg", "half-angle of the downward camera's cone "
                                         "[the mocap_bridge camera; in simulation the "
                                         "scenario's detection block]", "(0, 90)")
    camera_axis: str = param("body", "", "'body' = the cone tilts with the UAV (the tilt bound "
                             "applies); 'world' = gimballed camera (no tilt bound)",
                             choices=("body", "world"))
    pad_top_height: float = param(0.3, "m", "pad top above ground_z, for the footprint before "
                                  "the pad is seen [platform]", "[0, 5]")
    view_tilt_bound: bool = param(False, "", "in TRACKING and LANDING bound the tilt so the pad "
                                  "stays inside a body camera's cone with view_margin_deg "
                                  "(Reference.tilt_max, per step) [choice]")
    view_margin_deg: float = param(5.0, "deg", "margin inside the cone kept by the tilt bound "
                                   "[choice]", "[0, 45]")
    view_tilt_min_deg: float = param(12.0, "deg", "the in-view tilt bound never goes below "
                                     "this: control authority first [choice]", "[1, 89]")
    # --- detection hysteresis and dwell
    acquire_ticks: int = param(3, "-", "consecutive detected updates to accept a detection "
                               "[choice]", "[1, 1000]")
    lost_ticks: int = param(3, "-", "consecutive undetected updates to declare a loss [choice]",
                            "[1, 1000]")
    min_dwell: float = param(0.5, "s", "minimum time in a mode before a non-safety switch "
                             "[choice]", "[0, 10]")
    # --- tracking and landing gate
    track_settle_time: float = param(1.0, "s", "centred within hacc_rad this long before "
                                     "LANDING [choice]", "[0, 60]")
    hacc_rad: float = param(0.2, "m", "horizontal acceptance radius [PX4 PLD_HACC_RAD = 0.2]",
                            "(0, 2]")
    vx_max: float = param(1.0, "m/s; map", "platform speed limit along x for descending "
                          "[paper's x_rdb_max, not printed]", "(0, 5]")
    vy_max: float = param(1.0, "m/s; map", "platform speed limit along y for descending "
                          "[paper's y_rdb_max, not printed]", "(0, 5]")
    platform_speed_max: float = param(5.0, "m/s; map", "horizontal platform speed (norm) "
                                      "above which the descent waits [beyond the paper's "
                                      "per-axis vx_max, vy_max]", "(0, 5]")
    rel_speed_max: float = param(0.3, "m/s", "relative horizontal speed UAV - platform allowed "
                                 "for descending [beyond the paper: PX4 precland has no such "
                                 "gate]", "(0, 2]")
    gate_horizon: float = param(0.5, "s", "horizon of the predicted relative error of the "
                                "landing gate [~the MPC horizon np Ts = 0.2 s plus the ~0.3 s "
                                "attitude-loop lag]", "[0, 5]")
    gate_accel_weight: float = param(1.0, "-", "weight of the pad's acceleration in the "
                                     "predicted errors of the landing gate (error + relative "
                                     "velocity x gate_horizon - weight x acceleration x "
                                     "gate_horizon^2 / 2) and of the touchdown gate (the same "
                                     "over the time to contact): 1 = the UAV does not follow "
                                     "the pad's acceleration, 0 = it does (the MPC previews "
                                     "it; what it does not follow shows in the error and the "
                                     "relative velocity)", "[0, 1]")
    gate_open_ticks: int = param(3, "-", "consecutive passing updates to open the gate "
                                 "[hysteresis]", "[1, 1000]")
    gate_hysteresis: float = param(1.25, "-", "factor on the gate thresholds while it is open "
                                   "[hysteresis]", "[1, 3]")
    # --- descent
    descent_speed: float = param(0.7, "m/s", "descent speed [PX4 MPC_LAND_SPEED = 0.7]",
                                 "(0, 3]")
    flare_height: float = param(0.4, "m", "height above the pad below which the descent slows "
                                "[choice]", "[0, 3]")
    flare_speed: float = param(0.3, "m/s", "final descent speed, at most descent_speed "
                               "[PX4 MPC_LAND_CRWL = 0.3]", "(0, 1.5]")
    touchdown_gate_height: float = param(0.12, "m", "gear height above the pad below which "
                                         "the descent goes on only while the touchdown it "
                                         "leads to is predicted inside touchdown_gate_error "
                                         "and touchdown_gate_speed; else the UAV holds that "
                                         "height above the pad until it is (a pad that turns "
                                         "or brakes under the flare); 0 = off [choice: the "
                                         "tracking lag under the pad's acceleration is what "
                                         "sets the touchdown error]", "[0, 1]")
    touchdown_gate_error: float = param(0.03, "m", "predicted horizontal error at contact "
                                        "(error + relative velocity x time to contact - the "
                                        "pad's acceleration term) allowed by the touchdown "
                                        "gate [choice: below the 5 cm goal]", "(0, 1]")
    touchdown_gate_speed: float = param(0.1, "m/s", "relative horizontal speed allowed by the "
                                        "touchdown gate [choice]", "(0, 2]")
    touchdown_gate_patience: float = param(2.0, "s", "the touchdown gate's limits grow by "
                                           "their own value every this many seconds of "
                                           "holding (a platform that never runs straight "
                                           "gets the best moment within a few seconds, not "
                                           "a wait until the time limit); 0 = never [choice]",
                                           "[0, 60]")
    touchdown_gate_patience_max: float = param(0.0, "-", "the largest factor the patience "
                                               "grows the touchdown gate's limits by (2: at "
                                               "most twice touchdown_gate_error and "
                                               "touchdown_gate_speed, before the open gate's "
                                               "gate_hysteresis); 0 = no cap [choice: uncapped, "
                                               "4-6 s holds over a turning pad let touchdowns "
                                               "through at 7-10 cm]; 0 or at least 1", "[0, 100]")
    descent_lead: float = param(0.3, "m", "how far the height command may run ahead of the UAV "
                                "[anti-windup choice]", "(0, 2]")
    # --- the gentle touchdown: over a platform slower than gentle_pad_speed and
    # accelerating less than gentle_pad_accel for gentle_window (estimated), the last
    # gentle_height of the flare at gentle_flare_speed, the height command at most
    # flare_lead below the UAV, the push ramped at touchdown_push_rate, and the holds'
    # feed-forward the command's own rate. Elsewhere the turning and braking platforms'
    # tuning: with all of it everywhere twisty_random waited out its time limit 4 times
    # in 91 (1 without).
    gentle_flare_speed: float = param(0.08, "m/s", "gentle touchdown: the speed of the last "
                                      "gentle_height of the flare, at most flare_speed; 0 = "
                                      "no gentle touchdown [choice: the touchdown goal over "
                                      "platforms <= 0.5 m/s is 0.15 m/s relative]", "[0, 1.5]")
    gentle_height: float = param(0.10, "m", "gentle touchdown: gear height above the pad "
                                 "below which gentle_flare_speed applies [choice: the whole "
                                 "0.4 m flare cost 4-8 s a landing]", "(0, 3]")
    gentle_pad_speed: float = param(0.55, "m/s", "gentle touchdown: platform speed "
                                    "(estimated) under which the platform is gentle "
                                    "[choice]", "(0, 5]")
    gentle_pad_accel: float = param(0.6, "m/s^2", "gentle touchdown: platform acceleration "
                                    "(estimated) under which the platform is gentle [choice: "
                                    "a slow pad turning hard is not]", "(0, 10]")
    gentle_filter_s: float = param(0.0, "s", "gentle touchdown: time constant of the "
                                   "first-order low-pass on the estimated platform speed "
                                   "and acceleration magnitudes that gentle_pad_speed and "
                                   "gentle_pad_accel judge; 0 = the raw estimates [choice: "
                                   "one noisy estimate above either limit restarts "
                                   "gentle_window]", "[0, 10]")
    gentle_window: float = param(3.0, "s", "gentle touchdown: how long the platform must "
                                 "have been gentle, in TRACKING and LANDING [choice: a "
                                 "stop-and-go robot that paused is not]", "[0, 30]")
    flare_lead: float = param(0.03, "m", "below flare_height, how far the height command "
                              "may run ahead of the UAV, at most descent_lead (above it "
                              "descent_lead), over every platform: the controller closes a "
                              "height error by descending faster than the flare [choice: 0.3 "
                              "m let a UAV that bounced up after the touchdown gate's hold "
                              "touch down at 0.24 m/s under a 0.15 m/s flare, and one that "
                              "came down from a view-keeping climb pass the touchdown gate's "
                              "height at 0.4 m/s]", "(0, 2]")
    touchdown_push_rate: float = param(0.15, "m/s", "gentle touchdown: in ground contact (the "
                                       "land detector's first stage, from touchdown_height "
                                       "above the pad) the height command goes down from the "
                                       "UAV's height to -touchdown_push at this rate "
                                       "(elsewhere at once); 0 = at once [choice: at once made "
                                       "the last 2 cm a 27 cm step]", "[0, 5]")
    final_approach_height: float = param(0.3, "m", "height above the pad below which a brief "
                                         "loss does not abort [PX4 PLD_FAPPR_ALT = 0.1, raised: "
                                         "the camera cone's footprint under 0.3 m is smaller "
                                         "than the pad's motion between frames]", "[0, 2]")
    final_approach_timeout: float = param(1.0, "s", "how long (target age) the descent may "
                                          "continue on the prediction below "
                                          "final_approach_height [PX4 precland uses 0.5 s "
                                          "beacon age there; 1.0 s gives the estimator's 0.5 s "
                                          "plus margin]", "[0, 5]")
    # --- touchdown (platform frame)
    gear_height: float = param(0.05, "m", "body origin to the bottom of the landing gear "
                               "[AR.Drone 2.0, ~5 cm; measure on the vehicle]", "[0, 0.5]")
    touchdown_height: float = param(0.05, "m", "gear height above the pad top counted as "
                                    "contact [choice]", "(0, 0.3]")
    contact_gap: float = param(0.005, "m", "gear height above the pad top at or below which a "
                               "first contact (the land detector's GROUND_CONTACT, seen from "
                               "touchdown_height) is on the pad: with the landing gate closed "
                               "the UAV climbs away only from higher, from here the contact's "
                               "push goes on [choice: PX4 SIH has no pad body, its vehicle "
                               "stops on the ground under the moving pad, and climbing away "
                               "from every such contact kept a 0.5 m/s circle from ever "
                               "landing; a gear 1 cm above a braking pad still climbs away]",
                               "[0, 0.3]")
    touchdown_vz: float = param(0.15, "m/s", "relative vertical speed counted as stopped "
                                "[choice; PX4 LNDMC_Z_VEL_MAX = 0.5 in world frame]", "(0, 1]")
    touchdown_radius: float = param(0.25, "m", "horizontal error allowed at touchdown [choice: "
                                    "pad radius]", "(0, 2]")
    touchdown_ticks: int = param(5, "-", "consecutive contact updates for the land "
                                 "detector's first stage (ground contact) [choice]", "[1, 500]")
    touchdown_vxy: float = param(0.5, "m/s", "relative horizontal speed counted as stopped "
                                 "[PX4 LNDMC_XY_VEL_MAX = 1.5 in world frame; relative to the "
                                 "pad here]", "(0, 3]")
    land_thrust_max: float = param(0.4, "-", "commanded thrust (0..1) at or below which a "
                                   "vehicle in contact rests on the surface (land detector "
                                   "stage 2, maybe landed) [0.8 x hover 0.5: in free air it "
                                   "would sink at 2 m/s^2; PX4 uses MPC_MANTHR_MIN + 0.01]",
                                   "(0, 1]")
    maybe_landed_time: float = param(0.1, "s", "contact with low thrust held this long -> maybe "
                                     "landed [PX4 MAYBE_LAND_DETECTOR_TRIGGER_TIME 0.25 s; "
                                     "shorter on a moving pad]", "[0, 10]")
    landed_time: float = param(0.1, "s", "maybe landed held this long -> landed, motors off "
                               "[PX4 LAND_DETECTOR_TRIGGER_TIME 0.3 s; shorter on a moving pad]",
                               "[0, 10]")
    unknown_surface_speed: float = param(0.1, "m/s", "vertical standstill speed for a contact "
                                         "on a surface of unknown height (position untrusted, "
                                         "or neither floor nor pad) [choice]", "(0, 1]")
    unknown_surface_thrust_max: float = param(0.3, "-", "commanded thrust (0..1) at or below "
                                              "which a standing vehicle of unknown height "
                                              "rests on something [0.6 x hover]", "(0, 1]")
    unknown_surface_time: float = param(1.0, "s", "that standstill at that thrust held this "
                                        "long -> maybe landed [choice: several times what a "
                                        "free vehicle needs to move]", "[0, 10]")
    touchdown_push: float = param(0.25, "m", "how far below contact the height command goes, "
                                  "so the controller presses the gear onto the pad [choice: "
                                  "0.1 m left the thrust near land_thrust_max for 1.5 s on the "
                                  "pad, the disturbance observer taking the pad's push for a "
                                  "disturbance, and a UAV sliding on a turning pad failed safe]",
                                  "[0, 0.5]")
    # --- re-acquisition and safe end
    search_timeout: float = param(5.0, "s", "time searching around the predicted platform "
                                  "before the spiral restarts [PX4 PLD_BTOUT = 5]", "(0, 600]")
    search_radius: float = param(0.5, "m", "radius of the search spiral around the prediction "
                                 "[choice]", "(0, 10]")
    search_radial_speed: float = param(0.1, "m/s", "growth rate of the search spiral, below "
                                       "reference_speed_max [choice]", "(0, 2]")
    search_prediction_max: float = param(3.0, "s", "the platform is extrapolated at most this "
                                         "long past its last estimate [choice: a turning robot "
                                         "invalidates longer predictions]", "[0, 10]")
    lost_timeout: float = param(0.0, "s", "target age up to which a loss in TRACKING or "
                                "LANDING is flown on the prediction (descent paused, climb to "
                                "z_track) instead of starting a search; 0 = the estimator's "
                                "loss starts a search at once [PX4 PLD_BTOUT = 5 s: shorter, "
                                "the platform moves]", "[0, 10]")
    search_reset_time: float = param(0.0, "s", "tracked this long without a loss -> the search "
                                     "count restarts (the attempts count one loss episode); "
                                     "0 = never [choice]", "[0, 600]")
    search_widen_speed: float = param(0.0, "m/s", "the search spiral's radius grows with the "
                                      "prediction's age at this rate (the platform's speed "
                                      "uncertainty), up to patrol_radius_max [choice]", "[0, 5]")
    gate_climb_after: float = param(0.0, "s", "landing gate closed this long -> climb back to "
                                    "z_track above the pad and wait there (the paper: the UAV "
                                    "waited until the speed decreased); 0 = hold the height "
                                    "reached [choice]", "[0, 60]")
    max_searches: int = param(3, "-", "searches allowed before ABORT [PX4 PLD_MAX_SRCH = 3]",
                              "[0, 100]")
    abort_hold_time: float = param(2.0, "s", "hover time at the start of ABORT [choice]",
                                   "[0, 60]")
    abort_descent_speed: float = param(0.3, "m/s", "descent speed to the ground in ABORT "
                                       "[PX4 MPC_LAND_CRWL]", "(0, 2]")
    ground_z: float = param(0.0, "m; map", "floor height [arena]", "[-100, 100]")
    # --- geofence and limits
    geofence_min: tuple[float, ...] = param((-4.0, -4.0, -0.2), "m; map", "(x, y, z) low "
                                            "corner of the arena box, below geofence_max on "
                                            "every axis [arena]", "[-1000, 1000]", sizes=3)
    geofence_max: tuple[float, ...] = param((4.0, 4.0, 3.0), "m; map", "(x, y, z) high corner "
                                            "of the arena box [arena]", "[-1000, 1000]",
                                            sizes=3)
    geofence_breach_margin: float = param(0.5, "m", "UAV outside the box by more than this -> "
                                          "ABORT [choice]", "[0, 10]")
    geofence_brake_accel: float = param(3.0, "m/s^2", "deceleration assumed for the stopping "
                                        "point [less than half of g tan 35 deg, the tilt "
                                        "limit]", "(0, 20]")
    geofence_reaction_time: float = param(0.25, "s", "time before the braking starts [the "
                                          "MPC's input delay and attitude lag, 0.08 + 0.165 s]",
                                          "[0, 10]")
    reference_speed_max: float = param(2.0, "m/s", "bound on the horizontal reference speed "
                                       "[choice]", "(0, 5]")
    pose_timeout: float = param(0.2, "s", "UAV pose older than this -> FAILSAFE_DESCEND (the "
                                "controller flies level and descends on its own) [safety: "
                                "stale input]", "(0, 5]")
    # --- failsafe and restart
    failsafe_recover_time: float = param(1.0, "s", "FAILSAFE_DESCEND -> FAILSAFE_HOLD only once "
                                         "the UAV state has been trusted again this long, "
                                         "doubled at each further loss of the flight (at most "
                                         "16 x): a state that comes and goes is not flown on "
                                         "again at once [hysteresis; meanwhile the reference "
                                         "holds the last trusted position]", "[0, 60]")
    implausible_depth: float = param(0.15, "m", "the gear measured this far below the floor (or "
                                     "the pad top while over the pad) means the position is "
                                     "wrong -> FAILSAFE_DESCEND [choice]", "(0, 2]")
    join_height: float = param(0.15, "m", "a guidance that starts (or restarts) with the gear "
                               "this far above the floor, moving vertically faster than "
                               "join_speed, joins the flight in FAILSAFE_HOLD instead of "
                               "starting IDLE (the autopilot's armed state and fresh controller "
                               "setpoints, when known, decide first) [choice]", "(0, 5]")
    join_speed: float = param(0.2, "m/s", "the vertical speed of the join_height rule "
                              "[choice]", "(0, 5]")

    def __post_init__(self) -> None:
        validate(self)
        lo, hi = self.geofence_min, self.geofence_max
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
        check_range("flare_lead", self.flare_lead, 0.0, self.descent_lead, lo_open=True)
        if 0.0 < self.touchdown_gate_patience_max < 1.0:
            raise ConfigError(f"touchdown_gate_patience_max: {self.touchdown_gate_patience_max:g} "
                              f"would shrink the limits; 0 (no cap) or at least 1")
        check_range("gentle_flare_speed", self.gentle_flare_speed, 0.0, self.flare_speed)
