# Hard braking at the corners: a 6 m square at 1.0 m/s, each leg from rest to rest at
# 1.5 m/s^2 (three times the shipped robots' 0.5; the UAV following it overshoots the
# corner by ~0.3 m and tilts 25-35 deg catching up), 1 s stops. Brief losses at the tilt
# peaks used to count as searches; a descent caught by a corner must wait (and climb so
# the pad stays in view), not abort. A 5 m square at 1.2 m/s and 2 m/s^2 never left a
# long enough straight for the 0.15 m/s flare.
name: braking_corners
description: 6 m square at 1.0 m/s, 1.5 m/s^2 braking into every corner, 1 s stops
seed: 12
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 1.5               # [m/s^2] hard braking
  trajectory:
    type: polyline
    waypoints: [[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]   # [m; map]
    speeds: [1.0]              # [m/s] every leg
    stops_s: [1.0]             # [s] at every corner
    loop: true
uav:
  start: ground
  start_position: [-1.0, -1.0, 0.0]  # [m; map]
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}

# What a lab would not control, drawn per seed (docs/scenarios.md, "randomize").
randomize:
  uav.start_position[0]: {uniform: [-1.3, -0.7]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [-1.3, -0.7]}          # [m; map]
  platform.start_phase_s: {uniform: [0.0, 20.0]}           # [s] about one lap of the square
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
