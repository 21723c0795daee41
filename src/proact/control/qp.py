r"""The whole-body QP (paper §IV-B "Whole-body Robot Control"): stack the named terms, solve, check.

`WholeBodyQP` holds the terms of `proact.control.qp_terms` (costs: command magnitude, command
smoothing, arm posture, twist slack, twist scale; constraints: twist tracking, command limits,
slack limits, scale limits, base-speed polygon, footprint obstacles, robot-part obstacles),
stacks their pieces into
:math:`\min \tfrac12 z^\top H z + c^\top z` s.t. :math:`Gz \le h,\ Az = b,\ lb \le z \le ub` and
hands that to the solver: DAQP through its own API by default, or any qpsolvers backend
(`QPParams.solver`, `QPParams.solver_interface`; the measurement is in ``docs/qp.md``).

Per tick the problem is written into preallocated arrays already in DAQP's layout (a
`_Workspace` per number of footprint and robot-part obstacle rows): only the blocks that change
(c, the obstacle rows and right-hand sides, J and the target column) are rewritten. `WholeBodyQP.build` stacks the terms'
own pieces into fresh arrays and is the reference the workspace is tested against, bit for bit.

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
import warnings
from ctypes import c_int
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.control.obstacles import CapsuleHalfPlanes, ObstacleHalfPlanes, WallObstacles
from proact.control.params import QPParams
from proact.control.qp_terms import (
    ALPHA,
    ARM,
    BASE_OMEGA,
    BASE_XY,
    EPS,
    N_U,
    N_Z,
    U,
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
    obstacle_omega_coefficients,
)

__all__ = ["QPResult", "StackedQP", "STATUSES", "WholeBodyQP", "measure_solvers"]

Array = NDArray[np.float64]

STATUSES = ("ok", "infeasible", "solver_failure", "non_finite_input")

#: DAQP settings. Its default primal tolerance (1e-6) let bounds be violated by up to 8.5e-7 in a
#: stress run of 5000 random problems, too close to `QPParams.feasibility_tolerance`; at 1e-9 the
#: worst was 1.2e-10, at the same speed.
DAQP_SETTINGS: dict[str, Any] = {"primal_tol": 1e-9}
#: Solver settings passed through qpsolvers, tight enough that the returned solution passes the
#: feasibility check at `QPParams.feasibility_tolerance` (1e-6). ProxQP gets dense matrices.
QPSOLVERS_SETTINGS: dict[str, dict[str, Any]] = {
    "daqp": DAQP_SETTINGS,
    "proxqp": {"backend": "dense", "eps_abs": 1e-9, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 20000},
}
#: Backends that want sparse (CSC) matrices: H is converted once, G and A every solve.
SPARSE_SOLVERS = ("osqp",)
# DAQP's infinity: bounds at or beyond ±1e30 are treated as absent (the value qpsolvers uses).
_DAQP_INF = 1e30
_DAQP_EQUALITY = 5
_DAQP_EXITFLAGS = {
    1: "optimal", 2: "soft optimal", -1: "primal infeasible", -2: "cycling detected", -3: "unbounded",
    -4: "iteration limit reached", -5: "nonconvex problem", -6: "initial working set overdetermined",
}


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


class StackedQP(NamedTuple):
    """:math:`\\min \\tfrac12 z^T H z + c^T z` s.t. :math:`Gz \\le h,\\ Az = b,\\ lb \\le z \\le ub`, dense."""

    H: Array
    c: Array
    G: Array
    h: Array
    A: Array
    b: Array
    lb: Array
    ub: Array


def _shaped(name: str, x: ArrayLike, shape: tuple[int, ...]) -> Array:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"WholeBodyQP.solve: {name} must have shape {shape}, got {a.shape}")
    return a


def _stack(pieces: list[Array]) -> Array:
    return pieces[0] if len(pieces) == 1 else np.concatenate(pieces)


#: Inputs whose magnitudes stay below this cannot overflow any of the checks' sums (a few hundred
#: terms at most), so the 500 Hz path may skip checks whose outcome is then known.
_MODERATE = 1e300
# The quick feasibility check accepts only below this fraction of the tolerance; closer calls are
# re-checked the reference way (`_violation`), so its verdict is the one that counts.
_QUICK_ACCEPT = 1.0 - 1e-6


def _non_finite_reason(named: dict[str, Array]) -> str:
    bad = [name for name, a in named.items() if not np.all(np.isfinite(a))]
    return f"non-finite {', '.join(bad)}" if bad else "inputs so large that their sum overflows"


class _Workspace:
    """The stacked problem for `n_obstacles` footprint and `n_capsules` robot-part obstacle rows, in
    DAQP's layout, rewritten in place each tick.

    ``rows = [G; A]`` (speed polygon, footprint obstacles, robot-part obstacles, twist tracking),
    ``upper = [ub; h; b]``,
    ``lower = [lb; -1e30 (no lower side); b]``; `problem` is a `StackedQP` of views into them, so the
    qpsolvers path and the checks see the same numbers. The constant blocks (polygon rows and
    right-hand sides, -I on ε, bounds, c outside u) are written once here.
    """

    def __init__(self, qp: WholeBodyQP, n_obstacles: int, n_capsules: int = 0) -> None:
        G_poly, h_poly = qp._polygon.compute_qp_inequalities(None)  # type: ignore[arg-type]  # constant
        n_poly = G_poly.shape[0]
        A_template = qp._tracking._A_template
        b = qp._tracking._b
        n_foot = n_poly + n_obstacles
        n_ineq, n_eq = n_foot + n_capsules, A_template.shape[0]
        self.n_poly, self.n_ineq = n_poly, n_ineq
        self.rows = np.zeros((n_ineq + n_eq, N_Z))
        self.rows[:n_poly] = G_poly
        self.rows[n_ineq:] = A_template
        self.upper = np.concatenate((qp._ub, h_poly, np.zeros(n_obstacles + n_capsules), b))
        self.lower = np.concatenate((qp._lb, np.full(n_ineq, -_DAQP_INF), b))
        self.sense = np.zeros(N_Z + n_ineq + n_eq, dtype=c_int)
        self.sense[N_Z + n_ineq:] = _DAQP_EQUALITY
        self.c = np.zeros(N_Z)
        self.c[ALPHA] = -qp._reward.w_alpha  # the only constant linear cost (see `_stack_tick`)
        self.G_obstacles = self.rows[n_poly:n_foot]
        self.G_capsules = self.rows[n_foot:n_ineq]
        self.A = self.rows[n_ineq:]
        self.h_obstacles = self.upper[N_Z + n_poly: N_Z + n_foot]
        self.h_capsules = self.upper[N_Z + n_foot: N_Z + n_ineq]
        self.problem = StackedQP(
            H=qp._H, c=self.c, G=self.rows[:n_ineq], h=self.upper[N_Z: N_Z + n_ineq], A=self.A,
            b=self.upper[N_Z + n_ineq:], lb=qp._lb, ub=qp._ub,
        )

    def holds(self, p: StackedQP) -> bool:
        """True if `p` is this workspace's problem (possibly with H or c swapped), so its rows lie in `rows`."""
        q = self.problem
        return p.G is q.G and p.A is q.A and p.h is q.h and p.b is q.b and p.lb is q.lb and p.ub is q.ub


