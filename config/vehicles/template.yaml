# Vehicle file template: copy to config/vehicles/<name>.yaml (or anywhere, and pass the path)
# and fill in every value for YOUR quadrotor. `--vehicle NAME|PATH` on `mpc-landing mission`,
# `eval` and `run` applies it: the MPC's hover thrust and inner-loop model, the failsafe
# predictor, the guidance's gear height, geofence and land-detector thrust thresholds, the
# bridge's failsafe thrust, the camera cone. Every key is checked: an unknown key or a value
# out of range is refused with its name. The procedure is in docs/hardware.md.
name: my_quad
description: 250 mm frame, PX4 v1.15 on a Pixhawk 6C, 4S; numbers of 2026-12-01
# PX4's MPC_THR_HOVER after a few hover flights (PX4 learns it: read it back with
# `param show MPC_THR_HOVER`), or the mean thrust in a recorded hover. [0.05, 0.95]
hover_thrust: 0.45
# Inner loop: `mpc-landing identify BAG --write-vehicle THIS_FILE` writes both from a
# recorded step test (hover, small roll/pitch steps). Do not guess them: a wrong delay is
# what makes the position loop limit-cycle. tau in [0.005, 1] s, delay in [0, 0.5] s.
attitude_tau_s: 0.15
attitude_delay_s: 0.12
# Mocap body origin to the bottom of the landing gear, measured with the vehicle standing
# on the floor (the z the mocap reports there). [0, 0.5] m
gear_height_m: 0.08
camera:
  half_angle_deg: 30.0      # [deg] half of the camera's narrower field of view; (0, 90)
  max_range_m: 3.0          # [m] farthest distance at which the pad marker is detected
arena:
  # The box the vehicle may fly in, in the mocap's map frame (Z up), with the nets/walls
  # at least geofence_breach_margin (0.5 m) outside it.
  min: [-2.5, -2.5, -0.2]   # [m; map]
  max: [2.5, 2.5, 2.2]      # [m; map]
