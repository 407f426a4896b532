"""MAVLink adaptation of the offboard session: ticks out, PX4's heartbeat and acks in.

Frames: the session hands over ``map``/FLU attitudes; :func:`offboard.attitude_target_fields`
turns them into FRD -> NED quaternions for SET_ATTITUDE_TARGET. Talks to a pymavlink
connection; the decisions stay in :class:`mpc_landing.core.flight.offboard.OffboardSession`.
"""

from __future__ import annotations

from mpc_landing.core.flight.offboard import (
    FORCE_DISARM_MAGIC,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_STATE_ACTIVE,
    MAV_TYPE_ONBOARD_CONTROLLER,
    PX4_MAIN_OFFBOARD,
    Command,
    OffboardSession,
    Tick,
    attitude_target_fields,
)


def command_long_params(cmd: Command) -> tuple[int, tuple[float, ...]]:
    """(MAV_CMD, params 1..7) of a bridge command."""
    if cmd is Command.SET_MODE_OFFBOARD:
        return MAV_CMD_DO_SET_MODE, (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                                     float(PX4_MAIN_OFFBOARD), 0.0, 0.0, 0.0, 0.0, 0.0)
    if cmd is Command.ARM:
        return MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if cmd is Command.DISARM:
        return MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return MAV_CMD_COMPONENT_ARM_DISARM, (0.0, FORCE_DISARM_MAGIC, 0.0, 0.0, 0.0, 0.0, 0.0)


class MavlinkSender:
    """Sends a session's ticks over a pymavlink connection ``conn`` (``conn.mav``)."""

    def __init__(self, conn, target_system: int, target_component: int):
        self.conn = conn
        self.target_system = int(target_system)
        self.target_component = int(target_component)

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(MAV_TYPE_ONBOARD_CONTROLLER, 8, 0, 0, MAV_STATE_ACTIVE)

    def send(self, tick: Tick, now: float) -> None:
        if tick.send_setpoint:
            q_ned_frd, thrust, mask = attitude_target_fields(tick.q_map_flu, tick.thrust)
            self.conn.mav.set_attitude_target_send(
                int(now * 1000) & 0xFFFFFFFF, self.target_system, self.target_component,
                mask, q_ned_frd, 0.0, 0.0, 0.0, thrust)
        if tick.command is not None:
            mav_cmd, p = command_long_params(tick.command)
            self.conn.mav.command_long_send(self.target_system, self.target_component,
                                            mav_cmd, 0, *p)

    def receive(self, session: OffboardSession, now: float, max_messages: int = 200) -> int:
        """Feed PX4's HEARTBEAT and COMMAND_ACK (non-blocking) into ``session``."""
        n = 0
        for _ in range(max_messages):
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            n += 1
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcSystem() == self.target_system \
                    and msg.autopilot == MAV_AUTOPILOT_PX4:
                session.px4_heartbeat(now, msg.base_mode, msg.custom_mode)
            elif kind == "COMMAND_ACK" and msg.get_srcSystem() == self.target_system:
                session.command_ack(now, msg.command, msg.result)
        return n
