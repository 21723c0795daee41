"""`proact eval conclusions RUN [RUN ...]`: what a study concludes, and whether other runs agree.

A study's conclusions, per scope (all trials, each starting configuration) and metric: which
controller is best (the lowest across-user mean, or the highest for speed: Table I's arrows) and
which pairwise differences are significant (Wilcoxon signed-rank, Holm over the three pairs,
α = 0.05: `proact.study.stats.study_tests`), each with its direction ("PROACT < MPC"). The stability
check of the powered study (docs/study.md) runs the same program under another seed stream and
with the other inference backend and asks this module whether the conclusions are the same.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from proact.control.factory import CONTROLLERS
from proact.study.stats import study_tests
from proact.study.table import METRIC_COLUMNS, participant_means, validate_records

__all__ = ["compare_conclusions", "conclusions", "conclusions_markdown"]


def _significant(tests: pd.DataFrame) -> str:
    rows = tests[(tests["test"] == "wilcoxon") & tests["significant"]]
    out = []
    for comparison, diff in zip(rows["comparison"], rows["median_diff"], strict=True):
        later, earlier = comparison.split(" vs ")
        out.append(f"{later} {'<' if diff < 0 else '>'} {earlier}")
    return "; ".join(sorted(out)) or "none"


def conclusions(records: pd.DataFrame, alpha: float = 0.05) -> pd.DataFrame:
    """One row per scope and metric: ``best`` controller and ``significant`` differences."""
    controllers = tuple(c for c in CONTROLLERS if c in set(records["controller"]))
    df = validate_records(records, controllers)
    rows = []
    for scope in (None, *sorted(set(df["configuration"]))):
        part = df if scope is None else df[df["configuration"] == scope]
        means = (
            participant_means(part, controllers=controllers)
            .groupby("controller")[list(METRIC_COLUMNS)]
            .mean()
        )
        tests = study_tests(part, controllers=controllers, alpha=alpha)
        for metric, column in METRIC_COLUMNS.items():
            values = means[metric].dropna()
            best = (
                (values.idxmax() if column.higher_is_better else values.idxmin())
                if len(values)
                else "n/a"
            )
            rows.append(
                {
                    "scope": scope or "all",
                    "metric": metric,
                    "best": best,
                    "significant": _significant(tests[tests["metric"] == metric]),
                }
            )
    return pd.DataFrame(rows)


def compare_conclusions(runs: Mapping[str, pd.DataFrame], alpha: float = 0.05) -> pd.DataFrame:
    """The conclusions of every run side by side (columns ``best: LABEL`` and ``significant:
    LABEL``) and ``same``: whether every run names the same best controller and the same
    significant differences."""
    tables = {
        label: conclusions(records, alpha).set_index(["scope", "metric"])
        for label, records in runs.items()
    }
    out = pd.concat(tables, axis=1)
    out.columns = [f"{what}: {label}" for label, what in out.columns]
    labels = list(tables)
    same = pd.Series(True, index=out.index)
    for what in ("best", "significant"):
        first = out[f"{what}: {labels[0]}"]
        for label in labels[1:]:
            same &= out[f"{what}: {label}"] == first
    out["same"] = same
    return out.reset_index()


def conclusions_markdown(table: pd.DataFrame) -> str:
    cols = list(table.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(":---" for _ in cols) + "|"]
    for row in table.itertuples(index=False):
        lines.append(
            "| "
            + " | ".join("yes" if v is True else "**no**" if v is False else str(v) for v in row)
            + " |"
        )
    agree = int(table["same"].sum()) if "same" in table else len(table)
    lines.append(f"\n{agree} of {len(table)} conclusions the same in every run.")
    return "\n".join(lines) + "\n"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "runs",
        nargs="+",
        type=Path,
        help="`proact study` run directories (the first is the reference)",
    )
    parser.add_argument(
        "--alpha",
        type=float,
        default=0.05,
        help="significance level on the Holm-adjusted p (default 0.05)",
    )
    parser.add_argument("--json", action="store_true", help="print the table as JSON")


def run(args: argparse.Namespace) -> int:
    from proact.study.compare import read_run_records

    runs = {str(path): read_run_records(path) for path in args.runs}
    table = compare_conclusions(runs, args.alpha)
    if args.json:
        print(json.dumps(table.to_dict(orient="records"), indent=2))
    else:
        print(conclusions_markdown(table), end="")
    return 0
