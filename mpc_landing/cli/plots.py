"""Figures: the mission (the paper's Fig. 8) and the controller comparison (Fig. 7)."""

from __future__ import annotations

import numpy as np

MODE_ORDER = ("IDLE", "TAKEOFF", "PATROL", "TRACKING", "LANDING", "LANDED", "ABORT")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_mission(log, result, path: str) -> None:
    """x, y, z of the UAV, platform and reference over time, and the mode timeline."""
    plt = _plt()
    t = np.array(log.t)
    uav, pad, ref = np.array(log.uav), np.array(log.platform), np.array(log.reference)
    fig, axes = plt.subplots(5, 1, figsize=(10, 11), sharex=True,
                             gridspec_kw={"height_ratios": [3, 3, 3, 1.5, 2]})
    labels = ("x [m]", "y [m]", "z [m]")
    for i, ax in enumerate(axes[:3]):
        ax.plot(t, pad[:, i], color="purple", lw=1.5, label="platform (truth)")
        ax.plot(t, ref[:, i], color="C0", lw=1, ls="--", label="reference (guidance)")
        ax.plot(t, uav[:, i], color="C3", lw=1.5, label="UAV (truth)")
        ax.set_ylabel(labels[i])
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    status = "landed" if result.landed else f"FAILED: {result.failure}"
    err = "" if result.touchdown_error_m is None else f", touchdown error {100 * result.touchdown_error_m:.1f} cm"
    axes[0].set_title(f"mission '{result.scenario}', controller '{result.controller}', seed "
                      f"{result.seed}: {status}{err}")
    axes[3].plot(t, log.tilt_deg, color="C2", lw=1)
    axes[3].set_ylabel("tilt [deg]")
    axes[3].grid(alpha=0.3)
    if t.size > 2:
        # The platform's ground speed (truth, differentiated) beside the tilt: a landing
        # that waits for a fast platform shows here.
        speed = np.hypot(np.gradient(pad[:, 0], t), np.gradient(pad[:, 1], t))
        ax_v = axes[3].twinx()
        ax_v.plot(t, speed, color="purple", lw=1, alpha=0.7)
        ax_v.set_ylabel("platform [m/s]", color="purple")
    codes = [MODE_ORDER.index(m) for m in log.mode]
    axes[4].step(t, codes, where="post", color="k")
    det = np.array(log.detected, dtype=float)
    axes[4].fill_between(t, -0.5, -0.5 + 0.4 * det, step="post", color="C1", alpha=0.5,
                         label="target detected")
    axes[4].set_yticks(range(len(MODE_ORDER)))
    axes[4].set_yticklabels(MODE_ORDER, fontsize=8)
    axes[4].set_ylim(-0.6, len(MODE_ORDER) - 0.5)
    axes[4].legend(loc="upper left", fontsize=8)
    axes[4].set_xlabel("t [s]")
    axes[4].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_compare(traces: dict, metrics: dict, path: str) -> None:
    """Waypoint responses of every controller (x, y, z) and their tilt."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    first = True
    for name, tr in traces.items():
        t = np.array(tr["t"])
        pos = np.array(tr["position"])
        if first:
            ref = np.array(tr["reference"])
            for i in range(3):
                axes[i].plot(t, ref[:, i], "k--", lw=1, label="waypoints (timing of the first controller)")
            first = False
        m = metrics[name]
        label = f"{name} ({m['completion_time_s']} s)" if m["completion_time_s"] else f"{name} (not done)"
        for i in range(3):
            axes[i].plot(t, pos[:, i], lw=1.3, label=label if i == 0 else None)
        axes[3].plot(t, tr["tilt_deg"], lw=1)
    for i, lab in enumerate(("x [m]", "y [m]", "z [m]", "tilt [deg]")):
        axes[i].set_ylabel(lab)
        axes[i].grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[0].set_title("controller comparison on the waypoint sequence (simulator, PX4-like inner loop)")
    axes[3].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
