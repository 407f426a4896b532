# Twisty random paths: a new speed (0.3-0.8 m/s) and turn rate (up to +-90 deg/s) every
# second, 1 m/s^2, inside +-3 m. Measured before this task's guidance: landed, but with a
# touchdown p95 of 11.9 cm and a relative speed p95 of 0.60 m/s.
name: twisty_random
description: seeded random walk, 0.3-0.8 m/s, a new turn rate (<= 90 deg/s) every 1 s
seed: 13
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 1.0               # [m/s^2]
  trajectory:
    type: random
    centre: [0.0, 0.0]         # [m; map]
    half_extent_m: [3.0, 3.0]  # [m]
    speed_min: 0.3             # [m/s]
    speed_max: 0.8             # [m/s]
    turn_rate_max_deg_s: 90.0  # [deg/s]
    segment_s: 1.0             # [s]
    start: [1.5, 1.0]          # [m; map]
    heading_deg: 90.0          # [deg]
    seed: null                 # null = scenario seed
uav:
  start: ground
  start_position: [-0.5, 0.0, 0.0]  # [m; map]
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}

# What a lab would not control, drawn per seed (docs/scenarios.md, "randomize").
randomize:
  uav.start_position[0]: {uniform: [-0.8, -0.2]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [-0.3, 0.3]}          # [m; map]
  platform.start_phase_s: {uniform: [0.0, 10.0]}           # [s] a different stretch of the seeded walk
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
