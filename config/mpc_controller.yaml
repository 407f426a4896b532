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
    trigger: state                  # 'state': one control step per new UAV state (the uav/twist completing the uav/pose of the same stamp, stamps at least 0.8/rate_hz apart), so a setpoint leaves as soon as its mocap sample is in, and the rate_hz timer runs only when no state came for 1.5 periods (the failsafe; stopped while states step, no idle wake-ups); 'timer': one step per rate_hz tick from the newest state (latency up to a period more); one of state, timer
    stale_timeout_s: 0.1            # [s] reference arrived longer ago than this: the guidance is silent (hold, then descend in place); the UAV state's age since its arrival is judged by mpc.failsafe.stale_timeout_s; in [0.005, 5]
    max_latency_s: 0.25             # [s] an input older than this when it arrived is stale although it just came (a backlog after a stall); staleness is otherwise judged by the time since the arrival [measured pipeline ~30 ms, README]; ignored on sim time (the stamp rule); in [0, 2]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    sim_wait_ticks: 5               # [-] on sim time (lockstep) a stale UAV state first means the graph has not caught up: skip up to this many ticks before the failsafe; 0 = never wait; in [0, 100]
    frame_id: map                   # frame of the attitude setpoint (REP-103 map, Z up)
    mpc:
      name: default                 # configuration label (reports, logs)
      model: attitude_lag           # prediction model: paper = eq. (17), the attitude follows its command at once; attitude_lag = eq. (17) plus a first-order roll/pitch lag; one of paper, attitude_lag
      mass_kg: 0.538                # [kg] vehicle mass [paper]; in [0.01, 100]
      gravity: 9.81                 # [m/s^2] gravity [paper]; in [9.7, 9.9]
      ts_s: 0.02                    # [s] sampling time [paper: 50 Hz]; in [0.001, 0.1]
      # Robust design value, not a fit: the simulator's loop is 0.135 s, PX4 SIH's 0.15 s; a
      # model between them and twice as slow lands over 0.135-0.33 s (mpc-landing robustness,
      # README "Robustness"). A vehicle file (--vehicle) sets the identified value instead.
      tau_attitude_s: 0.3           # [s] roll/pitch lag of the inner loop in the attitude_lag model (unused by the paper model); in [0.005, 1]
      # 0: the drag is left to the disturbance observer.
      drag_per_s: [0.0, 0.0, 0.0]   # [1/s] linear drag per axis (x, y, z) in the model; 3 values; each in [0, 10]
      # 25 steps = 0.5 s.
      n_p: 25                       # [steps] prediction horizon, at least n_c; in [1, 400]
      n_c: 25                       # [steps] control horizon; in [1, 200]
      w_y: [9.0, 9.0, 6.0, 3.0, 3.0, 2.0]  # [-] weights of the [x, y, z, vx, vy, vz] errors (the paper's W_y), at least one > 0; 6 values; each in [0, 1000]
      w_du: [3.0, 60.0, 60.0, 0.1]  # [-] weights of the moves of [u, phi, theta, psi] (the paper's W_du); 4 values; each in (0, 1000]
      thrust_max_g: 0.5             # [g] largest thrust above hover, as vertical acceleration in units of gravity (0.5 = 0.5 m g) [paper]; in (0, 1]
      thrust_min_g: -0.5            # [g] largest thrust below hover, negative, in units of gravity [paper: -0.5]; in [-1, 0)
      angle_max_deg: [45.0, 45.0, 180.0]  # [deg] upper bounds of the roll, pitch (each at most 89) and yaw inputs in the heading frame [paper]; 3 values; each in (0, 180]
      angle_min_deg: [-45.0, -45.0, -180.0]  # [deg] lower bounds of the roll, pitch (each at least -89) and yaw inputs [paper]; 3 values; each in [-180, 0)
      thrust_step_max_g: 0.0        # [g] largest thrust change per step; 0 together with an empty angle_step_max_deg: no move limits; in [0, 1]
      angle_step_max_deg: []        # [deg] largest roll, pitch and yaw change per step; empty: no move limits (set both move limits or neither); 0 or 3 values; each in (0, 180]
      solver: daqp                  # QP solver of eq. (28), or unconstrained = the closed form eq. (31); one of proxsuite, daqp, unconstrained
      preview: acceleration         # reference over the horizon: constant (the paper), constant velocity or constant acceleration of the target; one of constant, velocity, acceleration
      hover_thrust: 0.5             # [-] normalised collective thrust (0..1) that hovers; in [0.05, 0.95]
      tilt_max_deg: 25.0            # [deg] bound on the combined tilt of the attitude setpoint; in [1, 89]
      compensate_delay: true        # predict the state over the measurement age and the input delay before solving
      # Robust design value: the simulator's vehicle has 0.09 s (25 ms link included), PX4
      # SIH 0.15 s; the sweep lands from 0.08 to 0.16 s.
      input_delay_s: 0.15           # [s] command path delay to compensate (link plus attitude-loop dead time); in [0, 0.5]
      observer:
        enabled: true               # disturbance observer on (offset-free tracking) or off
        q_state: 1.0e-06            # [-] process noise of the physical states (variance per step); in (0, 1]
        q_disturbance: 0.0001       # [-] random walk of the disturbances (variance per step; bigger = faster); in (0, 1]
        r_measurement: 0.0001       # [-] measurement noise of position, velocity and attitude (variance); in (0, 1]
      failsafe:
        enabled: true               # run the state monitor and the failsafe actions; false = the old behaviour (no setpoint from stale inputs, none of the checks below)
        stale_timeout_s: 0.1        # [s] the UAV state older than this is stale [the nodes' stale_timeout_s: in the lockstep graph across processes the newest pose is up to 0.06 s old at a controller tick; a frozen stream is caught at its first repeat, independently]; in [0.005, 5]
        frozen_samples: 2           # [-] this many consecutive bit-identical poses in flight mean a frozen stream [2: one exact repeat; mocap noise never repeats a pose in flight]; in [2, 1000]
        airborne_thrust_ratio: 0.8  # [-] commanded thrust / hover thrust at or above which a vehicle that has flown since the arming is flying, so that a repeated pose is frozen data [pressed onto the pad or the floor after touchdown the controller commands less]; in (0, 2]
        frozen_rise_m: 0.005        # [m] before the vehicle has moved since the arming (standing on the ground: noise-free or quantised mocap repeats its pose exactly) repeated poses are frozen data only once the commanded thrust above hover should have lifted it this far since the pose last changed [5 mm: 0.1 s at 1.1 x hover; mocap quantisation is 0.1 mm]; in (0, 1]
        accel_noise: 3.0            # [m/s^2] standard deviation of the error of the commanded acceleration (lag, thrust scale, drag, wind) in the predictor [measured on the eval missions, see docs/safety.md]; in (0, 50]
        position_noise_m: 0.003     # [m] standard deviation of the position measurement [mocap 1.5 mm plus the pipeline's rounding, with margin]; in (0, 1]
        gate_sigmas: 8.0            # [-] innovation gate in standard deviations of the predicted innovation; in [1, 100]
        gate_min_m: 0.03            # [m] the gate never below this; in [0, 10]
        step_gate_m: 0.02           # [m] a sample-to-sample move this much beyond the predicted one is a jump, per 20 ms of sample interval [2 cm in 20 ms: a 1 m/s velocity step; noise and model error give < 3 mm]; in [0.001, 10]
        recovery_samples: 10        # [-] consecutive consistent samples before the trust comes back; in [1, 10000]
        input_delay_s: 0.08         # [s] command path delay (link + attitude-loop dead time) of the predictor [as mpc.input_delay_s]; in [0, 1]
        tau_attitude_s: 0.165       # [s] roll/pitch lag of the vehicle in the predictor [as mpc.tau_attitude_s]; in [0.005, 5]
        drag_per_s: 0.37            # [1/s] horizontal linear drag of the vehicle in the predictor and the blind descent [AR.Drone 2.0 frame in the sim: 0.2 N s/m / 0.538 kg = 0.37; identify on the vehicle]; in [0, 10]
        descent_speed: 0.4          # [m/s] the failsafe descent rate [PX4 Land without position: MPC_LAND_SPEED 0.7; gentler here]; in [0.05, 3]
        brake_accel: 2.0            # [m/s^2] the blind descent brakes the last trusted horizontal velocity with at most this deceleration [~12 deg of tilt]; in [0.1, 10]
        brake_time_s: 0.7           # [s] time constant of that braking ; in [0.05, 10]
        blind_handover_s: 2.0       # [s] after this long without a trusted state the controller stops its setpoints, so that PX4's own offboard-loss failsafe (Land, with its IMU and baro for the vertical speed and its own land detector) takes the vehicle down [choice: the blind descent only bridges the time PX4 needs (COM_OF_LOSS_T 1 s) with a level, braked attitude; open loop on a model it cannot land by itself: a 1 % thrust error is 0.1 m/s^2]; in [0.1, 600]
        reference_hold_s: 2.0       # [s] with the guidance silent (no fresh reference) but the state trusted, hold the position this long before descending in place; in [0, 600]
        descent_lead_m: 0.3         # [m] how far the failsafe height command runs ahead of the vehicle [as guidance.descent_lead]; in [0.01, 5]
        land_thrust_ratio: 0.6      # [-] the controller's own land detection (descending in place without the guidance): commanded thrust at or below this x hover counts as low; in [0.05, 1]
        land_time_s: 1.0            # [s] low thrust and vertical standstill held this long before ground idle; in [0, 60]
        land_speed_max: 0.1         # [m/s] vertical 'standstill' below this speed; in [0.001, 5]
        idle_thrust: 0.05           # [0..1] thrust after the controller's own confirmed landing [PX4's land detector wants <= MPC_MANTHR_MIN + 0.01 = 0.09]; in [0, 0.2]
