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
