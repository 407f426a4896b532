# mpc_controller with the paper's printed design (section V), reproducible on its own:
# eq. (17) model, np = nc = 10, W_y = diag(8, 8, 6, 2, 2, 2), W_du = diag(0.8, 0.5, 0.1, 0.1),
# u_max = -u_min = [0.5 mg, 45 deg, 45 deg, 180 deg]. Not the flight default (README, "Tuning").
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/mpc_controller:
  ros__parameters:
    rate_hz: 50.0                   # [Hz] control rate; must equal 1/mpc.ts_s; in [1, 1000]
    stale_timeout_s: 0.1            # [s] pose, twist or reference older than this -> no setpoint; in [0.005, 5]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    frame_id: map                   # frame of the attitude setpoint (REP-103 map, Z up)
    mpc:
      name: paper                   # configuration label (reports, logs)
      # Eq. (17): the attitude follows its command at once.
      model: paper                  # prediction model: paper = eq. (17), the attitude follows its command at once; attitude_lag = eq. (17) plus a first-order roll/pitch lag; one of paper, attitude_lag
      mass_kg: 0.538                # [kg] vehicle mass [paper]; in [0.01, 100]
      gravity: 9.81                 # [m/s^2] gravity [paper]; in [9.7, 9.9]
      ts_s: 0.02                    # [s] sampling time [paper: 50 Hz]; in [0.001, 0.1]
      # Unused by the paper model (no attitude states).
      tau_attitude_s: 0.165         # [s] roll/pitch lag of the inner loop in the attitude_lag model (unused by the paper model); in [0.005, 1]
      # None in the paper.
      drag_per_s: [0.0, 0.0, 0.0]   # [1/s] linear drag per axis (x, y, z) in the model; 3 values; each in [0, 10]
      n_p: 10                       # [steps] prediction horizon, at least n_c; in [1, 400]
      n_c: 10                       # [steps] control horizon; in [1, 200]
      w_y: [8.0, 8.0, 6.0, 2.0, 2.0, 2.0]  # [-] weights of the [x, y, z, vx, vy, vz] errors (the paper's W_y), at least one > 0; 6 values; each in [0, 1000]
      w_du: [0.8, 0.5, 0.1, 0.1]    # [-] weights of the moves of [u, phi, theta, psi] (the paper's W_du); 4 values; each in (0, 1000]
      thrust_max_g: 0.5             # [g] largest thrust above hover, as vertical acceleration in units of gravity (0.5 = 0.5 m g) [paper]; in (0, 1]
      thrust_min_g: -0.5            # [g] largest thrust below hover, negative, in units of gravity [paper: -0.5]; in [-1, 0)
      angle_max_deg: [45.0, 45.0, 180.0]  # [deg] upper bounds of the roll, pitch (each at most 89) and yaw inputs in the heading frame [paper]; 3 values; each in (0, 180]
      angle_min_deg: [-45.0, -45.0, -180.0]  # [deg] lower bounds of the roll, pitch (each at least -89) and yaw inputs [paper]; 3 values; each in [-180, 0)
      thrust_step_max_g: 0.0        # [g] largest thrust change per step; 0 together with an empty angle_step_max_deg: no move limits; in [0, 1]
      angle_step_max_deg: []        # [deg] largest roll, pitch and yaw change per step; empty: no move limits (set both move limits or neither); 0 or 3 values; each in (0, 180]
      solver: proxsuite             # QP solver of eq. (28), or unconstrained = the closed form eq. (31); one of proxsuite, daqp, unconstrained
      # The paper holds r(k) over the horizon.
      preview: constant             # reference over the horizon: constant (the paper), constant velocity or constant acceleration of the target; one of constant, velocity, acceleration
      hover_thrust: 0.5             # [-] normalised collective thrust (0..1) that hovers; in [0.05, 0.95]
      tilt_max_deg: 45.0            # [deg] bound on the combined tilt of the attitude setpoint; in [1, 89]
      # The paper compensates no delay.
      compensate_delay: false       # predict the state over the measurement age and the input delay before solving
      input_delay_s: 0.0            # [s] command path delay to compensate (link plus attitude-loop dead time); in [0, 0.5]
      observer:
        # The paper has no disturbance estimate (the other observer values are then unused).
        enabled: false              # disturbance observer on (offset-free tracking) or off
        q_state: 1.0e-06            # [-] process noise of the physical states (variance per step); in (0, 1]
        q_disturbance: 0.0001       # [-] random walk of the disturbances (variance per step; bigger = faster); in (0, 1]
        r_measurement: 0.0001       # [-] measurement noise of position, velocity and attitude (variance); in (0, 1]
