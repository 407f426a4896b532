#!/usr/bin/env python3
"""Why the proxsuite backend warm-starts the way it does: replays the QPs of a 1500-step
closed loop (paper configuration, tilt bounds active in part of the steps) through ProxQP
with several warm-start / stopping settings and counts the steps whose solution differs
from daqp's by more than 1e-3. Prints one line per setting.

    .venv/bin/python scripts/qp_warmstart_check.py
"""

import dataclasses
import pathlib
import sys
import time

import numpy as np
import proxsuite

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from mpc_landing.core.flight.mpc import PositionMPC, load_settings  # noqa: E402
from mpc_landing.core.flight.types import AttitudeThrustSetpoint, Reference  # noqa: E402
from mpc_landing.core.sim.linear_plant import LinearPlant, LinearPlantParams  # noqa: E402

PX = proxsuite.proxqp


def record_problems(steps=1500):
    """Linear terms g and daqp's solutions along a closed loop with 2 m steps."""
    mpc = PositionMPC(dataclasses.replace(load_settings("paper"), solver="daqp"))
    plant = LinearPlant(LinearPlantParams(tau_s=0.165, delay_s=0.08), position=(0, 0, 1))
    gs, zs = [], []
    solve = mpc.backend.solve

    def spy(g, *args, **kwargs):
        res = solve(g, *args, **kwargs)
        gs.append(g.copy())
        zs.append(res.z.copy())
        return res

    mpc.backend.solve = spy
    for k in range(steps):
        t = plant.t
        target = np.array([2.0 * ((k // 200) % 2), 0.0, 1.0])
        cmd = mpc.step(t, plant.state(), Reference(t, target, yaw=0.0))
        plant.send(AttitudeThrustSetpoint(t, cmd.orientation, cmd.thrust))
        plant.step(0.02)
    return mpc, gs, zs


def replay(mpc, gs, zs, label, guess, eps, duality_gap):
    n, nu = len(mpc.lb), mpc.nu
    qp = PX.dense.QP(n, 0, 0, True)
    qp.init(H=mpc.H, g=gs[0], A=None, b=None, C=None, l=None, u=None, l_box=mpc.lb, u_box=mpc.ub)
    st = qp.settings
    st.eps_abs, st.eps_rel = eps, 0.0
    st.check_duality_gap = duality_gap
    st.eps_duality_gap_abs, st.eps_duality_gap_rel = 10 * eps, 0.0
    st.initial_guess = guess
    x = np.clip(zs[0], mpc.lb, mpc.ub)
    times, wrong, worst = [], 0, 0.0
    for g, z_ref in zip(gs, zs):
        qp.update(g=g)
        t0 = time.perf_counter()
        if guess == PX.InitialGuess.WARM_START:
            qp.solve(np.concatenate([x[nu:], x[-nu:]]), None, None)
        else:
            qp.solve()
        times.append(time.perf_counter() - t0)
        x = qp.results.x.copy()
        err = float(np.abs(x - z_ref).max())
        worst = max(worst, err)
        wrong += err > 1e-3
    print(f"{label:<58} median {np.median(times) * 1e6:6.1f} us  wrong {wrong:4d}/{len(gs)}"
          f"  max error {worst:.1e}")


def main():
    mpc, gs, zs = record_problems()
    # WARM_START_WITH_PREVIOUS_RESULT is not replayed: with box constraints it crashes
    # proxsuite 0.8.0 (segmentation fault on the second solve after update()).
    ws, cold = PX.InitialGuess.WARM_START, PX.InitialGuess.NO_INITIAL_GUESS
    replay(mpc, gs, zs, "explicit shifted WARM_START, duality gap, eps 1e-9", ws, 1e-9, True)
    replay(mpc, gs, zs, "explicit shifted WARM_START, no duality gap, eps 1e-5", ws, 1e-5, False)
    replay(mpc, gs, zs, "explicit shifted WARM_START, no duality gap, eps 1e-3", ws, 1e-3, False)
    replay(mpc, gs, zs, "no initial guess, duality gap, eps 1e-9", cold, 1e-9, True)


if __name__ == "__main__":
    main()
