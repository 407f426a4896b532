# sih_bridge: the SIH stand-in for PX4 SITL (docs/px4_sitl.md): SIH's ground truth from the
# display link -> mocap poses (with a mocap-like noise), the pad on a scenario's path at
# ground level, ODOMETRY to EKF2 over the display link; the truth on sim/ for judging.
# Simulation tool only, never on a vehicle.
# Comments after the values come from the parameter declarations (`mpc-landing params
# --write` rewrites them); notes above a key are kept.
/**/sih_bridge:
  ros__parameters:
    scenario: default               # scenario whose platform path the pad follows and whose UAV start position is SIH's spawn point in map (shipped name or YAML path); the pad height is taken as 0 (SIH has no pad)
    platform_speed: -1.0            # [m/s] pad speed along its path; -1 = the scenario's; in [-1, 5]
    wait_for_takeoff: true          # the pad waits until the UAV first climbs above takeoff_alt_m (the scenario's geometry at take-off)
    takeoff_alt_m: 0.1              # [m] UAV height that counts as airborne; in [0.01, 2]
    contact_alt_m: 0.02             # [m] UAV height at or below which it touches the ground (SIH's body origin is at ground contact); in [0, 0.5]
    hard_ground: true               # never report the UAV below z = 0 (SIH's fake ground is soft: the body sinks up to ~0.18 m after a touchdown, which a real floor and mocap never show)
    instance: 0                     # [-] PX4 SITL instance: display link PX4 19450+i -> here 19410+i; in [0, 9]
    target_system: 1                # [-] PX4's MAV_SYS_ID (SITL: instance + 1); in [1, 255]
    truth_rate_hz: 100.0            # [Hz] HIL_STATE_QUATERNION rate asked of PX4 (MAV_CMD_SET_MESSAGE_INTERVAL; its default is 25 Hz); in [10, 250]
    forward_odometry: true          # send the mocap pose to PX4 as ODOMETRY (VISION, LOCAL_NED/BODY_FRD) over the display link for EKF2
    pos_noise_std_m: 0.0005         # [m] mocap position noise per axis (a real system's; SIH's truth at rest is bit-identical); in [0, 0.1]
    att_noise_std_deg: 0.05         # [deg] mocap attitude noise per axis; in [0, 5]
    seed: 0                         # [-] seed of the mocap noise; in [0, 4294967295]
    sih_lat0_deg: 47.397742         # [deg] SIH_LOC_LAT0 of the PX4 run; in [-89.9, 89.9]
    sih_lon0_deg: 8.545594          # [deg] SIH_LOC_LON0 of the PX4 run; in [-180, 180]
    sih_h0_m: 489.4                 # [m] SIH_LOC_H0 of the PX4 run (AMSL); in [-500, 9000]
    mocap_prefix: mocap             # mocap topics: <mocap_prefix>/uav/pose and <mocap_prefix>/platform/pose
    frame_id: map                   # frame of every pose published (REP-103 map, Z up)
    diagnostics_period_s: 1.0       # [s] diagnostics publishing period; in [0.1, 60]
