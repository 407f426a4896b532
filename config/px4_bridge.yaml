# px4_bridge: the MAVLink offboard link to PX4 (facts in /work/shared/PX4.md).
# ROS 2 params-file layout: `ros2 run mpc_landing px4_bridge --ros-args --params-file <this>`.
/**/px4_bridge:   # the node under any namespace (mpc-landing run --namespace /veh1)
  ros__parameters:
    url: "udpin:127.0.0.1:14540"      # pymavlink connection; PX4 SITL instance 0 sends here
    target_system: 1                  # [-] PX4's MAV_SYS_ID (SITL: instance + 1)
    target_component: 1               # [-] PX4's autopilot component id
    source_system: 1                  # [-] own sysid = the autopilot's (onboard computer)
    source_component: 191             # [-] own component id (onboard computer)
    rate_hz: 50.0                     # [Hz] setpoint stream and session tick
    heartbeat_period_s: 1.0           # [s] own HEARTBEAT period
    stale_timeout_s: 0.1              # [s] setpoints older than this are not streamed
    stream_before_mode_s: 1.0         # [s] streaming before the OFFBOARD request
    retry_period_s: 0.5               # [s] command retry period
    low_thrust: 0.05                  # [0..1] thrust after the touchdown confirmation (<= 0.09)
    low_thrust_before_disarm_s: 1.0   # [s] low thrust before the first disarm command
    disarm_timeout_s: 5.0             # [s] PX4 not disarmed after touchdown: stop streaming
    state_timeout_s: 3.0              # [s] PX4 HEARTBEAT / EXTENDED_SYS_STATE age -> unknown
    hover_thrust: 0.5                 # [0..1] failsafe level setpoint without uav/twist (= mpc hover_thrust)
    failsafe_stream_s: 2.0            # [s] stale setpoints in flight: level failsafe this long, then PX4's failsafe
    failsafe_descent_mps: 0.3         # [m/s] descent the failsafe holds while uav/twist is fresh
    signing_key_file: ""              # MAVLink 2 signing key (32 bytes or 64 hex); empty = off
    signing_link_id: 0                # [-] signing link id
    diagnostics_period_s: 1.0         # [s] diagnostics period
