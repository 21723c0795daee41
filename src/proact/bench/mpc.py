"""`proact bench mpc`: latency of one MPC update (`MPC.predict`) at 20 Hz on one core.

Inputs are realistic: an object carried along the ``evaluation`` layout's reference path the way
a dyad would carry it (speed slowing in the turns, accelerating from rest and stopping at the
goal, a small lateral and heading sway), sampled at 20 Hz with a 3 s history. The MPC runs in
receding horizon over it, warm-started from its previous plan, lap after lap (reset at the start
of each lap) until ``--iters`` updates are timed. The whole update is timed: linearisation, QP
updates and solves, body twists. The process is pinned to one CPU.

Target (issue "Nominal twist sources and the prediction benchmark"): p99 ≤ 20 ms for K = 20
(the 20 Hz budget is 50 ms).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from proact.bench.report import machine_info, print_result
from proact.control.latency import latency_summary
from proact.errors import InputError
from proact.rates import SOURCE_RATE_HZ

TARGET_P99_MS = 20.0
HISTORY = 60  # 3 s, the deployed model's history (§V)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--horizon", type=int, default=20, help="K, planned steps at 20 Hz (default 20)"
    )
    parser.add_argument("--iters", type=int, default=2000, help="timed updates (default 2000)")
    parser.add_argument("--warmup", type=int, default=20, help="untimed updates first (default 20)")
    parser.add_argument(
        "--layout", default="evaluation", help="built-in layout to move along (default evaluation)"
    )
    parser.add_argument("--no-pin", action="store_true", help="do not pin the process to one CPU")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def carried_motion(
    path: np.ndarray,
    rate_hz: float = SOURCE_RATE_HZ,
    v_cruise: float = 0.65,
    a_lat: float = 0.35,
    accel: float = 0.5,
    seed: int = 0,
):
    """A dyad-like object trajectory along ``path`` (M, 2) as a `Trial` at ``rate_hz``.

    Speed: :math:`v(s) = \\min(v_{cruise}, \\sqrt{a_{lat}/|\\kappa(s)|}, \\sqrt{2 a s},
    \\sqrt{2 a (L - s)})` (slower in turns, bounded acceleration from rest and to the goal);
    position: the path point plus a lateral sway of 3 cm at 0.4 Hz; yaw: the path tangent plus
    2° of sway; 1 s standing still at either end (m, rad).
    """
    from proact.data.trial import Trial
    from proact.geometry.lie import matrix_to_pose7, planar_pose_matrix, quat_make_continuous
    from proact.geometry.polyline import Polyline, curvature

    poly = Polyline(path)
    kappa = np.abs(curvature(poly.points))
    kappa = np.convolve(
        kappa, np.ones(7) / 7, mode="same"
    )  # mean over ±0.3 m: smooth speed in turns
    s_grid = poly.s
    dt = 1.0 / rate_hz
    s, ss = 0.0, [0.0] * int(rate_hz)
    while s < poly.length - 1e-3:
        k = float(np.interp(s, s_grid, kappa))
        v = min(
            v_cruise, np.sqrt(a_lat / max(k, 1e-6)), np.sqrt(2 * accel * max(poly.length - s, 0.0))
        )
        v = max(min(v, np.sqrt(2 * accel * s) + accel * dt), 0.02)
        s = min(s + v * dt, poly.length)
        ss.append(s)
    ss += [poly.length] * int(rate_hz)
    s_arr = np.array(ss)
    t = np.arange(s_arr.size) * dt
    xy = poly.point_at(s_arr)
    heading = np.unwrap(np.asarray(poly.heading_at(s_arr), dtype=float))
    normal = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 2)
    ramp = np.clip(np.minimum(s_arr, poly.length - s_arr) / 0.5, 0.0, 1.0)  # no sway at rest
    xy = xy + (0.03 * ramp * np.sin(2 * np.pi * 0.4 * t + phase[0]))[:, None] * normal
    yaw = heading + np.deg2rad(2.0) * ramp * np.sin(2 * np.pi * 0.4 * t + phase[1])
    pose7 = matrix_to_pose7(planar_pose_matrix(xy[:, 0], xy[:, 1], yaw, 0.5))
    pose7[:, 3:] = quat_make_continuous(pose7[:, 3:])
    return Trial("bench_mpc", t, pose7, {"rate_hz": rate_hz, "layout": "bench"})


def time_mpc(horizon: int, iters: int, warmup: int, layout: str = "evaluation"):
    """(seconds per update (iters,), MPCInfo per timed update)."""
    from proact.planning.mpc import MPC
    from proact.planning.mpc_problem import MPCParams
    from proact.planning.sources import trial_inputs
    from proact.workspace import builtin_workspace

    ws = builtin_workspace(layout)
    path = ws.reference_path_or_plan()
    trial = carried_motion(path)
    mpc = MPC(MPCParams(horizon=horizon))
    steps = np.arange(HISTORY, trial.n_samples)
    times, infos = [], []
    total = warmup + iters
    done = 0
    while done < total:
        mpc.reset()
        for obs, _ in trial_inputs(trial, steps, HISTORY, path, ws.goal):
            t0 = time.perf_counter()
            mpc.predict(obs)
            dt = time.perf_counter() - t0
            if done >= warmup:
                times.append(dt)
                infos.append(mpc.last_info)
            done += 1
            if done >= total:
                break
    return np.array(times), infos


def run(args: argparse.Namespace) -> int:
    if args.iters < 10:
        raise InputError(f"--iters must be at least 10, got {args.iters}")
    if args.horizon < 1:
        raise InputError(f"--horizon must be positive, got {args.horizon}")
    pinned = None
    if not args.no_pin and hasattr(os, "sched_setaffinity"):
        pinned = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {pinned})
    times, infos = time_mpc(args.horizon, args.iters, args.warmup, args.layout)
    us = latency_summary(times)
    ms = {
        "p50_ms": us["p50_us"] / 1e3,
        "p99_ms": us["p99_us"] / 1e3,
        "max_ms": us["max_us"] / 1e3,
        "mean_ms": us["mean_us"] / 1e3,
    }
    qp_iters = np.array([i.qp_iterations for i in infos])
    result = {
        "benchmark": "MPC update (20 Hz)",
        "horizon": args.horizon,
        "layout": args.layout,
        "updates": us["n"],
        "fallbacks": int(sum(i.fallback for i in infos)),
        "osqp_iterations": {
            "p50": float(np.percentile(qp_iters, 50)),
            "p99": float(np.percentile(qp_iters, 99)),
            "max": int(qp_iters.max()),
        },
        "latency": ms,
        "target_p99_ms": TARGET_P99_MS,
        "target_met": ms["p99_ms"] <= TARGET_P99_MS,
        "pinned_cpu": pinned,
        "machine": machine_info(),
    }
    print_result(result, args.json)
    return 0
