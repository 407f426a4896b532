# mpc_controller with the paper's printed design (section V), reproducible on its own:
# eq. (17) model, np = nc = 10, W_y = diag(8, 8, 6, 2, 2, 2), W_du = diag(0.8, 0.5, 0.1, 0.1),
# u_max = -u_min = [0.5 mg, 45 deg, 45 deg, 180 deg]. Not the flight default (README, "Tuning").
/**/mpc_controller:   # the node under any namespace (mpc-landing run --namespace /veh1)
  ros__parameters:
    rate_hz: 50.0                 # [Hz]
    stale_timeout_s: 0.1          # [s]
    diagnostics_period_s: 1.0     # [s]
    frame_id: map
    mpc:
      name: paper
      model: paper                # eq. (17): attitude follows its command at once
      mass_kg: 0.538              # [kg]
      gravity: 9.81               # [m/s^2]
      ts_s: 0.02                  # [s]
      drag_per_s: [0.0, 0.0, 0.0]   # [1/s] none in the paper
      tau_attitude_s: 0.165       # [s] unused by the paper model (no attitude states)
      n_p: 10                     # [steps]
      n_c: 10                     # [steps]
      w_y: [8.0, 8.0, 6.0, 2.0, 2.0, 2.0]     # [-]
      w_du: [0.8, 0.5, 0.1, 0.1]              # [-]
      u_max: [0.5, 45.0, 45.0, 180.0]         # [m*g, deg, deg, deg]
      u_min: [-0.5, -45.0, -45.0, -180.0]     # [m*g, deg, deg, deg]
      solver: proxsuite
      preview: constant           # the paper holds r(k) over the horizon
      hover_thrust: 0.5           # [0..1]
      tilt_max_deg: 45.0          # [deg]
      compensate_delay: false     # the paper compensates no delay
      input_delay_s: 0.0          # [s]
      observer:
        enabled: false            # the paper has no disturbance estimate
