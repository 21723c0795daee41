"""Tests for the whole-body QP: each term alone, the stacked program against other solvers,
behaviour, safety."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon

from proact.control.low_level import LowLevelController
from proact.control.obstacles import (
    CapsuleHalfPlanes,
    ObstacleHalfPlanes,
    WallObstacles,
    footprint_world,
)
from proact.control.params import QPParams
from proact.control.qp import STATUSES, WholeBodyQP
from proact.control.qp_measure import measure_solvers
from proact.control.qp_terms import (
    ALPHA,
    EPS,
    N_Z,
    ArmPostureCost,
    BaseSpeedPolygon,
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
    braking_speed_bound,
)

# the paper's §V values, written out here independently of params.py
W_U = np.array([0.1] * 6 + [0.3] * 3)
W_S = np.array([8.0] * 6 + [30.0, 30.0, 10.0])
W_P = np.array([0.75] * 5 + [0.67])
W_EPS = np.array([30.0, 30.0, 30.0, 15.0, 15.0, 15.0])
U_MAX = np.array([0.75, 1.0, 1.0, 1.0, 1.0, 1.0, 0.8, 0.8, 1.5])
EPS_MAX = np.array([0.015] * 3 + [0.05] * 3)
V_MAX, KAPPA, W_ALPHA = 0.8, 0.5, 2.0
KAPPA_BODY = 2.0  # the gain of the rows that are not the paper's (the turning footprint, the parts)
FOOTPRINT = np.array([[0.5, 0.35], [-0.5, 0.35], [-0.5, -0.35], [0.5, -0.35]])
Q_NOM = np.array([1.3, -1.2, 2.1, -0.9, 1.3, 0.0])
TOL = 1e-6
#: The paper's wall rows (base translation only), `--paper-walls`: what the tests of the paper's
#: obstacle constraint use (the default program is rotation-aware, with robot-part rows).
PAPER = QPParams.paper()


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def arm_like_jacobian(rng: np.random.Generator, arm_xy: bool = True) -> np.ndarray:
    """A 6x9 EE body Jacobian with a well-conditioned arm block and the true base-column structure.

    Base columns: the EE body twist of a base twist (v_x, v_y, ω_z) is Ad(T_ee_base) of it, i.e.
    R^T e_x, R^T e_y (linear) and R^T (e_z × p), R^T e_z for ω_z, with R, p the EE in the base
    frame. With `arm_xy` False the arm cannot move the EE in base x/y (so only the base can).
    """
    U_, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V_, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    arm = U_ @ np.diag(rng.uniform(0.3, 1.5, 6)) @ V_.T
    R = random_rotation(rng) if arm_xy else np.eye(3)
    p = np.array([rng.uniform(0.6, 1.1), rng.uniform(-0.3, 0.3), rng.uniform(0.8, 1.2)])
    if not arm_xy:
        arm[:2] = 0.0
    base = np.zeros((6, 3))
    base[:3, 0], base[:3, 1] = R.T @ [1.0, 0.0, 0.0], R.T @ [0.0, 1.0, 0.0]
    base[:3, 2], base[3:, 2] = R.T @ np.cross([0.0, 0.0, 1.0], p), R.T @ [0.0, 0.0, 1.0]
    return np.hstack((arm, base))


def random_inputs(rng: np.random.Generator, n_halfplanes: int = 5) -> QPInputs:
    normals = rng.normal(size=(n_halfplanes, 2))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return QPInputs(
        jacobian=arm_like_jacobian(rng),
        twist_ee_target=rng.normal(size=6) * 0.5,
        u_prev=rng.uniform(-1, 1, 9) * U_MAX,
        q_arm=Q_NOM + rng.normal(size=6),
        q_arm_nominal=Q_NOM,
        # closest footprint points too: the default program is rotation-aware
        halfplanes=ObstacleHalfPlanes(
            normals,
            rng.uniform(0.0, 1.5, n_halfplanes),
            rng.uniform(-1.0, 1.0, (n_halfplanes, 2)) * FOOTPRINT[0],
        ),
    )


def quadratic(H: np.ndarray, c: np.ndarray, z: np.ndarray) -> float:
    return float(0.5 * z @ H @ z + c @ z)


def z_of(res) -> np.ndarray:
    return np.concatenate((res.u, res.epsilon, [res.alpha]))


def solve_loop(
    qp: WholeBodyQP, J, target, obstacles, pose=(0.0, 0.0, 0.0), ticks=600, q_arm=Q_NOM, u0=None
):
    """Closed loop on the QP alone (J and pose fixed): u_prev is the previous command."""
    u = np.zeros(9) if u0 is None else np.asarray(u0, dtype=float)
    for _ in range(ticks):
        res = qp.solve(
            QPInputs(
                J,
                target,
                u,
                q_arm,
                Q_NOM,
                obstacles,
                base_pose=np.array(pose),
                footprint_base=FOOTPRINT,
            )
        )
        assert res.status == "ok", res.reason
        u = res.u
    return res


def largest_feasible_scale(J: np.ndarray, target: np.ndarray) -> float:
    """max α s.t. J u - α target - ε = 0 under the box, slack and speed-polygon limits (an LP)."""
    from scipy.optimize import linprog

    G, h = BaseSpeedPolygon(V_MAX, 16).compute_qp_inequalities(None)  # type: ignore[arg-type]
    A_eq = np.hstack((J, -np.eye(6), -target[:, None]))
    bounds = [(-m, m) for m in U_MAX] + [(-m, m) for m in EPS_MAX] + [(0.0, None)]
    cost = np.zeros(N_Z)
    cost[ALPHA] = -1.0
    lp = linprog(cost, A_ub=G, b_ub=h, A_eq=A_eq, b_eq=np.zeros(6), bounds=bounds, method="highs")
    assert lp.status == 0
    return float(lp.x[ALPHA])


# --------------------------------------------------------------------------- parameters


def test_params_defaults_are_the_papers():
    p = QPParams()
    np.testing.assert_array_equal(p.W_u_diag, W_U)
    np.testing.assert_array_equal(p.W_s_diag, W_S)
    np.testing.assert_array_equal(p.W_p_diag, W_P)
    np.testing.assert_array_equal(p.W_eps_diag, W_EPS)
    np.testing.assert_array_equal(p.u_max, U_MAX)
    np.testing.assert_array_equal(p.u_min, -U_MAX)
    np.testing.assert_array_equal(p.eps_max, EPS_MAX)
    assert (p.w_alpha, p.v_max, p.kappa, p.kappa_body) == (W_ALPHA, V_MAX, KAPPA, KAPPA_BODY)
    assert p.kappa_footprint == KAPPA_BODY and QPParams.paper().kappa_footprint == KAPPA
    assert (
        p.near_distance == pytest.approx(V_MAX / KAPPA)
        and QPParams(obstacle_near_distance=2.0).near_distance == 2.0
    )
    assert p.interface == "direct" and QPParams(solver="proxqp").interface == "qpsolvers"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"W_u_diag": (0.1,) * 8}, "W_u_diag"),
        ({"W_eps_diag": (30.0, 30.0, 30.0, 15.0, 15.0, 0.0)}, "W_eps_diag"),
        ({"u_max": (1.0,) * 8 + (np.nan,)}, "u_max"),
        ({"W_u_diag": (0.0,) * 9, "W_s_diag": (0.0,) * 9}, "zero weight"),
        ({"kappa": 0.0}, "kappa"),
        ({"kappa_body": -1.0}, "kappa_body"),
        ({"obstacle_near_distance": 0.0}, "obstacle_near_distance"),
        ({"v_max": -1.0}, "v_max"),
        ({"alpha_regularization": 0.0}, "alpha_regularization"),
        ({"speed_polygon_sides": 3}, "speed_polygon_sides"),
        ({"solver": "no_such_solver"}, "solver"),
        ({"solver": "osqp", "solver_interface": "direct"}, "solver_interface"),
        ({"solver_interface": "ros"}, "solver_interface"),
        ({"obstacle_rotation_aware": "yes"}, "obstacle_rotation_aware"),
        ({"obstacle_brake_decel": 0.0}, "obstacle_brake_decel"),
        ({"obstacle_brake_decel": np.inf}, "obstacle_brake_decel"),
        ({"obstacle_brake_delay": -0.01}, "obstacle_brake_delay"),
        ({"obstacle_brake_delay": True}, "obstacle_brake_delay"),
    ],
)
def test_params_reject_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        QPParams(**kwargs)


def test_params_from_mapping():
    assert QPParams.from_mapping({"kappa": 0.25}).kappa == 0.25
    with pytest.raises(ValueError, match=r"study\.yaml.*kapa"):
        QPParams.from_mapping({"kapa": 0.25}, source="study.yaml")


# --------------------------------------------------------------------------- each term alone


def test_command_magnitude_cost_is_the_norm():
    rng = np.random.default_rng(0)
    term, inputs = CommandMagnitudeCost(tuple(W_U)), random_inputs(rng)
    H, c = term.compute_qp_objective(inputs)
    for z in rng.normal(size=(5, N_Z)):
        assert quadratic(H, c, z) == pytest.approx(np.sum((W_U * z[U]) ** 2), rel=1e-12)


def test_command_smoothing_cost_is_the_norm_up_to_a_constant():
    rng = np.random.default_rng(1)
    term, inputs = CommandSmoothingCost(tuple(W_S)), random_inputs(rng)
    H, c = term.compute_qp_objective(inputs)
    constant = np.sum((W_S * inputs.u_prev) ** 2)
    for z in rng.normal(size=(5, N_Z)):
        assert quadratic(H, c, z) + constant == pytest.approx(
            np.sum((W_S * (z[U] - inputs.u_prev)) ** 2), rel=1e-12
        )


def test_arm_posture_cost_is_the_norm_around_the_clipped_command():
    rng = np.random.default_rng(2)
    term, inputs = ArmPostureCost(tuple(W_P), gain=1.0, velocity_max=0.3), random_inputs(rng)
    H, c = term.compute_qp_objective(inputs)
    qdot_posture = np.clip(1.0 * (Q_NOM - inputs.q_arm), -0.3, 0.3)
    constant = np.sum((W_P * qdot_posture) ** 2)
    for z in rng.normal(size=(5, N_Z)):
        expected = np.sum((W_P * (z[:6] - qdot_posture)) ** 2)
        assert quadratic(H, c, z) + constant == pytest.approx(expected, rel=1e-12)
    assert np.all(H[6:, :] == 0.0) and np.all(H[:, 6:] == 0.0)  # arm joints only


def test_posture_velocity_is_proportional_then_clipped():
    term = ArmPostureCost(tuple(W_P), gain=2.0, velocity_max=0.3)
    q = Q_NOM + np.array([0.01, -0.05, 1.0, -1.0, 0.0, 0.15])
    np.testing.assert_allclose(term.posture_velocity(q, Q_NOM), [-0.02, 0.1, -0.3, 0.3, 0.0, -0.3])


def test_twist_slack_cost_and_scale_reward():
    rng = np.random.default_rng(3)
    inputs = random_inputs(rng)
    H_e, c_e = TwistSlackCost(tuple(W_EPS)).compute_qp_objective(inputs)
    H_a, c_a = TwistScaleReward(W_ALPHA, 1e-6).compute_qp_objective(inputs)
    for z in rng.normal(size=(5, N_Z)):
        assert quadratic(H_e, c_e, z) == pytest.approx(np.sum((W_EPS * z[EPS]) ** 2), rel=1e-12)
        assert quadratic(H_a, c_a, z) == pytest.approx(
            -W_ALPHA * z[ALPHA] + 1e-6 * z[ALPHA] ** 2, rel=1e-12
        )


def test_twist_tracking_constraint_encodes_the_equation():
    rng = np.random.default_rng(4)
    inputs = random_inputs(rng)
    A, b = TwistTrackingConstraint().compute_qp_equalities(inputs)
    for z in rng.normal(size=(5, N_Z)):
        expected = inputs.jacobian @ z[U] - z[ALPHA] * inputs.twist_ee_target - z[EPS]
        np.testing.assert_allclose(A @ z - b, expected, atol=1e-14)


def test_bound_terms_bound_only_their_block():
    lb, ub = CommandLimits(tuple(-U_MAX), tuple(U_MAX)).compute_qp_bounds()
    np.testing.assert_array_equal(lb[U], -U_MAX)
    np.testing.assert_array_equal(ub[U], U_MAX)
    assert np.all(np.isinf(lb[9:])) and np.all(np.isinf(ub[9:]))
    lb, ub = SlackLimits(tuple(EPS_MAX)).compute_qp_bounds()
    np.testing.assert_array_equal(ub[EPS], EPS_MAX)
    np.testing.assert_array_equal(lb[EPS], -EPS_MAX)
    assert np.isinf(lb[:9]).all() and np.isinf(ub[ALPHA])
    lb, ub = ScaleLimits().compute_qp_bounds()
    assert (lb[ALPHA], ub[ALPHA]) == (0.0, 1.0) and np.isinf(lb[:ALPHA]).all()


@pytest.mark.parametrize("sides", [4, 16, 30])
def test_base_speed_polygon_is_inscribed(sides):
    G, h = BaseSpeedPolygon(V_MAX, sides).compute_qp_inequalities(None)  # type: ignore[arg-type]
    assert np.all(G[:, :6] == 0.0) and np.all(G[:, 8:] == 0.0)
    # the largest speed allowed in direction θ is min_k h_k / (g_k · d) over rows facing d
    theta = np.linspace(0, 2 * np.pi, 3601)
    d = np.stack((np.cos(theta), np.sin(theta)), axis=1)
    proj = d @ G[:, 6:8].T
    reach = np.min(np.where(proj > 1e-12, h / np.where(proj > 1e-12, proj, 1.0), np.inf), axis=1)
    assert reach.max() <= V_MAX * (1 + 1e-12)
    assert reach.min() >= V_MAX * np.cos(np.pi / sides) * (1 - 1e-12)
    if sides % 4 == 0:  # vertices on the axes: pure v_x or v_y reaches v_max
        np.testing.assert_allclose(reach[[0, 900, 1800, 2700]], V_MAX, rtol=1e-12)


def test_obstacle_constraint_encodes_the_half_planes():
    rng = np.random.default_rng(5)
    inputs = random_inputs(rng, n_halfplanes=7)
    G, h = ObstacleConstraint(KAPPA).compute_qp_inequalities(inputs)
    hp = inputs.halfplanes
    for z in rng.normal(size=(20, N_Z)):
        v = z[6:8]
        np.testing.assert_array_equal(G @ z <= h, hp.normals_base @ v >= -KAPPA * hp.clearances)
    np.testing.assert_allclose(G @ z - h, -(hp.normals_base @ z[6:8]) - KAPPA * hp.clearances)


def test_stacked_problem_sums_the_pieces_and_is_strictly_convex():
    rng = np.random.default_rng(6)
    qp, inputs = WholeBodyQP(), random_inputs(rng)
    p = qp.build(inputs)
    H_sum = sum(t.compute_qp_objective(inputs)[0] for t in qp.objectives)
    c_sum = sum(t.compute_qp_objective(inputs)[1] for t in qp.objectives)
    np.testing.assert_allclose(p.H, H_sum)
    np.testing.assert_allclose(p.c, c_sum)
    np.testing.assert_array_equal(p.H, p.H.T)
    assert np.linalg.eigvalsh(p.H).min() > 0.0
    # the constant Hessian sum is built once and shared read-only
    again = qp.build(random_inputs(rng))
    assert again.H is p.H and not p.H.flags.writeable
    assert p.G.shape == (16 + 5, N_Z) and p.A.shape == (6, N_Z)
    np.testing.assert_array_equal(p.lb[U], -U_MAX)
    np.testing.assert_array_equal(p.ub[EPS], EPS_MAX)


# --------------------------------------------------------------------------- optimality


@pytest.mark.parametrize("seed", range(8))
def test_solution_is_the_optimum_found_by_other_solvers(seed):
    rng = np.random.default_rng(100 + seed)
    inputs = random_inputs(rng, n_halfplanes=8)
    inputs = inputs._replace(twist_ee_target=inputs.twist_ee_target * 3.0)  # some limits active
    qp = WholeBodyQP()
    res = qp.solve(inputs)
    assert res.status == "ok", res.reason
    z = z_of(res)
    p = qp.build(inputs)
    # ProxQP through qpsolvers, with its own KKT certificate
    problem = qpsolvers.Problem(p.H, p.c, p.G, p.h, p.A, p.b, p.lb, p.ub)
    ref = qpsolvers.solve_problem(
        problem, solver="proxqp", backend="dense", eps_abs=1e-10, eps_rel=0.0
    )
    assert ref.found and ref.is_optimal(1e-7)
    np.testing.assert_allclose(z, ref.x, atol=1e-6)
    # z is feasible (checked by solve) and no worse than the reference, up to what the reference's
    # own constraint violation r can buy: at most sum |multipliers| * r below the true optimum
    slack = (
        np.abs(ref.y).sum() + np.abs(ref.z).sum() + np.abs(ref.z_box).sum()
    ) * ref.primal_residual()
    assert quadratic(p.H, p.c, z) <= quadratic(p.H, p.c, ref.x) + slack + 1e-12 * abs(
        quadratic(p.H, p.c, z)
    )
    # and the same stack solved by OSQP and ProxQP through WholeBodyQP
    for solver in ("osqp", "proxqp"):
        other = WholeBodyQP(solver=solver).solve(inputs)
        assert other.status == "ok", other.reason
        np.testing.assert_allclose(z_of(other), z, atol=1e-6)


# --------------------------------------------------------------------------- behaviour


def test_small_feasible_target_is_tracked_fully():
    rng = np.random.default_rng(7)
    J = arm_like_jacobian(rng)
    target = np.array([0.15, -0.05, 0.03, 0.1, 0.0, -0.1])
    res = solve_loop(WholeBodyQP(), J, target, ObstacleHalfPlanes.empty())
    assert res.alpha == pytest.approx(1.0, abs=1e-9)
    # J u = target + ε, and the slack is a small fraction of what it may be
    np.testing.assert_allclose(J @ res.u, target + res.epsilon, atol=1e-9)
    assert np.all(np.abs(res.epsilon) <= 0.1 * EPS_MAX)


def test_target_beyond_the_limits_is_scaled_not_distorted():
    rng = np.random.default_rng(8)
    J = arm_like_jacobian(rng)
    direction = np.array([0.8, 0.4, -0.2, 0.0, 0.6, 0.2])
    # twice the largest twist in this direction that the limits allow (even with all the slack)
    target = 2.0 * largest_feasible_scale(J, direction) * direction
    assert largest_feasible_scale(J, target) == pytest.approx(0.5, rel=1e-9)
    res = solve_loop(WholeBodyQP(), J, target, ObstacleHalfPlanes.empty(), ticks=2000)
    assert 0.0 < res.alpha <= 0.5 + 1e-9
    achieved = J @ res.u
    # the achieved twist is α · target up to the bounded slack: the direction is kept
    np.testing.assert_allclose(achieved, res.alpha * target + res.epsilon, atol=1e-9)
    assert np.all(np.abs(res.epsilon) <= EPS_MAX + TOL)
    cosine = achieved @ target / (np.linalg.norm(achieved) * np.linalg.norm(target))
    assert cosine > 0.99


def test_obstacle_limits_the_approach_and_not_the_motion_along_the_wall():
    rng = np.random.default_rng(9)
    J = arm_like_jacobian(rng, arm_xy=False)  # only the base moves the EE in x, y
    wall = np.array([[[0.7, -3.0], [0.7, 3.0]]])  # 0.2 m in front of the base
    h = 0.2
    toward = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    res = solve_loop(WholeBodyQP(PAPER), J, toward, wall)
    approach = res.u[6]  # n = (-1, 0): n·v = -v_x
    assert -approach >= -KAPPA * h - TOL
    assert approach == pytest.approx(KAPPA * h, abs=1e-4)  # active: as fast as allowed
    assert res.alpha < 0.5
    along = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    with_wall = solve_loop(WholeBodyQP(PAPER), J, along, wall)
    free = solve_loop(WholeBodyQP(PAPER), J, along, ObstacleHalfPlanes.empty())
    np.testing.assert_allclose(with_wall.u, free.u, atol=1e-9)
    assert with_wall.alpha == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(J @ with_wall.u, along + with_wall.epsilon, atol=1e-9)


def test_base_speed_never_exceeds_v_max():
    rng = np.random.default_rng(10)
    J = arm_like_jacobian(rng, arm_xy=False)
    qp = WholeBodyQP()
    for angle in np.linspace(0, 2 * np.pi, 9):
        heading = np.array([np.cos(angle), np.sin(angle)])
        target = np.concatenate((2.0 * heading, np.zeros(4)))
        u0 = np.concatenate((np.zeros(6), 0.7 * heading, [0.0]))  # start near the steady state
        res = solve_loop(qp, J, target, ObstacleHalfPlanes.empty(), ticks=400, u0=u0)
        speed = np.linalg.norm(res.u[6:8])
        assert speed <= V_MAX + TOL
        assert speed >= V_MAX * np.cos(np.pi / 16) - 1e-3  # pressed against the polygon


# --------------------------------------------------------------------------- safety


def expect_zero(res, status: str) -> None:
    assert res.status == status, res.reason
    assert res.reason
    np.testing.assert_array_equal(res.u, np.zeros(9))
    np.testing.assert_array_equal(res.epsilon, np.zeros(6))
    assert res.alpha == 0.0


def inputs_of(args: list) -> QPInputs:
    """`QPInputs` from `good_args`' list [J, target, u_prev, q_arm, q_arm_nominal, base_pose, walls
    or half-planes, footprint] (a list, so that one entry at a time can be spoilt by index)."""
    J, target, u_prev, q_arm, q_nom, pose, obstacles, *footprint = args
    return QPInputs(
        J,
        target,
        u_prev,
        q_arm,
        q_nom,
        obstacles,
        base_pose=pose,
        footprint_base=footprint[0] if footprint else None,
    )


def good_args(rng: np.random.Generator) -> list:
    return [
        arm_like_jacobian(rng),
        rng.normal(size=6) * 0.3,
        np.zeros(9),
        Q_NOM.copy(),
        Q_NOM.copy(),
        np.zeros(3),
        np.array([[[1.0, -1.0], [1.0, 1.0]]]),
        FOOTPRINT.copy(),
    ]


@pytest.mark.parametrize("index", range(8))
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_gives_zero_command(index, bad):
    rng = np.random.default_rng(11)
    args = good_args(rng)
    args[index] = np.array(args[index], dtype=float)
    args[index].flat[rng.integers(args[index].size)] = bad
    expect_zero(WholeBodyQP().solve(inputs_of(args)), "non_finite_input")


def test_non_finite_halfplanes_give_zero_command():
    rng = np.random.default_rng(12)
    args = good_args(rng)
    args[6] = ObstacleHalfPlanes(np.array([[1.0, 0.0]]), np.array([np.nan]), np.zeros((1, 2)))
    expect_zero(WholeBodyQP().solve(inputs_of(args)), "non_finite_input")


def test_unreachable_half_plane_is_infeasible():
    rng = np.random.default_rng(13)
    args = good_args(rng)
    # a negative clearance asks for v_x >= 5 m/s, beyond u_max: no feasible point, zero included
    args[6] = ObstacleHalfPlanes(np.array([[1.0, 0.0]]), np.array([-10.0]), np.zeros((1, 2)))
    for solver in ("daqp", "proxqp"):
        expect_zero(WholeBodyQP(solver=solver).solve(inputs_of(args)), "infeasible")


def test_invalid_solver_output_is_rejected():
    rng = np.random.default_rng(14)
    qp = WholeBodyQP()
    qp._backend = lambda ws: (np.full(N_Z, 0.5), "")  # breaks ε and the speed polygon
    expect_zero(qp.solve(inputs_of(good_args(rng))), "solver_failure")

    def raising(p):
        raise ArithmeticError("solver blew up")

    qp._backend = raising
    res = qp.solve(inputs_of(good_args(rng)))
    expect_zero(res, "solver_failure")
    assert "blew up" in res.reason


def test_wrong_shapes_raise_value_error():
    rng = np.random.default_rng(15)
    args = good_args(rng)
    args[0] = np.zeros((6, 8))
    with pytest.raises(ValueError, match="jacobian"):
        WholeBodyQP().solve(inputs_of(args))
    args = good_args(rng)
    args[7] = None
    with pytest.raises(ValueError, match="footprint_base"):
        WholeBodyQP().solve(inputs_of(args))


def test_raw_walls_equal_precomputed_halfplanes_and_follow_changes():
    rng = np.random.default_rng(16)
    args = good_args(rng)
    qp = WholeBodyQP()
    walls = np.array([[[0.6, -1.0], [0.6, 1.0]], [[-3.0, 0.5], [3.0, 0.5]]])
    args[1] = np.array([0.5, 0.2, 0.0, 0.0, 0.0, 0.0])
    args[6] = walls
    from_walls = qp.solve(inputs_of(args))
    near = QPParams().near_distance_for(float(np.linalg.norm(FOOTPRINT, axis=1).max()))
    hp = WallObstacles(walls, FOOTPRINT, near).halfplanes(args[5], with_points=True)
    from_hp = qp.solve(inputs_of([*args[:6], hp]))
    np.testing.assert_array_equal(from_walls.u, from_hp.u)
    walls[:] += 10.0  # moved in place: the cached geometry must not be reused
    moved = qp.solve(inputs_of(args))
    free = qp.solve(inputs_of([*args[:6], ObstacleHalfPlanes.empty()]))
    np.testing.assert_array_equal(moved.u, free.u)


def test_solver_choice_is_reported():
    assert WholeBodyQP().solver == "daqp"
    assert WholeBodyQP(solver="proxqp").solver == "proxqp (qpsolvers)"
    assert WholeBodyQP(QPParams(solver_interface="qpsolvers")).solver == "daqp (qpsolvers)"
    assert set(STATUSES) == {"ok", "infeasible", "solver_failure", "non_finite_input"}


def test_measure_solvers_runs_and_solvers_agree():
    out = measure_solvers(n_solves=60, n_walls=10)
    for name in ("daqp", "daqp (qpsolvers)", "proxqp (qpsolvers)", "osqp (qpsolvers)"):
        assert out[name]["failures"] == 0
        assert out[name]["max_abs_u_diff"] < 1e-5
        assert out[name]["p50_us"] > 0


# --------------------------------------------------------------------------- properties


def random_scene(rng: np.random.Generator):
    """Walls around a random base pose: some far, some near, some touching or crossing the
    footprint."""
    pose = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi)])
    n = int(rng.integers(0, 25))
    centres = pose[:2] + rng.uniform(-2.5, 2.5, size=(n, 2))
    angles = rng.uniform(0, np.pi, n)
    half = (
        0.5 * rng.uniform(0.0, 3.0, n)[:, None] * np.stack((np.cos(angles), np.sin(angles)), axis=1)
    )
    return pose, np.stack((centres - half, centres + half), axis=1).reshape(n, 2, 2)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    target_scale=st.floats(0.0, 2.0),
    random_prev=st.booleans(),
    generic_jacobian=st.booleans(),
)
def test_property_limits_and_walls_hold(seed, target_scale, random_prev, generic_jacobian):
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(6, 9)) if generic_jacobian else arm_like_jacobian(rng)
    target = np.concatenate((rng.normal(size=3), rng.normal(size=3)))
    target *= target_scale / max(np.linalg.norm(target), 1e-12)
    u_prev = rng.uniform(-1, 1, 9) * U_MAX if random_prev else np.zeros(9)
    q_arm = Q_NOM + rng.normal(size=6)
    pose, walls = random_scene(rng)
    res = WholeBodyQP(PAPER).solve(
        QPInputs(J, target, u_prev, q_arm, Q_NOM, walls, base_pose=pose, footprint_base=FOOTPRINT)
    )
    assert res.status == "ok", res.reason  # zero is always feasible, so a solution must come back
    assert np.all(np.abs(res.u) <= U_MAX + TOL)
    assert np.linalg.norm(res.u[6:8]) <= V_MAX + TOL
    assert np.all(np.abs(res.epsilon) <= EPS_MAX + TOL) and -TOL <= res.alpha <= 1 + TOL
    np.testing.assert_allclose(J @ res.u, res.alpha * target + res.epsilon, atol=1e-6)
    # independent check with shapely: translating the footprint by v dt opens or closes each wall's
    # clearance at a rate of at least -κ h (the paper's constraint is on translation only)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    v_world = np.array([[c, -s], [s, c]]) @ res.u[6:8]
    base = footprint_world(FOOTPRINT, pose)
    dt = 1e-7
    for wall in walls:
        shp_wall = (
            LineString(wall)
            if not np.array_equal(wall[0], wall[1])
            else LineString([wall[0], wall[0] + 1e-12])
        )
        h = Polygon(base).distance(shp_wall)
        if h < 0.05:
            continue  # touching walls are checked through n·v >= 0 below; FD is unreliable there
        rate = (Polygon(base + dt * v_world).distance(shp_wall) - h) / dt
        assert rate >= -KAPPA * h - 1e-5 - 2 * dt * V_MAX**2 / h
    hp = WallObstacles(walls, FOOTPRINT, QPParams().near_distance).halfplanes(pose)
    assert np.all(hp.normals_base @ res.u[6:8] >= -KAPPA * hp.clearances - TOL)


finite_or_not = st.sampled_from([np.nan, np.inf, -np.inf, 1.0])


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    index=st.integers(0, 7),
    bad=finite_or_not,
    use_halfplanes=st.booleans(),
)
def test_property_never_raises_on_numbers(seed, index, bad, use_halfplanes):
    rng = np.random.default_rng(seed)
    args = good_args(rng)
    if use_halfplanes and index in (5, 7):
        index = 6
    if use_halfplanes:
        pose, walls = random_scene(rng)
        args[5] = pose
        args[6] = WallObstacles(walls, FOOTPRINT).halfplanes(pose, with_points=True)
        if index == 6:
            hp = args[6]
            args[6] = ObstacleHalfPlanes(
                np.vstack((hp.normals_base, [[1.0, 0.0]])),
                np.append(hp.clearances, bad),
                np.vstack((hp.points_base, [[0.0, 0.0]])),
            )
    if not (use_halfplanes and index == 6) and not np.isfinite(bad):
        args[index] = np.array(args[index], dtype=float)
        args[index].flat[rng.integers(args[index].size)] = bad
    res = WholeBodyQP().solve(inputs_of(args))
    if np.isfinite(bad):
        assert res.status == "ok", res.reason
    else:
        expect_zero(res, "non_finite_input")


def test_defaults_can_be_replaced_per_instance():
    p = dataclasses.replace(QPParams(), kappa=0.25, speed_polygon_sides=8)
    qp = WholeBodyQP(p)
    assert qp.params.kappa == 0.25 and qp.inequalities[0].sides == 8
    assert qp.params.near_distance == pytest.approx(V_MAX / 0.25)  # follows κ unless set explicitly


# --------------------------------------------------------------------------- the 500 Hz fast path


def random_halfplanes(rng: np.random.Generator, k: int, with_points: bool) -> ObstacleHalfPlanes:
    normals = rng.normal(size=(k, 2))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    clearances = rng.uniform(0.0, 1.5, k)
    clearances[rng.uniform(size=k) < 0.2] = 0.0  # touching rows
    points = rng.uniform(-0.5, 0.5, (k, 2)) if with_points else None
    return ObstacleHalfPlanes(normals, clearances, points)


def random_capsule_rows(rng: np.random.Generator, k: int) -> CapsuleHalfPlanes:
    """Robot-part rows a·u >= -κh with the structure of n·J_P: base xy columns a unit vector turned
    by the yaw."""
    rates = rng.normal(size=(k, 9)) * 0.5
    normals = rng.normal(size=(k, 2))
    rates[:, 6:8] = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    clearances = rng.uniform(0.0, 1.5, k)
    clearances[rng.uniform(size=k) < 0.2] = 0.0
    return CapsuleHalfPlanes(rates, clearances, rng.integers(0, 8, k), rng.integers(0, 12, k))


@settings(max_examples=120, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(0, 9),
    rotation_aware=st.booleans(),
    repeat=st.booleans(),
    n_capsules=st.integers(0, 12),
)
def test_property_reused_workspace_is_a_fresh_build_bit_for_bit(
    seed, k, rotation_aware, repeat, n_capsules
):
    """The tick's cached workspace, rewritten tick after tick, holds exactly what a fresh `build` of
    the same inputs holds (footprint and robot-part rows included: no stale entry survives), and
    DAQP solves both the same."""
    from proact.control.qp_workspace import QPWorkspace

    rng = np.random.default_rng(seed)
    qp = WholeBodyQP(QPParams(obstacle_rotation_aware=rotation_aware))
    for _ in range(3 if repeat else 1):  # a reused workspace is fully rewritten
        inputs = random_inputs(rng)._replace(
            halfplanes=random_halfplanes(rng, k, rotation_aware),
            u_prev=rng.uniform(-1, 1, 9) * U_MAX * rng.integers(0, 2),
            capsules=random_capsule_rows(rng, n_capsules),
        )
        ws = qp.workspace(inputs)
        ref = qp.build(inputs)
        for name, a, b in zip(ws.problem._fields, ws.problem, ref, strict=True):
            assert a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
        fresh = QPWorkspace(
            ref.H,
            ref.lb,
            ref.ub,
            qp.objectives,
            qp.inequalities,
            qp.equalities,
            (16, k, n_capsules),
            (6,),
        )
        fresh.write(inputs)
        x_ws, what = qp._backend(ws)
        x_fresh, what_fresh = qp._backend(fresh)
        assert what == what_fresh
        if x_fresh is not None:
            np.testing.assert_array_equal(x_ws, x_fresh)


def test_each_term_writes_only_its_block():
    """A term's `compute_qp_*` (its piece alone) is its block of the stacked program."""
    rng = np.random.default_rng(21)
    qp = WholeBodyQP()
    inputs = random_inputs(rng)._replace(
        halfplanes=random_halfplanes(rng, 4, True), capsules=random_capsule_rows(rng, 3)
    )
    p = qp.build(inputs)
    blocks = [term.compute_qp_inequalities(inputs) for term in qp.inequalities]
    np.testing.assert_array_equal(p.G, np.vstack([G for G, _ in blocks]))
    np.testing.assert_array_equal(p.h, np.concatenate([h for _, h in blocks]))
    A, b = qp.equalities[0].compute_qp_equalities(inputs)
    np.testing.assert_array_equal(p.A, A)
    np.testing.assert_array_equal(p.b, b)
    c = np.zeros(N_Z)
    for term in qp.objectives:
        c = c + term.compute_qp_objective(inputs)[1]
    np.testing.assert_array_equal(p.c, c)


