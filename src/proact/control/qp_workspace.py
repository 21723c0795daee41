r"""The whole-body QP's preallocated workspace: the stacked program, in DAQP's layout, written by
the terms.

One `QPWorkspace` per row layout (how many rows each inequality and equality term has). Its
arrays hold :math:`\min \tfrac12 z^\top H z + c^\top z` s.t. :math:`Gz \le h,\ Az = b,\ lb \le z
\le ub` the way DAQP takes it::

    rows  = [G; A]                       (inequality terms' blocks, then the equality terms')
    upper = [ub; h; b]
    lower = [lb; -1e30 (no lower side); b]
    sense = [0 ...; 5 (equality) ...]

and `problem` is a `StackedQP` of views into them, so the qpsolvers path, the checks and
`WholeBodyQP.build` see the same numbers. When a workspace is made, the arrays are zeroed, the
bounds and H written, each term's `init_qp_*` writes its constant entries into its block and
the constant cost terms (``varies = False``) add their linear pieces into the constant part of c;
every tick `write` starts c from that constant part, lets each varying cost term add its linear
piece and each varying constraint write its per-tick entries into its block
(``proact.control.qp_terms``). A term writes the same entries every tick, so nothing from an
earlier tick survives; nothing is allocated. (The constant pieces of c are summed before the
varying ones; where the two share an entry that is another order of addition than term order.
No two of the paper's cost terms share one.)
"""

from __future__ import annotations

from collections.abc import Sequence
from ctypes import c_int
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from proact.control.qp_terms import N_Z, EqualityTerm, InequalityTerm, ObjectiveTerm, QPInputs

__all__ = ["DAQP_EQUALITY", "DAQP_INF", "QPWorkspace", "StackedQP"]

Array = NDArray[np.float64]

#: DAQP's infinity: bounds at or beyond ±1e30 are treated as absent (the value qpsolvers uses).
DAQP_INF = 1e30
#: DAQP's sense flag of an equality row.
DAQP_EQUALITY = 5
#: ``ndarray.max`` without its Python wrapper (the same reduction).
_MAX = np.maximum.reduce


class StackedQP(NamedTuple):
    """:math:`\\min \\tfrac12 z^T H z + c^T z` s.t. :math:`Gz \\le h,\\ Az = b,\\ lb \\le z \\le
    ub`, dense."""

    H: Array
    c: Array
    G: Array
    h: Array
    A: Array
    b: Array
    lb: Array
    ub: Array


