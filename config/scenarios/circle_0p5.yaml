# Robot on a 2 m circle at 0.5 m/s about the arena centre; UAV on the ground at the centre.
name: circle_0p5
description: circle of radius 2 m at 0.5 m/s, counter-clockwise
seed: 2
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: circle
    centre: [0.0, 0.0]         # [m; map]
    radius_m: 2.0              # [m]
    speed: 0.5                 # [m/s]
    clockwise: false
    start_angle_deg: 0.0       # [deg] starts at (2, 0)
uav:
  start: ground
  start_position: [0.0, 0.0, 0.0]   # [m; map] 2 m from the robot
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}
# What a lab does not control, drawn per seed (docs/scenarios.md, "randomize"): where the
# UAV is put down and facing, where the robot is on its path at take-off, the link's latency,
# the mocap calibration, the battery (true / believed thrust), drafts, camera misses.
randomize:
  uav.start_position[0]: {uniform: [-0.3, 0.3]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [-0.3, 0.3]}          # [m; map]
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  platform.start_phase_s: {uniform: [0.0, 25.0]}           # [s] about one lap of the path
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