class WholeBodyQP:
    """The paper's whole-body QP as a stack of named terms; see the module docstring.

    An instance keeps per-tick buffers and caches: use one per control loop (not thread-safe).

    Args:
        params: QP parameters (defaults: the paper's §V values).
        solver: overrides `params.solver` (e.g. "daqp", "proxqp", "osqp").
        solver_interface: overrides `params.solver_interface` ("auto" when only `solver` is given).
    """

    def __init__(self, params: QPParams | None = None, solver: str | None = None,
                 solver_interface: str | None = None) -> None:
        params = params if params is not None else QPParams()
        if solver is not None or solver_interface is not None:
            params = dataclasses.replace(
                params,
                solver=params.solver if solver is None else solver,
                solver_interface=solver_interface if solver_interface is not None
                else ("auto" if solver is not None else params.solver_interface),
            )
        self.params = params
        p = params
        self.posture = ArmPostureCost(p.W_p_diag, p.posture_gain, p.posture_velocity_max)
        self.objectives = (
            CommandMagnitudeCost(p.W_u_diag),
            CommandSmoothingCost(p.W_s_diag),
            self.posture,
            TwistSlackCost(p.W_eps_diag),
            TwistScaleReward(p.w_alpha, p.alpha_regularization),
        )
        self.equalities = (TwistTrackingConstraint(),)
        self.inequalities = (BaseSpeedPolygon(p.v_max, p.speed_polygon_sides),
                             ObstacleConstraint(p.kappa_footprint, p.obstacle_rotation_aware),
                             CapsuleObstacleConstraint(p.kappa_body))
        self.bounds = (CommandLimits(p.u_min, p.u_max), SlackLimits(p.eps_max), ScaleLimits())
        # the terms by role, for the tick's in-place stacking (`_stack_tick`), which writes exactly
        # what `build` stacks from them; it is used while these tuples are the ones made here
        self._smoothing, self._posture, self._reward = self.objectives[1], self.objectives[2], self.objectives[4]
        self._tracking, self._polygon, self._obstacle = self.equalities[0], self.inequalities[0], self.inequalities[1]
        self._capsule_term = self.inequalities[2]
        self._terms = (self.objectives, self.equalities, self.inequalities, self.bounds)
        self._rotation_aware = p.obstacle_rotation_aware
        # the bounds do not depend on the inputs: intersect them once
        lbs, ubs = zip(*(term.compute_qp_bounds() for term in self.bounds))
        self._lb, self._ub = np.maximum.reduce(lbs), np.minimum.reduce(ubs)
        if not (np.all(np.isfinite(self._lb)) and np.all(np.isfinite(self._ub))):
            raise ValueError("WholeBodyQP: the bound terms must bound every decision variable")
        self._lb.setflags(write=False)
        self._ub.setflags(write=False)
        self._interface = p.interface
        self._settings = dict(QPSOLVERS_SETTINGS.get(p.solver, {}))
        self._daqp_sense: dict[int, NDArray[np.intc]] = {}
        self._daqp_minus_inf = np.full(1024, -_DAQP_INF)
        self._H_sparse = None
        self._hessians: tuple[list[Array], Array] | None = None
        self._walls_key: tuple[bytes, tuple[int, ...], bytes, tuple[int, ...]] | None = None
        self._walls: WallObstacles | None = None
        # the Hessian is input-independent: sum it once, as `build` does (zeros are valid inputs)
        zeros = QPInputs(np.zeros((6, N_U)), np.zeros(6), np.zeros(N_U), np.zeros(6), np.zeros(6),
                         ObstacleHalfPlanes.empty(with_points=True))
        self._H = self._hessian_sum([term.compute_qp_objective(zeros)[0] for term in self.objectives])
        self._workspaces: dict[tuple[int, int], _Workspace] = {}
        self._workspace: _Workspace | None = None  # the one `_stack_tick` wrote last

    @property
    def solver(self) -> str:
        """The solver and how it is called, e.g. "daqp" or "proxqp (qpsolvers)"."""
        return self.params.solver if self._interface == "direct" else f"{self.params.solver} (qpsolvers)"

    # --- stacking ---------------------------------------------------------------------------------
    def build(self, inputs: QPInputs) -> StackedQP:
        """Stack every term's piece for `inputs` (shapes are assumed checked, as `solve` does)."""
        objective = [term.compute_qp_objective(inputs) for term in self.objectives]
        inequality = [term.compute_qp_inequalities(inputs) for term in self.inequalities]
        equality = [term.compute_qp_equalities(inputs) for term in self.equalities]
        return StackedQP(
            H=self._hessian_sum([H for H, _ in objective]), c=sum(c for _, c in objective),  # type: ignore[arg-type]
            G=_stack([G for G, _ in inequality]), h=_stack([h for _, h in inequality]),
            A=_stack([A for A, _ in equality]), b=_stack([b for _, b in equality]),
            lb=self._lb, ub=self._ub,
        )

    def _hessian_sum(self, hessians: list[Array]) -> Array:
        """Σ H_i, reused while every term returns the very same read-only H as last time (they are constant)."""
        last = self._hessians
        if last is not None and all(a is b for a, b in zip(hessians, last[0])) and len(hessians) == len(last[0]):
            return last[1]
        total = sum(hessians)
        if all(not H.flags.writeable for H in hessians):  # only read-only pieces are safe to cache
            total.setflags(write=False)
            self._hessians = (hessians, total)
        return total  # type: ignore[return-value]

    # --- solving ----------------------------------------------------------------------------------
    def solve(
        self,
        jacobian: ArrayLike,
        twist_ee_target: ArrayLike,
        u_prev: ArrayLike,
        q_arm: ArrayLike,
        q_arm_nominal: ArrayLike,
        base_pose: ArrayLike | None,
        walls_or_halfplanes: ObstacleHalfPlanes | WallObstacles | ArrayLike,
        footprint_base: ArrayLike | None = None,
        capsules: CapsuleHalfPlanes | None = None,
    ) -> QPResult:
        """Solve one tick.

        Args:
            jacobian: J (6, 9), u ↦ EE body twist in the EE frame.
            twist_ee_target: target EE body twist (6,), (m/s, rad/s).
            u_prev: previous command (9,) (the one actually sent: zero after a stop).
            q_arm, q_arm_nominal: arm joint positions and nominal posture (6,), rad.
            base_pose: (x, y, yaw) of the base in the world (m, m, rad); unused with half-planes.
            walls_or_halfplanes: precomputed `ObstacleHalfPlanes`, a `WallObstacles`, or the
                world walls (N, 2, 2) in m (their geometry is precomputed once and reused while
                walls and footprint stay the same). With `QPParams.obstacle_rotation_aware`,
                precomputed half-planes must carry `points_base`.
            footprint_base: convex base outline (M, 2) in the base frame, m; needed with raw walls.
            capsules: the robot-part rows (`proact.control.obstacles.CapsuleObstacles`; they need
                the robot's kinematics, so the caller computes them), None for none. Rows given
                with `QPParams.obstacle_parts` off are a programming error.

        Wrong shapes raise ValueError (a programming error); everything numerical is a status.
        """
        start = time.perf_counter()
        J = _shaped("jacobian", jacobian, (6, 9))
        target = _shaped("twist_ee_target", twist_ee_target, (6,))
        u_prev_a = _shaped("u_prev", u_prev, (9,))
        q = _shaped("q_arm", q_arm, (6,))
        q_nom = _shaped("q_arm_nominal", q_arm_nominal, (6,))
        # NaN and inf propagate through a sum; only on failure look for the culprit
        if not math.isfinite(float(J.sum() + target.sum() + u_prev_a.sum() + q.sum() + q_nom.sum())):
            named = {"jacobian": J, "twist_ee_target": target, "u_prev": u_prev_a, "q_arm": q, "q_arm_nominal": q_nom}
            return self._failure("non_finite_input", _non_finite_reason(named), start)
        halfplanes = self._halfplanes(walls_or_halfplanes, base_pose, footprint_base)
        if isinstance(halfplanes, str):
            return self._failure("non_finite_input", halfplanes, start)
        if capsules is None:
            capsules = CapsuleHalfPlanes.empty()
        elif not isinstance(capsules, CapsuleHalfPlanes):
            raise ValueError(f"WholeBodyQP.solve: capsules must be CapsuleHalfPlanes or None, got {type(capsules).__name__}")
        elif len(capsules) and not self.params.obstacle_parts:
            raise ValueError("WholeBodyQP.solve: robot-part (capsule) rows given with QPParams.obstacle_parts off")
        if not math.isfinite(float(capsules.rates.sum() + capsules.clearances.sum())):
            return self._failure("non_finite_input", "non-finite robot-part (capsule) half-planes", start)
        return self._solve_checked(J, target, u_prev_a, q, q_nom, halfplanes, start, capsules)

    def _solve_tick(
        self,
        jacobian: Array,
        twist_ee_target: Array,
        u_prev: Array,
        q_arm: Array,
        q_arm_nominal: Array,
        base_pose: tuple[float, float, float],
        walls_world: Array,
        footprint_base: Array,
        capsules: CapsuleHalfPlanes = CapsuleHalfPlanes.empty(),
    ) -> QPResult:
        """`solve` for the 500 Hz tick, which has checked its inputs: the same result, fewer checks.

        The caller guarantees float arrays of the right shapes, `base_pose` as three floats, and
        q_arm, u_prev, q_arm_nominal, base_pose finite with magnitudes below `_MODERATE` (J of a
        finite configuration is bounded by the arm's reach). Then the only inputs that can still
        fail `solve`'s checks are the target (the admittance state is unbounded) and the obstacle
        geometry, and those are checked here, the same way.
        """
        start = time.perf_counter()
        if not sum(map(abs, twist_ee_target.tolist())) <= _MODERATE:  # also catches NaN
            if not math.isfinite(float(jacobian.sum() + twist_ee_target.sum() + u_prev.sum() + q_arm.sum()
                                       + q_arm_nominal.sum())):
                named = {"jacobian": jacobian, "twist_ee_target": twist_ee_target, "u_prev": u_prev,
                         "q_arm": q_arm, "q_arm_nominal": q_arm_nominal}
                return self._failure("non_finite_input", _non_finite_reason(named), start)
        walls = self._wall_obstacles(walls_world, footprint_base)
        if isinstance(walls, str):
            return self._failure("non_finite_input", walls, start)
        halfplanes = walls._halfplanes(base_pose[0], base_pose[1], base_pose[2], self._rotation_aware)
        # `_halfplanes_reason` in plain Python: these clearances are <= near_distance and the
        # normals and points bounded unless NaN, so no sum can overflow and the verdict is the same
        total = sum(halfplanes.clearances.tolist()) + sum(halfplanes.normals_base.ravel().tolist())
        if halfplanes.points_base is not None:
            total += sum(halfplanes.points_base.ravel().tolist())
        if not math.isfinite(total):
            return self._failure("non_finite_input", "non-finite obstacle half-planes", start)
        if len(capsules) and not math.isfinite(float(capsules.rates.sum() + capsules.clearances.sum())):
            return self._failure("non_finite_input", "non-finite robot-part (capsule) half-planes", start)
        return self._solve_checked(jacobian, twist_ee_target, u_prev, q_arm, q_arm_nominal, halfplanes, start,
                                   capsules)

    def _solve_checked(self, J: Array, target: Array, u_prev: Array, q: Array, q_nom: Array,
                       halfplanes: ObstacleHalfPlanes, start: float,
                       capsules: CapsuleHalfPlanes = CapsuleHalfPlanes.empty()) -> QPResult:
        """Stack, solve and check a tick whose inputs passed `solve`'s checks."""
        if self._terms == (self.objectives, self.equalities, self.inequalities, self.bounds):
            problem = self._stack_tick(J, target, u_prev, q, q_nom, halfplanes, capsules)
        else:  # someone swapped the terms: stack whatever they are
            problem = self.build(QPInputs(J, target, u_prev, q, q_nom, halfplanes, capsules))
        try:
            x, status, reason = self._solve_problem(problem)
        except Exception as exc:  # a solver raising on a numerical problem is a failure, not a crash
            x, status, reason = None, "solver_failure", f"{self.solver} raised {type(exc).__name__}: {exc}"
        if x is None:
            return self._failure(status, reason, start)
        if not self._quickly_feasible(problem, x):
            violation = self._violation(problem, x)
            if violation:
                return self._failure("solver_failure", f"{self.solver} returned an invalid solution: {violation}", start)
        return QPResult(x[U].copy(), x[EPS].copy(), float(x[ALPHA]), "ok", "", time.perf_counter() - start)

    def _stack_tick(self, J: Array, target: Array, u_prev: Array, q: Array, q_nom: Array,
                    hp: ObstacleHalfPlanes, capsules: CapsuleHalfPlanes = CapsuleHalfPlanes.empty()) -> StackedQP:
        """What `build` returns, written into the workspace for these numbers of obstacle rows.

        Same operations on the same numbers as the terms' own pieces, so the arrays are equal bit
        for bit (tested): c = Σ of the terms' c in `build`'s order (the zero pieces add nothing),
        footprint rows -n_i (and the ω_z column when rotation-aware) with h = κ h_i, robot-part rows
        -a_k on u with h = κ h_k, A = [J, -I, -ẋ]. Each workspace has a fixed layout (the footprint
        rows write only the base columns, the part rows only u), so no stale entry survives a tick.
        """
        k = hp.clearances.shape[0]
        n_caps = capsules.clearances.shape[0]
        ws = self._workspaces.get((k, n_caps))
        if ws is None:
            ws = self._workspaces[(k, n_caps)] = _Workspace(self, k, n_caps)
        # c_u = -2 W_s² u_prev, plus -2 W_p² q̇_posture on the arm, with q̇_posture = clip(K_p (q_nom - q))
        # (`ArmPostureCost.posture_velocity`); nine components: plain floats beat numpy calls
        posture = self._posture
        gain, limit = posture.gain, posture.velocity_max
        c_u = [w * u for w, u in zip(self._smoothing._minus_2w2.tolist(), u_prev.tolist())]
        for j, (w, qn, qj) in enumerate(zip(posture._minus_2w2.tolist(), q_nom.tolist(), q.tolist())):
            c_u[j] += w * min(max(gain * (qn - qj), -limit), limit)
        c = ws.c
        c[U] = c_u
        if k:
            G = ws.G_obstacles
            np.negative(hp.normals_base, out=G[:, BASE_XY])
            if self._obstacle.rotation_aware:
                if hp.points_base is None:
                    raise ValueError("ObstacleConstraint: rotation_aware needs half-planes with points_base")
                np.negative(obstacle_omega_coefficients(hp.normals_base, hp.points_base), out=G[:, BASE_OMEGA])
            np.multiply(self._obstacle.kappa, hp.clearances, out=ws.h_obstacles)
        if n_caps:
            np.negative(capsules.rates, out=ws.G_capsules[:, U])
            np.multiply(self._capsule_term.kappa, capsules.clearances, out=ws.h_capsules)
        A = ws.A
        A[:, U] = J
        np.negative(target, out=A[:, ALPHA])
        self._workspace = ws
        return ws.problem

    def _halfplanes(self, obstacles: Any, base_pose: ArrayLike | None,
                    footprint_base: ArrayLike | None) -> ObstacleHalfPlanes | str:
        """The tick's half-planes, or a string saying which input is non-finite."""
        if isinstance(obstacles, ObstacleHalfPlanes):
            hp = obstacles
            if self._rotation_aware and hp.points_base is None and len(hp):
                raise ValueError("WholeBodyQP.solve: obstacle_rotation_aware needs ObstacleHalfPlanes with points_base")
        else:
            if base_pose is None:
                raise ValueError("WholeBodyQP.solve: base_pose is required with walls")
            pose = _shaped("base_pose", base_pose, (3,))
            if not math.isfinite(float(pose.sum())):
                return f"non-finite base_pose {pose.tolist()}"
            if isinstance(obstacles, WallObstacles):
                walls = obstacles
            else:
                walls_or_reason = self._wall_obstacles(obstacles, footprint_base)
                if isinstance(walls_or_reason, str):
                    return walls_or_reason
                walls = walls_or_reason
            hp = walls._halfplanes(float(pose[0]), float(pose[1]), float(pose[2]), self._rotation_aware)
        return self._halfplanes_reason(hp) or hp

    @staticmethod
    def _halfplanes_reason(hp: ObstacleHalfPlanes) -> str:
        """"" if the half-planes are finite, else what is wrong with them."""
        total = float(hp.normals_base.sum() + hp.clearances.sum())
        if hp.points_base is not None:
            total += float(hp.points_base.sum())
        return "" if math.isfinite(total) else "non-finite obstacle half-planes"

    def _wall_obstacles(self, walls_world: ArrayLike, footprint_base: ArrayLike | None) -> WallObstacles | str:
        """A `WallObstacles` for these walls and footprint, rebuilt only when their values change."""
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
        self._walls = WallObstacles(walls, footprint, self.params.near_distance_for(radius), self.params.obstacle_margin)
        self._walls_key = key
        return self._walls

    def _solve_problem(self, p: StackedQP) -> tuple[Array | None, str, str]:
        # solvers want a writable H; the stacked one is shared and read-only
        p = StackedQP(p.H.copy(), p.c, p.G, p.h, p.A, p.b, p.lb, p.ub)
        if self._interface == "direct":
            return self._solve_daqp(p)
        return self._solve_qpsolvers(p)

    def _zero_is_feasible(self, p: StackedQP) -> bool:
        return bool(np.all(p.h >= 0.0) and np.all(p.b == 0.0) and np.all(p.lb <= 0.0) and np.all(p.ub >= 0.0))

    def _no_solution(self, p: StackedQP, what: str) -> tuple[None, str, str]:
        if self._zero_is_feasible(p):
            return None, "solver_failure", f"{self.solver}: {what} although u = 0 is feasible"
        return None, "infeasible", f"{self.solver}: {what}; u = 0 is infeasible too (negative clearance?)"

    def _solve_daqp(self, p: StackedQP) -> tuple[Array | None, str, str]:
        # DAQP: blower <= [z (simple bounds first); G z; A z] <= bupper, equality rows flagged in sense
        ws = self._workspace
        if ws is not None and ws.holds(p):  # the tick's problem is already in this layout
            rows, upper, lower, sense = ws.rows, ws.upper, ws.lower, ws.sense
        else:
            n_ineq, n_eq = p.G.shape[0], p.A.shape[0]
            sense = self._daqp_sense.get(n_ineq)
            if sense is None:
                sense = np.zeros(N_Z + n_ineq + n_eq, dtype=c_int)
                sense[N_Z + n_ineq:] = _DAQP_EQUALITY
                self._daqp_sense[n_ineq] = sense
            if n_ineq > self._daqp_minus_inf.shape[0]:
                self._daqp_minus_inf = np.full(2 * n_ineq, -_DAQP_INF)
            rows = np.concatenate((p.G, p.A))
            upper = np.concatenate((p.ub, p.h, p.b))
            lower = np.concatenate((p.lb, self._daqp_minus_inf[:n_ineq], p.b))
        x, _, exitflag, _ = daqp.solve(p.H, p.c, rows, upper, lower, sense, **DAQP_SETTINGS)
        if exitflag in (1, 2):
            return x, "ok", ""
        what = f"DAQP exit flag {exitflag} ({_DAQP_EXITFLAGS.get(exitflag, 'unknown')})"
        return self._no_solution(p, what)

    def _solve_qpsolvers(self, p: StackedQP) -> tuple[Array | None, str, str]:
        import qpsolvers

        solver = self.params.solver
        ws = self._workspace
        if ws is not None and ws.holds(p):
            # the workspace is rewritten every tick and only DAQP is known to leave its inputs alone
            p = StackedQP(p.H, p.c.copy(), p.G.copy(), p.h.copy(), p.A.copy(), p.b.copy(), p.lb, p.ub)
        H, G, A = p.H, p.G, p.A
        if solver in SPARSE_SOLVERS:
            import scipy.sparse as sp

            if self._H_sparse is None:
                self._H_sparse = sp.csc_matrix(H)  # H is the same every tick
            H, G, A = self._H_sparse, sp.csc_matrix(G), sp.csc_matrix(A)
        problem = qpsolvers.Problem(H, p.c, G, p.h, A, p.b, p.lb, p.ub)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a failed solve is reported through the status
            solution = qpsolvers.solve_problem(problem, solver=solver, **self._settings)
        if solution.found and solution.x is not None:
            return np.asarray(solution.x, dtype=float), "ok", ""
        return self._no_solution(p, "no solution found")

    def _quickly_feasible(self, p: StackedQP, x: Array) -> bool:
        """True if `x` meets every constraint of the workspace problem `p` well within the tolerance.

        One pass in DAQP's layout: max(y - upper, lower - y) over y = [x; rows x] (the -1e30 lower
        sides of the inequalities cannot bind for an x inside its bounds). False means "not shown
        here", and `_violation` decides; NaN compares False, so it ends up there too.
        """
        ws = self._workspace
        if ws is None or not ws.holds(p) or x.shape != (N_Z,):
            return False
        y = np.concatenate((x, ws.rows @ x))
        excess = np.maximum(y - ws.upper, ws.lower - y)
        return bool(excess.max() <= _QUICK_ACCEPT * self.params.feasibility_tolerance)

    def _violation(self, p: StackedQP, x: Array) -> str:
        """Empty if `x` is finite and meets every constraint within the tolerance, else what it breaks."""
        tol = self.params.feasibility_tolerance
        if x.shape != (N_Z,) or not np.all(np.isfinite(x)):
            return f"non-finite or mis-shaped solution {x!r}"
        # one pass over lb <= x <= ub, G x <= h, A x = b (as b <= A x <= b)
        y = np.concatenate((x, p.G @ x, p.A @ x))
        excess = np.concatenate((p.lb - x, y[N_Z:] - np.concatenate((p.h, p.b)), p.b - y[N_Z + p.G.shape[0]:]))
        excess[:N_Z] = np.maximum(excess[:N_Z], x - p.ub)
        if excess.max(initial=0.0) <= tol:
            return ""
        worst = {
            "bounds": float(excess[:N_Z].max()),
            "inequalities": float(excess[N_Z: N_Z + p.G.shape[0]].max(initial=0.0)),
            "equalities": float(excess[N_Z + p.G.shape[0]:].max()),
        }
        return ", ".join(f"{k} violated by {v:.3g}" for k, v in worst.items() if v > tol)

    def _failure(self, status: str, reason: str, start: float) -> QPResult:
        return QPResult(np.zeros(9), np.zeros(6), 0.0, status, reason, time.perf_counter() - start)


