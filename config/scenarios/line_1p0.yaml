# Robot shuttling at 1.0 m/s along a 7 m line (y = -2 m): a straight run of 60 s at
# 1 m/s would leave the 10 m arena, so it stops, turns on the spot and comes back.
name: line_1p0
description: line shuttle at 1.0 m/s over 7 m with 1 s turn-arounds
seed: 3
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: line
    start: [-3.5, -2.0]        # [m; map]
    heading_deg: 0.0           # [deg] along +x
    speed: 1.0                 # [m/s]
    length_m: 7.0              # [m] ends at x = 3.5, pad edge 1.25 m from the wall
    pause_s: 1.0               # [s]
uav:
  start: ground
  start_position: [-2.0, 0.0, 0.0]  # [m; map]
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}
