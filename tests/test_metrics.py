"""Pilot-study metrics (`proact.study.metrics`) against hand-computed values on synthetic logs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from proact.sim.trial_log import COLUMN_GROUPS, COLUMNS, TrialLog, write_trial_log
from proact.study.metrics import (
    DEFAULT_WINDOW_S,
    TrialMetrics,
    compute_metrics,
    log_outcome,
    metrics_from_log,
    records_from_logs,
    window_means,
)

DT = 0.01  # 100 Hz, the episode log's default rate: 5 samples per 50 ms window


def yaw_pose7(theta: np.ndarray, xy: np.ndarray | None = None) -> np.ndarray:
    """Object poses at yaw `theta` (rad), quaternion (x, y, z, w)."""
    n = theta.shape[0]
    pose = np.zeros((n, 7))
    if xy is not None:
        pose[:, :2] = xy
    pose[:, 5] = np.sin(theta / 2)
    pose[:, 6] = np.cos(theta / 2)
    return pose


def world_to_body(theta: np.ndarray, v_world_xy: np.ndarray) -> np.ndarray:
    """Body twists (N, 6) of an object at yaw `theta` moving at world velocity `v_world_xy`."""
    c, s = np.cos(theta), np.sin(theta)
    twist = np.zeros((theta.shape[0], 6))
    twist[:, 0] = c * v_world_xy[:, 0] + s * v_world_xy[:, 1]
    twist[:, 1] = -s * v_world_xy[:, 0] + c * v_world_xy[:, 1]
    return twist


def run(
    t, v_world_xy, *, theta=None, wrench=None, twist_ee=None, outcome="goal", **kw
) -> TrialMetrics:
    theta = np.full(t.shape, 0.5) if theta is None else theta  # yawed: body ≠ world coordinates
    zeros = np.zeros((t.shape[0], 6))
    return compute_metrics(
        t,
        yaw_pose7(theta),
        world_to_body(theta, v_world_xy),
        zeros if wrench is None else wrench,
        zeros if twist_ee is None else twist_ee,
        outcome,
        **kw,
    )


def times(n: int, dt: float = DT) -> np.ndarray:
    return np.arange(n) * dt


# ----------------------------------------------------------------------------- 50 ms windows


def test_window_means_bins_by_time_from_the_first_sample() -> None:
    t = 3.0 + times(12)  # windows [3.00, 3.05), [3.05, 3.10), [3.10, 3.15): 5, 5, 2 samples
    x = np.arange(12.0)[:, None]
    t_start, t_mean, mean = window_means(t, x, 0.05)
    np.testing.assert_allclose(t_start, [3.00, 3.05, 3.10])
    np.testing.assert_allclose(t_mean, [3.02, 3.07, 3.105])
    np.testing.assert_allclose(mean[:, 0], [2.0, 7.0, 10.5])


def test_window_means_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="strictly increasing"):
        window_means(np.array([0.0, 0.01, 0.01]), np.zeros((3, 1)))
    with pytest.raises(ValueError, match="window_s"):
        window_means(times(3), np.zeros((3, 1)), 0.0)
    with pytest.raises(ValueError, match="values"):
        window_means(times(3), np.zeros((4, 1)))


# ----------------------------------------------------------------------------- speed, acceleration,
# time


def test_constant_velocity_after_rest() -> None:
    """Rest for 0.3 s, then 0.4 m/s along a diagonal: speed 0.4 exactly, acceleration 0 after
    the start, first motion at 0.30 s."""
    t = times(200)
    v = np.where(t[:, None] >= 0.3 - 1e-9, 0.4 * np.array([0.6, 0.8]), 0.0)
    m = run(t, v)
    assert m.success and m.outcome == "goal"
    assert m.t_first_motion == pytest.approx(0.30)
    assert m.time_s == pytest.approx(1.99 - 0.30)
    assert m.avg_speed == pytest.approx(0.4, abs=1e-12)
    assert m.avg_accel == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("dt", [0.01, 0.002])
def test_constant_acceleration_is_exact_after_averaging(dt: float) -> None:
    """v = a·t from rest along world y (object yawed 90°): every window mean is a·t̄, so each
    difference quotient is a. At 100 Hz the first window averages 0.01 m/s (< 0.02), the
    second 0.035 m/s: first motion at 0.05 s and speed a·mean(t̄_k, k = 1..39) = a·1.02."""
    a = 0.5
    t = times(round(2.0 / dt), dt)
    v = np.column_stack([np.zeros_like(t), a * t])
    m = run(t, v, theta=np.full(t.shape, math.pi / 2))
    assert m.avg_accel == pytest.approx(a, rel=1e-9)
    assert m.t_first_motion == pytest.approx(0.05)
    if dt == 0.01:
        assert m.avg_speed == pytest.approx(a * 1.02, rel=1e-12)


def test_velocity_step_gives_one_spike_of_dv_over_the_window() -> None:
    """0.2 m/s, then 0.5 m/s from t = 1.00 s (a window edge): one window pair differs by 0.3
    m/s, the spike 0.3 / 0.05 = 6 m/s², the other 38 pairs 0: mean 6/39."""
    t = times(200)
    v = np.column_stack([np.where(t >= 1.0 - 1e-9, 0.5, 0.2), np.zeros_like(t)])
    m = run(t, v)
    assert m.t_first_motion == 0.0
    assert m.avg_accel == pytest.approx((0.3 / 0.05) / 39, rel=1e-12)
    assert m.avg_speed == pytest.approx((20 * 0.2 + 20 * 0.5) / 40, rel=1e-12)


def test_velocity_step_inside_a_window_splits_the_spike() -> None:
    """The step at t = 1.02 s: window [1.00, 1.05) holds 2 samples at 0.2 and 3 at 0.5 (mean
    0.38), so the 6 m/s² spike splits into 3.6 + 2.4; the mean is unchanged."""
    t = times(200)
    v = np.column_stack([np.where(t >= 1.02 - 1e-9, 0.5, 0.2), np.zeros_like(t)])
    m = run(t, v)
    assert m.avg_accel == pytest.approx(6.0 / 39, rel=1e-12)


def test_direction_change_at_constant_speed_counts_the_vector_difference() -> None:
    """0.4 m/s along x, then 0.4 m/s along y: speed constant, the spike |Δv| / 0.05 = 0.4√2 /
    0.05."""
    t = times(200)
    after = t >= 1.0 - 1e-9
    v = np.column_stack([np.where(after, 0.0, 0.4), np.where(after, 0.4, 0.0)])
    m = run(t, v)
    assert m.avg_speed == pytest.approx(0.4, rel=1e-12)
    assert m.avg_accel == pytest.approx(0.4 * math.sqrt(2) / 0.05 / 39, rel=1e-12)


def test_turning_object_acceleration_is_taken_in_the_world_frame() -> None:
    """Constant body velocity (v, 0, 0) and yaw rate ω: the body-frame velocity never changes,
    the world-frame one turns. Window mean of n samples δ = ω·dt apart: |v̄| = v·ρ with
    ρ = sin(nδ/2) / (n·sin(δ/2)); consecutive windows are ωΔ apart, so
    |Δv̄| / Δ = 2·v·ρ·sin(ωΔ/2) / Δ (≈ v·ω, the centripetal acceleration)."""
    v, omega, n = 0.5, 1.0, 5
    t = times(400)
    theta = omega * t
    twist = np.zeros((t.size, 6))
    twist[:, 0] = v
    twist[:, 5] = omega
    zeros = np.zeros((t.size, 6))
    m = compute_metrics(t, yaw_pose7(theta), twist, zeros, zeros, "goal")
    delta = omega * DT
    rho = math.sin(n * delta / 2) / (n * math.sin(delta / 2))
    assert m.avg_speed == pytest.approx(v * rho, rel=1e-10)
    assert m.avg_accel == pytest.approx(2 * v * rho * math.sin(omega * 0.05 / 2) / 0.05, rel=1e-10)
    assert m.avg_accel == pytest.approx(v * omega, rel=1e-3)


# ----------------------------------------------------------------------------- first motion


def test_first_motion_is_the_first_window_above_the_threshold() -> None:
    """Motion at 0.1 m/s from t = 0.73 s: window [0.70, 0.75) averages 2 of 5 samples = 0.04
    m/s > 0.02, so the first motion is that window's first sample, 0.70 s; with a 0.05 m/s
    threshold it is the next window, 0.75 s. A one-sample 0.08 m/s jitter at 0.3 s averages to
    0.016 m/s and is ignored."""
    t = times(200)
    vx = np.where(t >= 0.73 - 1e-9, 0.1, 0.0)
    vx[30] = 0.08
    v = np.column_stack([vx, np.zeros_like(t)])
    assert run(t, v).t_first_motion == pytest.approx(0.70)
    m = run(t, v, motion_threshold=0.05)
    assert m.t_first_motion == pytest.approx(0.75)
    assert m.time_s == pytest.approx(1.99 - 0.75)


def test_goal_time_truncates_the_interval() -> None:
    t = times(300)
    v = np.column_stack([np.where(t < 2.0, 0.3, 0.0), np.zeros_like(t)])  # stops at 2.0 s
    m = run(t, v, t_goal=2.0)
    assert m.t_end == 2.0 and m.time_s == pytest.approx(2.0)
    assert m.avg_speed == pytest.approx((40 * 0.3) / 41, rel=1e-12)  # the goal sample's window: 0


# ----------------------------------------------------------------------------- force, torque, work


def test_force_and_torque_are_means_of_norms_from_first_motion() -> None:
    t = times(200)
    v = np.column_stack([np.where(t >= 0.5 - 1e-9, 0.3, 0.0), np.zeros_like(t)])
    wrench = np.zeros((t.size, 6))
    wrench[:, :3] = np.where(
        t[:, None] < 0.5 - 1e-9, [50.0, 0, 0], [6.0, 0.0, -8.0]
    )  # 10 N in motion
    wrench[:, 3:] = [0.0, 3.0, 4.0]  # 5 N·m
    m = run(t, v, wrench=wrench)
    assert m.avg_force == pytest.approx(10.0, rel=1e-12)
    assert m.avg_torque == pytest.approx(5.0, rel=1e-12)


def test_work_of_constant_negative_power() -> None:
    """w = (10, 0, 0, 0, 0, 2) N / N·m, ẋ = (−0.3, 0, 0, 0, 0, 0.5): power −3 + 1 = −2 W;
    |power|·(t_e − t_m) = 2 · 1.99 J."""
    t = times(200)
    v = np.column_stack([np.full_like(t, 0.3), np.zeros_like(t)])
    wrench = np.tile([10.0, 0, 0, 0, 0, 2.0], (t.size, 1))
    twist_ee = np.tile([-0.3, 0, 0, 0, 0, 0.5], (t.size, 1))
    m = run(t, v, wrench=wrench, twist_ee=twist_ee)
    assert m.interaction_work == pytest.approx(2.0 * 1.99, rel=1e-12)


def test_work_takes_the_absolute_power_before_integrating() -> None:
    """+2 W for t < 1 s, −2 W after: the signed integral is ~0, the metric 2 · 1.99 J (|p| is
    constant, so the trapezoid rule is exact across the sign change)."""
    t = times(200)
    v = np.column_stack([np.full_like(t, 0.3), np.zeros_like(t)])
    wrench = np.tile([10.0, 0, 0, 0, 0, 0], (t.size, 1))
    twist_ee = np.zeros((t.size, 6))
    twist_ee[:, 0] = np.where(t < 1.0 - 1e-9, 0.2, -0.2)
    m = run(t, v, wrench=wrench, twist_ee=twist_ee)
    assert m.interaction_work == pytest.approx(2.0 * 1.99, rel=1e-12)


def test_work_is_the_trapezoid_rule_on_the_samples_from_first_motion() -> None:
    """Power p = c·t (linear, so the trapezoid rule is exact) from first motion at 0.5 s to
    1.99 s: ∫ c·t dt = c/2 (1.99² − 0.5²)."""
    c = 3.0
    t = times(200)
    v = np.column_stack([np.where(t >= 0.5 - 1e-9, 0.3, 0.0), np.zeros_like(t)])
    wrench = np.zeros((t.size, 6))
    wrench[:, 2] = 1.0
    twist_ee = np.zeros((t.size, 6))
    twist_ee[:, 2] = c * t
    m = run(t, v, wrench=wrench, twist_ee=twist_ee)
    assert m.t_first_motion == pytest.approx(0.5)
    assert m.interaction_work == pytest.approx(c / 2 * (1.99**2 - 0.5**2), rel=1e-12)


# ----------------------------------------------------------------------------- outcomes and errors


def test_failed_trial_is_measured_to_its_end() -> None:
    t = times(150)
    v = np.column_stack([np.full_like(t, 0.3), np.zeros_like(t)])
    m = run(t, v, outcome="grasp_loss")
    assert not m.success and m.outcome == "grasp_loss"
    assert m.time_s == pytest.approx(1.49) and m.avg_speed == pytest.approx(0.3)


def test_trial_without_motion() -> None:
    t = times(50)
    v = np.zeros((50, 2))
    m = run(t, v, outcome="timeout")
    assert not m.success and math.isnan(m.time_s) and math.isnan(m.interaction_work)
    with pytest.raises(ValueError, match="never moved"):
        run(t, v, outcome="goal")


def test_compute_metrics_rejects_bad_input() -> None:
    t = times(20)
    v = np.column_stack([np.full_like(t, 0.3), np.zeros_like(t)])
    with pytest.raises(ValueError, match="outcome"):
        run(t, v, outcome="crashed")
    with pytest.raises(ValueError, match="t_goal"):
        run(t, v, outcome="collision", t_goal=0.1)
    with pytest.raises(ValueError, match="outside"):
        run(t, v, t_goal=5.0)
    with pytest.raises(ValueError, match="twist_ee_body"):
        run(t, v, twist_ee=np.zeros((19, 6)))
    bad = np.zeros((20, 6))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="wrench_ee: non-finite"):
        run(t, v, wrench=bad)


# ----------------------------------------------------------------------------- from a TrialLog


def make_log(meta_overrides: dict | None = None) -> tuple[TrialLog, dict[str, np.ndarray]]:
    """A TrialLog whose groups hold a synthetic trial: rest 0.2 s, then 0.4 m/s, goal at 1.5 s."""
    t = times(151)
    theta = np.full(t.shape, 0.3)
    v = np.column_stack([np.where(t >= 0.2 - 1e-9, 0.4, 0.0), np.zeros_like(t)])
    rng = np.random.default_rng(1)
    groups = {
        "t": t[:, None],
        "pose7": yaw_pose7(theta),
        "twist_obj_body": world_to_body(theta, v),
        "twist_ee_body": rng.normal(size=(t.size, 6)),
        "wrench_ee": rng.normal(size=(t.size, 6)),
        "wrench_ee_true": rng.normal(size=(t.size, 6)),
    }
    data = np.zeros((t.size, len(COLUMNS)))
    data[:, COLUMNS.index("ee_qw")] = 1.0
    for name, block in groups.items():
        cols = [COLUMNS.index(c) for c in COLUMN_GROUPS[name]]
        data[:, cols] = block
    meta = {
        "trial_id": "u1-proact-0",
        "person": {"person_id": "u1"},
        "controller": "PROACT",
        "configuration": "robot_ahead",
        "termination": "goal",
        "outcome": "goal",
        "events": [{"t": 1.5, "kind": "goal", "detail": ""}],
        "completion_time_s": 1.5,
    }
    meta |= meta_overrides or {}
    return TrialLog(data=data, meta=meta), groups


def test_metrics_from_log_matches_compute_metrics() -> None:
    log, g = make_log()
    args = (g["t"][:, 0], g["pose7"], g["twist_obj_body"])
    expected = compute_metrics(*args, g["wrench_ee"], g["twist_ee_body"], "goal", t_goal=1.5)
    assert metrics_from_log(log) == expected
    assert expected.time_s == pytest.approx(1.3) and expected.avg_speed == pytest.approx(0.4)
    true = compute_metrics(*args, g["wrench_ee_true"], g["twist_ee_body"], "goal", t_goal=1.5)
    assert metrics_from_log(log, true_wrench=True) == true
    assert true.avg_force != expected.avg_force


def test_goal_after_a_logged_collision_is_a_failure() -> None:
    events = [
        {"t": 0.8, "kind": "collision", "detail": "object-wall"},
        {"t": 1.5, "kind": "goal", "detail": ""},
    ]
    log, _ = make_log({"events": events})
    assert log_outcome(log.meta) == ("collision", None)
    m = metrics_from_log(log)
    assert not m.success and m.outcome == "collision" and m.t_end == pytest.approx(1.5)


def test_unfinished_log_is_rejected() -> None:
    log, _ = make_log({"termination": None, "outcome": "running"})
    with pytest.raises(ValueError, match=r"u1-proact-0.*termination"):
        metrics_from_log(log)


def test_records_from_logs_reads_parquet(tmp_path) -> None:
    log, _ = make_log()
    path = tmp_path / "trial.parquet"
    write_trial_log(path, log)
    records = records_from_logs([path, log])
    assert list(records[["user", "controller", "configuration", "trial"]].iloc[0]) == [
        "u1",
        "PROACT",
        "robot_ahead",
        "u1-proact-0",
    ]
    assert records["success"].tolist() == [True, True]
    np.testing.assert_allclose(records["time_s"], [1.3, 1.3])
    assert DEFAULT_WINDOW_S == 0.05
