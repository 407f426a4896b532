# guidance: the state machine of section IV.
# The shipped (flight) values; every field of the core's config dataclass appears, with its
# unit and origin in the comment (test_params_files.py checks completeness). The ROS-free
# core and the node read the same file; the dataclass defaults are the published values
# (paper, PX4) the tuning started from.
guidance:
  ros__parameters:
    guidance:
      z_track: 2.0   # tracking/patrol altitude [m; map]; paper's z_track is not printed. 2 m: the camera footprint (35 deg cone) on the pad is 1.2 m in radius, wide enough for the spiral pitch.
      vz_track: 0.5   # climb/return-to-altitude speed [m/s] [paper's v_z_track, not printed; below PX4 MPC_TKO_SPEED 1.5 m/...
      takeoff_tolerance: 0.1   # |z - z_track| [m] counted as "reached" [choice].
      takeoff_hold: 1.0   # time within tolerance [s] before PATROL [choice; hysteresis].
      takeoff_timeout: 15.0   # take-off not finished after this [s] -> ABORT [choice; paper reaches z_track 5 s after take-off].
      patrol_center: [0.0, 0.0]   # spiral centre (x, y) [m; map]; the arena centre (empty = the take-off point).
      patrol_angular_speed: 0.6   # nominal spiral angular speed [rad/s] [choice].
      patrol_radial_speed: 0.12   # radius growth/shrink rate [m/s]; with patrol_speed_max the pitch stays under the footprint diameter.
      patrol_radius_min: 0.0   # spiral radius bounds [m] [choice].
      patrol_radius_max: 3.5   # spiral radius bounds [m]: most of a 10 m x 10 m arena inside the geofence.
      patrol_speed_max: 1.5   # bound on the patrol reference speed [m/s]: faster than the fastest platform swept (1.5 m/s).
      patrol_alternate: true   # reverse the sense of rotation at every bounce of the radius [-] [choice: beyond the paper].
      patrol_timeout: 120.0   # time in one PATROL visit [s] before ABORT [choice: battery].
      acquire_ticks: 3   # consecutive detected updates to accept a detection [-] [choice].
      lost_ticks: 3   # consecutive undetected updates to declare a loss [-] [choice].
      min_dwell: 0.5   # minimum time in a mode before a non-safety switch [s] [choice].
      track_settle_time: 1.0   # centred within hacc_rad this long [s] before LANDING [choice].
      hacc_rad: 0.2   # horizontal acceptance radius [m] [PX4 PLD_HACC_RAD = 0.2].
      vx_max: 2.0   # platform speed limit per axis [m/s; map] for descending (paper's x_rdb_max, not printed). 2 m/s: the gate on the predicted relative error decides; 1 m/s per axis never opened on a 1.5 m/s circle.
      vy_max: 2.0   # as vx_max (paper's y_rdb_max).
      rel_speed_max: 0.3   # relative horizontal speed UAV - platform allowed [m/s] [DESIGN §9].
      gate_horizon: 0.5   # horizon of the predicted relative error [s] [DESIGN §9; ~the MPC horizon np Ts = 0.2 s plus the ~0.3...
      gate_open_ticks: 3   # consecutive passing updates to open the gate [-] [hysteresis].
      gate_hysteresis: 1.25   # factor (>= 1) on the gate thresholds while it is open [-].
      descent_speed: 0.7   # descent speed [m/s] [PX4 MPC_LAND_SPEED = 0.7].
      flare_height: 0.4   # height above the pad below which the descent slows [m] [choice].
      flare_speed: 0.15   # final descent speed [m/s]. PX4 MPC_LAND_CRWL is 0.3; 0.15 measured softer and more accurate (touchdown error p95 9.6 -> 5.8 cm in stop_and_go).
      descent_lead: 0.3   # how far the height command may run ahead of the UAV [m] [anti-windup choice].
      final_approach_height: 0.3   # height above the pad [m] below which a brief loss does not abort [PX4 PLD_FAPPR_ALT = 0.1, raised: t...
      final_approach_timeout: 1.0   # how long (target age) the descent may continue on the prediction below final_approach_height [s] [PX...
      gear_height: 0.05   # body origin to the bottom of the landing gear [m] [AR.Drone 2.0, ~5 cm; measure on the vehicle].
      touchdown_height: 0.02   # gear height above the pad top counted as contact [m]: motors off no more than 2 cm above it.
      touchdown_vz: 0.15   # relative vertical speed counted as "stopped" [m/s] [choice; PX4 LNDMC_Z_VEL_MAX = 0.5 in world frame...
      touchdown_radius: 0.25   # horizontal error allowed at touchdown [m] [choice: pad radius].
      touchdown_ticks: 5   # consecutive contact updates before motors off [-] [choice].
      touchdown_push: 0.1   # how far below contact the height command goes, so the controller presses the gear onto the pad [m] [...
      touchdown_vxy: 0.5   # relative horizontal speed counted as "stopped" [m/s] [PX4 LNDMC_XY_VEL_MAX = 1.5 in world frame; relative to the pad here].
      land_thrust_max: 0.4   # commanded thrust [0..1] at or below which a vehicle in contact rests on the surface (maybe landed) [0.8 x hover 0.5: in free air it would sink at 2 m/s^2].
      maybe_landed_time: 0.1   # contact with low thrust held this long -> maybe landed [s] [PX4 0.25 s; shorter on a moving pad].
      landed_time: 0.1   # maybe landed held this long -> landed, motors off [s] [PX4 0.3 s; shorter on a moving pad].
      unknown_surface_speed: 0.1   # vertical standstill speed for a contact on a surface of unknown height (position untrusted, or neither floor nor pad) [m/s] [choice].
      unknown_surface_thrust_max: 0.3   # commanded thrust [0..1] at or below which a vehicle holding its height rests on something [0.6 x hover: no vehicle hovers there].
      unknown_surface_time: 1.0   # that standstill at that thrust held this long -> maybe landed [s] [choice].
      search_timeout: 5.0   # time searching around the predicted platform before the spiral restarts [s] [PX4 PLD_BTOUT = 5].
      search_radius: 0.5   # radius of the search spiral around the prediction [m] [choice].
      search_radial_speed: 0.1   # its growth rate [m/s] [choice].
      search_prediction_max: 1.0   # the platform is extrapolated at most this long past its last estimate [s]: a 3 s extrapolation of a 1.5 m/s platform led the search into the geofence.
      max_searches: 3   # searches allowed before ABORT [-] [PX4 PLD_MAX_SRCH = 3].
      abort_hold_time: 2.0   # hover time at the start of ABORT [s] [choice].
      abort_descent_speed: 0.3   # descent speed to the ground in ABORT [m/s] [PX4 MPC_LAND_CRWL].
      ground_z: 0.0   # floor height [m; map] [arena].
      geofence_min: [-4.0, -4.0, -0.2]   # (x, y, z) corners of the arena box [m; map] [arena].
      geofence_max: [4.0, 4.0, 3.0]   # (x, y, z) corners of the arena box [m; map] [arena].
      geofence_breach_margin: 0.5   # UAV outside the box by more than this [m] -> ABORT [choice].
      geofence_brake_accel: 3.0   # deceleration assumed for the stopping point [m/s^2] [less than half of g tan 35 deg].
      geofence_reaction_time: 0.25   # time before the braking starts [s] [MPC input delay + attitude lag, 0.08 + 0.165 s].
      reference_speed_max: 2.0   # bound on the horizontal reference speed [m/s] [choice].
      pose_timeout: 0.2   # UAV pose older than this [s] -> FAILSAFE_DESCEND (the controller flies level and descends on its own) [DESIGN §8].
      implausible_depth: 0.15   # gear measured this far below the floor (or the pad top while over it) -> position wrong -> FAILSAFE_DESCEND [m] [choice].
      join_height: 0.15   # a guidance (re)started with the gear this far above the floor [m], moving vertically faster than join_speed, joins the flight (FAILSAFE_HOLD) [choice].
      join_speed: 0.2   # the vertical speed of that rule [m/s] [choice]; the autopilot's armed state and fresh controller setpoints decide first.
