r"""The MPC baseline of §V-A: goal-directed receding-horizon planning of object twists.

"Optimizes object twists over a receding horizon using a cost combining path tracking,
smoothness, and goal progress, representing conventional goal-directed motion planning": it has
no model of the partner, only the layout's reference path, the goal and limits of a carried
object. The same planner is the MPC controller's twist source in the pilot study.

**Model.** The object as a planar body :math:`(x, y, \psi)` in ``world`` (roll, pitch and height
constant), driven over :math:`K` steps of :math:`\Delta t = 1/20` s by its planar velocity
:math:`u_k = (\dot x_k, \dot y_k, \dot\psi_k)` in ``world``, held over step :math:`k`:

.. math::
    p_{k+1} = p_k + \Delta t\,(\dot x_k, \dot y_k), \qquad
    \psi_{k+1} = \psi_k + \Delta t\,\dot\psi_k .

World-frame velocities keep the dynamics linear and the limits exact: a speed or an acceleration
has the same norm in the body frame. The output are the body twists between consecutive planned
poses, :math:`\xi_k = \log_6(T_k^{-1} T_{k+1})/\Delta t` (the training-data definition), with
:math:`v_z = \omega_x = \omega_y = 0`.

**Cost** (linearised around the warm-start trajectory :math:`\bar p_k`, whose closest reference
path points :math:`c_k` have arc length :math:`\bar s_k`, unit tangent :math:`t_k`, normal
:math:`n_k` and heading :math:`\theta_k`):

.. math::
    J = \sum_{k=1}^{K} \Big[ w_{lat}\,(n_k^\top (p_k - c_k))^2
        + w_{head}\,(\psi_k - \theta_k - \psi_{off})^2
        - w_{prog}\,[\bar s_k < s_g]\; t_k^\top (p_k - c_k)
        + w_{goal}\,[\bar s_k \ge s_g]\; \lVert p_k - g \rVert^2 \Big]
      + \sum_{k=0}^{K-1} \Big[ w_{acc} \Big\lVert \frac{v_k - v_{k-1}}{\Delta t} \Big\rVert^2
        + w_{\alpha} \Big(\frac{\omega_k - \omega_{k-1}}{\Delta t}\Big)^2 \Big]
      + w_{reg} \lVert u \rVert^2

path tracking (lateral distance and heading alignment with the path tangent; :math:`\psi_{off}
\in \{0, \pi\}`, the carrying direction found at reset), goal progress (arc length gained along
the path, summed over the horizon: reaching further sooner is better; after the goal's arc
length :math:`s_g` a pull to the goal point :math:`g`) and smoothness (accelerations; step 0
against the measured current velocity :math:`v_{-1}`).

**Constraints** (limits of a carried object, :class:`MPCParams`): planar speed
:math:`\lVert v_k \rVert \le \min(v_{max}, \sqrt{2 a_{stop} d_{k+1}})` with :math:`d_{k+1} =
s_g - \bar s_{k+1}` the remaining path length (the object can still stop at the goal with
deceleration :math:`a_{stop}`), planar acceleration :math:`\lVert v_k - v_{k-1}\rVert \le a_{max}
\Delta t`, :math:`|\omega_k| \le \omega_{max}`, :math:`|\omega_k - \omega_{k-1}| \le \alpha_{max}
\Delta t`. Norm bounds are inscribed regular polygons (``polygon_sides``), so the true norm never
exceeds a limit. Where the measured motion already exceeds a limit, the bound of step k is
relaxed to what full deceleration reaches by then, so the program stays feasible.

**Solver.** The condensed QP in the :math:`3K` velocities is solved by OSQP, set up once (the
constraint matrix is constant; cost and bounds are updated in place), warm-started from the
previous plan shifted by the elapsed steps, in ``sqp_iterations`` linearise-and-solve rounds
(sequential QP, real-time-iteration style). A failed solve returns the previous plan shifted (or
zero twists), flagged in :attr:`MPC.last_info`; it never raises.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from proact.errors import InputError
from proact.geometry.lie import (
    body_twists_from_poses,
    planar_pose_matrix,
    wrap_angle,
    yaw_from_matrix,
)
from proact.geometry.polyline import Polyline
from proact.planning.sources import SOURCE_RATE_HZ, SourceInput, TwistSource

__all__ = ["MPC", "MPCInfo", "MPCParams"]

Array = NDArray[np.float64]

_OK_STATUS = ("solved", "solved inaccurate")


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


@dataclass(frozen=True)
class MPCInfo:
    """What the last update did. ``ok`` False: ``fallback`` twists (previous plan shifted, or
    zero) were returned; ``status`` says why. Times in s."""

    ok: bool
    status: str
    fallback: bool
    sqp_iterations: int
    qp_iterations: int
    qp_time_s: float
    total_time_s: float


class MPC(TwistSource):
    """Goal-directed MPC twist source (module docstring). ``predict(obs) -> (K, 6)``."""

    name = "mpc"

    def __init__(self, params: MPCParams | None = None) -> None:
        self.params = params or MPCParams()
        p = self.params
        self.horizon = int(p.horizon)
        K, dt = self.horizon, p.dt
        self._L = np.tril(np.full((K, K), dt))  # positions after step k: p_{k+1} = p_0 + (L u)_k
        angles = np.pi * np.arange(p.polygon_sides // 2) / (p.polygon_sides // 2)
        self._normals = np.stack(
            [np.cos(angles), np.sin(angles)], axis=1
        )  # half the polygon: two-sided rows
        self._cos = math.cos(math.pi / p.polygon_sides)  # face distance / vertex radius
        self._A = self._constraint_matrix()
        self._P_const = self._constant_hessian()
        self._P_rows, self._P_cols, self._P_indptr = self._hessian_pattern()
        self._solver: osqp.OSQP | None = None  # set up at the first solve after `reset`
        self._path_src: Array | None = None
        self._path: Polyline | None = None
        self.last_info: MPCInfo | None = None
        self.reset()

    # ------------------------------------------------------------------ structure (built once)
    # Variables w = [X; U]: X_k = (x, y, ψ) after step k (p_{k+1}, ψ_{k+1}) and U_k = (ẋ, ẏ, ψ̇) of
    # step k, k = 0..K-1, each block k at 3k. The sparse (non-condensed) form keeps OSQP's
    # problem well conditioned: dynamics are equality rows, costs on X are 2x2 blocks.

    def _constraint_matrix(self) -> sp.csc_matrix:
        """Rows: dynamics (3K, equalities), speed faces (K·N/2), acceleration faces (K·N/2), yaw
        rate (K), yaw acceleration (K)."""
        K, m, dt = self.horizon, self._normals.shape[0], self.params.dt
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
                put(r, U0 + 3 * k, self._normals[i, 0])
                put(r, U0 + 3 * k + 1, self._normals[i, 1])
                r += 1
        for k in range(K):  # n_i · (v_k − v_{k−1})
            for i in range(m):
                put(r, U0 + 3 * k, self._normals[i, 0])
                put(r, U0 + 3 * k + 1, self._normals[i, 1])
                if k > 0:
                    put(r, U0 + 3 * k - 3, -self._normals[i, 0])
                    put(r, U0 + 3 * k - 2, -self._normals[i, 1])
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
        mask = self._P_const != 0.0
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

    def _hessian_csc(self, P: Array) -> sp.csc_matrix:
        return sp.csc_matrix(
            (P[self._P_rows, self._P_cols], self._P_rows, self._P_indptr), shape=P.shape
        )

    # ------------------------------------------------------------------ state between updates

    def reset(self) -> None:
        """Forget the previous plan, the progress along the path, the heading offset and the
        solver's state (its duals and adapted ρ would otherwise carry one trial into the next)."""
        self._solver = None
        self._u_prev_plan: Array | None = None  # (K, 3) world velocities of the last plan
        self._t_prev: float | None = None
        self._s_prev: float | None = None
        self._heading_offset: float | None = None

    def _set_path(self, obs: SourceInput) -> None:
        if self._path_src is obs.reference_path or (
            self._path_src is not None
            and self._path_src.shape == obs.reference_path.shape
            and np.array_equal(self._path_src, obs.reference_path)
        ):
            self._path_src = obs.reference_path
            return
        self._path_src = obs.reference_path
        self._path = Polyline(obs.reference_path)
        if self._path.length <= 0.0:
            raise ValueError("SourceInput.reference_path: all points coincide")
        self.reset()

    def _goal_s(self, obs: SourceInput) -> tuple[float, Array]:
        """Arc length s_g of the goal projected on the last ``goal_search`` m of the path, and g."""
        path = self._path
        assert path is not None
        if obs.goal is None:
            return path.length, path.points[-1].copy()
        lo = max(0.0, path.length - self.params.goal_search)
        g, _, s = path.closest_points(obs.goal.position[None], s_range=(lo, path.length))
        return float(s[0]), g[0]

    # ------------------------------------------------------------------ one update

    def predict(self, obs: SourceInput) -> Array:
        """Plan K steps from the current pose of ``obs``; body twists (K, 6). Never raises on a
        solver failure (see :attr:`last_info`); bad input raises ValueError."""
        t0 = time.perf_counter()
        p, K = self.params, self.horizon
        if abs(obs.rate_hz - p.rate_hz) > 1e-9:
            raise InputError(
                f"MPC: planned at {p.rate_hz:g} Hz, the input is sampled at {obs.rate_hz:g} Hz"
            )
        self._set_path(obs)
        path = self._path
        assert path is not None

        T_cur = obs.T_world_obj
        p0 = T_cur[:2, 3].copy()
        psi0 = float(yaw_from_matrix(T_cur))
        u_meas = self._measured_velocity(obs, psi0)
        s_goal, g = self._goal_s(obs)

        steps = 0 if self._t_prev is None else round((obs.t - self._t_prev) * p.rate_hz)
        s0 = self._progress(p0, steps)
        if self._heading_offset is None:
            d = psi0 - float(path.heading_at(s0))
            self._heading_offset = p.heading_symmetry * round(wrap_angle(d) / p.heading_symmetry)
        shifted = self._shifted_plan(steps)
        u_ws = (
            shifted
            if shifted is not None
            else np.repeat(self._clip_to_limits(u_meas)[None], K, axis=0)
        )

        qp_iters, qp_time, status, solved = 0, 0.0, "not run", None
        u_lin = u_ws
        for _ in range(p.sqp_iterations):
            sol, st, iters, secs = self._solve_qp(p0, psi0, u_meas, u_lin, s0, s_goal, g)
            qp_iters += iters
            qp_time += secs
            status = st
            if sol is None:
                break
            solved = u_lin = sol
        ok = solved is not None
        if solved is not None:
            u_plan = solved
        else:  # previous plan shifted, or stand still
            u_plan = shifted if shifted is not None else np.zeros((K, 3))
        self._u_prev_plan = u_plan
        self._t_prev = float(obs.t)
        twists = self._body_twists(p0, psi0, u_plan)
        self.last_info = MPCInfo(
            ok=ok,
            status=status,
            fallback=not ok,
            sqp_iterations=p.sqp_iterations,
            qp_iterations=qp_iters,
            qp_time_s=qp_time,
            total_time_s=time.perf_counter() - t0,
        )
        return twists

    def _measured_velocity(self, obs: SourceInput, psi0: float) -> Array:
        """The current body twist's planar part as world velocity (ẋ, ẏ, ψ̇)."""
        xi = obs.twist_obj_body
        c, s = math.cos(psi0), math.sin(psi0)
        return np.array([c * xi[0] - s * xi[1], s * xi[0] + c * xi[1], xi[5]])

    def _clip_to_limits(self, u: Array) -> Array:
        p = self.params
        v = u[:2] * min(1.0, p.v_max * self._cos / max(float(np.hypot(u[0], u[1])), 1e-12))
        return np.array([v[0], v[1], float(np.clip(u[2], -p.omega_max, p.omega_max))])

    def _progress(self, p0: Array, steps: int) -> float:
        """Arc length of the current position: near the last one when tracking, global at reset."""
        path = self._path
        assert path is not None
        if self._s_prev is None or steps <= 0 or steps > self.horizon:
            _, _, s = path.closest_points(p0[None])
        else:
            ahead = self.params.v_max * steps * self.params.dt * 2.0 + self.params.search_margin
            _, _, s = path.closest_points(
                p0[None],
                s_range=(self._s_prev - self.params.search_back - 0.5, self._s_prev + ahead),
            )
        self._s_prev = float(s[0])
        return self._s_prev

    def _shifted_plan(self, steps: int) -> Array | None:
        """The previous plan advanced by ``steps`` (last velocity repeated), or None."""
        if self._u_prev_plan is None or steps < 0 or steps >= self.horizon:
            return None
        if steps == 0:
            return self._u_prev_plan.copy()
        u = self._u_prev_plan
        return np.vstack([u[steps:], np.repeat(u[-1:], steps, axis=0)])

    def _solve_qp(
        self,
        p0: Array,
        psi0: float,
        u_meas: Array,
        u_lin: Array,
        s0: float,
        s_goal: float,
        g: Array,
    ) -> tuple[Array | None, str, int, float]:
        """Linearise around the rollout of ``u_lin`` and solve once: (u (K, 3) or None, status,
        OSQP iterations, solve time)."""
        p, K, dt, L = self.params, self.horizon, self.params.dt, self._L
        path = self._path
        assert path is not None
        # Warm-start rollout and its closest path points.
        pos = p0 + L @ u_lin[:, :2]  # (K, 2): p_1..p_K
        psi_ws = psi0 + L @ u_lin[:, 2]
        window = (s0 - p.search_back, s0 + p.v_max * K * dt + p.search_margin)
        c, _, s_ws = path.closest_points(pos, s_range=window)
        tangent = np.asarray(path.heading_at(s_ws), dtype=float)
        tx, ty = np.cos(tangent), np.sin(tangent)
        nx, ny = -ty, tx
        theta = tangent + float(self._heading_offset or 0.0)
        theta += (
            2.0 * np.pi * np.round((psi_ws - theta) / (2.0 * np.pi))
        )  # unwrap next to the rollout
        before_goal = s_ws < s_goal - 1e-6

        # Cost ½ wᵀPw + qᵀw on w = [X; U].
        P = self._P_const.copy()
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
        m = self._normals.shape[0]
        k1 = np.arange(1, K + 1)
        speed_meas = float(np.hypot(u_meas[0], u_meas[1]))
        remaining = np.maximum(s_goal - s_ws, 0.0)  # path length left at the end of each step
        v_bound = np.minimum(p.v_max, np.sqrt(2.0 * p.a_stop * remaining)) * self._cos
        v_bound = np.maximum(v_bound, speed_meas - k1 * p.a_max * dt * self._cos) + 1e-9
        a_bound = p.a_max * dt * self._cos
        w_bound = np.maximum(p.omega_max, abs(u_meas[2]) - k1 * p.alpha_max * dt) + 1e-9
        alpha_bound = p.alpha_max * dt
        dyn = np.zeros(3 * K)
        dyn[:3] = (p0[0], p0[1], psi0)
        acc_centre = np.zeros(K * m)
        acc_centre[:m] = self._normals @ u_meas[:2]
        dw_centre = np.zeros(K)
        dw_centre[0] = u_meas[2]
        lo = np.concatenate(
            [dyn, -np.repeat(v_bound, m), acc_centre - a_bound, -w_bound, dw_centre - alpha_bound]
        )
        hi = np.concatenate(
            [dyn, np.repeat(v_bound, m), acc_centre + a_bound, w_bound, dw_centre + alpha_bound]
        )
        x_ws = np.concatenate([np.column_stack([pos, psi_ws]).reshape(-1), u_lin.reshape(-1)])

        t_start = time.perf_counter()
        try:
            if self._solver is None:
                self._solver = osqp.OSQP()
                self._solver.setup(
                    self._hessian_csc(P),
                    q,
                    self._A,
                    lo,
                    hi,
                    verbose=False,
                    warm_starting=True,
                    polishing=p.polish,
                    eps_abs=p.eps_abs,
                    eps_rel=p.eps_rel,
                    max_iter=p.max_iter,
                    time_limit=p.time_limit_s,
                )
            else:
                self._solver.update(q=q, l=lo, u=hi, Px=P[self._P_rows, self._P_cols])
            self._solver.warm_start(x=x_ws)
            res = self._solver.solve(raise_error=False)
        except Exception as exc:  # the solver library itself failed: fall back, never raise
            return None, f"osqp error: {exc}", 0, time.perf_counter() - t_start
        secs = time.perf_counter() - t_start
        status = str(res.info.status)
        x = res.x
        if status not in _OK_STATUS or x is None or not np.all(np.isfinite(x)):
            return None, status, int(res.info.iter), secs
        return np.asarray(x[3 * K :], dtype=float).reshape(K, 3), status, int(res.info.iter), secs

    def _body_twists(self, p0: Array, psi0: float, u: Array) -> Array:
        """Body twists (K, 6) between the planned planar poses (the dataset's twist definition)."""
        pos = np.vstack([p0, p0 + self._L @ u[:, :2]])
        psi = np.concatenate([[psi0], psi0 + self._L @ u[:, 2]])
        return body_twists_from_poses(planar_pose_matrix(pos[:, 0], pos[:, 1], psi), self.params.dt)

    def planned_world_velocities(self) -> Array | None:
        """The last plan's world velocities (K, 3): (ẋ, ẏ, ψ̇) per step, or None."""
        return None if self._u_prev_plan is None else self._u_prev_plan.copy()
