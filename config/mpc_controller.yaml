# mpc_controller, flight default: what lands in this project's simulator (README, "Tuning").
# ROS 2 params-file layout: `ros2 run mpc_landing mpc_controller --ros-args --params-file <this>`.
# The `mpc` block is also what the ROS-free core loads as the `default` configuration.
# Beyond the paper: a first-order roll/pitch lag in the prediction model (the inner attitude
# loop is not instantaneous), heavier move weights on the angles, a 0.5 s horizon, a
# constant-acceleration preview of the platform, delay compensation, disturbance observer.
mpc_controller:
  ros__parameters:
    rate_hz: 50.0                 # [Hz] control rate (read-only)
    stale_timeout_s: 0.1          # [s] reference older than this: guidance silent (hold, then descend in place)
    diagnostics_period_s: 1.0     # [s]
    frame_id: map                 # frame of the published attitude
    mpc:
      name: default
      model: attitude_lag         # "paper" (eq. 17) or "attitude_lag"
      mass_kg: 0.538              # [kg] (paper)
      gravity: 9.81               # [m/s^2]
      ts_s: 0.02                  # [s] 50 Hz (paper)
      tau_attitude_s: 0.165       # [s] roll/pitch lag of the inner loop (fitted, README)
      drag_per_s: [0.0, 0.0, 0.0]   # [1/s] linear drag in the model (0: left to the observer)
      n_p: 25                     # [steps] prediction horizon, 0.5 s
      n_c: 25                     # [steps] control horizon
      w_y: [8.0, 8.0, 6.0, 2.0, 2.0, 2.0]     # [-] weights of [x, y, z, vx, vy, vz] errors
      w_du: [0.8, 30.0, 30.0, 0.1]            # [-] weights of [u, phi, theta, psi] moves
      u_max: [0.5, 45.0, 45.0, 180.0]         # [m*g, deg, deg, deg]
      u_min: [-0.5, -45.0, -45.0, -180.0]     # [m*g, deg, deg, deg]
      solver: daqp                # proxsuite | daqp | unconstrained (eq. 31)
      preview: acceleration       # constant | velocity | acceleration
      hover_thrust: 0.5           # [0..1] normalised thrust that hovers
      tilt_max_deg: 35.0          # [deg] combined tilt bound
      compensate_delay: true      # predict over measurement age + input delay
      input_delay_s: 0.08         # [s] link 25 ms + attitude-loop dead time 55 ms (fitted)
      observer:
        enabled: true
        q_state: 1.0e-6           # [-] per-step variance of the physical states
        q_disturbance: 1.0e-4     # [-] per-step random walk of the disturbances
        r_measurement: 1.0e-4     # [-] measurement variance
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
