#!/usr/bin/env python3
"""The target filter's acceleration error on a 1.5 m/s circle (r = 2 m, |a| = 1.1 m/s^2),
for several jerk process noises of the constant-acceleration Kalman filter: the figure behind
`process_noise: 1.0` in config/target_estimator.yaml. Prints one line per setting.

    .venv/bin/python scripts/estimator_accel_check.py
"""

import dataclasses
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from mpc_landing.core.evaluation.batch import with_speed  # noqa: E402
from mpc_landing.core.evaluation.mission import MissionConfig  # noqa: E402
from mpc_landing.core.flight.estimator import TargetEstimator  # noqa: E402
from mpc_landing.core.flight.mocap import MocapProcessor  # noqa: E402
from mpc_landing.core.sim.scenarios import load_scenario  # noqa: E402
from mpc_landing.core.sim.simulator import Simulator  # noqa: E402


def errors(process_noise: float, seconds: float = 30.0):
    cfg = MissionConfig.shipped()
    sim = Simulator(with_speed(load_scenario("circle_0p5"), 1.5))
    proc = MocapProcessor(cfg.mocap, "platform")
    est = TargetEstimator(dataclasses.replace(cfg.estimator, process_noise=process_noise))
    ea, ev, ep = [], [], []
    for k in range(int(seconds / 0.02)):
        t = k * 0.02
        meas = None
        for body, pose in sim.mocap_samples():
            if body == "platform":
                out = proc.push(pose.t, pose.position, pose.orientation, t_now=t).output
                if out is not None:
                    meas = out.pose
        e = est.update(t, meas)
        truth = sim.platform_state(t)
        if t > 6.0:     # after the robot reached its speed
            ea.append(np.linalg.norm(e.acceleration[:2] - truth.acceleration[:2]))
            ev.append(np.linalg.norm(e.velocity[:2] - truth.velocity[:2]))
            ep.append(np.linalg.norm(e.position[:2] - truth.position[:2]))
        sim.advance(0.02)
    return np.mean(ea), np.mean(ev), np.mean(ep)


if __name__ == "__main__":
    for q in (0.02, 0.2, 1.0, 5.0):
        a, v, p = errors(q)
        print(f"process_noise {q:5.2f}: acceleration error {a:.3f} m/s^2, velocity {v:.3f} m/s, "
              f"position {1000 * p:.1f} mm")
