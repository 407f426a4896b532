# Paper-like run (Macés-Hernández et al., section VI): a slow ground robot shuttling on a
# short straight path, the UAV on the ground 2.5 m away, so the camera only finds the
# robot once the patrol spiral brings it overhead. Positions [m; map], speeds [m/s].
name: default
description: slow robot (0.25 m/s) shuttling on a 3 m line; UAV starts 2.5 m away on the ground
seed: 1
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}   # [m] mocap lab 10 m x 10 m x 3 m
platform:
  size_m: 0.5                  # [m] square pad side
  height_m: 0.3                # [m] pad top above the ground
  accel_max: 0.3               # [m/s^2]
  start_delay_s: 0.0           # [s]
  trajectory:
    type: line
    start: [-1.5, -1.0]        # [m; map]
    heading_deg: 30.0          # [deg]
    speed: 0.25                # [m/s]
    length_m: 3.0              # [m] shuttle length (stays inside the arena)
    pause_s: 2.0               # [s] stop and turn at each end
uav:
  start: ground
  start_position: [0.5, 0.5, 0.0]   # [m; map] 2.5 m from the robot's start
  start_yaw_deg: 0.0
plant:
  hover_thrust: 0.5            # [-] what the controller believes
  thrust_scale: 0.98           # [-] real vehicle 2 % weaker
  tilt_bias_deg: [0.5, 0.5]    # [deg] roll, pitch offset of the attitude loop
  drag: [0.2, 0.2, 0.1]        # [N s/m; FLU]
  motor_tau: 0.025             # [s]
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1, dropout_prob: 0.0, y_up: false}
link: {delay_s: 0.025, jitter_s: 0.005, dropout_prob: 0.0}     # [s], [s], [-]
detection: {fov_half_angle_deg: 35.0, range_m: 3.0, dropout_prob: 0.0}
disturbance: {accel: [0.0, 0.0, 0.0], gust_std: 0.0, gust_tau_s: 2.0}
# What a lab does not control, drawn per seed (docs/scenarios.md, "randomize"): where the
# UAV is put down and facing, where the robot is on its path at take-off, the link's latency,
# the mocap calibration, the battery (true / believed thrust), drafts, camera misses.
randomize:
  uav.start_position[0]: {uniform: [0.2, 0.8]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [0.2, 0.8]}          # [m; map]
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  platform.start_phase_s: {uniform: [0.0, 30.0]}           # [s] about one lap of the path
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
