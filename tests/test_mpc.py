"""The MPC baseline (proact.planning.mpc): progress, stopping, limits, fallbacks, carrying
direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from proact.geometry.lie import body_twists_from_poses, planar_pose_matrix, se3_exp, yaw_from_matrix
from proact.geometry.polyline import fillet
from proact.planning import MPC, MPCParams, SourceInput
from proact.workspace import Pose2D

DT = 0.05
# The tests check what the solver computes, not how fast a shared test machine is: a generous
# per-QP time limit keeps a loaded machine from turning a solve into a (correct) fallback.
TIMELESS = MPCParams(time_limit_s=1.0)
STRAIGHT = np.column_stack([np.linspace(0.0, 6.0, 61), np.zeros(61)])
# An S with 0.5 m corners, like the evaluation layout's turns.
S_CURVE = fillet(
    np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 1.8], [0.5, 1.8], [0.5, 3.6], [3.5, 3.6]]), 0.5
)


def closed_loop(
    mpc: MPC,
    path: np.ndarray,
    steps: int,
    start: np.ndarray | None = None,
    goal: Pose2D | None = None,
    twist0: np.ndarray | None = None,
    history: int = 3,
):
    """Move the object by the MPC's first twist every 50 ms. Returns poses (steps+1, 4, 4), the
    first twists (steps, 6), the plans' world velocities (steps, K, 3), the measured planar
    velocities at each update (steps, 3) and the infos."""
    T0 = start if start is not None else planar_pose_matrix(path[0, 0], path[0, 1], 0.0)
    xi0 = np.zeros(6) if twist0 is None else twist0
    poses = [T0 @ se3_exp(-(history - k) * DT * xi0) for k in range(history)] + [T0]
    twists = list(body_twists_from_poses(np.stack(poses), DT))
    firsts, plans, measured, infos = [], [], [], []
    for k in range(steps):
        obs = SourceInput(
            np.stack(poses[-history - 1 :]), np.stack(twists[-history:]), path, goal, t=k * DT
        )
        xi = mpc.predict(obs)
        assert xi.shape == (mpc.horizon, 6)
        psi = float(yaw_from_matrix(poses[-1]))
        v = twists[-1]
        measured.append(
            [
                math.cos(psi) * v[0] - math.sin(psi) * v[1],
                math.sin(psi) * v[0] + math.cos(psi) * v[1],
                v[5],
            ]
        )
        firsts.append(xi[0])
        plans.append(mpc.planned_world_velocities())
        infos.append(mpc.last_info)
        T_next = poses[-1] @ se3_exp(xi[0] * DT)
        twists.append(body_twists_from_poses(np.stack([poses[-1], T_next]), DT)[0])
        poses.append(T_next)
    return np.stack(poses[history:]), np.array(firsts), np.stack(plans), np.array(measured), infos


def test_straight_path_steady_progress_then_stop_at_the_goal() -> None:
    p = TIMELESS
    poses, firsts, _, _, infos = closed_loop(MPC(p), STRAIGHT, 240)
    assert all(i.ok for i in infos)
    t = np.arange(240) * DT
    speed = np.hypot(firsts[:, 0], firsts[:, 1])
    cruise = (t > 2.0) & (t < 5.0)
    face = p.v_max * math.cos(
        math.pi / p.polygon_sides
    )  # the polygon face along the path direction
    assert speed[cruise].min() > 0.98 * face and speed[cruise].max() <= p.v_max + 1e-3
    assert speed[cruise].std() < 0.01  # steady
    assert (
        np.abs(poses[:, 1, 3]).max() < 1e-3 and np.abs(firsts[:, 1]).max() < 1e-3
    )  # on the path, no sideways
    assert np.abs(yaw_from_matrix(poses)).max() < 1e-3
    x = poses[1:, 0, 3]
    assert abs(x[-1] - 6.0) < 0.03 and speed[-20:].max() < 0.01  # stopped at the goal
    assert x.max() < 6.0 + 0.03  # no overshoot
    # Slows before the goal: the speed keeps to the stopping profile sqrt(2 a_stop d) (one step's
    # slack).
    d_goal = 6.0 - x
    assert np.all(
        speed[d_goal < 0.8]
        <= np.sqrt(2 * p.a_stop * np.maximum(d_goal[d_goal < 0.8], 0)) + p.a_max * DT + 1e-3
    )
    assert speed[(d_goal > 0.1) & (d_goal < 0.3)].max() < 0.75 * face  # well below cruising


def test_converges_to_the_path_and_stops_at_an_early_goal() -> None:
    start = planar_pose_matrix(0.2, 0.3, 0.2)  # 0.3 m beside the path, turned by 0.2 rad
    poses, firsts, _, _, infos = closed_loop(
        MPC(TIMELESS), STRAIGHT, 200, start=start, goal=Pose2D(4.0, 0.0)
    )
    assert all(i.ok for i in infos)
    after = poses[60:]  # from 3 s on
    assert np.abs(after[:, 1, 3]).max() < 0.02 and np.abs(yaw_from_matrix(after)).max() < 0.05
    assert abs(poses[-1, 0, 3] - 4.0) < 0.03 and np.hypot(*firsts[-1, :2]) < 0.01


def test_limits_hold_on_a_winding_path() -> None:
    p = TIMELESS
    _, firsts, plans, measured, infos = closed_loop(MPC(p), S_CURVE, 320)
    assert all(i.ok for i in infos)
    tol = 1e-3  # OSQP's constraint tolerance is 1e-4 relative
    speed = np.hypot(plans[..., 0], plans[..., 1])
    assert (
        speed.max() <= p.v_max + tol and speed.max() > 0.95 * p.v_max
    )  # reaches but respects the limit
    assert np.abs(plans[..., 2]).max() <= p.omega_max + tol
    with_meas = np.concatenate(
        [measured[:, None, :], plans], axis=1
    )  # step 0 is limited against the measurement
    accel = np.hypot(*np.moveaxis(np.diff(with_meas[..., :2], axis=1), -1, 0)) / DT
    alpha = np.abs(np.diff(with_meas[..., 2], axis=1)) / DT
    assert accel.max() <= p.a_max + tol / DT and alpha.max() <= p.alpha_max + tol / DT
    assert np.abs(plans[..., 2]).max() > 0.5  # the corners really demand turning
    # Output: planar body twists only.
    assert np.all(firsts[:, [2, 3, 4]] == 0.0)
    assert np.hypot(firsts[:, 0], firsts[:, 1]).max() <= p.v_max + tol


def test_motion_beyond_the_limits_stays_feasible_and_decelerates() -> None:
    p = TIMELESS
    mpc = MPC(p)
    T = planar_pose_matrix(np.arange(4) * 1.4 * DT, 0.0, np.arange(4) * 2.0 * DT)
    xi = body_twists_from_poses(T, DT)  # 1.4 m/s and 2 rad/s: above v_max and omega_max
    mpc.predict(SourceInput(T, xi, STRAIGHT, t=0.0))
    assert mpc.last_info.ok
    u = mpc.planned_world_velocities()
    speed = np.hypot(u[:, 0], u[:, 1])
    assert speed[0] >= 1.4 - p.a_max * DT - 1e-3  # cannot brake harder than a_max
    assert np.all(np.diff(speed[:8]) < 0) and speed[-1] <= p.v_max + 1e-3
    assert abs(u[-1, 2]) <= p.omega_max + 1e-3


def test_solver_failure_returns_the_previous_plan_shifted(monkeypatch: pytest.MonkeyPatch) -> None:
    mpc = MPC(TIMELESS)
    poses, _, plans, _, _ = closed_loop(mpc, STRAIGHT, 30)
    previous = plans[-1]
    monkeypatch.setattr(mpc, "_solve_qp", lambda *a, **k: (None, "forced failure", 0, 0.0))
    T_hist = poses[-4:]
    obs = SourceInput(T_hist, body_twists_from_poses(T_hist, DT), STRAIGHT, t=30 * DT)
    out = mpc.predict(obs)
    info = mpc.last_info
    assert not info.ok and info.fallback and info.status == "forced failure"
    shifted = np.vstack([previous[1:], previous[-1:]])
    np.testing.assert_allclose(mpc.planned_world_velocities(), shifted)
    assert np.hypot(out[0, 0], out[0, 1]) == pytest.approx(np.hypot(*shifted[0, :2]), abs=1e-6)
    # No previous plan: zero twists.
    fresh = MPC()
    monkeypatch.setattr(fresh, "_solve_qp", lambda *a, **k: (None, "forced failure", 0, 0.0))
    assert not fresh.predict(obs).any() and fresh.last_info.fallback


def test_a_real_solver_failure_is_flagged_not_raised() -> None:
    mpc = MPC(MPCParams(max_iter=1))  # OSQP stops before converging
    T = planar_pose_matrix(np.arange(4) * 0.03, 0.0, 0.0)
    out = mpc.predict(SourceInput(T, body_twists_from_poses(T, DT), STRAIGHT, t=0.0))
    assert mpc.last_info.fallback and not mpc.last_info.ok and "iterations" in mpc.last_info.status
    assert out.shape == (20, 6) and not out.any()


def test_an_object_carried_backwards_is_not_turned_around() -> None:
    start = planar_pose_matrix(0.0, 0.0, math.pi)  # x axis against the direction of travel
    poses, firsts, _, _, infos = closed_loop(MPC(TIMELESS), STRAIGHT, 80, start=start)
    assert all(i.ok for i in infos)
    yaw = np.unwrap(yaw_from_matrix(poses))
    assert np.abs(yaw - math.pi).max() < 0.01
    assert (
        poses[-1, 0, 3] > 2.0 and firsts[-1, 0] < -0.7
    )  # moving along the path, backwards in its body frame


def test_params_are_validated() -> None:
    with pytest.raises(ValueError, match="polygon_sides"):
        MPCParams(polygon_sides=7)
    with pytest.raises(ValueError, match="w_lateral"):
        MPCParams(w_lateral=-1.0)
    with pytest.raises(ValueError, match="v_max"):
        MPCParams(v_max=0.0)
    mpc = MPC(MPCParams(horizon=5))
    T = planar_pose_matrix(np.arange(4) * 0.03, 0.0, 0.0)
    with pytest.raises(ValueError, match="Hz"):
        mpc.predict(SourceInput(T, body_twists_from_poses(T, 0.1), STRAIGHT, rate_hz=10.0))


def test_reset_starts_a_trial_afresh_whatever_ran_before() -> None:
    """A source reused across trials (one per study worker) must give the trial's own result:
    `reset` also drops the solver's duals and adapted rho."""
    fresh = MPC(TIMELESS)
    _, expected, *_ = closed_loop(fresh, S_CURVE, 30)
    reused = MPC(TIMELESS)
    closed_loop(reused, S_CURVE, 45, start=planar_pose_matrix(0.4, 0.1, 0.2))  # another trial first
    reused.reset()
    _, firsts, *_ = closed_loop(reused, S_CURVE, 30)
    np.testing.assert_array_equal(firsts, expected)
