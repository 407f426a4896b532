# mocap_bridge: mocap processing and the virtual downward camera.
# The shipped (flight) values; every field of the core's config dataclass appears, with its
# unit and origin in the comment (test_params_files.py checks completeness). The ROS-free
# core and the node read the same file; the dataclass defaults are the published values
# (paper, PX4) the tuning started from.
/**/mocap_bridge:   # the node under any namespace (mpc-landing run --namespace /veh1)
  ros__parameters:
    mocap:
      output_rate_hz: 50.0   # pipeline rate [Hz] (DESIGN §2: 50 Hz).
      velocity_cutoff_hz: 10.0   # low-pass cutoff [Hz] of the velocity differentiator; 10 Hz keeps the lag ~20 ms while cutting sub-mm...
      velocity_damping: 0.7071067811865475   # damping ratio [-] of that low-pass (Butterworth).
      max_speed: 10.0   # samples implying a speed above this [m/s] are jumps (marker swap, ghost); well above the AR.Drone 2....
      max_age: 0.1   # a sample older than this [s] when it arrives is stale (needs ``t_now``).
      future_tolerance: 0.05   # a stamp may lead the receiver's clock by this much [s] (clock skew).
      quat_norm_tolerance: 0.05   # | |q| - 1 | above this [-] is rejected; within it q is normalised.
      frozen_count: 20   # this many consecutive bit-identical poses mean tracking is lost (Motive repeats the last pose); from...
      jump_reacquire_count: 25   # after this many consecutive jump rejections the body is taken to have really moved (re-labelled, or ...
      velocity_max_dt: 0.2   # a gap longer than this [s] restarts the velocity filter.
      y_up: false   # the mocap frame is Y-up and is converted to ``map`` Z-up.
    camera:
      half_angle_deg: 30.0   # half-angle of the field-of-view cone [deg], measured from the cone axis.
      axis: body   # 'body' = cone axis along the UAV's body -z (tilts with roll/pitch, a fixed camera); 'world' = along ...
      max_range: 3.0   # farthest camera-to-pad distance [m] at which the pad is still recognised.
      min_range: 0.0   # closest distance [m] (the pad overfills the image below it); 0 disables.
      camera_offset: [0.0, 0.0, 0.0]   # camera position in the body frame [m; FLU].
      dropout_probability: 0.0   # probability [-] that a frame that should see the pad does not (blur, occlusion); drawn from the Gene...
      marker_radius_m: 0.1   # radius [m] of the marker around the pad centre that must be partly in view [choice].
