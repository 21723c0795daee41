"""`proact bench control`: latency of the full 500 Hz tick (filter, admittance, kinematics,
Jacobian, QP build and solve) along the scripted demonstration's moving configuration.

By default the QP is the study's: rotation-aware footprint rows plus the rows of the arm's links
and of the grasped half of the carried container (held at its end face, as in the study), so the
tick costs what it costs in a trial. ``--paper-walls`` times the paper's program (footprint
translation rows only), the program before issue 10, for a before/after on one machine.

``--stages`` adds the split of the tick into its stages (filter/admittance, kinematics, rows, solve;
`proact.bench.control_stages`), from a second run along the same trajectory whose commands are
checked against the first's.

Target (issue 13): p99 ≤ 150 µs on the 2-core development machine, goal 100 µs (issue 2's was
250 µs; the budget at 500 Hz is 2000 µs).
"""

from __future__ import annotations

import argparse

import numpy as np

from proact.bench.report import machine_info, print_result
from proact.control.latency import latency_summary
from proact.errors import InputError
from proact.rates import CONTROL_DT

TARGET_P99_US = 150.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--ticks",
        type=int,
        default=20000,
        help="number of timed 2 ms ticks (default 20000 = 40 s of control)",
    )
    parser.add_argument(
        "--solver",
        default=None,
        help="qpsolvers backend (daqp, proxqp, osqp); default: the QP's default",
    )
    parser.add_argument("--warmup", type=int, default=500, help="untimed ticks first (default 500)")
    parser.add_argument(
        "--paper-walls",
        action="store_true",
        help="the paper's wall rows only (no rotation term, no arm or object rows)",
    )
    parser.add_argument(
        "--stages",
        action="store_true",
        help=(
            "also time the tick's stages (filter/admittance, kinematics, rows, solve) in a second "
            "run"
        ),
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def container_grasp():
    """T_ee_obj of the study's container held at its end face B: the cup's z into the object, y up,
    at the preset's grip point (the grasp `proact.sim.episode` places; written out here so that the
    benchmark needs no simulator)."""
    from proact.sim.objects import object_preset

    obj = object_preset("container")
    T_obj_cup = np.eye(4)
    T_obj_cup[:3, :3] = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    T_obj_cup[:3, 3] = obj.grip_offset("B")
    return np.linalg.inv(T_obj_cup), obj.size


def _controller(args: argparse.Namespace):
    """The benchmark's controller and start state (the scripted demo's, carrying the container by
    default)."""
    from proact.control.low_level import LowLevelController
    from proact.control.params import QPParams
    from proact.demo import demo_start

    controller, start = demo_start(solver=args.solver)
    if args.paper_walls:
        controller = LowLevelController(
            robot=controller.robot, walls=controller.walls, qp=QPParams.paper(), solver=args.solver
        )
    else:
        controller.set_carried_object(*container_grasp())
    return controller, start


def run(args: argparse.Namespace) -> int:
    from proact.control.scripted import DEFAULT_PHASES, run_scripted

    if args.ticks < 100:
        raise InputError(f"--ticks must be at least 100, got {args.ticks}")
    controller, start = _controller(args)
    period = sum(p.duration_s for p in DEFAULT_PHASES)
    repeats = int(np.ceil((args.ticks + args.warmup) * CONTROL_DT / period))
    phases = DEFAULT_PHASES * repeats
    log = run_scripted(controller, start, phases)
    timed = slice(args.warmup, args.warmup + args.ticks)
    summary = latency_summary(log.tick_time_s[timed])
    cpu = latency_summary(log.tick_cpu_s[timed])
    cpu.pop("n")
    result = {
        "benchmark": "control tick (500 Hz)",
        "solver": controller.qp.solver,
        "walls": "paper"
        if controller.qp.params.is_paper_walls
        else "default (rotation-aware + arm and object capsules)",
        "capsules": len(controller.capsules),
        "ticks": summary.pop("n"),
        "safety_stops": int((~log.ok[timed]).sum()),
        "latency": summary,
        # CPU time of the tick's thread: what the tick itself costs, without preemption by other
        # processes (wall-clock p99 on a shared 2-core machine mostly measures the scheduler)
        "cpu_time": cpu,
        "target_p99_us": TARGET_P99_US,
        "target_met": summary["p99_us"] <= TARGET_P99_US,
        "machine": machine_info(),
    }
    if args.stages:
        from proact.bench.control_stages import staged_run

        stages = staged_run(lambda: _controller(args)[0], start, phases, log.u, timed)
        for name, s in stages.items():
            s.pop("n")
            result[f"stage_{name}"] = s  # CPU time per stage, µs
    print_result(result, args.json)
    return 0
