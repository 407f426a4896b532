"""The delay prediction on jittered wall-clock stamps: microseconds per `_predict_delay`
(a 50 Hz controller with +-4 ms jitter, measurements 2-30 ms old, the default settings)
and per `WindowPredictor.predict` of a 9-segment window. Prints figures; asserts nothing.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/bench_window.py
"""

import timeit

import numpy as np

from mpc_landing.core.flight.mpc import PositionMPC, load_settings

N = 3000


def main() -> None:
    c = PositionMPC(load_settings("default"))
    rng = np.random.default_rng(3)
    t = 1.0
    for _ in range(40):
        t += 0.02 + rng.uniform(-0.004, 0.004)
        c._history.append((t, rng.normal(size=c.nu)))
    x, d = rng.normal(size=c.nx), rng.normal(size=c.nd)

    def call():
        now = t + rng.uniform(0.0, 0.004)
        return c._predict_delay(now, now - rng.uniform(0.002, 0.03), x, d)

    call()
    print(f"_predict_delay, jittered window: {timeit.timeit(call, number=N) / N * 1e6:.1f} us")
    durations = [0.013, 0.02, 0.021, 0.019, 0.02, 0.0195, 0.0203, 0.02, 0.011]
    inputs = [rng.normal(size=c.nu) for _ in durations]
    w = getattr(c, "_window", None)            # absent before the sixth session
    if w is not None:
        us = timeit.timeit(lambda: w.predict(x, d, durations, inputs), number=N) / N * 1e6
        print(f"WindowPredictor.predict, 9 segments: {us:.1f} us")


if __name__ == "__main__":
    main()
