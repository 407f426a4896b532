"""The paper's section VI-A comparison, in the full simulator: MPC vs PID vs LQR vs backstepping.

Frames: ``map``. Every controller flies the same waypoint sequence
(:data:`waypoints.PAPER_WAYPOINTS`) on the same nonlinear plant (PX4-like attitude loop,
motor lag, drag, link delay, mocap noise, the ``default`` scenario's imperfections), fed by
the same mocap processing; the sequencer moves to the next waypoint once the vehicle has
settled within 5 cm, so a controller that settles sooner finishes sooner.
"""

from __future__ import annotations

import math

import numpy as np

from mpc_landing.core.evaluation.mission import load_node_block, make_controller
from mpc_landing.core.evaluation.waypoints import PAPER_WAYPOINTS, WaypointSequencer
from mpc_landing.core.flight.mocap import MocapConfig, MocapProcessor
from mpc_landing.core.flight.types import AttitudeThrustSetpoint, VehicleState
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.simulator import Simulator

COMPARED = ("mpc", "mpc_paper", "pid", "lqr", "backstepping")


def fly_waypoints(controller: str, time_limit_s: float = 60.0, scenario: str = "default",
                  seed: int = 1, waypoints=PAPER_WAYPOINTS, stop_when_done: bool = True,
                  controller_settings=None) -> dict:
    """Fly ``waypoints`` [m; map] with ``controller``, starting in hover at the first one;
    returns the trace (lists per 50 Hz step, positions from the simulator's truth)."""
    sc = load_scenario(scenario).with_overrides(**{
        "seed": seed, "uav.start": "air", "uav.start_position": list(waypoints[0]),
        "uav.start_yaw_deg": 0.0})
    sim = Simulator(sc)
    ctrl = make_controller(controller, controller_settings)
    ts = ctrl.settings.ts_s
    proc = MocapProcessor(load_node_block("mocap_bridge.yaml", "mocap", MocapConfig), "uav")
    seq = WaypointSequencer(tuple(waypoints))
    sim.set_armed(True, 0.0)
    tr = {"t": [], "position": [], "reference": [], "u": [], "thrust": [], "tilt_deg": []}
    pose = twist = None
    for k in range(int(round(time_limit_s / ts))):
        t = k * ts
        for body, sample in sim.mocap_samples():
            if body != "uav":
                continue
            out = proc.push(sample.t, sample.position, sample.orientation, t_now=t).output
            if out is not None:
                pose, twist = out.pose, out.twist
        if pose is not None:
            ref = seq.reference(t, pose.position, twist.linear)
            cmd = ctrl.step(t, VehicleState(pose.t, pose.position, twist.linear, pose.orientation), ref)
            sim.send_setpoint(t, AttitudeThrustSetpoint(t, cmd.orientation, cmd.thrust))
            truth = sim.truth()
            tr["t"].append(t)
            tr["position"].append(truth.uav.position.tolist())
            tr["reference"].append(ref.position.tolist())
            tr["u"].append(cmd.u[:3].tolist())
            tr["thrust"].append(cmd.thrust)
            tr["tilt_deg"].append(math.degrees(truth.uav.tilt))
            if seq.done and stop_when_done:
                break
        sim.advance(ts)
    tr["done"] = seq.done
    tr["switch_times"] = list(seq.switch_times)
    return tr


def metrics(tr: dict) -> dict:
    """completion_time_s (None if not done), overshoot_m (largest excursion past a waypoint
    along the leg), rms_error_m (to the active waypoint), effort (sum |Δu| of thrust [N] and
    of roll+pitch [rad], thrust variance), max_tilt_deg."""
    pos, ref = np.array(tr["position"]), np.array(tr["reference"])
    u = np.array(tr["u"])
    overshoot = 0.0
    starts = [np.array(PAPER_WAYPOINTS[0])] + [ref[i - 1] for i in range(1, len(ref))
                                                if not np.allclose(ref[i], ref[i - 1])]
    leg_index = np.cumsum([0] + [0 if np.allclose(ref[i], ref[i - 1]) else 1 for i in range(1, len(ref))])
    for leg in range(int(leg_index[-1]) + 1):
        rows = leg_index == leg
        target = ref[rows][0]
        start = starts[leg] if leg < len(starts) else target
        d = target - start
        if np.linalg.norm(d) < 1e-9:
            continue
        d = d / np.linalg.norm(d)
        past = (pos[rows] - target) @ d
        overshoot = max(overshoot, float(past.max()))
    du = np.abs(np.diff(u, axis=0))
    return {
        "completion_time_s": round(tr["switch_times"][-1], 2) if tr["done"] else None,
        "overshoot_m": round(overshoot, 4),
        "rms_error_m": round(float(np.sqrt(np.mean(np.sum((pos - ref) ** 2, axis=1)))), 4),
        "effort": {"sum_abs_du_thrust_n": round(float(du[:, 0].sum()), 2),
                   "sum_abs_du_tilt_rad": round(float(du[:, 1:3].sum()), 3),
                   "thrust_variance": round(float(np.var(tr["thrust"])), 6)},
        "max_tilt_deg": round(float(np.max(tr["tilt_deg"])), 1),
    }


def run_compare(controllers=COMPARED, progress=None) -> tuple[dict, dict]:
    """(metrics per controller, traces per controller)."""
    out, traces = {}, {}
    for name in controllers:
        traces[name] = fly_waypoints(name)
        out[name] = metrics(traces[name])
        if progress:
            progress(name)
    return out, traces


def format_table(res: dict) -> str:
    head = (f"{'controller':<12} {'done [s]':>9} {'overshoot':>10} {'rms err':>8} "
            f"{'sum|du| T':>10} {'sum|du| tilt':>12} {'var thrust':>11} {'max tilt':>9}")
    lines = [head, "-" * len(head)]
    for name, m in res.items():
        done = "not done" if m["completion_time_s"] is None else f"{m['completion_time_s']:.2f}"
        e = m["effort"]
        lines.append(f"{name:<12} {done:>9} {100 * m['overshoot_m']:>8.1f}cm {m['rms_error_m']:>7.3f}m "
                     f"{e['sum_abs_du_thrust_n']:>9.1f}N {e['sum_abs_du_tilt_rad']:>10.2f}rad "
                     f"{e['thrust_variance']:>11.5f} {m['max_tilt_deg']:>8.1f}°")
    return "\n".join(lines)
