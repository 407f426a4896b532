# mpc_controller with the paper's printed design (section V), reproducible on its own:
# eq. (17) model, np = nc = 10, W_y = diag(8, 8, 6, 2, 2, 2), W_du = diag(0.8, 0.5, 0.1, 0.1),
# u_max = -u_min = [0.5 mg, 45 deg, 45 deg, 180 deg]. Not the flight default (README, "Tuning").
mpc_controller:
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
      failsafe:                   # onboard failsafe layer (core/flight/state_monitor.py, docs/safety.md)
        enabled: true             # false: no monitor, no failsafe actions (old behaviour)
        stale_timeout_s: 0.1      # [s] UAV state older: not trusted (the nodes' stale_timeout_s)
        frozen_samples: 2         # [-] bit-identical poses in a row while flying = frozen stream
        airborne_thrust_ratio: 0.8  # [-] thrust/hover at or above which a repeated pose is frozen data
        accel_noise: 3.0          # [m/s^2] std of the commanded-acceleration error in the predictor
        position_noise_m: 0.003   # [m] std of the position measurement
        gate_sigmas: 8.0          # [-] innovation gate (nominal missions: at most 1.9 sigma)
        gate_min_m: 0.03          # [m] the gate never below this
        step_gate_m: 0.02         # [m] sample-to-sample move beyond the predicted one = jump (nominal: 10 mm)
        recovery_samples: 10      # [-] smooth samples before the trust comes back (0.2 s)
        input_delay_s: 0.08       # [s] command path delay of the predictor (as input_delay_s)
        tau_attitude_s: 0.165     # [s] roll/pitch lag of the predictor (as tau_attitude_s)
        drag_per_s: 0.37          # [1/s] horizontal linear drag (sim: 0.2 N s/m / 0.538 kg)
        descent_speed: 0.4        # [m/s] failsafe descent rate
        brake_accel: 2.0          # [m/s^2] horizontal braking of the failsafe descent (~12 deg)
        brake_time_s: 0.7         # [s] time constant of that braking
        blind_handover_s: 2.0     # [s] without a trusted state: stop setpoints, PX4's Land takes over
        reference_hold_s: 2.0     # [s] guidance silent, state trusted: hold, then descend in place
        descent_lead_m: 0.3       # [m] failsafe height command lead (as guidance.descent_lead)
        land_thrust_ratio: 0.6    # [-] own land detection: thrust at or below this x hover is low
        land_time_s: 1.0          # [s] vertical standstill at low thrust -> ground idle
        land_speed_max: 0.1       # [m/s] vertical standstill below this
        idle_thrust: 0.05         # [0..1] ground idle after the own confirmed landing (PX4 wants <= 0.09)