# --- measurement ------------------------------------------------------------------------------------


def measure_solvers(
    solvers: tuple[tuple[str, str], ...] = (("daqp", "direct"), ("daqp", "qpsolvers"), ("proxqp", "qpsolvers"),
                                            ("osqp", "qpsolvers")),
    n_solves: int = 2000,
    n_walls: int = 20,
    seed: int = 0,
    timer: Callable[[], float] = time.perf_counter,
) -> dict[str, Any]:
    """Per-solve latency of `WholeBodyQP.solve` for each (solver, interface) on realistic ticks.

    The ticks come from a closed loop at 500 Hz with the first solver: the packaged robot
    (`proact.robot.model.RobotModel`, its Jacobian at the current configuration) starts at the
    nominal arm posture among `n_walls` random walls 0.2–2 m from the footprint and integrates
    its own commands; the EE target is a smooth random process (first-order filtered noise with a
    0.5 s time constant, linear speed up to 1 m/s, angular up to 1 rad/s), refreshed at 20 Hz like
    the twist source. Every solver then solves the same ticks, round-robin per tick so that load
    from other processes hits all of them alike. Times include building the matrices and, where
    used, the qpsolvers call; the half-planes are precomputed per tick and timed on their own
    (`halfplanes_us`), as is `build` (`build_us`). Returns `proact.bench.report.latency_summary` (µs)
    plus `quiet_mean_us` (the least mean over blocks of 100 ticks, the cost when other processes
    leave the core alone), failures and the largest |u - u_reference| per solver. `timer` is `time.perf_counter` (wall
    time) or, on a shared machine, `time.thread_time` (this thread's CPU time, which leaves out
    the time other processes hold the core).
    """
    from proact.bench.report import latency_summary
    from proact.robot.model import RobotModel, RobotState

    rng = np.random.default_rng(seed)
    robot = RobotModel()
    footprint = robot.footprint_base
    obstacles = WallObstacles(_random_walls(rng, footprint, n_walls), footprint)
    qps = [WholeBodyQP(QPParams(solver=solver, solver_interface=interface)) for solver, interface in solvers]
    state = RobotState(q_arm=robot.q_arm_nominal.copy(), base_pose=np.zeros(3))
    dt, tau = 0.002, 0.5
    drive = np.zeros(6)
    u_prev = np.zeros(9)
    times: dict[str, list[float]] = {qp.solver: [] for qp in qps}
    diffs: dict[str, list[float]] = {qp.solver: [] for qp in qps}
    failures = dict.fromkeys(times, 0)
    hp_times, build_times, n_rows, alphas = [], [], [], []
    for i in range(n_solves):
        if i % 25 == 0:  # 20 Hz twist source: filtered noise, clipped to 1 m/s and 1 rad/s
            drive += (25 * dt / tau) * (rng.normal(0.0, 1.5, 6) - drive)
            target = np.concatenate((_clip_norm(drive[:3], 1.0), _clip_norm(drive[3:], 1.0)))
        _, J = robot.kinematics(state.q_arm, state.base_pose)
        t0 = timer()
        hp = obstacles.halfplanes(state.base_pose, with_points=True)  # the default program is rotation-aware
        hp_times.append(timer() - t0)
        n_rows.append(len(hp))
        t0 = timer()
        qps[0].build(QPInputs(J, target, u_prev, state.q_arm, robot.q_arm_nominal, hp))
        build_times.append(timer() - t0)
        results = []
        for qp in qps:
            t0 = timer()
            res = qp.solve(J, target, u_prev, state.q_arm, robot.q_arm_nominal, None, hp)
            times[qp.solver].append(timer() - t0)
            failures[qp.solver] += not res.ok
            results.append(res)
        for qp, res in zip(qps, results):
            diffs[qp.solver].append(float(np.max(np.abs(res.u - results[0].u))))
        alphas.append(results[0].alpha)
        u_prev = results[0].u
        state = robot.integrate(state, u_prev, dt)
    skip = min(200, n_solves // 10)  # warm-up: first calls pay for imports and caches

    def summary(seconds: list[float]) -> dict[str, float]:
        # the least mean over blocks of 100 consecutive ticks: the cost when the core is not shared
        blocks = np.asarray(seconds[skip:])[: (len(seconds) - skip) // 100 * 100].reshape(-1, 100)
        quiet = float(blocks.mean(axis=1).min() * 1e6) if blocks.size else float("nan")
        return {**latency_summary(seconds[skip:]), "quiet_mean_us": quiet}

    out: dict[str, Any] = {
        "n_solves": n_solves, "n_walls": n_walls, "mean_halfplanes": float(np.mean(n_rows)),
        "mean_alpha": float(np.mean(alphas)), "halfplanes_us": summary(hp_times), "build_us": summary(build_times),
    }
    for name in times:
        out[name] = {**summary(times[name]), "failures": failures[name], "max_abs_u_diff": float(np.max(diffs[name]))}
    return out


def _clip_norm(x: Array, limit: float) -> Array:
    norm = float(np.linalg.norm(x))
    return x if norm <= limit else x * (limit / norm)


def _random_ball(rng: np.random.Generator, dim: int, radius: float) -> Array:
    direction = rng.normal(size=dim)
    return direction / np.linalg.norm(direction) * radius * rng.uniform() ** (1.0 / dim)


def _random_walls(rng: np.random.Generator, footprint: Array, n: int) -> Array:
    """`n` segments 0.3–1.5 m long whose clearance to the footprint at any pose in the ±0.3 m box is ≥ 0.2 m and ≤ 2 m."""
    from proact.geometry.segments import polygon_segments_distance

    reach = float(np.max(np.linalg.norm(footprint, axis=1))) + 0.3 * math.sqrt(2.0)
    disc = np.array([[reach * math.cos(a), reach * math.sin(a)] for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)])
    walls: list[Array] = []
    while len(walls) < n:
        centre = _random_ball(rng, 2, 3.0)
        angle, length = rng.uniform(0, np.pi), rng.uniform(0.3, 1.5)
        half = 0.5 * length * np.array([math.cos(angle), math.sin(angle)])
        seg = np.stack((centre - half, centre + half))
        if 0.2 <= polygon_segments_distance(disc, seg[None])[0] <= 2.0:
            walls.append(seg)
    return np.array(walls)
