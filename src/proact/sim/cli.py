"""`proact sim ...`: pictures of trials and single human-robot episodes from the command line.

- ``proact sim show TRIAL.parquet [--out PNG] [--gif] [--layout NAME|FILE] [--render]``: a top-down
  PNG (and GIF) of an episode log or a dyad trial (`proact.sim.show`);
- ``proact sim episode [--layout L] [--configuration C] [--controller zero|compliance] ...``: run
  one episode with a simulated person and save its log (`proact.sim.episode`).

Register with `add_parser(subparsers)` (module ``proact.sim.cli``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from proact.errors import InputError

__all__ = ["add_parser"]

CONTROLLERS = ("zero", "compliance")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    sim = subparsers.add_parser(
        "sim",
        help="simulator: pictures of trials, human-robot episodes",
        description="The MuJoCo simulator of collaborative transport.",
    )
    cmds = sim.add_subparsers(dest="sim_command", metavar="COMMAND", required=True)

    show = cmds.add_parser(
        "show",
        help="top-down PNG (and GIF) of a trial file",
        description="Draw a trial (episode log or dyad trial) from above: walls, reference path, "
        "object footprints over time, robot base, person.",
    )
    show.add_argument(
        "trial", type=Path, help="a trial Parquet file (episode log or dataset trial)"
    )
    show.add_argument(
        "--out", type=Path, default=None, help="PNG path (default: TRIAL.png next to the trial)"
    )
    show.add_argument(
        "--gif", action="store_true", help="also write an animated GIF (next to the PNG)"
    )
    show.add_argument("--gif-out", type=Path, default=None, help="GIF path (implies --gif)")
    show.add_argument(
        "--layout",
        default=None,
        help="workspace file or built-in layout name (dyad trials; default: "
        "the dataset's layouts/ folder, else the built-in of that name)",
    )
    show.add_argument(
        "--render",
        action="store_true",
        help="also a MuJoCo offscreen render (episode logs; needs MUJOCO_GL)",
    )
    show.set_defaults(func=_run_show)

    ep = cmds.add_parser(
        "episode",
        help="run one human-robot episode and save its log",
        description=(
            "One simulated person (the leader) carries the object with the simulated robot."
        ),
    )
    ep.add_argument(
        "--layout",
        default="evaluation",
        help="built-in layout name or workspace file (default evaluation)",
    )
    ep.add_argument(
        "--configuration", default="robot_ahead", choices=("robot_ahead", "robot_behind")
    )
    ep.add_argument("--object", default="container", help="object preset (default container)")
    ep.add_argument(
        "--controller",
        default="compliance",
        choices=CONTROLLERS,
        help=(
            "zero: the robot holds still; compliance: admittance + whole-body QP with zero "
            "nominal twist"
        ),
    )
    ep.add_argument("--seed", type=int, default=0)
    ep.add_argument("--max-time", type=float, default=60.0, help="timeout in s (default 60)")
    ep.add_argument(
        "--log-every", type=int, default=5, help="log every n-th 500 Hz tick (default 5: 100 Hz)"
    )
    ep.add_argument(
        "--out", type=Path, default=Path("runs/sim/episode.parquet"), help="log path (Parquet)"
    )
    ep.add_argument("--show", action="store_true", help="also write the PNG and GIF of the episode")
    ep.add_argument("--json", action="store_true", help="print the summary as JSON")
    ep.set_defaults(func=_run_episode)


def _run_show(args: argparse.Namespace) -> int:
    if args.render and not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = (
            "egl"  # MuJoCo picks its GL backend when first imported: headless EGL
        )
    from proact.sim.show import show_trial

    try:
        written = show_trial(
            args.trial,
            out=args.out,
            gif=args.gif or args.gif_out is not None,
            gif_out=args.gif_out,
            layout=args.layout,
            render=args.render,
        )
    except RuntimeError as exc:  # no GL backend for --render (the PNG and GIF are written by then)
        print(f"proact: error: {exc}", file=sys.stderr)
        return 2
    for path in written:
        print(path)
    return 0


def _load_layout(name: str):
    from proact.workspace import builtin_workspace, list_builtin_workspaces, load_workspace

    if Path(name).is_file():
        return load_workspace(name)
    if name in list_builtin_workspaces():
        return builtin_workspace(name)
    raise InputError(
        f"--layout {name!r}: neither a workspace file nor a built-in layout "
        f"({', '.join(list_builtin_workspaces())})"
    )


def _run_episode(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from proact.rates import CONTROL_RATE_HZ
    from proact.sim.episode import Episode, run_episode
    from proact.sim.person_params import PersonParams

    workspace = _load_layout(args.layout)
    episode = Episode(
        workspace,
        PersonParams(),
        args.configuration,
        args.object,
        seed=args.seed,
        max_time_s=args.max_time,
        controller_name=args.controller,
        log_every=args.log_every,
    )
    if args.controller == "compliance":
        from proact.control.low_level import LowLevelController

        controller = LowLevelController(walls=workspace.walls)
        zero_twist = np.zeros(6)

        def step(obs):
            return controller.tick(obs.q_arm, obs.base_pose_odom, obs.wrench_ee, zero_twist).u
    else:
        zero_u = np.zeros(9)

        def step(obs):
            return zero_u

    bar = tqdm(
        total=round(args.max_time * CONTROL_RATE_HZ),
        unit="tick",
        desc="episode",
        leave=False,
        mininterval=0.5,
    )
    log = run_episode(episode, step, on_step=lambda obs, info: bar.update(1))
    bar.close()
    from proact.sim.trial_log import write_trial_log

    write_trial_log(args.out, log)
    summary = {
        "log": str(args.out),
        "termination": log.meta["termination"],
        "duration_s": round(float(log.t[-1]), 3),
        "start_shift_m": log.meta["start_shift_m"],
        "events": log.events,
    }
    if args.show:
        from proact.sim.show import show_trial

        summary["pictures"] = [str(p) for p in show_trial(args.out, gif=True)]
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for key, value in summary.items():
            print(f"{key:<14} {value}")
    return 0
