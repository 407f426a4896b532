"""PX4's offboard-loss failsafe as the simulator's autopilot stand-in (not flight code).

Frames: attitudes (w, x, y, z) FLU -> ``map``; vertical speed [m/s; map, up]; time [s] on
the clock of the caller (sim time in the simulator).

What PX4 does (docs/px4_facts.md, "Failsafes"): no setpoint for COM_OF_LOSS_T (1 s) ->
the offboard-loss action, without position Land; when the setpoints stream again, the
failsafe framework restores OFFBOARD (seen about 1 s later). The descent and its land
detection are :class:`px4_peer.AutoLand`'s, the same as the MAVLink peer's, so the
topic-mode simulation and the MAVLink one end a lost offboard link the same way.
"""

from __future__ import annotations

import math

from mpc_landing.core.sim.px4_peer import AutoLand

OFFBOARD = "OFFBOARD"
AUTO_LAND = "AUTO.LAND"

#: PX4's COM_OF_LOSS_T [s].
OF_LOSS_T = 1.0

#: Setpoints streaming this long restore OFFBOARD after the failsafe [s] (seen in SIH).
RESTORE_T = 1.0

#: A gap longer than this between setpoints restarts the "streaming again" timer [s].
STREAM_GAP_S = 0.5


class OffboardFailsafe:
    """The autopilot's mode under the offboard-loss failsafe.

    ``setpoint(t)`` on every setpoint that reaches the autopilot; ``update(...)`` before
    each plant step while armed: returns the setpoint AUTO.LAND flies (None in OFFBOARD)
    and whether the autopilot disarms now (its land detector). ``events`` lists
    (t, text) of every mode change.
    """

    def __init__(self, of_loss_t: float = OF_LOSS_T, restore_t: float = RESTORE_T):
        self.of_loss_t = float(of_loss_t)
        self.restore_t = float(restore_t)
        self.mode = OFFBOARD
        #: The user's intended mode (PX4's user_intended_mode): the restore brings it back.
        self.user_mode = OFFBOARD
        self.events: list[tuple[float, str]] = []
        self._last: float | None = None
        self._stream_since: float | None = None
        self._armed = False
        self._autoland = AutoLand()

    def user_takeover(self, t: float, mode: str) -> None:
        """The user switched to ``mode`` (an RC mode switch, a GCS's mode command) at ``t``
        [s]: PX4's intended mode is no longer OFFBOARD, so it is never restored (the
        failsafe framework's user takeover, ``commander/failsafe/framework.cpp``
        ``FailsafeBase::getSelectedAction``). The sim flies AUTO.LAND for any mode but
        OFFBOARD (it has no other mode)."""
        self.mode = AUTO_LAND if mode != OFFBOARD else OFFBOARD
        self.user_mode = mode
        self.events.append((t, f"user takeover: {mode}"))

    def setpoint(self, t: float) -> None:
        """A setpoint reached the autopilot at ``t`` [s]."""
        if self._last is None or t - self._last > STREAM_GAP_S:
            self._stream_since = t
        self._last = t

    @property
    def armed(self) -> bool:
        """Armed as the autopilot last saw it."""
        return self._armed

    def setpoint_age(self, t: float) -> float:
        """Time since the last setpoint [s] (inf before the first)."""
        return math.inf if self._last is None else t - self._last

    def update(self, t: float, armed: bool, yaw: float, vz: float, in_contact: bool,
               hover_thrust: float):
        """(setpoint (q, thrust) or None, disarm now) at ``t`` [s]; ``yaw`` [rad], ``vz``
        [m/s] and ``in_contact`` are what PX4's own estimator and land detector know."""
        if armed and not self._armed:
            # Arming counts as the start of the stream (PX4 arms in OFFBOARD only with it,
            # after the companion asked for OFFBOARD).
            self._last = self._stream_since = t
            self.mode = self.user_mode = OFFBOARD
        self._armed = armed
        if not armed:
            return None, False
        if self.mode == OFFBOARD:
            if t - self._last > self.of_loss_t:
                self.mode = AUTO_LAND
                self._autoland = AutoLand()
                self.events.append((t, f"offboard lost ({t - self._last:.2f} s without a "
                                       f"setpoint): AUTO.LAND"))
            else:
                return None, False
        if (self.user_mode == OFFBOARD and t - self._last <= STREAM_GAP_S
                and self._stream_since is not None
                and t - self._stream_since >= self.restore_t):
            self.mode = OFFBOARD
            self.events.append((t, "setpoints back: OFFBOARD restored"))
            return None, False
        q, thrust, landed = self._autoland.command(t, yaw, vz, in_contact, hover_thrust)
        if landed:
            self.events.append((t, "AUTO.LAND: landed, disarmed"))
            self._armed = False
            return (q, thrust), True
        return (q, thrust), False
