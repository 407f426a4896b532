"""``mpc-landing mpc-demo``: the MPC alone on the light plant, waypoints and a moving target.

ROS-free. The ``paper`` configuration flies the plant its model assumes (eq. 17: the
attitude follows at once); the flight default flies the plant with a PX4-like 0.165 s
roll/pitch lag and 80 ms of delay (the simulator's attitude loop fitted as first order plus
dead time, with the link), which is what its model was built for. ``--plant``
swaps them, which is how the paper's tuning is seen to oscillate.
"""

from __future__ import annotations

import json
import math

import numpy as np

from mpc_landing.core.evaluation.waypoints import WaypointSequencer
from mpc_landing.core.flight.mpc import PositionMPC, load_settings
from mpc_landing.core.flight.types import Reference
from mpc_landing.core.sim.linear_plant import (
    LinearPlant,
    LinearPlantParams,
    run_closed_loop,
)

PLANTS = {
    "ideal": LinearPlantParams(),                               # eq. (17)
    "px4": LinearPlantParams(tau_s=0.165, delay_s=0.08),         # the simulator's attitude loop, fitted: lag + dead time + link
}


def circle_reference(t: float, radius: float = 1.0, speed: float = 1.0, z: float = 1.0) -> Reference:
    """A target on a circle [m; map] at ``speed`` [m/s], with velocity and acceleration."""
    w = speed / radius
    c, s = math.cos(w * t), math.sin(w * t)
    return Reference(t, np.array([radius * c, radius * s, z]), np.array([-speed * s, speed * c, 0.0]),
                     np.array([-speed * w * c, -speed * w * s, 0.0]), yaw=0.0)


def run_demo(config: str, plant_name: str | None = None) -> tuple[dict, dict]:
    """Fly the waypoint sequence and the 1 m/s circle; returns (metrics, traces)."""
    settings = load_settings(config)
    plant_name = plant_name or ("ideal" if settings.model == "paper" else "px4")
    params = PLANTS[plant_name]

    seq = WaypointSequencer()
    mpc = PositionMPC(settings)
    plant = LinearPlant(params, position=seq.waypoints[0])
    wp = run_closed_loop(mpc, plant, lambda t, s: seq.reference(t, s.position, s.velocity), 60.0,
              stop=lambda: seq.done)
    pos, refs = np.array(wp.position), np.array(wp.reference)
    u = np.array(wp.u)
    err = np.linalg.norm(pos - refs, axis=1)

    mpc = PositionMPC(settings)
    plant = LinearPlant(params, position=(1.0, 0.0, 1.0))
    circ = run_closed_loop(mpc, plant, lambda t, s: circle_reference(t), 20.0)
    cpos, cref = np.array(circ.position), np.array(circ.reference)
    cerr = np.linalg.norm(cpos[-250:, :2] - cref[-250:, :2], axis=1)
    cu = np.array(circ.u)

    metrics = {
        "config": settings.name,
        "plant": plant_name,
        "waypoints": {
            "completed": seq.done,
            "completion_time_s": round(seq.switch_times[-1], 3) if seq.done else None,
            "switch_times_s": [round(t, 3) for t in seq.switch_times],
            "rms_error_m": round(float(np.sqrt(np.mean(err ** 2))), 4),
            "max_tilt_deg": round(float(np.degrees(np.abs(u[:, 1:3]).max())), 2),
        },
        "circle_1mps": {
            "steady_error_mean_m": round(float(cerr.mean()), 4),
            "steady_error_max_m": round(float(cerr.max()), 4),
            "max_tilt_deg": round(float(np.degrees(np.abs(cu[-250:, 1:3]).max())), 2),
        },
    }
    return metrics, {"waypoints": wp, "circle": circ}   # ClosedLoopLog each


def plot_demo(metrics: dict, traces: dict, path: str) -> None:
    """Positions vs references and inputs for the waypoints; XY of the circle."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    wp, circ = traces["waypoints"], traces["circle"]
    t = np.array(wp.t)
    pos, ref, u = np.array(wp.position), np.array(wp.reference), np.array(wp.u)
    fig = plt.figure(figsize=(12, 8))
    gs = fig.add_gridspec(3, 2)
    for i, name in enumerate("xyz"):
        ax = fig.add_subplot(gs[i, 0])
        ax.plot(t, ref[:, i], "k--", lw=1, label="reference")
        ax.plot(t, pos[:, i], "C3", label="UAV")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.set_title(f"waypoints — MPC '{metrics['config']}' on plant '{metrics['plant']}'")
            ax.legend(loc="lower right")
    ax.set_xlabel("t [s]")
    ax = fig.add_subplot(gs[0, 1])
    ax.plot(t, np.degrees(u[:, 1]), label="phi")
    ax.plot(t, np.degrees(u[:, 2]), label="theta")
    ax.set_ylabel("attitude cmd [deg]")
    ax.legend()
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(gs[1, 1])
    ax.plot(t, wp.thrust, "C2")
    ax.set_ylabel("thrust [0..1]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(gs[2, 1])
    cp, cr = np.array(circ.position), np.array(circ.reference)
    ax.plot(cr[:, 0], cr[:, 1], "k--", lw=1, label="target 1 m/s")
    ax.plot(cp[:, 0], cp[:, 1], "C3", lw=1, label="UAV")
    ax.set_aspect("equal")
    ax.set_title(f"circle: steady error {100 * metrics['circle_1mps']['steady_error_mean_m']:.1f} cm")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(args) -> int:
    metrics, traces = run_demo(args.config, args.plant)
    w, c = metrics["waypoints"], metrics["circle_1mps"]
    print(f"MPC '{metrics['config']}' on plant '{metrics['plant']}'")
    print(f"  waypoints: completed={w['completed']} in {w['completion_time_s']} s, "
          f"rms error {w['rms_error_m']} m, max tilt {w['max_tilt_deg']} deg")
    print(f"  1 m/s circle: steady error {c['steady_error_mean_m']} m (max {c['steady_error_max_m']}), "
          f"max tilt {c['max_tilt_deg']} deg")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(metrics, f, indent=2)
    if args.plot:
        plot_demo(metrics, traces, args.plot)
        print(f"  plot: {args.plot}")
    return 0
