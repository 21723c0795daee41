"""The quadratic program of one update of the MPC baseline (`proact.planning.mpc`, whose module
docstring gives the model, the cost and the constraints): its parameters (`MPCParams`), the
structure built once per parameter set (the constraint matrix, the constant part of the Hessian
and its sparsity pattern: `MPCProblem`) and, per update, the cost and the bounds linearised
around the warm-start trajectory (`MPCProblem.linearised`). Solving it is `proact.planning.mpc`'s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from proact.errors import InputError
from proact.geometry.polyline import Polyline
from proact.rates import SOURCE_RATE_HZ

__all__ = ["MPCParams", "MPCProblem"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MPCParams:
    """Parameters of the MPC baseline. Units in brackets; defaults chosen from the physics of a
    carried object and checked on the training layouts only (docs/planning.md), never on the
    test split.

    Limits of a carried object (two persons walking with a load):

    - ``v_max`` [m/s] 0.8: planar speed of the object centre, a brisk walk with a load (the
      simulated dyads and the paper's recordings move at 0.5-0.8 m/s);
    - ``omega_max`` [rad/s] 1.0: yaw rate; a 1.2 m stretcher turning at 1 rad/s moves its ends
      sideways at 0.6 m/s, as fast as the persons walk;
    - ``a_max`` [m/s²] 0.8: planar acceleration (walking starts reach ~1 m/s² unloaded);
    - ``alpha_max`` [rad/s²] 1.5: yaw acceleration;
    - ``a_stop`` [m/s²] 0.5: deceleration planned for the stop at the goal, below ``a_max`` so
      the stop stays feasible under the discrete limits.

    Cost weights (see the module docstring): ``w_lateral`` [1/m²], ``w_heading`` [1/rad²],
    ``w_accel`` [s⁴/m²], ``w_alpha`` [s⁴/rad²], ``w_progress`` [1/m], ``w_goal`` [1/m²],
    ``w_reg`` [s²/m²]. Scale: a 0.1 m lateral offset costs as much per step as a 0.3 rad
    heading error; progress is worth more than smooth but slow driving, so the plan drives at
    the limits wherever the path and the goal allow -- the goal-directed planner of the paper.

    Solver: ``sqp_iterations`` linearise-and-solve rounds per update; closest points of the
    warm start are searched from ``search_back`` [m] behind the current progress to ``v_max K
    Δt + search_margin`` [m] ahead (a winding path cannot make the plan jump lanes); the goal
    is projected on the last ``goal_search`` [m] of the path; ``heading_symmetry`` [rad]: the
    object may be carried either way round (ends exchangeable), so its heading offset to the
    path tangent is a multiple of it, fixed at reset. OSQP: ``eps_abs``, ``eps_rel``,
    ``max_iter``, ``time_limit_s`` per QP, ``polish`` (refine the active set: exact limits).
    """

    horizon: int = 20
    rate_hz: float = SOURCE_RATE_HZ
    v_max: float = 0.8
    omega_max: float = 1.0
    a_max: float = 0.8
    alpha_max: float = 1.5
    a_stop: float = 0.5
    polygon_sides: int = 16
    w_lateral: float = 100.0
    w_heading: float = 10.0
    w_accel: float = 0.02
    w_alpha: float = 0.01
    w_progress: float = 10.0
    w_goal: float = 100.0
    w_reg: float = 1e-4
    sqp_iterations: int = 2
    search_back: float = 0.3
    search_margin: float = 0.5
    goal_search: float = 3.0
    heading_symmetry: float = math.pi
    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    time_limit_s: float = 0.02
    polish: bool = False

    def __post_init__(self) -> None:
        for name in ("horizon", "polygon_sides", "sqp_iterations", "max_iter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"MPCParams.{name}: must be a positive integer, got {v!r}")
        if self.polygon_sides < 4 or self.polygon_sides % 2:
            raise InputError(
                f"MPCParams.polygon_sides: must be an even number >= 4, got {self.polygon_sides!r}"
            )
        positive = (
            "rate_hz",
            "v_max",
            "omega_max",
            "a_max",
            "alpha_max",
            "a_stop",
            "eps_abs",
            "eps_rel",
            "time_limit_s",
            "heading_symmetry",
        )
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"MPCParams.{name}: must be a positive number, got {v!r}")
        for f in fields(self):
            if f.name.startswith("w_") or f.name.startswith("search_") or f.name == "goal_search":
                v = getattr(self, f.name)
                if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                    raise InputError(
                        f"MPCParams.{f.name}: must be a non-negative number, got {v!r}"
                    )
        if self.w_reg <= 0:
            raise InputError(
                "MPCParams.w_reg: must be positive (keeps the QP strictly convex), "
                f"got {self.w_reg!r}"
            )

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class MPCProblem:
    """The QP of one MPC update for `params`: structure built once (`A`, `P_const` and the
    pattern `P_rows`, `P_cols`, `P_indptr` of the upper triangle of P), cost and bounds per
    update (`linearised`)."""

    def __init__(self, params: MPCParams) -> None:
        self.params = p = params
        self.horizon = int(p.horizon)
        K, dt = self.horizon, p.dt
        self.L = np.tril(np.full((K, K), dt))  # positions after step k: p_{k+1} = p_0 + (L u)_k
        angles = np.pi * np.arange(p.polygon_sides // 2) / (p.polygon_sides // 2)
        # half the polygon: two-sided rows
        self.normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self.cos = math.cos(math.pi / p.polygon_sides)  # face distance / vertex radius
        self.A = self._constraint_matrix()
        self.P_const = self._constant_hessian()
        self.P_rows, self.P_cols, self.P_indptr = self._hessian_pattern()

    # ------------------------------------------------------------------ structure (built once)
    # Variables w = [X; U]: X_k = (x, y, ψ) after step k (p_{k+1}, ψ_{k+1}) and U_k = (ẋ, ẏ, ψ̇) of
    # step k, k = 0..K-1, each block k at 3k. The sparse (non-condensed) form keeps OSQP's
    # problem well conditioned: dynamics are equality rows, costs on X are 2x2 blocks.

    def _constraint_matrix(self) -> sp.csc_matrix:
        """Rows: dynamics (3K, equalities), speed faces (K·N/2), acceleration faces (K·N/2), yaw
        rate (K), yaw acceleration (K)."""
        K, m, dt = self.horizon, self.normals.shape[0], self.params.dt
        U0 = 3 * K
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def put(r: int, c: int, v: float) -> None:
            rows.append(r)
            cols.append(c)
            vals.append(v)

        r = 0
        for k in range(K):  # X_k − X_{k−1} − Δt U_k = 0  (X_{−1} = current pose: in the bounds)
            for c in range(3):
                put(r, 3 * k + c, 1.0)
                if k > 0:
                    put(r, 3 * (k - 1) + c, -1.0)
                put(r, U0 + 3 * k + c, -dt)
                r += 1
        for k in range(K):  # n_i · v_k
            for i in range(m):
                put(r, U0 + 3 * k, self.normals[i, 0])
                put(r, U0 + 3 * k + 1, self.normals[i, 1])
                r += 1
        for k in range(K):  # n_i · (v_k − v_{k−1})
            for i in range(m):
                put(r, U0 + 3 * k, self.normals[i, 0])
                put(r, U0 + 3 * k + 1, self.normals[i, 1])
                if k > 0:
                    put(r, U0 + 3 * k - 3, -self.normals[i, 0])
                    put(r, U0 + 3 * k - 2, -self.normals[i, 1])
                r += 1
        for k in range(K):  # ω_k
            put(r, U0 + 3 * k + 2, 1.0)
            r += 1
        for k in range(K):  # ω_k − ω_{k−1}
            put(r, U0 + 3 * k + 2, 1.0)
            if k > 0:
                put(r, U0 + 3 * k - 1, -1.0)
            r += 1
        return sp.csc_matrix((vals, (rows, cols)), shape=(r, 6 * K))

    def _constant_hessian(self) -> Array:
        """OSQP's P (cost ½ wᵀPw + qᵀw) of the terms that do not depend on the linearisation:
        smoothness and the ridge on U, heading on ψ."""
        p, K, dt = self.params, self.horizon, self.params.dt
        D = (np.eye(K) - np.eye(K, k=-1)) / dt  # (u_k − u_{k−1}) / Δt, u_{−1} in q
        DtD = D.T @ D
        P = np.zeros((6 * K, 6 * K))
        U = slice(3 * K, 6 * K)
        PU = P[U, U]
        for c, w in ((0, p.w_accel), (1, p.w_accel), (2, p.w_alpha)):
            PU[c::3, c::3] += 2.0 * w * DtD
        PU += 2.0 * p.w_reg * np.eye(3 * K)
        P[2 : 3 * K : 3, 2 : 3 * K : 3] += 2.0 * p.w_heading * np.eye(K)
        return P

    def _hessian_pattern(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """Upper-triangular CSC pattern of P (fixed, so OSQP's P is updated in place): the
        constant terms plus a 2x2 (x, y) block per step."""
        K = self.horizon
        mask = self.P_const != 0.0
        for k in range(K):
            mask[3 * k : 3 * k + 2, 3 * k : 3 * k + 2] = True
        mask = np.triu(mask)
        rows, cols, indptr = [], [], [0]
        for j in range(6 * K):
            i = np.flatnonzero(mask[:, j])
            rows.extend(i.tolist())
            cols.extend([j] * i.size)
            indptr.append(len(rows))
        return np.array(rows), np.array(cols), np.array(indptr)

    def hessian_csc(self, P: Array) -> sp.csc_matrix:
        return sp.csc_matrix(
            (P[self.P_rows, self.P_cols], self.P_rows, self.P_indptr), shape=P.shape
        )

    # ------------------------------------------------------------------ one update

    def linearised(
        self,
        path: Polyline,
        heading_offset: float,
        p0: Array,
        psi0: float,
        u_meas: Array,
        u_lin: Array,
        s0: float,
        s_goal: float,
        g: Array,
    ) -> tuple[Array, Array, Array, Array, Array]:
        """The QP linearised around the rollout of ``u_lin`` from the current pose (`p0`,
        `psi0`): ``(P, q, lo, hi, x_ws)``, cost ½ wᵀPw + qᵀw, bounds ``lo <= A w <= hi``, and the
        warm start ``x_ws`` (the rollout and ``u_lin``)."""
        p, K, dt, L = self.params, self.horizon, self.params.dt, self.L
        # Warm-start rollout and its closest path points.
        pos = p0 + L @ u_lin[:, :2]  # (K, 2): p_1..p_K
        psi_ws = psi0 + L @ u_lin[:, 2]
        window = (s0 - p.search_back, s0 + p.v_max * K * dt + p.search_margin)
        c, _, s_ws = path.closest_points(pos, s_range=window)
        tangent = np.asarray(path.heading_at(s_ws), dtype=float)
        tx, ty = np.cos(tangent), np.sin(tangent)
        nx, ny = -ty, tx
        theta = tangent + heading_offset
        theta += 2.0 * np.pi * np.round((psi_ws - theta) / (2.0 * np.pi))  # unwrap by the rollout
        before_goal = s_ws < s_goal - 1e-6

        # Cost ½ wᵀPw + qᵀw on w = [X; U].
        P = self.P_const.copy()
        q = np.zeros(6 * K)
        ix, iy, ipsi = np.arange(K) * 3, np.arange(K) * 3 + 1, np.arange(K) * 3 + 2
        w = 2.0 * p.w_lateral  # w_lat (n·p − n·c)²
        P[ix, ix] += w * nx * nx
        P[iy, iy] += w * ny * ny
        P[ix, iy] += w * nx * ny
        nc = nx * c[:, 0] + ny * c[:, 1]
        q[ix] -= w * nc * nx
        q[iy] -= w * nc * ny
        q[ipsi] -= 2.0 * p.w_heading * theta
        q[ix] -= p.w_progress * tx * before_goal
        q[iy] -= p.w_progress * ty * before_goal
        at_goal = (~before_goal).astype(float)
        P[ix, ix] += 2.0 * p.w_goal * at_goal
        P[iy, iy] += 2.0 * p.w_goal * at_goal
        q[ix] -= 2.0 * p.w_goal * at_goal * g[0]
        q[iy] -= 2.0 * p.w_goal * at_goal * g[1]
        # Smoothness against the measured velocity at step 0: ‖(u_0 − u_meas)/Δt‖².
        u0 = 3 * K
        q[u0] -= 2.0 * p.w_accel * u_meas[0] / dt**2
        q[u0 + 1] -= 2.0 * p.w_accel * u_meas[1] / dt**2
        q[u0 + 2] -= 2.0 * p.w_alpha * u_meas[2] / dt**2

        # Bounds.
        m = self.normals.shape[0]
        k1 = np.arange(1, K + 1)
        speed_meas = float(np.hypot(u_meas[0], u_meas[1]))
        remaining = np.maximum(s_goal - s_ws, 0.0)  # path length left at the end of each step
        v_bound = np.minimum(p.v_max, np.sqrt(2.0 * p.a_stop * remaining)) * self.cos
        v_bound = np.maximum(v_bound, speed_meas - k1 * p.a_max * dt * self.cos) + 1e-9
        a_bound = p.a_max * dt * self.cos
        w_bound = np.maximum(p.omega_max, abs(u_meas[2]) - k1 * p.alpha_max * dt) + 1e-9
        alpha_bound = p.alpha_max * dt
        dyn = np.zeros(3 * K)
        dyn[:3] = (p0[0], p0[1], psi0)
        acc_centre = np.zeros(K * m)
        acc_centre[:m] = self.normals @ u_meas[:2]
        dw_centre = np.zeros(K)
        dw_centre[0] = u_meas[2]
        lo = np.concatenate(
            [dyn, -np.repeat(v_bound, m), acc_centre - a_bound, -w_bound, dw_centre - alpha_bound]
        )
        hi = np.concatenate(
            [dyn, np.repeat(v_bound, m), acc_centre + a_bound, w_bound, dw_centre + alpha_bound]
        )
        x_ws = np.concatenate([np.column_stack([pos, psi_ws]).reshape(-1), u_lin.reshape(-1)])
        return P, q, lo, hi, x_ws
