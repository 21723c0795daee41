"""`proact log ...`: trial logs for other tools.

- ``proact log export TRIAL.parquet --mcap [-o OUT.mcap | -o BAGDIR] [--force] [--json]``: the
  trial as a ROS 2 bag in MCAP storage (`proact.ros2.mcap_export`; topics in docs/robot_bridge.md).

Register with `add_parser(subparsers)` (module ``proact.ros2.log_cli``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_parser"]

_EXPORT_HELP = """\
Write a trial log as a ROS 2 bag (rosbag2, MCAP storage) with standard message types, so
Foxglove, PlotJuggler and `ros2 bag` open it: object, ee and base poses (PoseStamped), body
twists (TwistStamped), the F/T and true grasp wrenches (WrenchStamped), the arm's joint states
(JointState, UR10e joint names), the commands (/forward_velocity_controller/commands, /cmd_vel),
the controller's nominal object twist (20 Hz), the person, the grasp, events and TF
(map -> odom -> base_link -> ee, map -> object, map -> person; REP-105 names).

Stamps are the trial's time (s since the trial start, from ROS time 0). TRIAL is an episode log
(`proact study`, `proact sim episode`) or a dataset's dyad trial (object pose and TF only).

Output: OUT ending in .mcap (default TRIAL.mcap) is one self-contained MCAP file (what Foxglove
and PlotJuggler open, `ros2 bag play FILE.mcap` from Iron on); any other OUT is a bag directory
(OUT/metadata.yaml + OUT/OUT.mcap) for `ros2 bag play OUT` on every distribution. The output is
written beside its place and renamed: it is complete or absent. Topic table: docs/robot_bridge.md,
"Trial logs as ROS 2 bags".
"""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    log = subparsers.add_parser(
        "log",
        help="trial logs for other tools (ROS 2 bags)",
        description="Trial logs for other tools.",
    )
    cmds = log.add_subparsers(dest="log_command", metavar="COMMAND", required=True)
    ex = cmds.add_parser(
        "export",
        help="write a trial log as a ROS 2 bag (MCAP)",
        description=_EXPORT_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ex.add_argument(
        "trial", type=Path, help="a trial log (.parquet): an episode log or a dataset trial"
    )
    fmt = ex.add_mutually_exclusive_group(required=True)
    fmt.add_argument(
        "--mcap", action="store_true", help="ROS 2 bag in MCAP storage (the one format so far)"
    )
    ex.add_argument(
        "-o",
        "--out",
        type=Path,
        default=None,
        help="OUT.mcap (one MCAP file) or a bag directory (default: TRIAL.mcap next to the trial)",
    )
    ex.add_argument("--force", action="store_true", help="replace OUT if it exists")
    ex.add_argument(
        "--json", action="store_true", help="print the summary (topics, message counts) as JSON"
    )
    ex.set_defaults(func=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    from proact.ros2.mcap_export import export_mcap

    summary = export_mcap(args.trial, args.out, overwrite=args.force)
    if args.json:
        print(json.dumps(summary.to_dict(), indent=2))
        return 0
    total = sum(summary.counts.values())
    print(
        f"{summary.out}: {summary.kind} log, {summary.duration_s:.2f} s, {total} messages on "
        f"{sum(1 for n in summary.counts.values() if n)} topics (MCAP file {summary.mcap_file})"
    )
    return 0
