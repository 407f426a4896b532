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
