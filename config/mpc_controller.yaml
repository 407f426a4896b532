# mpc_controller, flight default: what lands in this project's simulator (README, "Tuning").
# ROS 2 params-file layout: `ros2 run mpc_landing mpc_controller --ros-args --params-file <this>`.
# The `mpc` block is also what the ROS-free core loads as the `default` configuration.
# Beyond the paper: a first-order roll/pitch lag in the prediction model (the inner attitude
# loop is not instantaneous), heavier move weights on the angles, a 0.5 s horizon, a
# constant-acceleration preview of the platform, delay compensation, disturbance observer.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/mpc_controller:
  ros__parameters:
    rate_hz: 50.0                   # [Hz] control rate; must equal 1/mpc.ts_s; in [1, 1000]
    stale_timeout_s: 0.1            # [s] pose, twist or reference older than this -> no setpoint; in [0.005, 5]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    frame_id: map                   # frame of the attitude setpoint (REP-103 map, Z up)
    mpc:
      name: default                 # configuration label (reports, logs)
      model: attitude_lag           # prediction model: paper = eq. (17), the attitude follows its command at once; attitude_lag = eq. (17) plus a first-order roll/pitch lag; one of paper, attitude_lag
      mass_kg: 0.538                # [kg] vehicle mass [paper]; in [0.01, 100]
      gravity: 9.81                 # [m/s^2] gravity [paper]; in [9.7, 9.9]
      ts_s: 0.02                    # [s] sampling time [paper: 50 Hz]; in [0.001, 0.1]
      # Fitted to the PX4-like attitude loop (README, "Tuning").
      tau_attitude_s: 0.165         # [s] roll/pitch lag of the inner loop in the attitude_lag model (unused by the paper model); in [0.005, 1]
      # 0: the drag is left to the disturbance observer.
      drag_per_s: [0.0, 0.0, 0.0]   # [1/s] linear drag per axis (x, y, z) in the model; 3 values; each in [0, 10]
      # 25 steps = 0.5 s.
      n_p: 25                       # [steps] prediction horizon, at least n_c; in [1, 400]
      n_c: 25                       # [steps] control horizon; in [1, 200]
      w_y: [8.0, 8.0, 6.0, 2.0, 2.0, 2.0]  # [-] weights of the [x, y, z, vx, vy, vz] errors (the paper's W_y), at least one > 0; 6 values; each in [0, 1000]
      w_du: [0.8, 30.0, 30.0, 0.1]  # [-] weights of the moves of [u, phi, theta, psi] (the paper's W_du); 4 values; each in (0, 1000]
      thrust_max_g: 0.5             # [g] largest thrust above hover, as vertical acceleration in units of gravity (0.5 = 0.5 m g) [paper]; in (0, 1]
      thrust_min_g: -0.5            # [g] largest thrust below hover, negative, in units of gravity [paper: -0.5]; in [-1, 0)
      angle_max_deg: [45.0, 45.0, 180.0]  # [deg] upper bounds of the roll, pitch (each at most 89) and yaw inputs in the heading frame [paper]; 3 values; each in (0, 180]
      angle_min_deg: [-45.0, -45.0, -180.0]  # [deg] lower bounds of the roll, pitch (each at least -89) and yaw inputs [paper]; 3 values; each in [-180, 0)
      thrust_step_max_g: 0.0        # [g] largest thrust change per step; 0 together with an empty angle_step_max_deg: no move limits; in [0, 1]
      angle_step_max_deg: []        # [deg] largest roll, pitch and yaw change per step; empty: no move limits (set both move limits or neither); 0 or 3 values; each in (0, 180]
      solver: daqp                  # QP solver of eq. (28), or unconstrained = the closed form eq. (31); one of proxsuite, daqp, unconstrained
      preview: acceleration         # reference over the horizon: constant (the paper), constant velocity or constant acceleration of the target; one of constant, velocity, acceleration
      hover_thrust: 0.5             # [-] normalised collective thrust (0..1) that hovers; in [0.05, 0.95]
      tilt_max_deg: 35.0            # [deg] bound on the combined tilt of the attitude setpoint; in [1, 89]
      compensate_delay: true        # predict the state over the measurement age and the input delay before solving
      # Link 25 ms + attitude-loop dead time 55 ms (fitted).
      input_delay_s: 0.08           # [s] command path delay to compensate (link plus attitude-loop dead time); in [0, 0.5]
      observer:
        enabled: true               # disturbance observer on (offset-free tracking) or off
        q_state: 1.0e-06            # [-] process noise of the physical states (variance per step); in (0, 1]
        q_disturbance: 0.0001       # [-] random walk of the disturbances (variance per step; bigger = faster); in (0, 1]
        r_measurement: 0.0001       # [-] measurement noise of position, velocity and attitude (variance); in (0, 1]
