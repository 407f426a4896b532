# sim_plant: the simulated quadrotor, landing pad and mocap, and the graph's /clock.
# Every value with its unit; the plant itself (physics, link, noise, platform path) is the
# scenario file's business (config/scenarios/, docs/scenarios.md). Do not set use_sim_time:
# this node is the clock source and refuses it.
/**/sim_plant:   # the node under any namespace (mpc-landing run --namespace /veh1)
  ros__parameters:
    scenario: default            # [-] shipped scenario name (config/scenarios/<name>.yaml) or a path to a scenario YAML
    seed: -1                     # [-] random seed of the run; -1 = the scenario's own seed
    mode: lockstep               # [-] lockstep (waits for each step's setpoint; deterministic, faster than real time) | realtime (steps on the wall clock)
    step_s: 0.02                 # [s] sim time per step = the control period (paper Ts = 0.02 s, 50 Hz)
    watchdog_s: 0.2              # [s, wall] lockstep: step anyway after this long without a setpoint (before arming nobody sends one)
    publish_clock: true          # [-] publish /clock after every step (required in lockstep)
    frame_id: map                # [-] world frame of the ground truth and of the attitude setpoints (REP-103, Z up)
    mocap_prefix: mocap          # [-] mocap topics are <mocap_prefix>/uav/pose and <mocap_prefix>/platform/pose
    mocap_frame_id: mocap        # [-] frame_id of the mocap poses (= map unless the scenario's mocap is Y-up)
    truth_rate_hz: 50.0          # [Hz of sim time] rate of the sim/ ground-truth topics (evaluation only)
    max_setpoint_age_s: 0.1      # [s] a setpoint stamped this long before the plant's sim time is stale (5 control periods)
    diagnostics_period_s: 1.0    # [s, wall] period of sim_plant/diagnostics
    link: topics                 # [-] topics (mpc/* setpoints + guidance/arm) | mavlink (a PX4-like MAVLink peer on UDP; px4_bridge connects to it)
    mavlink_listen_port: 14580   # [-] mavlink: UDP port the peer listens on (PX4 SITL instance 0)
    mavlink_send_port: 14540     # [-] mavlink: UDP port the peer sends to (px4_bridge url udpin:127.0.0.1:14540)