def test_daqp_leaves_the_workspace_untouched():
    """The workspace is reused tick after tick, its constant blocks written once: DAQP must not
    write into the arrays it is given (true of daqp 0.11; this guards an upgrade)."""
    rng = np.random.default_rng(16)
    qp = WholeBodyQP()
    for k in (0, 3, 3, 8):
        inputs = random_inputs(rng)._replace(halfplanes=random_halfplanes(rng, k, True))
        ws = qp.workspace(inputs)
        before = [a.copy() for a in (ws.rows, ws.upper, ws.lower, ws.sense, ws.c, ws.H)]
        x, what = qp._backend(ws)
        assert x is not None, what
        for a, b in zip((ws.rows, ws.upper, ws.lower, ws.sense, ws.c, ws.H), before, strict=True):
            np.testing.assert_array_equal(a, b)


def test_stock_layers_are_replaced_the_public_way():
    """A layer whose public entry point is overridden is called through it, not through the fast
    path."""
    from proact.control.admittance import AdmittanceLayer

    class Doubling(AdmittanceLayer):
        def update(self, wrench_ee_raw, twist_ee_nominal):
            return 2.0 * super().update(wrench_ee_raw, twist_ee_nominal)

    walls = np.array([[[2.0, -1.0], [2.0, 1.0]]])
    stock, custom = LowLevelController(walls=walls), LowLevelController(walls=walls)
    custom.admittance = Doubling()
    q, pose, nominal = (
        stock.robot.q_arm_nominal.copy(),
        np.zeros(3),
        np.array([0.05, 0, 0, 0, 0, 0]),
    )
    for _ in range(3):
        a, b = stock.tick(q, pose, np.zeros(6), nominal), custom.tick(q, pose, np.zeros(6), nominal)
    np.testing.assert_array_equal(b.twist_ee_target, 2.0 * a.twist_ee_target)


