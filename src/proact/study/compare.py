"""`proact eval compare RUN_A RUN_B`: how far two study runs of the same plan differ, trial by
trial.

The same trial (same id: user, configuration, repetition, controller) in two runs that differ in
one setting -- the inference backend, noise on the predictions, the machine -- shows how sensitive
the study is to that setting: how many outcomes flip (goal in one run, a failure in the other)
and how far each metric moves in the trials both runs completed. Both runs' records are read from
their ``records.parquet`` (`proact.study.records.study_records`); trials present in only one run
are counted, not compared.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

from proact.errors import DataFileError
from proact.study.metrics import METRIC_NAMES

__all__ = ["compare_runs", "comparison_markdown", "read_run_records"]


def read_run_records(run: str | Path) -> pd.DataFrame:
    """The records of study run directory `run` (its ``records.parquet``)."""
    path = Path(run) / "records.parquet"
    if not path.is_file():
        raise FileNotFoundError(
            f"{run}: no records.parquet (not a finished `proact study` run directory)"
        )
    records = pd.read_parquet(path)
    missing = {"trial", "controller", "success", "outcome"} - set(records.columns)
    if missing:
        raise DataFileError(f"{path}: missing columns {sorted(missing)}")
    return records


def compare_runs(a: pd.DataFrame, b: pd.DataFrame) -> dict[str, Any]:
    """Per controller: trials in both runs, outcome flips (and which trials), and for the trials
    both completed the median and largest absolute change of each metric, also relative to the
    metric's mean in run `a`."""
    both = a.merge(b, on="trial", suffixes=("_a", "_b"))
    out: dict[str, Any] = {
        "only_in_a": sorted(set(a.trial) - set(b.trial)),
        "only_in_b": sorted(set(b.trial) - set(a.trial)),
        "controllers": {},
    }
    for controller, rows in both.groupby("controller_a", sort=False):
        flips = rows[rows.success_a != rows.success_b]
        ok = rows[rows.success_a & rows.success_b]
        metrics = {}
        for key in METRIC_NAMES:
            ca, cb = f"{key}_a", f"{key}_b"
            if ca not in ok or not len(ok):
                continue
            delta = (ok[cb] - ok[ca]).abs()
            scale = float(ok[ca].abs().mean())
            metrics[key] = {
                "median_abs": float(delta.median()),
                "max_abs": float(delta.max()),
                "median_rel": float(delta.median() / scale) if scale > 0 else math.nan,
                "identical": int((delta == 0).sum()),
            }
        out["controllers"][str(controller)] = {
            "trials": len(rows),
            "both_succeeded": len(ok),
            "success_a": int(rows.success_a.sum()),
            "success_b": int(rows.success_b.sum()),
            "flips": len(flips),
            "flipped_trials": [
                f"{t}: {oa} -> {ob}"
                for t, oa, ob in zip(flips.trial, flips.outcome_a, flips.outcome_b, strict=True)
            ],
            "metrics": metrics,
        }
    return out


def comparison_markdown(result: dict[str, Any], label_a: str, label_b: str) -> str:
    lines = [
        f"Run A: `{label_a}`; run B: `{label_b}`.",
        "",
        "| Controller | Trials | Success A | Success B | Outcome flips | Both succeeded |",
        "|:---|---:|---:|---:|---:|---:|",
    ]
    for name, c in result["controllers"].items():
        lines.append(
            f"| {name} | {c['trials']} | {c['success_a']} | {c['success_b']} | {c['flips']} | "
            f"{c['both_succeeded']} |"
        )
    lines += [
        "",
        "Change of each metric in the trials both runs completed (median / largest absolute; "
        "median relative to run A's mean; trials with bit-identical values):",
        "",
        "| Controller | Metric | Median abs. | Max abs. | Median rel. | Identical |",
        "|:---|:---|---:|---:|---:|---:|",
    ]
    for name, c in result["controllers"].items():
        for key, m in c["metrics"].items():
            lines.append(
                f"| {name} | {key} | {m['median_abs']:.3g} | {m['max_abs']:.3g} | "
                f"{100 * m['median_rel']:.2f} % | {m['identical']}/{c['both_succeeded']} |"
            )
    flipped = [t for c in result["controllers"].values() for t in c["flipped_trials"]]
    if flipped:
        lines += ["", "Flipped trials:", ""] + [f"- {t}" for t in flipped]
    for side in ("a", "b"):
        if result[f"only_in_{side}"]:
            lines.append(f"\n{len(result[f'only_in_{side}'])} trial(s) only in run {side.upper()}.")
    return "\n".join(lines) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_a", type=Path, help="a `proact study` run directory (the reference)")
    parser.add_argument("run_b", type=Path, help="a run of the same plan with one setting changed")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")


def run(args: argparse.Namespace) -> int:
    result = compare_runs(read_run_records(args.run_a), read_run_records(args.run_b))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(comparison_markdown(result, str(args.run_a), str(args.run_b)), end="")
    return 0
