# Robot driving a 6 m square, stopping 2-3 s at each corner (turning on the spot there):
# the landing gate must wait for the stops or land on the move.
name: stop_and_go
description: 6 m square loop, 0.6/0.8 m/s legs, stops of 3 s and 2 s at the corners
seed: 5
time_limit_s: 150.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: polyline
    waypoints: [[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]   # [m; map]
    speeds: [0.6, 0.8, 0.6, 0.8]     # [m/s] per leg (4 legs with loop)
    stops_s: [3.0, 2.0, 3.0, 2.0]    # [s] after arriving at each waypoint
    loop: true
uav:
  start: ground
  start_position: [-1.0, -1.0, 0.0]  # [m; map] 2.8 m from the robot
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 100.0, pos_noise_std_m: 0.0015, att_noise_std_deg: 0.1}
link: {delay_s: 0.025, jitter_s: 0.005}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}
# What a lab does not control, drawn per seed (docs/scenarios.md, "randomize"): where the
# UAV is put down and facing, where the robot is on its path at take-off, the link's latency,
# the mocap calibration, the battery (true / believed thrust), drafts, camera misses.
randomize:
  uav.start_position[0]: {uniform: [-1.3, -0.7]}          # [m; map] file value +- 0.3 m
  uav.start_position[1]: {uniform: [-1.3, -0.7]}          # [m; map]
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  platform.start_phase_s: {uniform: [0.0, 50.0]}           # [s] about one lap of the path
  link.delay_s: {normal: [0.025, 0.008], within: [0.01, 0.05]}   # [s]
  link.jitter_s: {uniform: [0.002, 0.010]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.0005, 0.003]}      # [m]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
