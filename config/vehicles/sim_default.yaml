# The project's own simulated vehicle (core/sim: AR.Drone 2.0 frame, PX4-like attitude loop,
# 25 ms link): what `mpc-landing mission` flies without --vehicle. Its inner loop as
# `mpc-landing identify` fits it from a step test through the link
# (test_identify.py): tau 0.135 s, dead time 0.09 s.
name: sim_default
description: the simulator's vehicle (AR.Drone 2.0 frame, PX4-like inner loop, 25 ms link)
hover_thrust: 0.5           # [-] QuadrotorParams.hover_thrust
attitude_tau_s: 0.135       # [s] roll/pitch lag (identified from the simulator)
attitude_delay_s: 0.09      # [s] setpoint -> attitude dead time, 25 ms link included (identified)
gear_height_m: 0.05         # [m] QuadrotorParams.gear_height
camera:
  half_angle_deg: 35.0      # [deg] the shipped scenarios' detection cone
  max_range_m: 3.0          # [m]
arena:
  min: [-4.0, -4.0, -0.2]   # [m; map] the shipped guidance geofence
  max: [4.0, 4.0, 3.0]
