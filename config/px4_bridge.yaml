# px4_bridge: the MAVLink offboard link to PX4 (facts in /work/shared/PX4.md).
# ROS 2 params-file layout: `ros2 run mpc_landing px4_bridge --ros-args --params-file <this>`.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/px4_bridge:
  ros__parameters:
    stale_timeout_s: 0.1            # [s] setpoints are streamed while the newest arrived at most this long ago (node clock; 0.1 s = 5 periods at 50 Hz) and is not older than the measured latency allows (input_guards.Freshness); the same for uav/twist; in [0.005, 1]
    max_latency_s: 0.25             # [s] a setpoint (or uav/twist) older than this when it arrived is stale although it just came (a backlog); the measured pipeline latency is ~30 ms (README); 0 = judge by the stamp alone (sim time); in [0, 2]
    stream_before_mode_s: 1.0       # [s] streaming time before OFFBOARD is requested (PX4 needs a setpoint stream first); in [0.5, 10]
    retry_period_s: 0.5             # [s] period of command retries; in [0.05, 10]
    low_thrust: 0.05                # [-] normalised thrust (0..1) commanded after the touchdown confirmation, at most 0.09 so that PX4's land detector sees a landing; in [0, 0.09]
    low_thrust_before_disarm_s: 1.0  # [s] low thrust time before the first disarm command; in [0.1, 10]
    disarm_timeout_s: 5.0           # [s] PX4 not disarmed this long after the touchdown confirmation: stop streaming (PX4's own failsafe lands and disarms); in [0.5, 60]
    state_timeout_s: 3.0            # [s] PX4 state older than this (no HEARTBEAT / EXTENDED_SYS_STATE) is unknown; in [1, 30]
    hover_thrust: 0.5               # [-] normalised hover thrust (0..1) the bridge's level failsafe setpoint starts from; in flight it is learnt from the controller's setpoints (thrust x cos tilt, ~2 s mean, within 0.6..1.4 x this value). PX4 does not apply MPC_THR_HOVER to attitude setpoints; in [0.05, 0.95]
    failsafe_stream_s: 2.0          # [s] stale setpoints in flight: stream the level failsafe setpoint this long (its last 0.5 s at most at hover), then stop and let PX4's offboard-loss failsafe act on that level setpoint; never stops at once: PX4 would hold the last, possibly tilted, setpoint; in [0.5, 30]
    failsafe_descent_mps: 0.3       # [m/s] descent rate the failsafe setpoint holds while a fresh vertical velocity is known; in [0, 2]
    url: "udpin:127.0.0.1:14540"    # pymavlink connection: udpin:|udpout:|udp:|tcp:host:port or a serial device /dev/<tty>[,baud]; PX4 SITL instance 0 sends its offboard link to udpin:127.0.0.1:14540
    target_system: 1                # [-] PX4's system id MAV_SYS_ID (SITL: instance + 1); in [1, 255]
    target_component: 1             # [-] PX4's autopilot component id; in [1, 255]
    source_system: 1                # [-] own system id: the autopilot's, as an onboard computer; in [1, 255]
    source_component: 191           # [-] own component id (191: onboard computer); in [1, 255]
    rate_hz: 50.0                   # [Hz] setpoint streaming and session tick rate; in [5, 500]
    send_on_setpoint: true          # tick the session and send in the callback that completes a setpoint pair, so a setpoint reaches PX4 as soon as the controller published it; the rate_hz timer then ticks only when none came for 0.9 period (the failsafe stream, the disarm); false: send on the timer only (up to a period more latency)
    receive_rate_hz: 250.0          # [Hz] how often the link is read at most (PX4's TIMESYNC is answered on receipt: PX4 uses only round trips under 10 ms); in [50, 2000]
    receive_mode: arrival           # 'arrival': a reader thread waits on the UDP socket and wakes the executor when datagrams are in (at most receive_rate_hz times a second; no wake-ups while PX4 is silent); 'poll': a receive_rate_hz timer reads the link (serial links always poll); one of arrival, poll
    heartbeat_period_s: 1.0         # [s] own HEARTBEAT period; in [0.1, 5]
    signing_key_file: ""            # MAVLink 2 signing key file (32 raw bytes or 64 hex digits); empty: no signing. When set, every frame sent is signed and unsigned frames are refused (PX4 needs the same key, MAV_SIGN_CFG and MAV_PROTO_VER = 2)
    signing_link_id: 0              # [-] MAVLink 2 signing link id of this link; in [0, 255]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
    odometry:
      enabled: true                 # forward uav/pose (+ uav/twist) to PX4 as ODOMETRY so EKF2 fuses the mocap (EKF2_EV_CTRL); false: PX4 has its own position source
      rate_hz: 50.0                 # [Hz] at most this many ODOMETRY per second, each new pose once (uav/pose comes at 50 Hz; EKF2 wants >= 30 Hz); in [30, 250]
      position_std_m: 0.005         # [m] standard deviation of the mocap position in pose_covariance (EKF2 takes max(this, EKF2_EVP_NOISE)); in (0, 10]
      attitude_std_rad: 0.02        # [rad] standard deviation of the mocap roll, pitch and yaw in pose_covariance (EKF2_EVA_NOISE is the floor); in (0, 3]
      velocity_std_mps: 0.05        # [m/s] standard deviation of the uav/twist velocity in velocity_covariance (EKF2_EVV_NOISE is the floor); in (0, 10]
      use_px4_noise: false          # send NaN as the first covariance element, so EKF2 uses its own EKF2_EVP_NOISE / EKF2_EVA_NOISE / EKF2_EVV_NOISE instead of the values above
      send_velocity: true           # send uav/twist's velocity (in body FRD) when it has the pose's stamp; else the velocity is NaN (unknown); EKF2 fuses it only with EKF2_EV_CTRL bit 2 (15)