def test_quick_feasibility_check_defers_to_the_full_one():
    from proact.control.qp import _violation

    rng = np.random.default_rng(17)
    qp = WholeBodyQP()
    inputs = random_inputs(rng)
    ws = qp.workspace(inputs)
    x, _ = qp._backend(ws)
    assert ws.max_excess(x) <= TOL and _violation(ws.problem, x, TOL) == ""
    assert ws.max_excess(np.full(N_Z, 0.5)) > TOL and _violation(ws.problem, np.full(N_Z, 0.5), TOL)
    assert np.isnan(ws.max_excess(np.full(N_Z, np.nan))) and _violation(
        ws.problem, np.full(N_Z, np.nan), TOL
    )


def scripted_inputs(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Smoothly varying raw wrenches and nominal twists: pushes toward -y, turns, rests."""
    out, wrench, nominal = [], np.zeros(6), np.zeros(6)
    for k in range(n):
        if k % 50 == 0:
            wrench = np.array(
                [
                    rng.normal(0, 10),
                    -25.0 * rng.uniform(0.5, 1.5),
                    rng.normal(0, 3),
                    0.0,
                    0.0,
                    rng.normal(0, 3),
                ]
            ) * (k % 200 < 150)
            nominal = np.concatenate((rng.normal(0, 0.1, 3), rng.normal(0, 0.1, 3)))
        out.append((wrench + rng.normal(0, 1, 6), nominal))
    return out


def reference_tick(
    ref: LowLevelController, q_arm, base_pose, wrench, nominal
) -> tuple[np.ndarray, str, float]:
    """The tick through the public, validating entry points only (what `tick` did before its fast
    path)."""
    target = ref.admittance.update(wrench, nominal)
    _, J = ref.robot.kinematics(q_arm, base_pose)
    res = ref.qp.solve(
        QPInputs(
            J,
            target,
            ref.u_prev,
            q_arm,
            ref.robot.q_arm_nominal,
            ref.walls,
            ref.capsule_halfplanes(q_arm, base_pose),
            base_pose,
            ref.robot.footprint_base,
        )
    )
    ref.u_prev = res.u if res.ok else np.zeros(9)
    return res.u, res.status, res.alpha


#: The container (0.678 x 0.388 x 0.464 m) held at its -x end face by the cup (z into the object,
#: y up), 0.16 m above its centre: the grasp of `proact.sim.episode` for the robot at end B.
CONTAINER_SIZE = (0.678, 0.388, 0.464)


def container_grasp() -> np.ndarray:
    T_obj_cup = np.eye(4)
    T_obj_cup[:3, :3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    T_obj_cup[:3, 3] = (-0.5 * CONTAINER_SIZE[0], 0.0, 0.16)
    return np.linalg.inv(T_obj_cup)


@pytest.mark.parametrize("variant", ["paper", "rotation_aware", "default", "default_carrying"])
def test_tick_fast_path_equals_the_validating_path(variant):
    """500 ticks pushed into a wall and turned, starting with a corner 9 mm inside it (so the
    touching rows, their escape normals and closest points are exercised), the carried object's
    robot half crossing a short wall (the capsules' touching rows): the fast tick gives the public
    path's command bit for bit, for the paper's rows, the rotation-aware ones and the default with
    the robot-part rows."""
    from proact.robot.model import RobotModel, RobotState

    rng = np.random.default_rng(18)
    robot = RobotModel()
    walls = np.array(
        [[[-3.0, 0.0], [6.0, 0.0]], [[-3.0, 3.0], [6.0, 3.0]], [[1.2, 0.1], [1.2, 0.6]]]
    )
    params = {"paper": PAPER, "rotation_aware": QPParams(obstacle_parts=False)}.get(
        variant, QPParams()
    )
    fast = LowLevelController(robot=robot, walls=walls, qp=params)
    ref = LowLevelController(robot=RobotModel(), walls=walls, qp=params)
    if variant == "default_carrying":
        for controller in (fast, ref):
            controller.set_carried_object(container_grasp(), CONTAINER_SIZE)
    assert len(fast.capsules) == {"paper": 0, "rotation_aware": 0, "default": 5}.get(variant, 6)
    state = RobotState(q_arm=robot.q_arm_nominal.copy(), base_pose=np.array([0.0, 0.34, 0.05]))
    touching = capsule_rows = capsules_touching = 0
    obstacles = WallObstacles(walls, robot.footprint_base, params.near_distance)
    for wrench, nominal in scripted_inputs(rng, 500):
        cmd = fast.tick(state.q_arm, state.base_pose, wrench, nominal)
        u, status, alpha = reference_tick(ref, state.q_arm, state.base_pose, wrench, nominal)
        assert cmd.status == status == "ok"
        np.testing.assert_array_equal(cmd.u, u)
        assert cmd.alpha == alpha
        touching += bool(np.any(obstacles.halfplanes(state.base_pose).clearances <= 1e-9))
        rows = fast.capsule_halfplanes(state.q_arm, state.base_pose)
        capsule_rows += len(rows)
        capsules_touching += bool(np.any(rows.clearances <= 1e-9))
        state = robot.integrate(state, cmd.u, 0.002)
    np.testing.assert_array_equal(fast.admittance.v_adm, ref.admittance.v_adm)
    assert touching > 50  # the touching (escape) branch was exercised
    assert (capsule_rows > 0) == (variant.startswith("default"))
    if variant == "default_carrying":
        assert capsules_touching > 50  # the object's edges at the short wall: the touching rows


@pytest.mark.parametrize(
    "change, status, name",
    [
        ({"q_arm": np.array([0, 0, np.nan, 0, 0, 0.0])}, "non_finite_input", "q_arm"),
        ({"base_pose": np.array([0.0, np.inf, 0.0])}, "non_finite_input", "base_pose"),
        ({"wrench_ee": [1.0, 2.0, 3.0]}, "bad_input", "wrench_ee"),
        ({"twist_ee_nominal": np.full(6, -np.inf)}, "non_finite_input", "twist_ee_nominal"),
        ({"q_arm": np.zeros(6), "wrench_ee": np.zeros((2, 3))}, "bad_input", "wrench_ee"),
        (
            {"q_arm": np.array([np.nan] * 6), "wrench_ee": "not a number"},
            "non_finite_input",
            "q_arm",
        ),
        ({"wrench_ee": "not a number"}, "exception", "ValueError"),
    ],
)
def test_tick_names_the_first_bad_input_as_before(change, status, name):
    from proact.robot.model import RobotModel

    robot = RobotModel()
    args = {
        "q_arm": robot.q_arm_nominal.copy(),
        "base_pose": np.zeros(3),
        "wrench_ee": np.zeros(6),
        "twist_ee_nominal": np.zeros(6),
        **change,
    }
    controller = LowLevelController(robot=robot, walls=np.array([[[1.0, -1.0], [1.0, 1.0]]]))
    cmd = controller.tick(**args)
    assert (cmd.ok, cmd.status) == (False, status) and name in cmd.reason
    np.testing.assert_array_equal(cmd.u, np.zeros(9))


def test_tick_with_huge_finite_inputs_takes_the_validating_path_and_agrees():
    from proact.robot.model import RobotModel

    for wrench, nominal in [
        (np.full(6, 1e305), np.zeros(6)),
        (np.zeros(6), np.full(6, 1e300)),
        (np.array([1.7e308, 1.7e308, 0, 0, 0, 0]), np.zeros(6)),
    ]:
        fast = LowLevelController(robot=RobotModel(), walls=np.array([[[1.0, -1.0], [1.0, 1.0]]]))
        ref = LowLevelController(robot=RobotModel(), walls=fast.walls)
        q, pose = fast.robot.q_arm_nominal.copy(), np.zeros(3)
        cmd = fast.tick(q, pose, wrench, nominal)
        try:
            u, status, _ = reference_tick(ref, q, pose, wrench, nominal)
        except ValueError:
            u, status = np.zeros(9), "exception"
        assert cmd.status == status
        np.testing.assert_array_equal(cmd.u, u)


# --------------------------------------------------------------------------- rotation-aware
# obstacles


def test_rotation_aware_row_constrains_the_closest_point_velocity():
    rng = np.random.default_rng(19)
    hp = random_halfplanes(rng, 7, with_points=True)
    inputs = random_inputs(rng)._replace(halfplanes=hp)
    G, h = ObstacleConstraint(KAPPA, rotation_aware=True).compute_qp_inequalities(inputs)
    for z in rng.normal(size=(40, N_Z)):
        v, omega = z[6:8], z[8]
        # the base-frame velocity of p is v + ω ẑ × p = v + ω (-p_y, p_x)
        velocity = v + omega * np.stack((-hp.points_base[:, 1], hp.points_base[:, 0]), axis=1)
        np.testing.assert_allclose(
            G @ z - h,
            -np.einsum("ij,ij->i", hp.normals_base, velocity) - KAPPA * hp.clearances,
            atol=1e-12,
        )
    assert np.all(G[:, :6] == 0.0) and np.all(G[:, 9:] == 0.0)
    with pytest.raises(ValueError, match="points_base"):
        ObstacleConstraint(KAPPA, rotation_aware=True).compute_qp_inequalities(
            random_inputs(rng)._replace(halfplanes=random_halfplanes(rng, 3, with_points=False))
        )
    with pytest.raises(ValueError, match="points_base"):
        plain = random_inputs(rng)
        without_points = ObstacleHalfPlanes(
            plain.halfplanes.normals_base, plain.halfplanes.clearances
        )
        WholeBodyQP(QPParams(obstacle_rotation_aware=True)).solve(
            plain._replace(halfplanes=without_points)
        )


def test_default_is_rotation_aware_with_part_rows_and_paper_walls_drop_both():
    """On by default; the paper's rows (`QPParams.paper`, --paper-walls) have no ω_z entry, and
    the ω_z entry and the gain κ_b are the only changes to the footprint rows."""
    assert QPParams().obstacle_rotation_aware is True and QPParams().obstacle_parts is True
    assert not QPParams().is_paper_walls and PAPER.is_paper_walls
    assert (PAPER.obstacle_rotation_aware, PAPER.obstacle_parts) == (False, False)
    assert QPParams.paper(kappa=0.25).kappa == 0.25
    rng = np.random.default_rng(20)
    hp = random_halfplanes(rng, 6, with_points=True)
    inputs = random_inputs(rng)._replace(halfplanes=hp)
    qp, aware = WholeBodyQP(PAPER), WholeBodyQP()
    G, h = qp.inequalities[1].compute_qp_inequalities(inputs)
    assert np.all(G[:, 8] == 0.0)
    G_aware, h_aware = aware.inequalities[1].compute_qp_inequalities(inputs)
    np.testing.assert_array_equal(np.delete(G_aware, 8, axis=1), np.delete(G, 8, axis=1))
    np.testing.assert_array_equal(  # the braking bound b(h) (docs/qp.md, "Braking")
        h_aware,
        braking_speed_bound(
            hp.clearances,
            KAPPA_BODY,
            QPParams().obstacle_brake_decel,
            QPParams().obstacle_brake_delay,
            np.empty_like(hp.clearances),
        ),
    )
    np.testing.assert_array_equal(h, KAPPA * hp.clearances)
    assert np.all(G_aware[:, 8] != 0.0)
    # closest points at the base origin: turning does not move them, so the programs coincide
    # (at the same gain)
    at_origin = ObstacleHalfPlanes(hp.normals_base, hp.clearances, np.zeros((6, 2)))
    plain = WholeBodyQP(QPParams.paper(kappa=KAPPA_BODY)).solve(
        inputs._replace(halfplanes=at_origin)
    )
    turned = aware.solve(inputs._replace(halfplanes=at_origin))
    assert plain.ok and turned.ok
    np.testing.assert_array_equal(plain.u, turned.u)
    # the paper's QP takes no robot-part rows (a caller computing them with the option off is a bug)
    rows = CapsuleHalfPlanes(np.ones((1, 9)), np.ones(1), [0], [0])
    with pytest.raises(ValueError, match="obstacle_parts"):
        qp.solve(inputs._replace(halfplanes=at_origin, capsules=rows))
    assert aware.solve(inputs._replace(halfplanes=at_origin, capsules=rows)).ok


def footprint_overlaps(walls: np.ndarray, footprint: np.ndarray, poses: np.ndarray) -> np.ndarray:
    from proact.geometry.segments import PolygonSegmentProximity

    proximity = PolygonSegmentProximity(footprint, walls)
    return np.array([proximity.query(p)[3].any() for p in poses])


def test_rotation_aware_keeps_the_scripted_footprint_off_the_wall():
    """The scripted demo's "push toward wall" phase turns the base next to the wall: the paper's
    rows let a corner swing into it, the rotation-aware rows do not."""
    from proact.control.scripted import DEFAULT_PHASES, run_scripted
    from proact.demo import demo_start

    phases = DEFAULT_PHASES[:3]  # pull forward, turn, push toward the wall
    assert phases[2].name.startswith("push toward wall")
    overlaps = {}
    for aware, params in (
        (False, PAPER),
        (True, QPParams(obstacle_parts=False)),
        ("default", QPParams()),
    ):
        controller, start = demo_start()
        controller = LowLevelController(robot=controller.robot, walls=controller.walls, qp=params)
        log = run_scripted(controller, start, phases)
        assert log.ok.all()
        overlaps[aware] = footprint_overlaps(
            controller.walls, controller.robot.footprint_base, log.base_pose
        )
    push = np.array(log.phase) == phases[2].name
    assert overlaps[False][push].sum() > 100  # the paper's program: the corner enters the wall
    assert not overlaps[True].any()  # rotation-aware: never
    assert not overlaps["default"].any()  # nor with the arm's rows added (the default)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), target_scale=st.floats(0.0, 2.0))
@example(seed=7778, target_scale=0.0)  # a wall just beyond v_max/κ that a turning corner approaches
def test_property_rotation_aware_clearance_rate_holds_for_the_rigid_motion(seed, target_scale):
    """With the option on, moving the footprint rigidly by (v, ω) dt opens or closes each wall's
    clearance at a rate of at least -κ h (checked with shapely), turn included."""
    rng = np.random.default_rng(seed)
    J = arm_like_jacobian(rng)
    target = rng.normal(size=6)
    target *= target_scale / max(np.linalg.norm(target), 1e-12)
    pose, walls = random_scene(rng)
    qp = WholeBodyQP(QPParams(obstacle_rotation_aware=True))
    res = qp.solve(
        QPInputs(
            J,
            target,
            rng.uniform(-1, 1, 9) * U_MAX,
            Q_NOM,
            Q_NOM,
            walls,
            base_pose=pose,
            footprint_base=FOOTPRINT,
        )
    )
    assert res.status == "ok", res.reason
    hp = WallObstacles(walls, FOOTPRINT, QPParams().near_distance).halfplanes(
        pose, with_points=True
    )
    v, omega = res.u[6:8], res.u[8]
    point_velocity = v + omega * np.stack((-hp.points_base[:, 1], hp.points_base[:, 0]), axis=1)
    assert np.all(
        np.einsum("ij,ij->i", hp.normals_base, point_velocity) >= -KAPPA_BODY * hp.clearances - TOL
    )
    dt = 1e-7
    c, s = np.cos(pose[2]), np.sin(pose[2])
    moved_pose = pose + dt * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], omega])
    base, moved = (
        Polygon(footprint_world(FOOTPRINT, pose)),
        Polygon(footprint_world(FOOTPRINT, moved_pose)),
    )
    for wall in walls:
        shp_wall = (
            LineString(wall)
            if not np.array_equal(wall[0], wall[1])
            else LineString([wall[0], wall[0] + 1e-12])
        )
        h = base.distance(shp_wall)
        if h < 0.05:
            continue  # touching walls are checked through the rows above; FD is unreliable there
        rate = (moved.distance(shp_wall) - h) / dt
        assert rate >= -KAPPA_BODY * h - 1e-5 - 2 * dt * 3.0**2 / h
