"""The microbenchmarks behind the sixth session's per-call figures (README "Budget", the
docstrings of throttle.py, intra.py, filters.py, estimator.py, mpc.py and qp.py): each old way
against the new one, microseconds per call on this machine. Prints figures; asserts nothing.

    OPENBLAS_NUM_THREADS=1 ROS_DOMAIN_ID=77 .venv/bin/python scripts/bench_micro.py
"""

import dataclasses
import math
import timeit

import numpy as np


def us(fn, number: int) -> float:
    fn()
    return timeit.timeit(fn, number=number) / number * 1e6


def row(what: str, old: float, new: float) -> None:
    print(f"  {what:<44} {old:9.2f} us -> {new:7.2f} us")


def main() -> None:
    import rclpy
    from filterpy.common import Q_continuous_white_noise
    from scipy.linalg import expm

    from mpc_landing.core.flight.estimator import EstimatorConfig, TargetEstimator
    from mpc_landing.core.flight.filters import foh_transition
    from mpc_landing.core.flight.mpc import MPCCommand, Status
    from mpc_landing.core.flight.qp import QPResult
    from mpc_landing.nodes.intra import IntraNode
    from mpc_landing.nodes.throttle import ThrottledLogger

    print("per call, old -> new:")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = IntraNode("bench_micro", context=ctx)
    logger = node.get_logger()
    th = ThrottledLogger(logger)
    logger.warning("first (logged)", throttle_duration_sec=1e6)
    th.warn("first (logged)", 1e6)
    row("a suppressed throttled warning", us(
        lambda: logger.warning("again", throttle_duration_sec=1e6), 2000),
        us(lambda: th.warn("again", 1e6), 20000))
    clock = node.get_clock()
    row("the node clock in seconds", us(lambda: clock.now().nanoseconds * 1e-9, 20000),
        us(node.now_s, 20000))
    node.destroy_node()
    rclpy.shutdown(context=ctx)

    wn, zeta, dt = 2 * math.pi * 10.0, 1 / math.sqrt(2), 0.0101
    aug = np.zeros((4, 4))
    aug[0:2, 0:2] = [[0.0, 1.0], [-wn * wn, -2 * zeta * wn]]
    aug[0:2, 2] = [0.0, wn * wn]
    aug[2, 3] = 1.0
    row("mocap filter transition of a new interval", us(lambda: expm(aug * dt), 2000),
        us(lambda: foh_transition(wn, zeta, dt), 20000))

    est = TargetEstimator(EstimatorConfig(model="ca", process_noise=1.7))

    def q_new():
        est._q_cache = None
        return est._process_noise(0.0203)

    row("estimator Q of a new tick interval", us(lambda: Q_continuous_white_noise(
        3, 0.0203, 1.7, block_size=3, order_by_dim=False), 2000), us(q_new, 20000))

    from filterpy.stats import logpdf

    from mpc_landing.core.flight.estimator import gaussian_log_likelihood

    innov = np.array([[0.004], [-0.002], [0.001]])
    s_innov = np.diag([4e-5, 3e-5, 5e-5]) + 1e-6
    row("imm: a filter's measurement log-likelihood", us(lambda: logpdf(x=innov, cov=s_innov),
                                                          2000),
        us(lambda: gaussian_log_likelihood(innov, s_innov), 20000))

    frozen = dataclasses.make_dataclass(
        "FrozenCommand", [(f.name, f.type, f) for f in dataclasses.fields(MPCCommand)],
        frozen=True)
    u, q, dmap = np.zeros(4), np.array([1.0, 0, 0, 0]), np.zeros(3)
    kw = dict(t=1.0, status=Status.OK, u=u, orientation=q, thrust=0.5, active_constraints=1,
              iterations=2, solve_time_s=1e-5, step_time_s=5e-5, qp_time_s=2e-5,
              disturbance=dmap, detail="")
    row("the command record (frozen -> slotted)", us(lambda: frozen(**kw), 20000),
        us(lambda: MPCCommand(**kw), 20000))

    frozen_qp = dataclasses.make_dataclass(
        "FrozenQPResult", [(n, QPResult.__annotations__[n]) for n in QPResult._fields],
        frozen=True)
    args = (u, True, "exitflag 1", 3, 1e-6)
    row("the QP result (frozen -> named tuple)", us(lambda: frozen_qp(*args), 20000),
        us(lambda: QPResult(*args), 20000))

    z, lb, ub = np.random.default_rng(0).normal(size=100), -np.ones(100), np.ones(100)
    row("clip of the 100 QP variables", us(lambda: np.clip(z, lb, ub), 20000),
        us(lambda: np.minimum(np.maximum(z, lb), ub), 20000))


if __name__ == "__main__":
    main()
