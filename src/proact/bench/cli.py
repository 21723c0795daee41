"""`proact bench NAME`: each benchmark is a module with `add_arguments(parser)` and `run(args)`."""

from __future__ import annotations

import argparse
import importlib

# name -> (module, one-line help)
BENCHMARKS = {
    "control": ("proact.bench.control", "the full 500 Hz tick: filter, admittance, kinematics, QP"),
    "predictor": (
        "proact.bench.predictor",
        "batch-1 latency of the learned twist predictor, one thread",
    ),
    "train": ("proact.bench.train", "training throughput of the paper-size model (samples/s)"),
    "sim": ("proact.bench.sim", "simulated seconds per wall second of a human-robot episode"),
    "mpc": ("proact.bench.mpc", "solve latency of the MPC baseline (K = 20), one core"),
    "study": (
        "proact.bench.study",
        "trials per minute of the closed-loop study, real-time factor of PROACT",
    ),
    "bridge": (
        "proact.bench.bridge",
        "ROS 2 bridge over DDS: observation-to-command latency, 500 Hz deadline misses",
    ),
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser(
        "bench",
        help="run a performance benchmark",
        description="Performance benchmarks. Record results with the command in "
        "docs/benchmarks.md.",
    )
    names = bench.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name, (module, help_text) in BENCHMARKS.items():
        p = names.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
