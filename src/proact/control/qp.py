r"""The whole-body QP (paper §IV-B "Whole-body Robot Control"): the named terms, written, solved,
checked.

`WholeBodyQP` holds the terms of `proact.control.qp_terms` (costs: command magnitude, command
smoothing, arm posture, twist slack, twist scale; constraints: twist tracking, command limits,
slack limits, scale limits, base-speed polygon, footprint obstacles, robot-part obstacles). Each
tick the terms write their pieces of
:math:`\min \tfrac12 z^\top H z + c^\top z` s.t. :math:`Gz \le h,\ Az = b,\ lb \le z \le ub`
into a preallocated `proact.control.qp_workspace.QPWorkspace` (one per row layout, already in
DAQP's layout), which goes to the solver: DAQP through its own API by default, or any qpsolvers
backend (`QPParams.solver`, `QPParams.solver_interface`; `proact.control.qp_solvers`; the
measurement is in ``docs/qp.md``). `WholeBodyQP.build` runs the same term code into a fresh
workspace and returns the stacked program for inspection.

`WholeBodyQP.solve` never raises for numerical reasons. Non-finite input, a solver failure, an
infeasible problem or a returned solution that violates a constraint by more than
`QPParams.feasibility_tolerance` all give :math:`u = 0` with `status` and `reason` set. Zero is
always feasible when every clearance is non-negative (:math:`u = 0, \varepsilon = 0, \alpha = 0`
meets the tracking equality, every box contains 0, the speed polygon contains the origin and
:math:`n_i \cdot 0 = 0 \ge -\kappa h_i`, and likewise every robot-part row :math:`a_k \cdot 0 \ge
-\kappa h_k`), so "infeasible" is reported only when a caller's
half-planes carry negative clearances; a solver that fails on a problem with a feasible zero is a
"solver_failure".
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.control.obstacles import CapsuleHalfPlanes, ObstacleHalfPlanes, WallObstacles
from proact.control.params import QPParams
from proact.control.qp_solvers import DaqpBackend, QpsolversBackend
from proact.control.qp_terms import (
    ALPHA,
    EPS,
    N_Z,
    ArmPostureCost,
    BaseSpeedPolygon,
    CapsuleObstacleConstraint,
    CommandLimits,
    CommandMagnitudeCost,
    CommandSmoothingCost,
    ObstacleConstraint,
    QPInputs,
    ScaleLimits,
    SlackLimits,
    TwistScaleReward,
    TwistSlackCost,
    TwistTrackingConstraint,
    U,
)
from proact.control.qp_workspace import QPWorkspace, StackedQP

__all__ = ["STATUSES", "QPResult", "WholeBodyQP"]

Array = NDArray[np.float64]

STATUSES = ("ok", "infeasible", "solver_failure", "non_finite_input")

# The quick feasibility check accepts only below this fraction of the tolerance; closer calls are
# re-checked the reference way (`_violation`), so its verdict is the one that counts.
_QUICK_ACCEPT = 1.0 - 1e-6
# Workspaces kept (one per row layout met); past this the cache starts over (a long run near many
# walls meets many layouts, each a few kB).
_MAX_WORKSPACES = 256


@dataclass(frozen=True)
class QPResult:
    """One solve.

    Attributes:
        u: the command (9,) to execute: [q̇_1..q̇_6 (rad/s), v_x, v_y (m/s, base frame), ω_z (rad/s)];
            zeros unless `status` is "ok".
        epsilon: the twist slack ε (6,) (zeros unless ok).
        alpha: the twist scale α in [0, 1] (0 unless ok).
        status: one of `STATUSES`.
        reason: empty when ok, else what went wrong.
        solve_time_s: wall time of the whole `WholeBodyQP.solve` call, s.
    """

    u: Array
    epsilon: Array
    alpha: float
    status: str
    reason: str
    solve_time_s: float

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _shaped(name: str, x: ArrayLike, shape: tuple[int, ...]) -> Array:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"WholeBodyQP.solve: {name} must have shape {shape}, got {a.shape}")
    return a


def _non_finite_reason(named: dict[str, Array]) -> str:
    bad = [name for name, a in named.items() if not np.all(np.isfinite(a))]
    return f"non-finite {', '.join(bad)}" if bad else "inputs so large that their sum overflows"


class WholeBodyQP:
    """The paper's whole-body QP as a stack of named terms; see the module docstring.

    An instance keeps per-tick workspaces and caches: use one per control loop (not thread-safe).
    The term tuples (`objectives`, `equalities`, `inequalities`, `bounds`) are fixed at
    construction.

    Args:
        params: QP parameters (defaults: the paper's §V values).
        solver: overrides `params.solver` (e.g. "daqp", "proxqp", "osqp").
        solver_interface: overrides `params.solver_interface` ("auto" when only `solver` is given).
    """

    def __init__(
        self,
        params: QPParams | None = None,
        solver: str | None = None,
        solver_interface: str | None = None,
    ) -> None:
        params = params if params is not None else QPParams()
        if solver is not None or solver_interface is not None:
            params = dataclasses.replace(
                params,
                solver=params.solver if solver is None else solver,
                solver_interface=solver_interface
                if solver_interface is not None
                else ("auto" if solver is not None else params.solver_interface),
            )
        self.params = params
        p = params
        self.objectives = (
            CommandMagnitudeCost(p.W_u_diag),
            CommandSmoothingCost(p.W_s_diag),
            ArmPostureCost(p.W_p_diag, p.posture_gain, p.posture_velocity_max),
            TwistSlackCost(p.W_eps_diag),
            TwistScaleReward(p.w_alpha, p.alpha_regularization),
        )
        self.equalities = (TwistTrackingConstraint(),)
        self.inequalities = (
            BaseSpeedPolygon(p.v_max, p.speed_polygon_sides),
            ObstacleConstraint(
                p.kappa_footprint,
                p.obstacle_rotation_aware,
                p.brake_decel_footprint,
                p.obstacle_brake_delay,
            ),
            CapsuleObstacleConstraint(p.kappa_body, p.obstacle_brake_decel, p.obstacle_brake_delay),
        )
        self.bounds = (CommandLimits(p.u_min, p.u_max), SlackLimits(p.eps_max), ScaleLimits())
        self._row_terms = (*self.inequalities, *self.equalities)
        self._rotation_aware = p.obstacle_rotation_aware
        # the bounds and the Hessians do not depend on the inputs: intersect and sum them once
        lbs, ubs = zip(*(term.compute_qp_bounds() for term in self.bounds), strict=True)
        self._lb, self._ub = np.maximum.reduce(lbs), np.minimum.reduce(ubs)
        if not (np.all(np.isfinite(self._lb)) and np.all(np.isfinite(self._ub))):
            raise ValueError("WholeBodyQP: the bound terms must bound every decision variable")
        self._H: Array = sum(term.hessian for term in self.objectives)  # type: ignore[assignment]
        for a in (self._lb, self._ub, self._H):
            a.setflags(write=False)
        self._interface = p.interface
        self._backend: Callable[[QPWorkspace], tuple[Array | None, str]] = (
            DaqpBackend() if p.interface == "direct" else QpsolversBackend(p.solver)
        )
        self._walls_key: tuple[bytes, tuple[int, ...], bytes, tuple[int, ...]] | None = None
        self._walls: WallObstacles | None = None
        self._workspaces: dict[tuple[int, ...], QPWorkspace] = {}

    @property
    def solver(self) -> str:
        """The solver and how it is called, e.g. "daqp" or "proxqp (qpsolvers)"."""
        return (
            self.params.solver
            if self._interface == "direct"
            else f"{self.params.solver} (qpsolvers)"
        )

    # --- the terms' rows
    # ----------------------------------------------------------------------------
    def _layout(self, inputs: QPInputs) -> tuple[int, ...]:
        """How many rows each inequality, then each equality term has for `inputs`."""
        return tuple([term.qp_rows(inputs) for term in self._row_terms])

    def _new_workspace(self, layout: tuple[int, ...]) -> QPWorkspace:
        n = len(self.inequalities)
        return QPWorkspace(
            self._H,
            self._lb,
            self._ub,
            self.objectives,
            self.inequalities,
            self.equalities,
            layout[:n],
            layout[n:],
        )

    def workspace(self, inputs: QPInputs) -> QPWorkspace:
        """The (cached) workspace for `inputs`' row layout, written with `inputs` (resolved
        half-planes)."""
        layout = self._layout(inputs)
        ws = self._workspaces.get(layout)
        if ws is None:
            if len(self._workspaces) >= _MAX_WORKSPACES:
                self._workspaces.clear()
            ws = self._workspaces[layout] = self._new_workspace(layout)
        ws.write(inputs)
        return ws

    def build(self, inputs: QPInputs) -> StackedQP:
        """The stacked program for `inputs` (half-planes as `ObstacleHalfPlanes`, shapes assumed
        checked, as `solve` does), in fresh arrays: the tick's term code run into a new workspace.
        H, lb and ub are the shared, read-only constants."""
        if not isinstance(inputs.halfplanes, ObstacleHalfPlanes):
            raise ValueError(
                f"WholeBodyQP.build: halfplanes must be ObstacleHalfPlanes, got "
                f"{type(inputs.halfplanes).__name__} (solve computes them from walls)"
            )
        ws = self._new_workspace(self._layout(inputs))
        ws.write(inputs)
        return ws.problem._replace(H=self._H, lb=self._lb, ub=self._ub)

    # --- solving
    # ------------------------------------------------------------------------------------
    def solve(self, inputs: QPInputs) -> QPResult:
        """Solve one tick (`QPInputs` says what each field is; `halfplanes` may be walls).

        Wrong shapes raise ValueError (a programming error), as do robot-part rows given with
        `QPParams.obstacle_parts` off and, with `QPParams.obstacle_rotation_aware`, precomputed
        half-planes without `points_base`; everything numerical is a status.
        """
        start = time.perf_counter()
        J = _shaped("jacobian", inputs.jacobian, (6, 9))
        target = _shaped("twist_ee_target", inputs.twist_ee_target, (6,))
        u_prev = _shaped("u_prev", inputs.u_prev, (9,))
        q = _shaped("q_arm", inputs.q_arm, (6,))
        q_nom = _shaped("q_arm_nominal", inputs.q_arm_nominal, (6,))
        # NaN and inf propagate through a sum; only on failure look for the culprit
        if not math.isfinite(
            float(J.sum())
            + sum(target.tolist())
            + sum(u_prev.tolist())
            + sum(q.tolist())
            + sum(q_nom.tolist())
        ):
            named = {
                "jacobian": J,
                "twist_ee_target": target,
                "u_prev": u_prev,
                "q_arm": q,
                "q_arm_nominal": q_nom,
            }
            return self._failure("non_finite_input", _non_finite_reason(named), start)
        halfplanes = self._halfplanes(inputs.halfplanes, inputs.base_pose, inputs.footprint_base)
        if isinstance(halfplanes, str):
            return self._failure("non_finite_input", halfplanes, start)
        capsules = inputs.capsules
        if capsules is None:
            capsules = CapsuleHalfPlanes.empty()
        elif not isinstance(capsules, CapsuleHalfPlanes):
            raise ValueError(
                "WholeBodyQP.solve: capsules must be CapsuleHalfPlanes or None, got "
                f"{type(capsules).__name__}"
            )
        elif len(capsules):
            if not self.params.obstacle_parts:
                raise ValueError(
                    "WholeBodyQP.solve: robot-part (capsule) rows given with "
                    "QPParams.obstacle_parts off"
                )
            if not math.isfinite(float(capsules.rates.sum()) + sum(capsules.clearances.tolist())):
                return self._failure(
                    "non_finite_input", "non-finite robot-part (capsule) half-planes", start
                )
        ws = self.workspace(QPInputs(J, target, u_prev, q, q_nom, halfplanes, capsules))
        try:
            x, what = self._backend(ws)
        except (
            Exception
        ) as exc:  # a solver raising on a numerical problem is a failure, not a crash
            return self._failure(
                "solver_failure", f"{self.solver} raised {type(exc).__name__}: {exc}", start
            )
        if x is None:
            return self._failure(*self._no_solution(ws.problem, what), start)
        tol = self.params.feasibility_tolerance
        if not (x.shape == (N_Z,) and ws.max_excess(x) <= _QUICK_ACCEPT * tol):  # NaN fails too
            violation = _violation(ws.problem, x, tol)
            if violation:
                return self._failure(
                    "solver_failure",
                    f"{self.solver} returned an invalid solution: {violation}",
                    start,
                )
        # x is the solver's fresh array: views into it are the result's own
        return QPResult(x[U], x[EPS], float(x[ALPHA]), "ok", "", time.perf_counter() - start)

    def _halfplanes(
        self, obstacles: Any, base_pose: ArrayLike | None, footprint_base: ArrayLike | None
    ) -> ObstacleHalfPlanes | str:
        """The tick's half-planes, or a string saying which input is non-finite."""
        if isinstance(obstacles, ObstacleHalfPlanes):
            hp = obstacles
            if self._rotation_aware and hp.points_base is None and len(hp):
                raise ValueError(
                    "WholeBodyQP.solve: obstacle_rotation_aware needs ObstacleHalfPlanes with "
                    "points_base"
                )
        else:
            if base_pose is None:
                raise ValueError("WholeBodyQP.solve: base_pose is required with walls")
            pose = _shaped("base_pose", base_pose, (3,))
            x, y, yaw = pose.tolist()
            if not math.isfinite(x + y + yaw):
                return f"non-finite base_pose {pose.tolist()}"
            if isinstance(obstacles, WallObstacles):
                walls = obstacles
            else:
                walls_or_reason = self._wall_obstacles(obstacles, footprint_base)
                if isinstance(walls_or_reason, str):
                    return walls_or_reason
                walls = walls_or_reason
            hp = walls._halfplanes(x, y, yaw, self._rotation_aware)
        # NaN and inf propagate through the sums (the geometry's clearances are bounded, its
        # normals and points too, so a finite row cannot overflow them)
        total = sum(hp.clearances.tolist()) + sum(hp.normals_base.ravel().tolist())
        if hp.points_base is not None:
            total += sum(hp.points_base.ravel().tolist())
        return hp if math.isfinite(total) else "non-finite obstacle half-planes"

    def _wall_obstacles(
        self, walls_world: ArrayLike, footprint_base: ArrayLike | None
    ) -> WallObstacles | str:
        """A `WallObstacles` for these walls and footprint, rebuilt only when their values
        change."""
        if footprint_base is None:
            raise ValueError("WholeBodyQP.solve: footprint_base is required with walls")
        walls = np.ascontiguousarray(walls_world, dtype=float)
        footprint = np.ascontiguousarray(footprint_base, dtype=float)
        key = (walls.tobytes(), walls.shape, footprint.tobytes(), footprint.shape)
        if self._walls is not None and key == self._walls_key:
            return self._walls
        if not np.all(np.isfinite(walls)):
            return "non-finite walls"
        if not np.all(np.isfinite(footprint)):
            return "non-finite footprint_base"
        radius = float(np.sqrt((footprint.reshape(-1, 2) ** 2).sum(axis=1).max()))
        self._walls = WallObstacles(
            walls, footprint, self.params.near_distance_for(radius), self.params.obstacle_margin
        )
        self._walls_key = key
        return self._walls

    def _no_solution(self, p: StackedQP, what: str) -> tuple[str, str]:
        zero_feasible = bool(
            np.all(p.h >= 0.0)
            and np.all(p.b == 0.0)
            and np.all(p.lb <= 0.0)
            and np.all(p.ub >= 0.0)
        )
        if zero_feasible:
            return "solver_failure", f"{self.solver}: {what} although u = 0 is feasible"
        return "infeasible", f"{self.solver}: {what}; u = 0 is infeasible too (negative clearance?)"

    def _failure(self, status: str, reason: str, start: float) -> QPResult:
        return QPResult(np.zeros(9), np.zeros(6), 0.0, status, reason, time.perf_counter() - start)


def _violation(p: StackedQP, x: Array, tol: float) -> str:
    """Empty if `x` is finite and meets every constraint of `p` within `tol`, else what it
    breaks."""
    if x.shape != (N_Z,) or not np.all(np.isfinite(x)):
        return f"non-finite or mis-shaped solution {x!r}"
    # one pass over lb <= x <= ub, G x <= h, A x = b (as b <= A x <= b)
    y = np.concatenate((x, p.G @ x, p.A @ x))
    excess = np.concatenate(
        (p.lb - x, y[N_Z:] - np.concatenate((p.h, p.b)), p.b - y[N_Z + p.G.shape[0] :])
    )
    excess[:N_Z] = np.maximum(excess[:N_Z], x - p.ub)
    if excess.max(initial=0.0) <= tol:
        return ""
    worst = {
        "bounds": float(excess[:N_Z].max()),
        "inequalities": float(excess[N_Z : N_Z + p.G.shape[0]].max(initial=0.0)),
        "equalities": float(excess[N_Z + p.G.shape[0] :].max()),
    }
    return ", ".join(f"{k} violated by {v:.3g}" for k, v in worst.items() if v > tol)
