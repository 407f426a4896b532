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

# What a lab would not control, drawn per seed (docs/scenarios.md, "randomize").
randomize:
  uav.start_position[0]: {uniform: [-1.8, -1.2]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [0.7, 1.3]}          # [m; map]
  platform.start_phase_s: {uniform: [0.0, 20.0]}           # [s] about one figure-eight
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
