# PX4 SITL with the SIH quadx model (PX4 main of early 2026), flown GPS-less with mocap fed to
# EKF2 (docs/px4_facts.md). The inner loop was fitted from a SIH flight: the MPC's attitude
# setpoint reaches PX4's ATTITUDE after 0.13-0.15 s of dead time with tau 0.13-0.16 s.
name: px4_sih
description: PX4 SITL, SIH quadx; hover thrust and inner loop fitted from a SIH flight (issue 8)
hover_thrust: 0.49          # [-] PX4 MPC_THR_HOVER of the SIH quadx
attitude_tau_s: 0.15        # [s] roll/pitch lag (identified)
attitude_delay_s: 0.15      # [s] setpoint -> attitude dead time, link included (identified)
gear_height_m: 0.0          # [m] SIH's body origin is at ground contact
camera:
  half_angle_deg: 35.0      # [deg] the SIH stand-in's camera cone
  max_range_m: 3.0          # [m]
arena:
  min: [-4.0, -4.0, -0.2]   # [m; map] geofence low corner
  max: [4.0, 4.0, 3.0]      # [m; map] geofence high corner
