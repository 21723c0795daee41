"""`proact bench bridge`: the ROS 2 bridge's latency and the 500 Hz loop's deadline misses.

Two processes on this machine, DDS on loopback, as `proact robot sim` + `proact robot run`:
the simulator (`proact.ros2.sim_server`, real time, stamping each reading with the wall clock at
publication, as a driver does) in a child process, and here the run loop
(`proact.ros2.run.run_robot_trial`, clock-paced at 500 Hz) with a study controller.

Reported:

- **latency** (p50 / p99 / max): from the publication of a joint-state reading (its stamp) to the
  moment the command computed from it has been written to DDS: the DDS delivery, the bridge's
  conversion, the controller's tick and the two command writes -- "from a published observation
  to the command it produced";
- **deadline misses**: ticks whose work ended after their 2 ms period, of all ticks, and the
  largest lateness; the tick work (poll + read + controller + send) p50 / p99, split into the
  controller's step and the rest (bridge and loop); with the clock trigger the **jitter** of the
  loop's wake-up (actual minus scheduled start of a tick; a late tick starts at once);
- the simulator's own overruns (its ticks late on the wall clock), which delay the readings.

Target (issue 12): latency p99 <= 2 ms on this machine. A machine shared with other jobs adds
waiting for the CPU to all of these; the report gives the load average at the start.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from proact.bench.report import machine_info, print_result
from proact.errors import InputError

TARGET_P99_MS = 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seconds", type=float, default=10.0, help="seconds of the 500 Hz loop (default 10)"
    )
    parser.add_argument(
        "--controller",
        default="Compliance-only",
        choices=("Compliance-only", "MPC", "PROACT"),
        help="the study controller in the loop (default Compliance-only)",
    )
    parser.add_argument(
        "--trigger",
        default="clock",
        choices=("clock", "data"),
        help="the loop paced by this host's clock (default) or by each arriving joint state",
    )
    parser.add_argument(
        "--sync-source",
        action="store_true",
        help=(
            "MPC/PROACT's update inside the 500 Hz tick as in the study (default: a worker thread)"
        ),
    )
    parser.add_argument(
        "--layout", default="evaluation", help="built-in layout or file (default evaluation)"
    )
    parser.add_argument(
        "--robot", default="mmo700_ur10e", help="robot file or shipped name (default mmo700_ur10e)"
    )
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="DDS domain (default: 60..99, from the process id)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    import yaml

    from proact.config_files import read_mapping_file
    from proact.ros2.interface import DdsRobotInterface
    from proact.ros2.robot_cli import build_controller, load_layout
    from proact.ros2.robot_file import builtin_robot_file, parse_robot_file
    from proact.ros2.run import run_robot_trial

    if not args.seconds > 0:
        raise InputError(f"--seconds must be > 0, got {args.seconds}")
    path = Path(args.robot) if Path(args.robot).is_file() else builtin_robot_file(args.robot)
    data = copy.deepcopy(read_mapping_file(path, "robot file"))
    data["domain_id"] = (
        args.domain_id if args.domain_id is not None else 60 + os.getpid() % 40
    )  # apart from the tests' 100+
    robot = parse_robot_file(data, str(path))
    workspace = load_layout(args.layout)
    controller = build_controller(args.controller, workspace, async_source=not args.sync_source)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    with tempfile.TemporaryDirectory() as tmp:
        robot_path = Path(tmp) / "robot.yaml"
        robot_path.write_text(yaml.safe_dump(data), encoding="utf-8")
        sim_cmd = [
            sys.executable,
            "-c",
            "import sys; from proact.cli import main; sys.exit(main())",
            "robot",
            "sim",
            "--robot",
            str(robot_path),
            "--layout",
            args.layout,
            "--loopback",
            "--json",
            "--max-time",
            f"{args.seconds + 2 * robot.ft_zero_s + 30:g}",
        ]
        proc = subprocess.Popen(sim_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            bridge = DdsRobotInterface(robot, loopback=True)
            res = run_robot_trial(
                bridge,
                controller,
                workspace,
                duration_s=args.seconds,
                wait_timeout_s=60.0,
                trigger=args.trigger,
            )
            bridge.close()
        finally:
            proc.terminate()  # SIGTERM: the simulator ends cleanly and prints its summary
            try:
                out, err = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate()
    try:
        sim = json.loads(out)
    except json.JSONDecodeError:
        sim = {"error": (err or "")[-500:]}
    timing = res.timing()
    p99 = timing["latency_ms_p99"]
    result = {
        "benchmark": (
            "ROS 2 bridge over Cyclone DDS (loopback): simulator process -> run loop -> commands"
        ),
        "controller": args.controller,
        "trigger": args.trigger,
        "source": getattr(controller.source, "name", ""),
        "layout": args.layout,
        "termination": res.termination,
        "reason": res.reason,
        "ticks": res.ticks,
        "latency_ms_p50": timing["latency_ms_p50"],
        "latency_ms_p99": p99,
        "latency_ms_max": timing["latency_ms_max"],
        "deadline_misses": res.deadline_misses,
        "deadline_miss_fraction": round(res.deadline_misses / res.ticks, 5) if res.ticks else None,
        "max_lateness_ms": timing["max_lateness_ms"],
        "tick_work_ms_p50": timing["tick_work_ms_p50"],
        "tick_work_ms_p99": timing["tick_work_ms_p99"],
        "controller_ms_p50": timing["controller_ms_p50"],
        "controller_ms_p99": timing["controller_ms_p99"],
        "bridge_ms_p50": timing["bridge_ms_p50"],
        "bridge_ms_p99": timing["bridge_ms_p99"],
        "wake_jitter_ms_p50": timing["wake_jitter_ms_p50"],
        "wake_jitter_ms_p99": timing["wake_jitter_ms_p99"],
        "events": [e for e in res.events if e["kind"] != "deadline_miss"][:10]
        + [e for e in res.events if e["kind"] == "deadline_miss"][:5],
        "sim_overruns": sim.get("overruns"),
        "sim_ticks": sim.get("ticks"),
        "sim_commands": sim.get("commands"),
        "target_latency_ms_p99": TARGET_P99_MS,
        "target_met": p99 is not None and p99 <= TARGET_P99_MS,
        "load_average_1min": round(load, 2),
        "cyclonedds": _version("cyclonedds"),
        "machine": machine_info(),
    }
    print_result(result, args.json)
    return 0


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"
