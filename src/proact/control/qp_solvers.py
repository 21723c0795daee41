"""The whole-body QP's solver backends: DAQP through its own API (the default) or any qpsolvers
backend.

Both take a `proact.control.qp_workspace.QPWorkspace` and return ``(z or None, what went wrong)``;
`WholeBodyQP` turns a None into a status. DAQP reads the workspace's arrays as they are (they are
already in its layout and it leaves them untouched: `tests/test_qp.py`); a qpsolvers backend
gets copies, since the workspace is rewritten every tick and only DAQP is known not to keep or
modify its inputs.
"""

from __future__ import annotations

import warnings
from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray

from proact.control.qp_workspace import QPWorkspace, StackedQP

__all__ = [
    "DAQP_RETRY_SETTINGS",
    "DAQP_SETTINGS",
    "QPSOLVERS_SETTINGS",
    "SPARSE_SOLVERS",
    "DaqpBackend",
    "QpsolversBackend",
]

Array = NDArray[np.float64]

#: DAQP settings. Its default primal tolerance (1e-6) let bounds be violated by up to 8.5e-7 in a
#: stress run of 5000 random problems, too close to `QPParams.feasibility_tolerance`; at 1e-9 the
#: worst was 1.2e-10, at the same speed.
DAQP_SETTINGS: dict[str, Any] = {"primal_tol": 1e-9}
#: DAQP's own default primal tolerance, tried once after a "primal infeasible" exit: on
#: degenerate ticks (many wall rows through u = 0, e.g. parts touching several walls) the tight
#: tolerance can misreport infeasibility; the caller still checks the solution at
#: `QPParams.feasibility_tolerance` (1e-6).
DAQP_RETRY_SETTINGS: dict[str, Any] = {"primal_tol": 1e-6}
#: Solver settings passed through qpsolvers, tight enough that the returned solution passes the
#: feasibility check at `QPParams.feasibility_tolerance` (1e-6). ProxQP gets dense matrices.
QPSOLVERS_SETTINGS: dict[str, dict[str, Any]] = {
    "daqp": DAQP_SETTINGS,
    "proxqp": {"backend": "dense", "eps_abs": 1e-9, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 20000},
}
#: Backends that want sparse (CSC) matrices: H is converted once, G and A every solve.
SPARSE_SOLVERS = ("osqp",)
_DAQP_EXITFLAGS = {
    1: "optimal",
    2: "soft optimal",
    -1: "primal infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "nonconvex problem",
    -6: "initial working set overdetermined",
}


class DaqpBackend:
    """DAQP's ``solve`` on the workspace's own arrays: blower <= [z (simple bounds first); G z; A z]
    <= bupper."""

    name = "daqp"

    def __init__(self) -> None:
        self._settings = DAQP_SETTINGS

    def __call__(self, ws: QPWorkspace) -> tuple[Array | None, str]:
        x, _, exitflag, _ = daqp.solve(
            ws.H, ws.c, ws.rows, ws.upper, ws.lower, ws.sense, **self._settings
        )
        if exitflag == -1:
            x, _, exitflag, _ = daqp.solve(
                ws.H, ws.c, ws.rows, ws.upper, ws.lower, ws.sense, **DAQP_RETRY_SETTINGS
            )
        if exitflag in (1, 2):
            return x, ""
        return None, f"DAQP exit flag {exitflag} ({_DAQP_EXITFLAGS.get(exitflag, 'unknown')})"


class QpsolversBackend:
    """`solver` through ``qpsolvers.solve_problem``, on copies of the workspace's problem."""

    def __init__(self, solver: str) -> None:
        self.name = solver
        self._settings = dict(QPSOLVERS_SETTINGS.get(solver, {}))
        self._H_sparse: Any = None

    def __call__(self, ws: QPWorkspace) -> tuple[Array | None, str]:
        import qpsolvers

        p: StackedQP = ws.snapshot()
        H, G, A = p.H, p.G, p.A
        if self.name in SPARSE_SOLVERS:
            import scipy.sparse as sp

            if self._H_sparse is None:
                self._H_sparse = sp.csc_matrix(H)  # H is the same every tick
            H, G, A = self._H_sparse, sp.csc_matrix(G), sp.csc_matrix(A)
        problem = qpsolvers.Problem(H, p.c, G, p.h, A, p.b, p.lb, p.ub)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a failed solve is reported through the status
            solution = qpsolvers.solve_problem(problem, solver=self.name, **self._settings)
        if solution.found and solution.x is not None:
            return np.asarray(solution.x, dtype=float), ""
        return None, "no solution found"
