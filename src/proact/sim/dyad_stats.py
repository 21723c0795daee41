"""Statistics of dyad demonstrations: how fast, how sharply turning and how hard the pairs carry.

``python -m proact.sim.dyad_stats [--preset default] [--every 10] [--seed 0]`` simulates every
n-th trial job of a `proact data generate` preset (without mocap noise) and prints, as JSON, the
outcomes, durations, object speed, |ω_z| and path curvature |ω_z|/v while moving (v > 0.1 m/s),
and each person's mean horizontal hand force: the numbers docs/study.md compares across person
model versions ("The simulated partners").
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from proact.errors import InputError

__all__ = ["dyad_statistics", "main"]

MOVING_SPEED = 0.1  # m/s: samples below this are standing, not carrying


def _summary(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {
        "mean": float(a.mean()),
        "p50": float(np.percentile(a, 50)),
        "p95": float(np.percentile(a, 95)),
    }


def dyad_statistics(preset: str = "default", every: int = 10, seed: int = 0) -> dict[str, Any]:
    """Simulate every `every`-th job of `preset` (seed `seed`) and summarise them (module
    docstring)."""
    from proact.sim.cohort import default_cohort
    from proact.sim.dyad import simulate_dyad
    from proact.sim.generate import PRESETS, _layout, _route, plan_jobs

    if preset not in PRESETS:
        raise InputError(f"preset: expected one of {sorted(PRESETS)}, got {preset!r}")
    if every < 1:
        raise InputError(f"every: expected an integer >= 1, got {every!r}")
    jobs = plan_jobs(PRESETS[preset], default_cohort(), seed)[::every]
    speed: list[float] = []
    yaw_rate: list[float] = []
    curvature: list[float] = []
    force_leader: list[float] = []
    force_follower: list[float] = []
    outcomes: dict[str, int] = {}
    durations: list[float] = []
    for job in jobs:
        behaviour = dict(job.cohort_behaviours)[job.behaviour]
        r = simulate_dyad(
            _layout(job.layout),
            job.object_name,
            job.leader,
            job.follower,
            behaviour,
            seed=job.seed,
            max_time_s=job.max_time_s,
            route=_route(job.layout, behaviour.clearance_margin),
            mocap_noise=False,
        )
        outcomes[r.outcome] = outcomes.get(r.outcome, 0) + 1
        durations.append(float(r.t[-1]))
        pose = r.pose7_true
        v = np.gradient(pose[:, :2], r.t, axis=0)
        sp = np.hypot(v[:, 0], v[:, 1])
        yaw = np.unwrap(
            2.0 * np.arctan2(pose[:, 5], pose[:, 6])
        )  # planar carrying: yaw from (qz, qw)
        wz = np.abs(np.gradient(yaw, r.t))
        moving = sp > MOVING_SPEED
        speed += sp[moving].tolist()
        yaw_rate += wz[moving].tolist()
        curvature += (wz[moving] / sp[moving]).tolist()
        force_leader.append(float(np.mean(np.hypot(r.leader.wrench[:, 0], r.leader.wrench[:, 1]))))
        force_follower.append(
            float(np.mean(np.hypot(r.follower.wrench[:, 0], r.follower.wrench[:, 1])))
        )
    return {
        "preset": preset,
        "every": every,
        "seed": seed,
        "n": len(jobs),
        "outcomes": outcomes,
        "duration_s": _summary(durations),
        "speed_mps": _summary(speed),
        "abs_wz_radps": _summary(yaw_rate),
        "curvature_per_m": _summary(curvature),
        "force_leader_n": _summary(force_leader),
        "force_follower_n": _summary(force_follower),
    }


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m proact.sim.dyad_stats",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--preset", default="default", help="generate preset (default: default)")
    p.add_argument(
        "--every", type=int, default=10, help="simulate every n-th trial job (default 10)"
    )
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    args = p.parse_args(argv)
    print(json.dumps(dyad_statistics(args.preset, args.every, args.seed), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
