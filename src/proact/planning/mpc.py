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
from dataclasses import dataclass

import numpy as np
import osqp
from numpy.typing import NDArray

from proact.errors import InputError
from proact.geometry.lie import (
    body_twists_from_poses,
    planar_pose_matrix,
    wrap_angle,
    yaw_from_matrix,
)
from proact.geometry.polyline import Polyline
from proact.planning.mpc_problem import MPCParams, MPCProblem
from proact.planning.sources import SourceInput, TwistSource

__all__ = ["MPC", "MPCInfo"]

Array = NDArray[np.float64]

_OK_STATUS = ("solved", "solved inaccurate")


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
        self._qp = MPCProblem(self.params)
        self.horizon = self._qp.horizon
        self._solver: osqp.OSQP | None = None  # set up at the first solve after `reset`
        self._path_src: Array | None = None
        self._path: Polyline | None = None
        self.last_info: MPCInfo | None = None
        self.reset()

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
        v = u[:2] * min(1.0, p.v_max * self._qp.cos / max(float(np.hypot(u[0], u[1])), 1e-12))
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
        p, K, qp = self.params, self.horizon, self._qp
        path = self._path
        assert path is not None
        P, q, lo, hi, x_ws = qp.linearised(
            path, float(self._heading_offset or 0.0), p0, psi0, u_meas, u_lin, s0, s_goal, g
        )

        t_start = time.perf_counter()
        try:
            if self._solver is None:
                self._solver = osqp.OSQP()
                self._solver.setup(
                    qp.hessian_csc(P),
                    q,
                    qp.A,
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
                self._solver.update(q=q, l=lo, u=hi, Px=P[qp.P_rows, qp.P_cols])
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
        pos = np.vstack([p0, p0 + self._qp.L @ u[:, :2]])
        psi = np.concatenate([[psi0], psi0 + self._qp.L @ u[:, 2]])
        # planar_pose_matrix checks the values and builds rotations about z: valid transforms
        poses = planar_pose_matrix(pos[:, 0], pos[:, 1], psi)
        return body_twists_from_poses(poses, self.params.dt, validate=False)

    def planned_world_velocities(self) -> Array | None:
        """The last plan's world velocities (K, 3): (ẋ, ẏ, ψ̇) per step, or None."""
        return None if self._u_prev_plan is None else self._u_prev_plan.copy()
