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
