# Seeded random walk: every 2 s a new target speed in [0.2, 0.8] m/s and a turn rate
# within +-30 deg/s, constant acceleration <= 0.5 m/s^2, kept within +-3.5 m of the
# centre. Change `seed` for another path (and other noise).
name: random_walk
description: seeded random walk, 0.2-0.8 m/s, inside +-3.5 m
seed: 6
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: random
    centre: [0.0, 0.0]         # [m; map]
    half_extent_m: [3.5, 3.5]  # [m]
    speed_min: 0.2             # [m/s]
    speed_max: 0.8             # [m/s]
    turn_rate_max_deg_s: 30.0  # [deg/s]
    segment_s: 2.0             # [s]
    start: [1.5, 1.5]          # [m; map]
    heading_deg: 0.0           # [deg]
    seed: null                 # null = scenario seed
uav:
  start: ground
  start_position: [-0.5, 0.0, 0.0]  # [m; map] 2.5 m from the robot
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}
