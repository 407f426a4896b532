"""QP backends for the MPC step: proxsuite (dense ProxQP) and daqp (dual active set).

Both solve ``min 1/2 z'Hz + g'z  s.t.  lb <= z <= ub,  cl <= C z <= cu`` with a constant
Hessian, constant box and constant ``C``; only ``g`` and (with move limits) ``cl``/``cu``
change per step, which is what lets each backend keep its factorisation and warm start.

proxsuite is warm-started *explicitly* (``InitialGuess.WARM_START`` with the shifted
previous primal/dual): measured on this QP, ``WARM_START_WITH_PREVIOUS_RESULT`` after
``update()`` sometimes returned a wrong active set while reporting success; the explicit
warm start with the duality-gap check did not (see README, "MPC").
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np


class QPResult(NamedTuple):
    """Outcome of one solve: ``z`` primal solution, ``success``, solver ``status`` text,
    ``iterations``, ``solve_time_s`` [s] (wall time of the solver call alone). A named
    tuple: built once per control step, 0.25 instead of 0.7 us (``scripts/bench_micro.py``)."""

    z: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float


class ProxsuiteBackend:
    """Dense ProxQP with native box constraints, ``update(g=...)`` per step.

    Warm start: the shifted previous solution passed explicitly (``InitialGuess.WARM_START``,
    primal only) with the duality-gap check on and eps_abs = 1e-9. Replaying the 1500 QPs of
    a closed loop (``scripts/qp_warmstart_check.py``): every solution within 1.2e-8 of daqp's;
    without the duality-gap check ProxQP stops early on a wrong active set while reporting
    success (1 step off by 6e-3 at eps 1e-5, 215 steps off by up to 1.7e-2 at eps 1e-3).
    proxsuite 0.8 cannot take box duals in ``solve`` (an empty dual vector crashes the
    process) and ``WARM_START_WITH_PREVIOUS_RESULT`` crashes with box constraints, so only
    the primal is warm-started, explicitly.
    """

    name = "proxsuite"
    warm_start = True       #: takes the caller's shifted previous solution

    def __init__(self, h, lb, ub, c=None, cl=None, cu=None, eps_abs: float = 1e-9,
                 max_iter: int = 1000):
        import proxsuite

        self._px = proxsuite.proxqp
        n = h.shape[0]
        n_in = 0 if c is None else c.shape[0]
        self.qp = self._px.dense.QP(n, 0, n_in, True)
        s = self.qp.settings
        s.eps_abs = eps_abs
        s.eps_rel = 0.0
        s.max_iter = max_iter
        s.check_duality_gap = True
        s.eps_duality_gap_abs = 10.0 * eps_abs
        s.eps_duality_gap_rel = 0.0
        s.verbose = False
        self.qp.init(H=h, g=np.zeros(n), A=None, b=None, C=c, l=cl, u=cu,
                     l_box=np.asarray(lb, dtype=float), u_box=np.asarray(ub, dtype=float))
        s.initial_guess = self._px.InitialGuess.WARM_START
        self._solved = self._px.QPSolverOutput.PROXQP_SOLVED

    def solve(self, g, z_warm, shift: int, cl=None, cu=None) -> QPResult:
        """Solve for linear term ``g`` (and move-limit rows ``cl``/``cu``), warm-started
        from ``z_warm`` (the caller's shifted previous solution; ``shift`` unused)."""
        if cl is not None:
            self.qp.update(g=g, l=cl, u=cu)
        else:
            self.qp.update(g=g)
        t0 = time.perf_counter()
        self.qp.solve(z_warm, None, None)
        dt = time.perf_counter() - t0
        res = self.qp.results
        status = res.info.status
        return QPResult(res.x.copy(), status == self._solved, status.name, int(res.info.iter), dt)


class DaqpBackend:
    """daqp ``Model``: workspace allocated once, active set carried to the next solve."""

    name = "daqp"
    warm_start = False      #: carries its active set itself; ``z_warm`` is not needed

    def __init__(self, h, lb, ub, c=None, cl=None, cu=None):
        import daqp

        n = h.shape[0]
        self._c = np.zeros((0, n)) if c is None else np.ascontiguousarray(c, dtype=float)
        self._lb = np.asarray(lb, dtype=float)
        self._ub = np.asarray(ub, dtype=float)
        bu = self._ub if c is None else np.concatenate([self._ub, cu])
        bl = self._lb if c is None else np.concatenate([self._lb, cl])
        self.model = daqp.Model()
        flag, _ = self.model.setup(np.ascontiguousarray(h), np.zeros(n), self._c, bu, bl)
        if flag < 0:
            raise RuntimeError(f"daqp setup failed with exit flag {flag}")

    def solve(self, g, z_warm, shift: int, cl=None, cu=None) -> QPResult:
        """Solve for linear term ``g`` (``z_warm``/``shift`` unused: daqp keeps its active set)."""
        if cl is not None:
            self.model.update(f=g, bupper=np.concatenate([self._ub, cu]),
                              blower=np.concatenate([self._lb, cl]))
        else:
            self.model.update(f=g)
        t0 = time.perf_counter()
        x, _fval, flag, info = self.model.solve()
        dt = time.perf_counter() - t0
        ok = flag >= 1
        return QPResult(np.array(x), ok, f"exitflag {flag}", int(info.get("iterations", 0)), dt)


BACKENDS = {"proxsuite": ProxsuiteBackend, "daqp": DaqpBackend}
