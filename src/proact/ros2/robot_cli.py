"""`proact robot run|sim|topics`: a study controller on a ROS 2 robot, and the simulator as one.

- ``proact robot run --robot FILE --controller PROACT|MPC|Compliance-only --layout L``: the 500 Hz
  loop against the robot's topics (`proact.ros2.run`), a trial log with ``--log``;
- ``proact robot sim --robot FILE [--layout L --configuration C --lockstep]``: the MuJoCo world
  with a simulated person, serving the same topics (`proact.ros2.sim_server`);
- ``proact robot topics --robot FILE``: the topic table the robot file describes.

Run both on one machine with ``--loopback`` (DDS on ``lo`` only). SIGINT and SIGTERM end a run
cleanly: zero commands, the log written. Register with `add_parser(subparsers)`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from proact.errors import InputError

__all__ = ["add_parser", "build_controller", "build_episode"]

CONTROLLERS = ("Compliance-only", "MPC", "PROACT")
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent.parent / "models" / "default"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        default="mmo700_ur10e",
        help="robot file (YAML) or a shipped one's name (default mmo700_ur10e)",
    )
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="DDS domain (ROS_DOMAIN_ID; default: the robot file's)",
    )
    p.add_argument(
        "--loopback",
        action="store_true",
        help="DDS on the loopback interface only (both ends on this host)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="simulator lockstep: one 2 ms tick per command, deterministic",
    )
    p.add_argument(
        "--layout",
        default="evaluation",
        help="built-in layout name or workspace file (default evaluation)",
    )
    p.add_argument(
        "--configuration",
        "--config",
        default="robot_ahead",
        choices=("robot_ahead", "robot_behind"),
        help="which end the robot holds (default robot_ahead)",
    )
    p.add_argument(
        "--object", default="container", help="carried object preset (default container)"
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    robot = subparsers.add_parser(
        "robot",
        help="run a controller on a ROS 2 robot (Cyclone DDS), or serve the simulator as one",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    cmds = robot.add_subparsers(dest="robot_command", metavar="COMMAND", required=True)

    run = cmds.add_parser(
        "run", help="the 500 Hz loop of a study controller against the robot's topics"
    )
    _common(run)
    run.add_argument("--controller", required=True, choices=CONTROLLERS)
    run.add_argument(
        "--checkpoint", type=Path, default=None, help="PROACT's model (default: the shipped model)"
    )
    run.add_argument("--backend", default="auto", help="PROACT's inference backend (default auto)")
    run.add_argument(
        "--duration",
        type=float,
        default=120.0,
        help="end the trial after this many seconds (default 120)",
    )
    run.add_argument(
        "--log",
        type=Path,
        default=None,
        help="write the trial log (Parquet, the study's format) here",
    )
    run.add_argument(
        "--person", default="operator", help="the person's id for the log (default operator)"
    )
    run.add_argument(
        "--sync-source",
        action="store_true",
        help="run MPC/PROACT's 20 Hz update inside the 500 Hz tick, as the study does (default: in "
        "a worker thread, unless --lockstep)",
    )
    run.add_argument(
        "--trigger",
        default="clock",
        choices=("clock", "data"),
        help="pace the loop by this host's clock (default) or by the robot's joint states (data)",
    )
    run.add_argument(
        "--wait",
        type=float,
        default=10.0,
        help="s to wait for every sensor stream at the start (default 10)",
    )
    run.set_defaults(func=_run_robot)

    sim = cmds.add_parser(
        "sim", help="the MuJoCo world with a simulated person, served as the robot's topics"
    )
    _common(sim)
    sim.add_argument(
        "--seed", type=int, default=0, help="episode seed (person, sensor noise; default 0)"
    )
    sim.add_argument(
        "--max-time", type=float, default=120.0, help="the episode's timeout in s (default 120)"
    )
    sim.add_argument(
        "--log", type=Path, default=None, help="write the simulator's episode log (the truth) here"
    )
    sim.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="STREAM:T:KIND",
        help=(
            "inject a fault: from sim time T the stream stops (stop) or carries NaN "
            "(nan), e.g. wrench:2:nan"
        ),
    )
    sim.add_argument(
        "--lockstep-timeout",
        type=float,
        default=10.0,
        help="lockstep: end after this long without a command",
    )
    sim.set_defaults(func=_run_sim)

    topics = cmds.add_parser("topics", help="print the robot file's topic table")
    topics.add_argument("--robot", default="mmo700_ur10e", help="robot file or shipped name")
    topics.add_argument("--json", action="store_true")
    topics.set_defaults(func=_run_topics)


# --------------------------------------------------------------------------- builders


def load_layout(name: str) -> Any:
    from proact.workspace import builtin_workspace, list_builtin_workspaces, load_workspace

    if Path(name).is_file():
        return load_workspace(name)
    if name in list_builtin_workspaces():
        return builtin_workspace(name)
    raise InputError(
        f"--layout {name!r}: neither a workspace file nor a built-in layout "
        f"({', '.join(list_builtin_workspaces())})"
    )


def build_controller(
    name: str,
    workspace: Any,
    object_name: str = "container",
    checkpoint: Path | None = None,
    backend: str = "auto",
    async_source: bool = False,
) -> Any:
    """The study's controller `name` for `workspace` (`proact.control.factory.make_controller`);
    with `async_source` its twist source (MPC, PROACT) runs in a worker thread
    (`proact.ros2.async_source`), as a real-time loop needs."""
    from proact.control.factory import make_controller, make_source
    from proact.sim.objects import object_preset

    if name == "PROACT" and checkpoint is None:
        checkpoint = DEFAULT_CHECKPOINT
    source = make_source(name, checkpoint, backend=backend)
    if async_source and name != "Compliance-only":  # Compliance-only's zero source costs nothing
        from proact.ros2.async_source import AsyncSource

        source = AsyncSource(source)
    return make_controller(
        name, workspace, source=source, object_size=object_preset(object_name).size
    )


def build_episode(
    robot: Any,
    workspace: Any,
    configuration: str,
    object_name: str,
    seed: int,
    max_time_s: float,
    person: Any = None,
    log_every: int = 5,
    controller_name: str = "over DDS",
) -> Any:
    """The simulator's `Episode` for `proact robot sim`: the default simulated person (leader),
    motion capture at the robot file's mocap rate."""
    from proact.sim.episode import Episode
    from proact.sim.mocap import MocapParams
    from proact.sim.person_params import PersonParams

    mocap = MocapParams(rate_hz=robot.topics["mocap_object"].rate_hz)
    return Episode(
        workspace,
        person or PersonParams(),
        configuration,
        object_name,
        seed=seed,
        max_time_s=max_time_s,
        controller_name=controller_name,
        log_every=log_every,
        mocap=mocap,
    )


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event):
    """SIGINT and SIGTERM set `stop` (the loop ends cleanly, sending zero) instead of raising
    somewhere inside a DDS write; a second SIGINT raises KeyboardInterrupt as usual."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        if stop.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _print(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        for key, value in summary.items():
            if key != "events":
                print(f"{key:<22} {value}")


# --------------------------------------------------------------------------- commands


def _run_robot(args: argparse.Namespace) -> int:
    from proact.ros2.interface import DdsRobotInterface
    from proact.ros2.robot_file import resolve_robot_file
    from proact.ros2.run import robot_trial_log, run_robot_trial

    robot = resolve_robot_file(args.robot)
    workspace = load_layout(args.layout)
    controller = build_controller(
        args.controller,
        workspace,
        args.object,
        args.checkpoint,
        args.backend,
        async_source=not (args.sync_source or args.lockstep),
    )
    bridge = DdsRobotInterface(robot, domain_id=args.domain_id, loopback=args.loopback)
    stop = threading.Event()
    with stop_on_signals(stop):
        try:
            result = run_robot_trial(
                bridge,
                controller,
                workspace,
                duration_s=args.duration,
                lockstep=args.lockstep,
                wait_timeout_s=args.wait,
                stop=stop,
                trigger=args.trigger,
            )
        finally:
            bridge.close()
            close = getattr(controller.source, "close", None)  # an AsyncSource's worker thread
            if callable(close):
                close()
    summary = {
        "termination": result.termination,
        "reason": result.reason,
        "completion_time_s": result.completion_time_s,
        "duration_s": round(result.duration_s, 3),
        **result.timing(),
        "zero_commands_sent": result.zero_sent,
        "zero_acknowledged": result.zero_acked,
        "events": result.events,
    }
    if args.log is not None and result.rows:
        from proact.sim.objects import object_preset
        from proact.sim.trial_log import write_trial_log

        meta = {
            "trial_id": args.log.stem,
            "layout": workspace.name,
            "workspace": workspace.to_dict(),
            "reference_route": workspace.reference_path_or_plan().tolist(),
            "person": {"person_id": args.person},
            "configuration": args.configuration,
            "controller": args.controller,
            "object": object_preset(args.object).to_dict(),
            "seed": 0,
            "control_rate_hz": robot.control_rate_hz,
            "log_rate_hz": robot.control_rate_hz / 5,
            "robot_file": robot.source,
            "source": "robot:ros2",
        }
        write_trial_log(args.log, robot_trial_log(result, controller, workspace, meta))
        summary["log"] = str(args.log)
    _print(summary, args.json)
    return 0 if result.termination in ("goal", "timeout") else 3


def _run_sim(args: argparse.Namespace) -> int:
    from proact.ros2.robot_file import resolve_robot_file
    from proact.ros2.sim_server import SimServer, parse_fault

    robot = resolve_robot_file(args.robot)
    workspace = load_layout(args.layout)
    faults = tuple(parse_fault(f) for f in args.fault)
    episode = build_episode(
        robot, workspace, args.configuration, args.object, args.seed, args.max_time
    )
    server = SimServer(
        robot,
        episode,
        lockstep=args.lockstep,
        loopback=args.loopback,
        domain_id=args.domain_id,
        faults=faults,
        lockstep_timeout_s=args.lockstep_timeout,
    )
    stop = threading.Event()
    print(
        f"proact robot sim: serving {robot.name} on DDS domain "
        f"{robot.domain_id if args.domain_id is None else args.domain_id}"
        f"{' (loopback)' if args.loopback else ''}{', lockstep' if args.lockstep else ''}",
        file=sys.stderr,
        flush=True,
    )
    with stop_on_signals(stop):
        summary = server.run(stop)
    if args.log is not None:
        trial_log = episode.log()
        trial_log.meta["sim_server"] = {k: v for k, v in summary.items() if k != "events"}
        trial_log.meta["events"] = trial_log.meta["events"] + summary["events"]
        from proact.sim.trial_log import write_trial_log

        write_trial_log(args.log, trial_log)
        summary["log"] = str(args.log)
    _print(summary, args.json)
    return 0


def _run_topics(args: argparse.Namespace) -> int:
    from proact.ros2.dds import describe
    from proact.ros2.robot_file import resolve_robot_file

    robot = resolve_robot_file(args.robot)
    rows = [describe(spec) for spec in robot.topics.values()]
    if args.json:
        print(
            json.dumps(
                {"robot": robot.name, "domain_id": robot.domain_id, "topics": rows}, indent=2
            )
        )
        return 0
    print(f"{robot.name} (DDS domain {robot.domain_id}, {robot.source})")
    for r in rows:
        print(
            f"  {r['role']:<17} {r['topic']:<42} {r['type']:<32} {r['reliability']:<11} depth "
            f"{r['depth']:<3} {r['rate_hz']:g} Hz"
        )
    return 0
