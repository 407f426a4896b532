# A gimballed camera (detection.axis: world, the cone along map -z whatever the tilt) with a
# 25 deg half-angle, on a 1.0 m/s figure-eight: the view does not tilt with the vehicle,
# so the guidance sets no tilt bound (camera_axis world).
name: gimbal_camera
description: gimballed 25 deg camera, figure-eight at 1.0 m/s
seed: 15
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: figure8
    centre: [0.0, 0.0]         # [m; map]
    size_m: 3.0                # [m]
    speed: 1.0                 # [m/s]
uav:
  start: ground
  start_position: [-1.5, 1.0, 0.0]  # [m; map]
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 25.0, range_m: 3.0, axis: world}
