# mocap_bridge: mocap processing and the virtual downward camera.
# The shipped (flight) values. The ROS-free core and the node read the same file; the
# defaults are the published values (paper, PX4) the tuning started from.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/mocap_bridge:
  ros__parameters:
    uav_body: uav                   # mocap rigid-body name of the UAV (e.g. mocap/<uav_body>/pose, see mocap_source)
    platform_body: platform         # mocap rigid-body name of the landing platform, not uav_body
    mocap_source: topics            # the mocap driver's topic layout: 'topics' = mocap/<body>/pose (PoseStamped, sim_plant), 'vrpn_mocap' = /vrpn_mocap/<body>/pose (PoseStamped), 'mocap4r2' = /rigid_bodies (mocap4r2_msgs/RigidBodies, by rigid_body_name, frame_number as the frame counter), 'motion_capture_tracking' = /poses (NamedPoseArray, by name); docs/mocap.md; one of topics, vrpn_mocap, mocap4r2, motion_capture_tracking
    mocap_topic: ""                 # topic override, '{body}' replaced by the body name for the per-body sources; empty: the source's default
    frame_id: map                   # frame of uav/pose, uav/twist and platform/pose (REP-103 map, Z up)
    mocap_best_effort: true         # subscribe the mocap topics best effort: a best-effort subscriber receives from reliable and best-effort publishers, a reliable one only from reliable ones; false: reliable
    detection_seed: 0               # [-] seed of the camera's dropout generator (camera.dropout_probability), so a run is reproducible; in [0, 2147483647]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    mocap:
      output_rate_hz: 50.0          # [Hz] pipeline rate (the 50 Hz of the paper's control loop); in [1, 1000]
      velocity_cutoff_hz: 10.0      # [Hz] low-pass cutoff of the velocity differentiator, below output_rate_hz; 10 Hz keeps the lag ~20 ms while cutting sub-mm mocap noise amplified by the difference; in (0, 500]
      velocity_damping: 0.7071067811865475  # [-] damping ratio of that low-pass (Butterworth: 1/sqrt(2)); in (0, 5]
      max_speed: 10.0               # [m/s] samples implying a speed above this are jumps (marker swap, ghost); well above the AR.Drone 2.0's ~5 m/s; in (0, 50]
      max_age: 0.1                  # [s] a sample older than this when it arrives is stale; in (0, 5]
      future_tolerance: 0.05        # [s] a stamp may lead the receiver's clock by this much (clock skew); in [0, 1]
      quat_norm_tolerance: 0.05     # [-] | |q| - 1 | above this is rejected; within it q is normalised; in (0, 0.5]
      frozen_count: 20              # [-] this many consecutive bit-identical poses of a body that was moving when they began mean tracking is lost (Motive repeats the last pose); from then on the repeats are rejected; 0 disables the check. A body at rest may repeat its pose (noise-free or quantised mocap): see frozen_min_speed; in [0, 10000]
      frozen_min_speed: 0.05        # [m/s] identical repeats count as frozen only when the body's filtered speed was above this at the last change of pose (tracking lost in motion); a vehicle standing still is bit-identical sample to sample and is published. A frozen stream of a slow vehicle is the controller's state monitor's to catch (it knows the commanded motion). With a frame counter (push(frame=)) a frame that does not advance is frozen at once, at any speed; in [0, 10]
      jump_reacquire_count: 25      # [-] after this many consecutive jump rejections the body is taken to have really moved (re-labelled, or a long occlusion) and the track restarts; in [1, 10000]
      velocity_max_dt: 0.2          # [s] a gap longer than this restarts the velocity filter; in (0, 5]
      y_up: false                   # the mocap frame is Y-up (Motive) and is converted to map Z-up
    camera:
      half_angle_deg: 30.0          # [deg] half-angle of the field-of-view cone, measured from the cone axis; in (0, 90)
      axis: body                    # 'body' = cone axis along the UAV's body -z (tilts with roll/pitch, a fixed camera); 'world' = along map -z (a gimballed camera); one of body, world
      max_range: 3.0                # [m] farthest camera-to-pad distance at which the pad is still recognised; in (0, 100]
      min_range: 0.0                # [m] closest distance, below max_range (the pad overfills the image below it); 0 disables; in [0, 100]
      camera_offset: [0.0, 0.0, 0.0]  # [m; FLU] camera position in the body frame; 3 values; each in [-2, 2]
      dropout_probability: 0.0      # [-] probability that a frame that should see the pad does not (blur, occlusion), drawn from the generator given to CameraModel; in [0, 1]
      # A 10 cm marker around the pad centre [choice].
      marker_radius_m: 0.1          # [m] radius of the marker around the pad centre that must be partly in view, so a camera a few centimetres above a pad it overlaps still sees it; 0 = the centre itself must be inside the cone; in [0, 5]
