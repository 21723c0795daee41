"""`proact eval NAME`: evaluations of the study layer.

Each evaluation is a module exposing `add_arguments(parser)` and `run(args) -> int`, registered in
`EVAL_COMMANDS`; add a new one by adding a line there. The modules keep heavy imports (torch,
pandas, matplotlib) inside their functions so `proact --help` stays fast.
Register this module in `proact.cli.COMMAND_MODULES` as ``"proact.study.cli"``.
"""

from __future__ import annotations

import argparse
import importlib

# name -> (module, one-line help)
EVAL_COMMANDS = {
    "prediction": (
        "proact.study.prediction_cli",
        "prediction benchmark (paper §V-A): learned model vs Constant Twist vs MPC, MAE per "
        "horizon",
    ),
    "conclusions": (
        "proact.study.conclusions",
        "what study runs conclude (best controller, significant differences per metric) and "
        "whether they agree",
    ),
    "compare": (
        "proact.study.compare",
        "two study runs of the same plan, trial by trial: outcome flips and how far each metric "
        "moved",
    ),
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    ev = subparsers.add_parser(
        "eval",
        help="run an evaluation of the paper (prediction benchmark, ...)",
        description=(
            "Evaluations of the paper's §V. Each writes a run directory with JSON, Markdown and "
            "figures."
        ),
    )
    names = ev.add_subparsers(dest="eval", metavar="NAME", required=True)
    for name, (module, help_text) in EVAL_COMMANDS.items():
        p = names.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
