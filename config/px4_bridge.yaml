# px4_bridge: the MAVLink offboard link to PX4 (facts in /work/shared/PX4.md).
# ROS 2 params-file layout: `ros2 run mpc_landing px4_bridge --ros-args --params-file <this>`.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
px4_bridge:
  ros__parameters:
    stale_timeout_s: 0.1            # [s] max setpoint age that is still streamed; in [0.005, 1]
    stream_before_mode_s: 1.0       # [s] streaming time before OFFBOARD is requested (PX4 needs a setpoint stream first); in [0.5, 10]
    retry_period_s: 0.5             # [s] period of command retries; in [0.05, 10]
    low_thrust: 0.05                # [-] normalised thrust (0..1) commanded before a normal disarm, at most 0.09 so that PX4's land detector sees a landing; in [0, 0.09]
    low_thrust_before_disarm_s: 1.0  # [s] low thrust time before the first disarm command; in [0.1, 10]
    disarm_timeout_s: 5.0           # [s] give up the low-thrust disarm after this long and stop streaming; in [0.5, 60]
    state_timeout_s: 3.0            # [s] PX4 state older than this (no HEARTBEAT) is unknown; in [1, 30]
    url: "udpin:127.0.0.1:14540"    # pymavlink connection: udpin:|udpout:|udp:|tcp:host:port or a serial device /dev/<tty>[,baud]; PX4 SITL instance 0 sends its offboard link to udpin:127.0.0.1:14540
    target_system: 1                # [-] PX4's system id MAV_SYS_ID (SITL: instance + 1); in [1, 255]
    target_component: 1             # [-] PX4's autopilot component id; in [1, 255]
    source_system: 1                # [-] own system id: the autopilot's, as an onboard computer; in [1, 255]
    source_component: 191           # [-] own component id (191: onboard computer); in [1, 255]
    rate_hz: 50.0                   # [Hz] setpoint streaming and session tick rate; in [5, 500]
    heartbeat_period_s: 1.0         # [s] own HEARTBEAT period; in [0.1, 5]
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
