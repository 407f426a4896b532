# sim_plant: the simulated quadrotor, landing pad and mocap, and the graph's /clock.
# Every value with its unit; the plant itself (physics, link, noise, platform path) is the
# scenario file's business (config/scenarios/, docs/scenarios.md). Do not set use_sim_time:
# this node is the clock source and refuses it.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/sim_plant:
  ros__parameters:
    scenario: default               # shipped scenario name (config/scenarios/<name>.yaml) or a path to a scenario YAML
    seed: -1                        # [-] random seed of the run; -1 = the scenario's own seed; in [-1, 9223372036854775807]
    mode: lockstep                  # lockstep (waits for each step's setpoint; deterministic, faster than real time) or realtime (steps on the wall clock); one of lockstep, realtime
    step_s: 0.02                    # [s] sim time per step = the control period (paper Ts = 0.02 s, 50 Hz); in [0.001, 1]
    watchdog_s: 0.2                 # [s, wall] lockstep: step anyway after this long without a setpoint (before arming nobody sends one); in [0.001, 10]
    lockstep_followers: ["uav/pose", "guidance/reference/pose", "target/pose"]  # lockstep: PoseStamped topics of the nodes on sim time (mocap_bridge, guidance, target_estimator) that the plant waits for as well as for the setpoint (each stamped at its node's tick or sample): a step is taken once each has a stamp at most follower_lag_steps steps (a slower node: its own period less a step) before the plant's time, so that no node falls behind on a busy machine; empty = the setpoint alone paces
    follower_lag_steps: 1           # [-] lockstep: how many steps a follower's newest stamp may trail the plant's sim time; in [0, 100]
    follower_timeout_s: 1.0         # [s, wall] lockstep: a follower whose stamps have not advanced for this long is not waited for (a stopped or dead node; the graph's failsafes then see its silence) until they advance again; in [0.01, 60]
    publish_clock: true             # publish /clock after every step (required in lockstep; false only with mode realtime)
    frame_id: map                   # world frame of the ground truth and of the attitude setpoints (REP-103, Z up)
    mocap_prefix: mocap             # mocap topics are <mocap_prefix>/uav/pose and <mocap_prefix>/platform/pose
    mocap_frame_id: mocap           # frame_id of the mocap poses (the mocap system's own frame; = map unless the scenario's mocap is Y-up)
    truth_rate_hz: 50.0             # [Hz of sim time] rate of the sim/ ground-truth topics (evaluation only), at most once per step; in [0.1, 1000]
    max_setpoint_age_s: 0.1         # [s] a setpoint stamped this long before the plant's sim time is stale and rejected (5 control periods); in [0.001, 10]
    diagnostics_period_s: 1.0       # [s, wall] period of its /diagnostics status; in [0.1, 60]
    link: topics                    # where the setpoints come from: topics (mpc/* setpoints + guidance/arm) or mavlink (a PX4-like MAVLink peer on UDP loopback that px4_bridge connects to); one of topics, mavlink
    mavlink_listen_port: 14580      # [-] mavlink: UDP port the peer listens on (PX4 SITL instance 0: 14580); in [1, 65535]
    mavlink_send_port: 14540        # [-] mavlink: UDP port the peer sends to (the companion's udpin; PX4 SITL: 14540), not mavlink_listen_port; in [1, 65535]
