# A narrow camera (15 deg half-angle: a 0.9 m wide footprint at the 2 m patrol height) and a
# far start in a larger arena (14 m x 14 m): the spiral's turns must be a footprint apart
# and reach the arena's edge, and the guidance's fence is the arena's (a fixed +-4 m fence
# aborted at t = 0). The robot drives a slow circle far from the take-off point.
name: narrow_cone_far
description: 15 deg camera, 14 m arena, robot on a 0.4 m/s circle 8 m from the start
seed: 14
time_limit_s: 240.0            # [s]
arena: {half_x_m: 7.0, half_y_m: 7.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: circle
    centre: [2.0, 2.0]         # [m; map]
    radius_m: 1.5              # [m]
    speed: 0.4                 # [m/s]
uav:
  start: ground
  start_position: [-3.0, -3.0, 0.0]  # [m; map] 8.2 m from the robot
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 15.0, range_m: 3.0}

# What a lab would not control, drawn per seed (docs/scenarios.md, "randomize").
randomize:
  uav.start_position[0]: {uniform: [-3.3, -2.7]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [-3.3, -2.7]}          # [m; map]
  platform.start_phase_s: {uniform: [0.0, 2.0]}           # [s] small: the far search already takes ~100 s of the 120 s patrol timeout
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