class QPWorkspace:
    """The stacked program for one row layout, rewritten in place by the terms each tick.

    Args:
        H: the summed (constant) Hessian; copied, writable (solvers' interfaces want one).
        lb, ub: the intersected (constant) bounds (N_Z,).
        objectives, inequalities, equalities: the terms, in stacking order.
        inequality_rows, equality_rows: each term's number of rows in this layout.
    """

    def __init__(
        self,
        H: Array,
        lb: Array,
        ub: Array,
        objectives: Sequence[ObjectiveTerm],
        inequalities: Sequence[InequalityTerm],
        equalities: Sequence[EqualityTerm],
        inequality_rows: Sequence[int],
        equality_rows: Sequence[int],
    ) -> None:
        self.objectives = tuple(term for term in objectives if term.varies)
        n_ineq, n_eq = int(sum(inequality_rows)), int(sum(equality_rows))
        self.n_ineq, self.n_eq = n_ineq, n_eq
        # [I; G; A]: the identity rows make `max_excess` one product; `rows` = [G; A] is a view
        self._rows_with_identity = np.zeros((N_Z + n_ineq + n_eq, N_Z))
        self._rows_with_identity[:N_Z] = np.eye(N_Z)
        self.rows = self._rows_with_identity[N_Z:]
        self.upper = np.zeros(N_Z + n_ineq + n_eq)
        self.lower = np.zeros(N_Z + n_ineq + n_eq)
        self.upper[:N_Z], self.lower[:N_Z] = ub, lb
        self.lower[N_Z : N_Z + n_ineq] = -DAQP_INF
        self.sense = np.zeros(N_Z + n_ineq + n_eq, dtype=c_int)
        self.sense[N_Z + n_ineq :] = DAQP_EQUALITY
        self.H = np.array(H, dtype=float)
        self.c = np.zeros(N_Z)
        # c is summed in plain floats (`ObjectiveTerm`), from the constant terms' part
        c_constant = [0.0] * N_Z
        for term in objectives:
            if not term.varies:
                term.add_qp_objective(None, c_constant)  # type: ignore[arg-type]  # not read
        self.c_constant = tuple(c_constant)
        self._c_sum = list(c_constant)
        self.y = np.zeros(N_Z + n_ineq + n_eq)  # scratch for the feasibility check: [z; rows z]
        self._rhs_varies = any(term.rhs_varies for term in equalities)
        self.excess = np.zeros(N_Z + n_ineq + n_eq)
        G, h = self.rows[:n_ineq], self.upper[N_Z : N_Z + n_ineq]
        A, b = self.rows[n_ineq:], self.upper[N_Z + n_ineq :]
        self._b, self._b_lower = b, self.lower[N_Z + n_ineq :]
        inequality_blocks = tuple(_blocks(inequalities, inequality_rows, G, h))
        equality_blocks = tuple(_blocks(equalities, equality_rows, A, b))
        for term, G_k, h_k in inequality_blocks:
            term.init_qp_inequalities(G_k, h_k)
        for term, A_k, b_k in equality_blocks:
            term.init_qp_equalities(A_k, b_k)
        # the tick writes only the varying terms (and none of an empty block)
        self.inequality_blocks = tuple(
            blk for blk in inequality_blocks if blk[0].varies and blk[2].shape[0]
        )
        self.equality_blocks = tuple(
            blk for blk in equality_blocks if blk[0].varies and blk[2].shape[0]
        )
        self._b_lower[:] = b
        self.problem = StackedQP(
            H=self.H, c=self.c, G=G, h=h, A=A, b=b, lb=self.lower[:N_Z], ub=self.upper[:N_Z]
        )

    def write(self, inputs: QPInputs) -> None:
        """Write this tick's program: c from the cost terms, the constraints' per-tick entries."""
        c = self._c_sum
        c[:] = self.c_constant
        for term in self.objectives:
            term.add_qp_objective(inputs, c)
        self.c[:] = c
        for inequality, G, h in self.inequality_blocks:
            inequality.write_qp_inequalities(inputs, G, h)
        for equality, A, b in self.equality_blocks:
            equality.write_qp_equalities(inputs, A, b)
        if self._rhs_varies:
            self._b_lower[:] = self._b  # an equality row's lower side is its right-hand side too

    def max_excess(self, z: Array) -> float:
        """max over every row of how far `z` (N_Z,) lies outside it: max(y - upper, lower - y) for
        y = [z; rows z] (an inequality's -1e30 lower side never binds for a z within its bounds).
        NaN in z gives NaN."""
        y, excess = self.y, self.excess
        np.matmul(
            self._rows_with_identity, z, out=y
        )  # [z; rows z] (1·z_i plus zeros is z_i exactly)
        np.subtract(y, self.upper, out=excess)
        np.subtract(self.lower, y, out=y)
        np.maximum(excess, y, out=excess)
        return float(_MAX(excess))

    def snapshot(self) -> StackedQP:
        """The program as fresh arrays (the workspace is rewritten next tick)."""
        return StackedQP(*(a.copy() for a in self.problem))


def _blocks(terms, rows, M: Array, v: Array):
    if len(terms) != len(rows):
        raise ValueError(f"QPWorkspace: {len(terms)} terms but {len(rows)} row counts")
    start = 0
    for term, n in zip(terms, rows, strict=True):
        yield term, M[start : start + n], v[start : start + n]
        start += n
