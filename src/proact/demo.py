"""`proact demo`: the main job.

By default it runs a reduced simulated pilot study (paper §V-B): 2 simulated users x 6 trials
(Compliance-only, MPC and PROACT, robot ahead of and behind the person) in the evaluation
workspace with the shipped default model, and prints the Table I summary and the report path.
The full study is `proact study` (6 users x 18 trials).

With `--stack` it instead runs the control benchmark and a short scripted demonstration of the
500 Hz stack alone: a scripted person wrench drives the admittance layer and the whole-body QP,
the robot is integrated kinematically from its own commands, and a wall limits the base.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from proact.rates import CONTROL_DT


def demo_start(solver: str | None = None):
    """The controller and start state used by the demo and the control benchmark: the robot at the
    evaluation workspace's start, facing along the start heading, with the layout's walls."""
    from proact.control.low_level import LowLevelController
    from proact.robot.model import RobotModel, RobotState
    from proact.workspace import builtin_workspace

    workspace = builtin_workspace("evaluation")
    robot = RobotModel()
    start = workspace.start
    base_pose = np.array([start.x, start.y, start.yaw])
    controller = LowLevelController(robot=robot, walls=workspace.walls, solver=solver)
    return controller, RobotState(q_arm=robot.q_arm_nominal.copy(), base_pose=base_pose)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="the main job: a reduced simulated pilot study (--stack: the control stack alone)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)"
    )
    p.add_argument(
        "--users", type=int, default=2, help="simulated users in the reduced study (default 2)"
    )
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: all cores)"
    )
    p.add_argument(
        "--checkpoint", type=Path, default=None, help="learned model (default: the shipped model)"
    )
    p.add_argument(
        "--stack",
        action="store_true",
        help="run the control benchmark + scripted stack demonstration instead",
    )
    p.add_argument(
        "--bench-ticks",
        type=int,
        default=10000,
        help="with --stack: ticks for the control benchmark (0 skips it; default 10000)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.stack:
        return run_stack(args)
    import pandas as pd

    from proact.study.records import failure_lines
    from proact.study.runner import run_reduced_study

    print(
        f"PROACT main job: reduced simulated pilot study ({args.users} users x 6 trials, "
        f"evaluation workspace)."
    )
    print("The full study: proact study --out runs/study\n")
    table_md, report_path = run_reduced_study(
        args.out,
        users=args.users,
        trials_per_condition=1,
        checkpoint=args.checkpoint,
        workers=args.workers,
    )
    print(table_md)
    records = pd.read_parquet(Path(report_path).parent / "records.parquet")
    failed = failure_lines(records)
    if failed:  # where each failed trial failed: which body hit which wall, when
        n_robot = (
            int(records["robot_caused"].eq(True).sum()) if "robot_caused" in records else 0
        )  # may hold None
        print(f"\nfailed trials ({len(failed)}; {n_robot} robot-caused collision(s)):")
        print("\n".join(f"  {line}" for line in failed))
    print(f"\nreport: {report_path}")
    return 0


def run_stack(args: argparse.Namespace) -> int:
    from proact import io_atomic
    from proact.bench import control as bench_control
    from proact.control.scripted import DEFAULT_PHASES, run_scripted

    print("PROACT control stack: control benchmark + scripted demonstration.\n")
    if args.bench_ticks > 0:
        print(f"== proact bench control --ticks {args.bench_ticks}")
        bench_control.run(
            argparse.Namespace(ticks=args.bench_ticks, solver=None, warmup=500, json=False)
        )
        print()

    controller, start = demo_start()
    log = run_scripted(controller, start, DEFAULT_PHASES)
    rows = summarize(log)
    print("== scripted demonstration (evaluation workspace, kinematic robot, 500 Hz)")
    header = (
        f"{'phase':<24} {'s':>5} {'base m/s':>9} {'|ω_z| rad/s':>11} {'min α':>6} "
        f"{'EE moved m':>10} {'stops':>5}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['phase']:<24} {r['duration_s']:>5.1f} {r['max_base_speed']:>9.3f} "
            f"{r['max_yaw_rate']:>11.3f} "
            f"{r['min_alpha']:>6.2f} {r['ee_displacement_m']:>10.3f} {r['safety_stops']:>5d}"
        )
    clearance = min_wall_clearance(controller, log)
    print(
        f"\nminimum base-to-wall clearance: {clearance:.3f} m; safety stops: {int((~log.ok).sum())}"
    )
    out = args.out / "stack"
    out.mkdir(parents=True, exist_ok=True)
    io_atomic.write_json(out / "summary.json", {"phases": rows, "min_wall_clearance_m": clearance})
    figure = out / "demo.png"
    plot(controller, log, figure)
    print(f"figure: {figure}\nsummary: {out / 'summary.json'}")
    return 0


def summarize(log) -> list[dict]:
    rows = []
    phases = np.array(log.phase)
    for name in dict.fromkeys(log.phase):
        idx = np.flatnonzero(phases == name)
        u = log.u[idx]
        rows.append(
            {
                "phase": name,
                "duration_s": float(len(idx) * CONTROL_DT),
                "max_base_speed": float(np.linalg.norm(u[:, 6:8], axis=1).max()),
                "max_yaw_rate": float(np.abs(u[:, 8]).max()),
                "min_alpha": float(log.alpha[idx].min()),
                "ee_displacement_m": float(
                    np.linalg.norm(log.ee_position[idx[-1]] - log.ee_position[idx[0]])
                ),
                "safety_stops": int((~log.ok[idx]).sum()),
            }
        )
    return rows


def min_wall_clearance(controller, log) -> float:
    from proact.control.obstacles import footprint_world
    from proact.geometry.segments import polygon_segments_distance

    step = 25
    return float(
        min(
            polygon_segments_distance(
                footprint_world(controller.robot.footprint_base, pose), controller.walls
            ).min()
            for pose in log.base_pose[::step]
        )
    )


def plot(controller, log, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from proact import io_atomic
    from proact.control.obstacles import footprint_world

    fig, (ax_map, ax_v) = plt.subplots(
        1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1, 1.4]}
    )
    for seg in controller.walls:
        ax_map.plot(seg[:, 0], seg[:, 1], color="0.2", lw=2)
    for pose in log.base_pose[::500]:
        poly = footprint_world(controller.robot.footprint_base, pose)
        ax_map.fill(poly[:, 0], poly[:, 1], alpha=0.12, color="tab:blue")
    ax_map.plot(log.base_pose[:, 0], log.base_pose[:, 1], color="tab:blue", label="base centre")
    ax_map.plot(
        log.ee_position[:, 0], log.ee_position[:, 1], color="tab:orange", label="end effector"
    )
    ax_map.set_aspect("equal")
    ax_map.set_xlabel("x [m]")
    ax_map.set_ylabel("y [m]")
    ax_map.legend(loc="best")
    ax_map.set_title("top-down: base footprints every 1 s")
    speed = np.linalg.norm(log.u[:, 6:8], axis=1)
    ax_v.plot(log.t, speed, label="base speed |v_xy| [m/s]")
    ax_v.plot(log.t, log.u[:, 8], label="ω_z [rad/s]")
    ax_v.plot(log.t, log.alpha, label="α", ls="--")
    ax_v.axhline(0.8, color="0.5", lw=0.8, ls=":")
    edges = np.flatnonzero(np.r_[True, np.array(log.phase[1:]) != np.array(log.phase[:-1])])
    for k, i in enumerate(edges):
        ax_v.axvline(log.t[i], color="0.7", lw=0.8)
        ax_v.text(
            log.t[i] + 0.05,
            1.02 + 0.07 * (k % 2),
            log.phase[i],
            fontsize=7,
            transform=ax_v.get_xaxis_transform(),
        )
    ax_v.set_xlabel("t [s]")
    ax_v.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    with io_atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
