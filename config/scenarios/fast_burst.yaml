# A platform that is faster than the landing gate allows (1.6 m/s) for several seconds in
# the middle of the descent, then slows: the UAV must wait at the tracking height above it
# (the paper: it "waited until [the speed] decreased") and land once it is slow again.
# Circle of 3.5 m at 0.8 m/s; from t = 12 s (about when the first descent starts) it
# speeds up to 1.9 m/s, from t = 22 s it slows to 0.6 m/s.
name: fast_burst
description: circle 3.5 m, 0.8 m/s, 1.9 m/s (above the gate) from 12 s to 22 s, then 0.6 m/s
seed: 11
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.6               # [m/s^2] 1.1 -> 1.9 m/s in under 2 s
  trajectory:
    type: circle
    centre: [0.0, 0.0]         # [m; map]
    radius_m: 3.5              # [m] 1.0 m/s^2 centripetal at 1.9 m/s
    speed: 0.8                 # [m/s]
    start_angle_deg: -90.0     # [deg] starts at (0, -3.5)
    speed_schedule: [[12.0, 1.9], [22.0, 0.6]]   # [s, m/s]
uav:
  start: ground
  start_position: [0.0, -1.5, 0.0]  # [m; map] 2 m from the robot
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}

# What a lab would not control, drawn per seed (docs/scenarios.md, "randomize").
randomize:
  uav.start_position[0]: {uniform: [-0.3, 0.3]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [-1.8, -1.2]}          # [m; map]
  platform.start_phase_s: {uniform: [0.0, 1.0]}           # [s] small: the burst must come mid-descent, which is what this scenario tests
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
