"""`proact bench sim`: simulated seconds per wall-clock second of a human-robot episode.

The episode has everything but the controller: MuJoCo physics (two 1 ms steps per 2 ms tick),
the robot's drives and servos, the suction grasp, the F/T sensor, odometry, motion capture, the
simulated person (the leader, in the paper's evaluation layout) and the per-trial log; the robot
is commanded zero (the controller is excluded, as it is timed by ``proact bench control``). It is
single-threaded (one core); ``--pin-cpu`` also pins it to one CPU. Both the wall-clock factor and
the CPU-time factor are reported: on a machine shared with other jobs the wall clock includes
waiting for the CPU.

Target (issue "simulator"): >= 20x real time on one core.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import NamedTuple

from proact.bench.report import machine_info, print_result
from proact.errors import InputError


class _Run(NamedTuple):
    sim_s: float
    wall_s: float
    cpu_s: float
    termination: str | None


TARGET_REALTIME_FACTOR = 20.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seconds", type=float, default=20.0, help="simulated seconds per repeat (default 20)"
    )
    parser.add_argument(
        "--repeats", type=int, default=3, help="episodes timed; the best is reported (default 3)"
    )
    parser.add_argument(
        "--layout", default="evaluation", help="built-in layout (default evaluation)"
    )
    parser.add_argument(
        "--configuration", default="robot_ahead", choices=("robot_ahead", "robot_behind")
    )
    parser.add_argument(
        "--log-every",
        type=int,
        default=5,
        help="log every n-th tick (default 5, the episode default)",
    )
    parser.add_argument(
        "--pin-cpu", action="store_true", help="pin the process to one CPU (sched_setaffinity)"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _pin_one_cpu() -> str:
    """Pin this process to one CPU (the last one it may use); returns what was done."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity on this OS)"
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[-1]})
    return f"pinned to CPU {cpus[-1]}"


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from proact.rates import CONTROL_DT
    from proact.sim.episode import Episode
    from proact.sim.person_params import PersonParams
    from proact.workspace import builtin_workspace

    if not (args.seconds > 0):
        raise InputError(f"--seconds must be > 0, got {args.seconds}")
    if args.repeats < 1:
        raise InputError(f"--repeats must be >= 1, got {args.repeats}")
    pinned = _pin_one_cpu() if args.pin_cpu else "not pinned (single-threaded: one core busy)"
    workspace = builtin_workspace(args.layout)
    episode = Episode(
        workspace,
        PersonParams(),
        args.configuration,
        seed=0,
        max_time_s=args.seconds,
        controller_name="zero (benchmark)",
        log_every=args.log_every,
    )
    u = np.zeros(9)
    runs: list[_Run] = []
    for rep in range(args.repeats):
        episode.reset(seed=rep)
        ticks = 0
        wall0, cpu0 = time.perf_counter(), time.process_time()
        done = False
        while not done:
            _, done, _ = episode.step(u)
            ticks += 1
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        sim_s = ticks * CONTROL_DT
        runs.append(_Run(sim_s, wall, cpu, episode.termination))
    best = min(runs, key=lambda r: r.wall_s)
    factor = best.sim_s / best.wall_s
    result = {
        "benchmark": (
            "simulated episode, physics + person + robot + sensors + log (controller excluded)"
        ),
        "layout": args.layout,
        "configuration": args.configuration,
        "simulated_s": round(best.sim_s, 3),
        "realtime_factor": round(factor, 2),
        "realtime_factor_cpu": round(best.sim_s / best.cpu_s, 2),
        "us_per_tick": round(best.wall_s / (best.sim_s / CONTROL_DT) * 1e6, 1),
        "repeats": [round(r.sim_s / r.wall_s, 2) for r in runs],
        "target_realtime_factor": TARGET_REALTIME_FACTOR,
        "target_met": factor >= TARGET_REALTIME_FACTOR,
        "cpu": pinned,
        "machine": machine_info(),
    }
    print_result(result, args.json)
    return 0
