"""The ``hardware`` profile of ``mpc-landing run``: the onboard nodes against a real PX4 and
a real mocap system, with a pre-flight gate and a shutdown that lands first.

- Nodes: mocap_bridge, target_estimator, guidance (``autostart`` off), mpc_controller and
  px4_bridge on the system clock (``--composed``: one ``onboard --px4-bridge`` process);
  the vehicle file (``--vehicle``) and the operator's params files give the rest.
- Pre-flight gate (:func:`preflight_problems`): nothing is asked of the vehicle until, for
  ``HEALTHY_FOR_S`` in a row, the UAV's pose arrives at ``MIN_MOCAP_RATE_HZ`` or more and
  is fresh, PX4's heartbeat is seen, PX4 is disarmed and on the ground, and guidance is
  IDLE. The pad is not required: ``platform/pose`` is the camera's detection, which the
  search provides (its mocap track shows in mocap_bridge's diagnostics). If that does not happen within ``--preflight-timeout``, the
  run refuses, naming every problem, and stops the nodes (nothing was armed).
- Take-off only with ``--takeoff`` (the orchestrator calls ``guidance/start`` once the gate
  passed); otherwise it says that the vehicle is ready and waits for the operator's call.
- Ctrl-C while PX4 is armed: ``guidance/land`` (guidance descends where it is, its land
  detector confirms, px4_bridge disarms once PX4 agrees), and the nodes are stopped only
  after PX4 reports disarmed (at most ``LAND_WAIT_S``). A second Ctrl-C stops the nodes at
  once: px4_bridge's level failsafe stream, then PX4's own offboard-loss failsafe lands.
"""

from __future__ import annotations

import dataclasses

#: Lowest UAV pose rate the gate accepts [Hz] (the controller runs at 50 Hz).
MIN_MOCAP_RATE_HZ = 30.0
#: Newest UAV pose no older than this at the gate [s; stamps vs the node clock].
MAX_MOCAP_AGE_S = 0.2
#: The gate's conditions must hold this long in a row [s; steady clock].
HEALTHY_FOR_S = 1.0
#: Longest wait for PX4's disarm after the land request [s; wall].
LAND_WAIT_S = 90.0
#: The flight nodes of the profile, in start order (producers first).
NODES = ("mocap_bridge", "target_estimator", "guidance", "mpc_controller", "px4_bridge")


@dataclasses.dataclass(frozen=True)
class GateInputs:
    """What the gate looks at. uav_stamps / pad_stamps: pose stamps of the last second or
    so [s] (the pad's, the camera's detections, are reported, not required); now: the node
    clock [s]; px4: a ``Px4Status`` or None (never heard); mode: guidance/mode or None."""

    uav_stamps: tuple
    pad_stamps: tuple
    now: float
    px4: object | None
    mode: str | None


def mocap_rate_hz(stamps, window_s: float = 1.0) -> float:
    """Samples per second over the last ``window_s`` of ``stamps`` (sorted) [Hz]."""
    if len(stamps) < 2:
        return 0.0
    last = stamps[-1]
    recent = [s for s in stamps if last - s <= window_s]
    span = recent[-1] - recent[0]
    return (len(recent) - 1) / span if span > 0 else 0.0


def preflight_problems(g: GateInputs) -> list[str]:
    """Every reason the vehicle may not be flown yet; empty when the gate may pass."""
    problems = []
    if not g.uav_stamps:
        problems.append("no UAV pose (uav/pose from mocap_bridge): is the mocap driver "
                        "running and the UAV's rigid body tracked?")
    else:
        rate = mocap_rate_hz(g.uav_stamps)
        if rate < MIN_MOCAP_RATE_HZ:
            problems.append(f"UAV pose at {rate:.1f} Hz, below {MIN_MOCAP_RATE_HZ:g} Hz")
        age = g.now - g.uav_stamps[-1]
        if age > MAX_MOCAP_AGE_S:
            problems.append(f"UAV pose {age:.2f} s old (> {MAX_MOCAP_AGE_S:g} s): mocap "
                            "stalled, or the mocap PC's and the companion's clocks differ")
    px4 = g.px4
    if px4 is None or not px4.known:
        problems.append("no PX4 heartbeat (px4/state): check px4_bridge's url and the link")
    else:
        if px4.armed:
            problems.append(f"PX4 is armed ({px4.mode}): land and disarm it first")
        if px4.landed_state not in ("ON_GROUND", "UNKNOWN"):
            problems.append(f"PX4's landed state is {px4.landed_state}, not ON_GROUND")
    if g.mode not in ("IDLE",):
        problems.append(f"guidance is {g.mode or 'silent'}, not IDLE")
    return problems


class Gate:
    """The pre-flight gate over time: passes once :func:`preflight_problems` stayed empty
    for ``HEALTHY_FOR_S`` of steady-clock time in a row."""

    def __init__(self, healthy_for_s: float = HEALTHY_FOR_S):
        self.healthy_for_s = float(healthy_for_s)
        self._since: float | None = None
        self.problems: list[str] = ["not checked yet"]

    def update(self, inputs: GateInputs, t_steady: float) -> bool:
        """One check at ``t_steady`` [s], the caller's steady clock (the orchestrator passes
        ``time.monotonic()``, tests pass the times they choose)."""
        self.problems = preflight_problems(inputs)
        if self.problems:
            self._since = None
            return False
        if self._since is None:
            self._since = t_steady
        return t_steady - self._since >= self.healthy_for_s
