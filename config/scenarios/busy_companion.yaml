# A lab's ordinary setup on a loaded companion computer: a 60 Hz mocap that is noisier and
# loses samples, a driver that stamps samples when they are received (vrpn_mocap,
# mocap4r2), so the stamps carry the companion's scheduling jitter, short stalls of the whole
# companion after which the mocap arrives in a backlog, and a slower link. The robot
# shuttles at 1.0 m/s along a 6 m line (y = +1.5 m).
name: busy_companion
description: 60 Hz noisy mocap stamped on receipt, companion stalls, line at 1.0 m/s
seed: 11
time_limit_s: 120.0            # [s]
arena: {half_x_m: 5.0, half_y_m: 5.0, ceiling_m: 3.0}
platform:
  size_m: 0.5                  # [m]
  height_m: 0.3                # [m]
  accel_max: 0.5               # [m/s^2]
  trajectory:
    type: line
    start: [3.0, 1.5]          # [m; map]
    heading_deg: 180.0         # [deg] along -x
    speed: 1.0                 # [m/s]
    length_m: 6.0              # [m]
    pause_s: 1.0               # [s]
uav:
  start: ground
  start_position: [0.0, -1.0, 0.0]  # [m; map]
plant: {thrust_scale: 0.98, tilt_bias_deg: [0.5, 0.5]}
mocap: {rate_hz: 60.0, pos_noise_std_m: 0.004, att_noise_std_deg: 0.3, dropout_prob: 0.05}
link: {delay_s: 0.04, jitter_s: 0.01}
detection: {fov_half_angle_deg: 35.0, range_m: 3.0}
timing:
  mocap_stamp: receipt         # stamped on arrival at the companion
  mocap_delay_s: 0.005         # [s] camera -> companion
  mocap_jitter_s: 0.02         # [s] extra delivery delay, uniform in [0, this]
  stall_rate_hz: 0.05          # [1/s] whole-companion stalls (one every 20 s on average)
  stall_s: 0.15                # [s] each
# What a lab does not control, drawn per seed (docs/scenarios.md, "randomize").
randomize:
  uav.start_position[0]: {uniform: [-0.5, 0.5]}          # [m; map]
  uav.start_position[1]: {uniform: [-1.5, -0.5]}         # [m; map]
  uav.start_yaw_deg: {uniform: [-180.0, 180.0]}          # [deg]
  platform.start_phase_s: {uniform: [0.0, 14.0]}         # [s] about one lap of the path
  link.delay_s: {uniform: [0.02, 0.06]}                  # [s]
  link.jitter_s: {uniform: [0.002, 0.015]}               # [s]
  mocap.pos_noise_std_m: {uniform: [0.001, 0.005]}       # [m]
  mocap.dropout_prob: {uniform: [0.0, 0.08]}             # [-]
  timing.mocap_stamp: {choice: [source, receipt], weights: [1, 2]}
  timing.mocap_jitter_s: {uniform: [0.0, 0.03]}          # [s]
  timing.stall_rate_hz: {uniform: [0.0, 0.1]}            # [1/s]
  timing.stall_s: {uniform: [0.05, 0.25]}                # [s]
  plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}  # [-]
  disturbance.accel[0]: {uniform: [-0.15, 0.15]}         # [m/s^2; map] steady draft
  disturbance.accel[1]: {uniform: [-0.15, 0.15]}         # [m/s^2; map]
  disturbance.gust_std: {uniform: [0.0, 0.15]}           # [m/s^2]
  detection.dropout_prob: {uniform: [0.0, 0.2]}          # [-] per camera frame
