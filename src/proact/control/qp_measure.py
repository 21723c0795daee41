"""`measure_solvers`: per-solve latency of `WholeBodyQP.solve` per solver backend on realistic ticks
(the measurement behind the solver choice in ``docs/qp.md``)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from proact.control.latency import latency_summary
from proact.control.obstacles import WallObstacles
from proact.control.params import QPParams
from proact.control.qp import WholeBodyQP
from proact.control.qp_terms import QPInputs
from proact.rates import CONTROL_DT

__all__ = ["measure_solvers"]

Array = NDArray[np.float64]


def measure_solvers(
    solvers: tuple[tuple[str, str], ...] = (
        ("daqp", "direct"),
        ("daqp", "qpsolvers"),
        ("proxqp", "qpsolvers"),
        ("osqp", "qpsolvers"),
    ),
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
    (`halfplanes_us`), as is `build` (`build_us`). Returns `proact.control.latency.latency_summary`
    (µs) plus `quiet_mean_us` (the least mean over blocks of 100 ticks, the cost when other
    processes leave the core alone), failures and the largest |u - u_reference| per solver. `timer`
    is `time.perf_counter` (wall time) or, on a shared machine, `time.thread_time` (this thread's
    CPU time, which leaves out the time other processes hold the core).
    """
    from proact.robot.model import RobotModel, RobotState

    rng = np.random.default_rng(seed)
    robot = RobotModel()
    footprint = robot.footprint_base
    obstacles = WallObstacles(_random_walls(rng, footprint, n_walls), footprint)
    qps = [
        WholeBodyQP(QPParams(solver=solver, solver_interface=interface))
        for solver, interface in solvers
    ]
    state = RobotState(q_arm=robot.q_arm_nominal.copy(), base_pose=np.zeros(3))
    dt, tau = CONTROL_DT, 0.5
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
        hp = obstacles.halfplanes(
            state.base_pose, with_points=True
        )  # the default program is rotation-aware
        hp_times.append(timer() - t0)
        n_rows.append(len(hp))
        t0 = timer()
        inputs = QPInputs(J, target, u_prev, state.q_arm, robot.q_arm_nominal, hp)
        qps[0].build(inputs)
        build_times.append(timer() - t0)
        results = []
        for qp in qps:
            t0 = timer()
            res = qp.solve(inputs)
            times[qp.solver].append(timer() - t0)
            failures[qp.solver] += not res.ok
            results.append(res)
        for qp, res in zip(qps, results, strict=True):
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
        "n_solves": n_solves,
        "n_walls": n_walls,
        "mean_halfplanes": float(np.mean(n_rows)),
        "mean_alpha": float(np.mean(alphas)),
        "halfplanes_us": summary(hp_times),
        "build_us": summary(build_times),
    }
    for name in times:
        out[name] = {
            **summary(times[name]),
            "failures": failures[name],
            "max_abs_u_diff": float(np.max(diffs[name])),
        }
    return out


def _clip_norm(x: Array, limit: float) -> Array:
    norm = float(np.linalg.norm(x))
    return x if norm <= limit else x * (limit / norm)


def _random_ball(rng: np.random.Generator, dim: int, radius: float) -> Array:
    direction = rng.normal(size=dim)
    return direction / np.linalg.norm(direction) * radius * rng.uniform() ** (1.0 / dim)


def _random_walls(rng: np.random.Generator, footprint: Array, n: int) -> Array:
    """`n` segments 0.3–1.5 m long whose clearance to the footprint at any pose in the ±0.3 m box is
    ≥ 0.2 m and ≤ 2 m."""
    from proact.geometry.segments import polygon_segments_distance

    reach = float(np.max(np.linalg.norm(footprint, axis=1))) + 0.3 * math.sqrt(2.0)
    disc = np.array(
        [
            [reach * math.cos(a), reach * math.sin(a)]
            for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ]
    )
    walls: list[Array] = []
    while len(walls) < n:
        centre = _random_ball(rng, 2, 3.0)
        angle, length = rng.uniform(0, np.pi), rng.uniform(0.3, 1.5)
        half = 0.5 * length * np.array([math.cos(angle), math.sin(angle)])
        seg = np.stack((centre - half, centre + half))
        if 0.2 <= polygon_segments_distance(disc, seg[None])[0] <= 2.0:
            walls.append(seg)
    return np.array(walls)
