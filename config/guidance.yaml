# guidance: the state machine of section IV.
# The shipped (flight) values. The ROS-free core and the node read the same file; the
# defaults are the published values (paper, PX4) the tuning started from.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/guidance:
  ros__parameters:
    rate_hz: 50.0                   # [Hz] guidance update and reference rate; in [1, 1000]
    frame_id: map                   # frame of the published reference (REP-103 map, Z up)
    autostart: true                 # take off once the UAV state has been fresh for autostart_steady_s and the target estimator streams; false: wait for the guidance/start service
    autostart_steady_s: 1.0         # [s] autostart on the wall clock: the UAV state fresh at every tick for this long first (a graph still starting stalls; on sim time 0: the lockstep plant waits); in [0, 60]
    stale_timeout_s: 0.1            # [s] max time since uav/pose and uav/twist arrived (node clock; 0.1 s = 5 periods at 50 Hz); older: no reference is published; in [0.005, 5]; live (ros2 param set)
    target_timeout_s: 0.1           # [s] max time since the target estimate arrived; older: not detected; in [0.005, 5]; live (ros2 param set)
    max_latency_s: 0.25             # [s] an input older than this when it arrived is stale although it just came (a backlog after a stall); staleness is otherwise judged by the time since the arrival [measured pipeline ~30 ms, README]; ignored on sim time (the stamp rule); in [0, 2]
    sim_wait_ticks: 5               # [-] on sim time (lockstep) a stale UAV state first means the graph has not caught up: skip up to this many ticks before FAILSAFE_DESCEND; 0 = never wait; in [0, 100]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    guidance:
      # The paper's z_track is not printed. 2 m: the camera footprint (35 deg cone) on the pad is
      # 1.2 m in radius, wide enough for the spiral pitch.
      z_track: 2.0                  # [m; map] tracking/patrol altitude [paper's z_track, not printed; with the printed 63 s -> 65 s descent it is ~1 m]; inside the geofence; in (0, 20]
      vz_track: 0.5                 # [m/s] climb/return-to-altitude speed [paper's v_z_track, not printed; below PX4 MPC_TKO_SPEED 1.5 m/s for an indoor arena]; in (0, 3]
      takeoff_tolerance: 0.1        # [m] |z - z_track| counted as reached [choice]; in (0, 1]
      takeoff_hold: 1.0             # [s] time within tolerance before PATROL [choice; hysteresis]; in [0, 10]
      takeoff_timeout: 15.0         # [s] take-off not finished after this -> ABORT [choice; the paper reaches z_track 5 s after take-off]; in (0, 300]
      # The arena centre.
      patrol_center: [0.0, 0.0]     # [m; map] spiral centre (x, y); empty = the take-off point [choice]; 0 or 2 values; each in [-100, 100]
      patrol_angular_speed: 0.6     # [rad/s] nominal spiral angular speed [choice]; in (0, 5]
      # With patrol_speed_max the spiral pitch stays under the camera footprint diameter.
      patrol_radial_speed: 0.12     # [m/s] spiral radius growth/shrink rate, below patrol_speed_max [choice: spiral pitch 2 pi 0.05/0.6 = 0.52 m, less than the camera footprint diameter at 1 m]; in (0, 2]
      patrol_radius_min: 0.0        # [m] smallest spiral radius, at most patrol_radius_max [choice]; in [0, 50]
      # Most of a 10 m x 10 m arena inside the geofence.
      patrol_radius_max: 3.5        # [m] largest spiral radius [choice]; in (0, 50]
      # Faster than the fastest platform swept (1.5 m/s). 2.5 m/s (was 1.5): a 15 deg
      # camera's spiral over a 14 m arena took longer than patrol_timeout to cover it
      # (narrow_cone_far: 65 % found the robot, 100 % at 2.5 over seeds 0-19); in the default
      # 8 m arena the spiral reaches it only on its outer turns.
      patrol_speed_max: 2.5         # [m/s] bound on the patrol reference speed [choice]; in (0, 5]
      patrol_alternate: true        # reverse the sense of rotation at every bounce of the radius [choice: beyond the paper; see Spiral]
      patrol_timeout: 120.0         # [s] time in one PATROL visit before ABORT [choice: battery]; in (0, 3600]
      # The spiral's turns a camera footprint apart (minus the overlap): a 15 deg cone gets a
      # tighter spiral than a 35 deg one.
      patrol_pitch_auto: true       # spiral pitch from the camera footprint at z_track (camera_half_angle_deg, pad_top_height, patrol_overlap) instead of patrol_radial_speed; the search spiral too [choice]
      patrol_overlap: 0.2           # [-] share of the footprint diameter that neighbouring spiral turns overlap: pitch = 2 r_footprint (1 - overlap) [choice: margin for the platform's motion during a turn]; in [0, 0.9]
      patrol_tilt_margin_deg: 3.0   # [deg] cone half-angle given up for the patrol's own tilt (a body camera) in the footprint [the spiral's accelerations tilt ~2-5 deg]; in [0, 45]
      # As mocap_bridge camera.half_angle_deg (the vehicle's camera); simulation: the scenario's.
      camera_half_angle_deg: 30.0   # [deg] half-angle of the downward camera's cone [the mocap_bridge camera; in simulation the scenario's detection block]; in (0, 90)
      camera_axis: body             # 'body' = the cone tilts with the UAV (the tilt bound applies); 'world' = gimballed camera (no tilt bound); one of body, world
      pad_top_height: 0.3           # [m] pad top above ground_z, for the footprint before the pad is seen [platform]; in [0, 5]
      # A body camera's 35 deg cone and a 35 deg tilt limit put the pad at the cone's edge at
      # full tilt: every loss on braking corners came with a 33-35 deg tilt peak.
      view_tilt_bound: true         # in TRACKING and LANDING bound the tilt so the pad stays inside a body camera's cone with view_margin_deg (Reference.tilt_max, per step) [choice]
      view_margin_deg: 5.0          # [deg] margin inside the cone kept by the tilt bound [choice]; in [0, 45]
      view_tilt_min_deg: 12.0       # [deg] the in-view tilt bound never goes below this: control authority first [choice]; in [1, 89]
      acquire_ticks: 3              # [-] consecutive detected updates to accept a detection [choice]; in [1, 1000]
      lost_ticks: 3                 # [-] consecutive undetected updates to declare a loss [choice]; in [1, 1000]
      min_dwell: 0.5                # [s] minimum time in a mode before a non-safety switch [choice]; in [0, 10]
      track_settle_time: 1.0        # [s] centred within hacc_rad this long before LANDING [choice]; in [0, 60]
      hacc_rad: 0.2                 # [m] horizontal acceptance radius [PX4 PLD_HACC_RAD = 0.2]; in (0, 2]
      # 2 m/s: the gate on the predicted relative error decides; 1 m/s per axis never opened on
      # a 1.5 m/s circle.
      vx_max: 2.0                   # [m/s; map] platform speed limit along x for descending [paper's x_rdb_max, not printed]; in (0, 5]
      # As vx_max.
      vy_max: 2.0                   # [m/s; map] platform speed limit along y for descending [paper's y_rdb_max, not printed]; in (0, 5]
      # Above the 1.5 m/s of the speed sweep: a faster platform is waited out at z_track.
      platform_speed_max: 1.6       # [m/s; map] horizontal platform speed (norm) above which the descent waits [beyond the paper's per-axis vx_max, vy_max]; in (0, 5]
      rel_speed_max: 0.3            # [m/s] relative horizontal speed UAV - platform allowed for descending [beyond the paper: PX4 precland has no such gate]; in (0, 2]
      gate_horizon: 0.5             # [s] horizon of the predicted relative error of the landing gate [~the MPC horizon np Ts = 0.2 s plus the ~0.3 s attitude-loop lag]; in [0, 5]
      # 0 (was 1): the MPC previews the pad's acceleration, so the UAV follows it; counting
      # it as unfollowed for 0.5 s closed the gate whenever a twisty_random pad turned
      # (seeds 0-59: 58 -> 60 of 60 landed, take-off to motors off median 49 -> 41 s).
      gate_accel_weight: 0.0        # [-] weight of the pad's acceleration in the predicted errors of the landing gate (error + relative velocity x gate_horizon - weight x acceleration x gate_horizon^2 / 2) and of the touchdown gate (the same over the time to contact): 1 = the UAV does not follow the pad's acceleration, 0 = it does (the MPC previews it; what it does not follow shows in the error and the relative velocity); in [0, 1]
      gate_open_ticks: 3            # [-] consecutive passing updates to open the gate [hysteresis]; in [1, 1000]
      gate_hysteresis: 1.25         # [-] factor on the gate thresholds while it is open [hysteresis]; in [1, 3]
      descent_speed: 0.7            # [m/s] descent speed [PX4 MPC_LAND_SPEED = 0.7]; in (0, 3]
      flare_height: 0.4             # [m] height above the pad below which the descent slows [choice]; in [0, 3]
      # PX4 MPC_LAND_CRWL is 0.3; 0.15 measured softer and more accurate (touchdown error p95
      # 9.6 -> 5.8 cm in stop_and_go).
      flare_speed: 0.15             # [m/s] final descent speed, at most descent_speed [PX4 MPC_LAND_CRWL = 0.3]; in (0, 1.5]
      # 0.06 m (was 0.12): the judged drop lasts 0.4 s instead of 0.8 s, less time for a
      # turning pad to surprise it (twisty_random, seeds 0-19: touchdown error p95 16.5 ->
      # 10.7 cm, relative speed p95 0.40 -> 0.30 m/s; all scenarios p95 8.3 -> 6.7 cm).
      touchdown_gate_height: 0.06   # [m] gear height above the pad below which the descent goes on only while the touchdown it leads to is predicted inside touchdown_gate_error and touchdown_gate_speed; else the UAV holds that height above the pad until it is (a pad that turns or brakes under the flare); 0 = off [choice: the tracking lag under the pad's acceleration is what sets the touchdown error]; in [0, 1]
      touchdown_gate_error: 0.03    # [m] predicted horizontal error at contact (error + relative velocity x time to contact - the pad's acceleration term) allowed by the touchdown gate [choice: below the 5 cm goal]; in (0, 1]
      touchdown_gate_speed: 0.1     # [m/s] relative horizontal speed allowed by the touchdown gate [choice]; in (0, 2]
      touchdown_gate_patience: 2.0  # [s] the touchdown gate's limits grow by their own value every this many seconds of holding (a platform that never runs straight gets the best moment within a few seconds, not a wait until the time limit); 0 = never [choice]; in [0, 60]
      touchdown_gate_patience_max: 2.0  # [-] the largest factor the patience grows the touchdown gate's limits by (2: at most twice touchdown_gate_error and touchdown_gate_speed, before the open gate's gate_hysteresis); 0 = no cap [choice: uncapped, 4-6 s holds over a turning pad let touchdowns through at 7-10 cm]; 0 or at least 1; in [0, 100]
      descent_lead: 0.3             # [m] how far the height command may run ahead of the UAV [anti-windup choice]; in (0, 2]
      gentle_flare_speed: 0.08      # [m/s] gentle touchdown: the speed of the last gentle_height of the flare, at most flare_speed; 0 = no gentle touchdown [choice: the touchdown goal over platforms <= 0.5 m/s is 0.15 m/s relative]; in [0, 1.5]
      gentle_height: 0.1            # [m] gentle touchdown: gear height above the pad below which gentle_flare_speed applies [choice: the whole 0.4 m flare cost 4-8 s a landing]; in (0, 3]
      gentle_pad_speed: 0.55        # [m/s] gentle touchdown: platform speed (estimated) under which the platform is gentle [choice]; in (0, 5]
      gentle_pad_accel: 0.6         # [m/s^2] gentle touchdown: platform acceleration (estimated) under which the platform is gentle [choice: a slow pad turning hard is not]; in (0, 10]
      # 0: the raw estimates (the shipped 5 mm filter's are quiet enough). A faster filter
      # needs it: with 2 mm measurement noise a raw estimate on a 0.5 m/s circle crosses
      # gentle_pad_accel 0.6 in 1.2 % of the ticks (11 % with a jerk density of 3), each
      # restarting gentle_window, and the slow platforms lost the gentle flare (relative
      # speed p95 0.19-0.21 m/s); low-passed 0.5 s the largest is 0.36 (0.48).
      gentle_filter_s: 0.0          # [s] gentle touchdown: time constant of the first-order low-pass on the estimated platform speed and acceleration magnitudes that gentle_pad_speed and gentle_pad_accel judge; 0 = the raw estimates [choice: one noisy estimate above either limit restarts gentle_window]; in [0, 10]
      gentle_window: 3.0            # [s] gentle touchdown: how long the platform must have been gentle, in TRACKING and LANDING [choice: a stop-and-go robot that paused is not]; in [0, 30]
      flare_lead: 0.03              # [m] below flare_height, how far the height command may run ahead of the UAV, at most descent_lead (above it descent_lead), over every platform: the controller closes a height error by descending faster than the flare [choice: 0.3 m let a UAV that bounced up after the touchdown gate's hold touch down at 0.24 m/s under a 0.15 m/s flare, and one that came down from a view-keeping climb pass the touchdown gate's height at 0.4 m/s]; in (0, 2]
      touchdown_push_rate: 0.15     # [m/s] gentle touchdown: in ground contact (the land detector's first stage, from touchdown_height above the pad) the height command goes down from the UAV's height to -touchdown_push at this rate (elsewhere at once); 0 = at once [choice: at once made the last 2 cm a 27 cm step]; in [0, 5]
      final_approach_height: 0.3    # [m] height above the pad below which a brief loss does not abort [PX4 PLD_FAPPR_ALT = 0.1, raised: the camera cone's footprint under 0.3 m is smaller than the pad's motion between frames]; in [0, 2]
      final_approach_timeout: 1.0   # [s] how long (target age) the descent may continue on the prediction below final_approach_height [PX4 precland uses 0.5 s beacon age there; 1.0 s gives the estimator's 0.5 s plus margin]; in [0, 5]
      gear_height: 0.05             # [m] body origin to the bottom of the landing gear [AR.Drone 2.0, ~5 cm; measure on the vehicle]; in [0, 0.5]
      # Motors off no more than 2 cm above the pad.
      touchdown_height: 0.02        # [m] gear height above the pad top counted as contact [choice]; in (0, 0.3]
      contact_gap: 0.005            # [m] gear height above the pad top at or below which a first contact (the land detector's GROUND_CONTACT, seen from touchdown_height) is on the pad: with the landing gate closed the UAV climbs away only from higher, from here the contact's push goes on [choice: PX4 SIH has no pad body, its vehicle stops on the ground under the moving pad, and climbing away from every such contact kept a 0.5 m/s circle from ever landing; a gear 1 cm above a braking pad still climbs away]; in [0, 0.3]
      touchdown_vz: 0.15            # [m/s] relative vertical speed counted as stopped [choice; PX4 LNDMC_Z_VEL_MAX = 0.5 in world frame]; in (0, 1]
      touchdown_radius: 0.25        # [m] horizontal error allowed at touchdown [choice: pad radius]; in (0, 2]
      touchdown_ticks: 5            # [-] consecutive contact updates for the land detector's first stage (ground contact) [choice]; in [1, 500]
      touchdown_vxy: 0.5            # [m/s] relative horizontal speed counted as stopped [PX4 LNDMC_XY_VEL_MAX = 1.5 in world frame; relative to the pad here]; in (0, 3]
      land_thrust_max: 0.4          # [-] commanded thrust (0..1) at or below which a vehicle in contact rests on the surface (land detector stage 2, maybe landed) [0.8 x hover 0.5: in free air it would sink at 2 m/s^2; PX4 uses MPC_MANTHR_MIN + 0.01]; in (0, 1]
      maybe_landed_time: 0.1        # [s] contact with low thrust held this long -> maybe landed [PX4 MAYBE_LAND_DETECTOR_TRIGGER_TIME 0.25 s; shorter on a moving pad]; in [0, 10]
      landed_time: 0.1              # [s] maybe landed held this long -> landed, motors off [PX4 LAND_DETECTOR_TRIGGER_TIME 0.3 s; shorter on a moving pad]; in [0, 10]
      unknown_surface_speed: 0.1    # [m/s] vertical standstill speed for a contact on a surface of unknown height (position untrusted, or neither floor nor pad) [choice]; in (0, 1]
      unknown_surface_thrust_max: 0.3  # [-] commanded thrust (0..1) at or below which a standing vehicle of unknown height rests on something [0.6 x hover]; in (0, 1]
      unknown_surface_time: 1.0     # [s] that standstill at that thrust held this long -> maybe landed [choice: several times what a free vehicle needs to move]; in [0, 10]
      touchdown_push: 0.25          # [m] how far below contact the height command goes, so the controller presses the gear onto the pad [choice: 0.1 m left the thrust near land_thrust_max for 1.5 s on the pad, the disturbance observer taking the pad's push for a disturbance, and a UAV sliding on a turning pad failed safe]; in [0, 0.5]
      search_timeout: 5.0           # [s] time searching around the predicted platform before the spiral restarts [PX4 PLD_BTOUT = 5]; in (0, 600]
      search_radius: 0.5            # [m] radius of the search spiral around the prediction [choice]; in (0, 10]
      search_radial_speed: 0.1      # [m/s] growth rate of the search spiral, below reference_speed_max [choice]; in (0, 2]
      # A 3 s extrapolation of a 1.5 m/s platform led the search into the geofence.
      search_prediction_max: 1.0    # [s] the platform is extrapolated at most this long past its last estimate [choice: a turning robot invalidates longer predictions]; in [0, 10]
      # A short loss (the tilt of a hard braking, a dropout burst) is flown on the prediction at
      # z_track, not counted as a search.
      lost_timeout: 1.5             # [s] target age up to which a loss in TRACKING or LANDING is flown on the prediction (descent paused, climb to z_track) instead of starting a search; 0 = the estimator's loss starts a search at once [PX4 PLD_BTOUT = 5 s: shorter, the platform moves]; in [0, 10]
      # Three brief losses far apart aborted missions over the pad: the count is per episode.
      search_reset_time: 2.0        # [s] tracked this long without a loss -> the search count restarts (the attempts count one loss episode); 0 = never [choice]; in [0, 600]
      # About the platforms' speed: the region the platform can be in grows with the age.
      search_widen_speed: 0.5       # [m/s] the search spiral's radius grows with the prediction's age at this rate (the platform's speed uncertainty), up to patrol_radius_max [choice]; in [0, 5]
      # Wait, don't abort: a gate closed for 1 s climbs back to z_track, where the footprint
      # is widest, and the descent resumes when it opens.
      gate_climb_after: 1.0         # [s] landing gate closed this long -> climb back to z_track above the pad and wait there (the paper: the UAV waited until the speed decreased); 0 = hold the height reached [choice]; in [0, 60]
      max_searches: 3               # [-] searches allowed before ABORT [PX4 PLD_MAX_SRCH = 3]; in [0, 100]
      abort_hold_time: 2.0          # [s] hover time at the start of ABORT [choice]; in [0, 60]
      abort_descent_speed: 0.3      # [m/s] descent speed to the ground in ABORT [PX4 MPC_LAND_CRWL]; in (0, 2]
      ground_z: 0.0                 # [m; map] floor height [arena]; in [-100, 100]
      geofence_min: [-4.0, -4.0, -0.2]  # [m; map] (x, y, z) low corner of the arena box, below geofence_max on every axis [arena]; 3 values; each in [-1000, 1000]
      geofence_max: [4.0, 4.0, 3.0]  # [m; map] (x, y, z) high corner of the arena box [arena]; 3 values; each in [-1000, 1000]
      geofence_breach_margin: 0.5   # [m] UAV outside the box by more than this -> ABORT [choice]; in [0, 10]
      geofence_brake_accel: 3.0     # [m/s^2] deceleration assumed for the stopping point [less than half of g tan 35 deg, the tilt limit]; in (0, 20]
      geofence_reaction_time: 0.25  # [s] time before the braking starts [the MPC's input delay and attitude lag, 0.08 + 0.165 s]; in [0, 10]
      reference_speed_max: 2.0      # [m/s] bound on the horizontal reference speed [choice]; in (0, 5]
      pose_timeout: 0.2             # [s] UAV pose older than this -> FAILSAFE_DESCEND (the controller flies level and descends on its own) [safety: stale input]; in (0, 5]
      failsafe_recover_time: 1.0    # [s] FAILSAFE_DESCEND -> FAILSAFE_HOLD only once the UAV state has been trusted again this long, doubled at each further loss of the flight (at most 16 x): a state that comes and goes is not flown on again at once [hysteresis; meanwhile the reference holds the last trusted position]; in [0, 60]
      implausible_depth: 0.15       # [m] the gear measured this far below the floor (or the pad top while over the pad) means the position is wrong -> FAILSAFE_DESCEND [choice]; in (0, 2]
      join_height: 0.15             # [m] a guidance that starts (or restarts) with the gear this far above the floor, moving vertically faster than join_speed, joins the flight in FAILSAFE_HOLD instead of starting IDLE (the autopilot's armed state and fresh controller setpoints, when known, decide first) [choice]; in (0, 5]
      join_speed: 0.2               # [m/s] the vertical speed of the join_height rule [choice]; in (0, 5]
