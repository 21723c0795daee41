r"""The pilot study's summary tables (paper Table I and the relative changes in §V-B's text).

Input: the study's **records**, a DataFrame with one row per trial and columns ``user``,
``controller``, ``configuration``, ``trial``, ``success`` and the metrics
`proact.study.metrics.METRIC_NAMES` (`proact.study.metrics.records_from_logs` makes one).

Aggregation, as Table I's caption says ("mean (SD) across participant-level means (N = 6)",
"exclude failed trials"):

1. failed trials are dropped;
2. participant-level means: per user and controller (and configuration, for the split table) the
   mean of each metric over that user's successful trials, :math:`\bar m_{u,c}`;
3. across users: the mean :math:`\frac{1}{N_c}\sum_u \bar m_{u,c}` and the sample SD
   (``ddof = 1``) of the :math:`\bar m_{u,c}`, over the :math:`N_c` users with at least one
   success.

Success is counted over all trials, ``k/n``. Relative changes (§V-B: "12.9 % shorter than
Compliance-only") are :math:`100\,(\mu_{target} - \mu_{ref})/\mu_{ref}` of those across-user
means; the configuration effect ("trials beginning with the robot behind the user have 7.0 % ...
lower completion time") compares, per configuration, the mean over controllers of the
controllers' across-user means.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from proact.errors import InputError
from proact.study.metrics import METRIC_NAMES

__all__ = [
    "CONTROLLERS",
    "METRIC_COLUMNS",
    "PAPER_TABLE_I",
    "RECORD_COLUMNS",
    "MetricColumn",
    "configuration_changes",
    "markdown_table",
    "participant_means",
    "relative_changes",
    "study_report_markdown",
    "study_table",
    "summarize",
    "validate_records",
]

#: The pilot study's controllers in Table I's order.
CONTROLLERS = ("Compliance-only", "MPC", "PROACT")
#: Table I of the paper (real-world pilot study, 6 users x 18 trials): success and, per metric,
#: (mean, SD) across participant-level means.
PAPER_TABLE_I: dict[str, dict[str, Any]] = {
    "Compliance-only": {
        "success": (36, 36),
        "time_s": (20.1, 2.2),
        "avg_speed": (0.445, 0.062),
        "avg_accel": (0.50, 0.08),
        "avg_force": (13.4, 1.5),
        "avg_torque": (3.06, 0.33),
        "interaction_work": (115.4, 17.9),
    },
    "MPC": {
        "success": (35, 36),
        "time_s": (18.8, 2.7),
        "avg_speed": (0.478, 0.071),
        "avg_accel": (0.84, 0.09),
        "avg_force": (9.3, 1.7),
        "avg_torque": (2.56, 0.55),
        "interaction_work": (59.2, 13.3),
    },
    "PROACT": {
        "success": (35, 36),
        "time_s": (17.5, 2.2),
        "avg_speed": (0.520, 0.068),
        "avg_accel": (0.84, 0.27),
        "avg_force": (8.2, 1.5),
        "avg_torque": (2.53, 0.77),
        "interaction_work": (47.1, 16.6),
    },
}

RECORD_COLUMNS = ("user", "controller", "configuration", "trial", "success", *METRIC_NAMES)


@dataclass(frozen=True)
class MetricColumn:
    """A Table I column: header (with the paper's ↑/↓: which direction is better) and the
    number of decimals the paper prints."""

    header: str
    decimals: int
    higher_is_better: bool


METRIC_COLUMNS: dict[str, MetricColumn] = {
    "time_s": MetricColumn("Time (s) ↓", 1, False),
    "avg_speed": MetricColumn("Avg. Speed (m/s) ↑", 3, True),
    "avg_accel": MetricColumn("Avg. Accel. (m/s²) ↓", 2, False),
    "avg_force": MetricColumn("Avg. Force (N) ↓", 1, False),
    "avg_torque": MetricColumn("Avg. Torque (N·m) ↓", 2, False),
    "interaction_work": MetricColumn("Int. Work (J) ↓", 1, False),
}
SUCCESS_HEADER = "Success Rate ↑"
NA = "n/a"


def validate_records(
    records: pd.DataFrame, controllers: Sequence[str] = CONTROLLERS
) -> pd.DataFrame:
    """A checked copy of `records` with ``success`` as bool; ValueError names the column/row."""
    if not isinstance(records, pd.DataFrame):
        raise ValueError(f"records: expected a pandas DataFrame, got {type(records).__name__}")
    missing = [c for c in RECORD_COLUMNS if c not in records.columns]
    if missing:
        raise InputError(f"records: missing column(s) {missing}")
    if records.empty:
        raise InputError("records: no trials")
    df = records.copy()
    unknown = sorted(set(df["controller"]) - set(controllers))
    if unknown:
        raise InputError(
            f"records: column 'controller' has {unknown}, not in controllers={list(controllers)}"
        )
    bad = ~df["success"].isin([True, False, 0, 1])
    if bad.any():
        raise InputError(
            f"records: column 'success', row {df.index[bad][0]!r}: expected a bool, "
            f"got {df.loc[bad, 'success'].iloc[0]!r}"
        )
    df["success"] = df["success"].astype(bool)
    key = ["user", "controller", "configuration", "trial"]
    dup = df.duplicated(key)
    if dup.any():
        raise InputError(f"records: duplicate trial {df.loc[dup, key].iloc[0].to_dict()}")
    for name in METRIC_NAMES:
        try:
            values = df[name].astype(np.float64)
        except (TypeError, ValueError):
            raise InputError(f"records: column {name!r} must be numeric") from None
        bad = df["success"] & ~np.isfinite(values)
        if bad.any():
            raise InputError(
                f"records: column {name!r}, row {df.index[bad][0]!r}: a successful trial "
                f"needs a finite value, got {values[bad].iloc[0]!r}"
            )
        df[name] = values
    return df


def _by(split_by_configuration: bool) -> list[str]:
    return ["configuration", "controller"] if split_by_configuration else ["controller"]


def participant_means(
    records: pd.DataFrame,
    *,
    split_by_configuration: bool = False,
    controllers: Sequence[str] = CONTROLLERS,
) -> pd.DataFrame:
    """Per user and controller (and configuration): the mean of each metric over the user's
    successful trials, with ``n_trials`` (how many). Users without a success there are absent."""
    df = validate_records(records, controllers)
    ok = df[df["success"]]
    keys = ["user", *_by(split_by_configuration)]
    out = ok.groupby(keys, sort=True)[list(METRIC_NAMES)].mean()
    out["n_trials"] = ok.groupby(keys, sort=True).size()
    return out.reset_index()


def _ordered_groups(
    df: pd.DataFrame, split_by_configuration: bool, controllers: Sequence[str]
) -> list[tuple[str, ...]]:
    present = [c for c in controllers if c in set(df["controller"])]
    if not split_by_configuration:
        return [(c,) for c in present]
    return [(cfg, c) for cfg in sorted(set(df["configuration"])) for c in present]


def summarize(
    records: pd.DataFrame,
    *,
    split_by_configuration: bool = False,
    controllers: Sequence[str] = CONTROLLERS,
) -> pd.DataFrame:
    """Numbers behind Table I, one row per controller (per configuration and controller):
    ``n_success``, ``n_trials``, ``n_users`` (users with a success) and ``{metric}_mean``,
    ``{metric}_sd`` across participant-level means (SD with ddof = 1; NaN for one user)."""
    df = validate_records(records, controllers)
    pm = participant_means(
        df, split_by_configuration=split_by_configuration, controllers=controllers
    )
    by = _by(split_by_configuration)
    rows = []
    for group in _ordered_groups(df, split_by_configuration, controllers):
        trials = df[(df[by] == list(group)).all(axis=1)]
        users = pm[(pm[by] == list(group)).all(axis=1)]
        row: dict[str, object] = dict(zip(by, group, strict=True))
        row |= {
            "n_success": int(trials["success"].sum()),
            "n_trials": len(trials),
            "n_users": len(users),
        }
        for name in METRIC_NAMES:
            row[f"{name}_mean"] = float(users[name].mean()) if len(users) else float("nan")
            row[f"{name}_sd"] = float(users[name].std(ddof=1)) if len(users) > 1 else float("nan")
        rows.append(row)
    return pd.DataFrame(rows)


def _mean_sd(mean: float, sd: float, decimals: int) -> str:
    if not np.isfinite(mean):
        return NA
    return (
        f"{mean:.{decimals}f} ({sd:.{decimals}f})"
        if np.isfinite(sd)
        else f"{mean:.{decimals}f} ({NA})"
    )


def study_table(
    records: pd.DataFrame,
    *,
    split_by_configuration: bool = False,
    controllers: Sequence[str] = CONTROLLERS,
) -> pd.DataFrame:
    """Table I as strings: ``Algorithm`` (and ``Configuration``), success ``k/n``, then each
    metric as ``mean (SD)`` across participant-level means with the paper's decimals."""
    s = summarize(records, split_by_configuration=split_by_configuration, controllers=controllers)
    out = pd.DataFrame({"Algorithm": s["controller"]})
    if split_by_configuration:
        out.insert(0, "Configuration", s["configuration"])
    out[SUCCESS_HEADER] = [f"{k}/{n}" for k, n in zip(s["n_success"], s["n_trials"], strict=True)]
    for name, col in METRIC_COLUMNS.items():
        out[col.header] = [
            _mean_sd(m, sd, col.decimals)
            for m, sd in zip(s[f"{name}_mean"], s[f"{name}_sd"], strict=True)
        ]
    return out


def _percent(target: float, reference: float) -> float:
    return 100.0 * (target - reference) / reference if reference != 0 else float("nan")


def relative_changes(
    records: pd.DataFrame,
    *,
    target: str = "PROACT",
    references: Sequence[str] = ("Compliance-only", "MPC"),
    controllers: Sequence[str] = CONTROLLERS,
) -> pd.DataFrame:
    """Percent change of each metric's across-user mean, ``target`` against each reference:
    one row per reference (``comparison`` = "PROACT vs MPC"), negative = lower. NaN where a
    mean is missing or the reference mean is 0."""
    s = summarize(records, controllers=controllers).set_index("controller")
    for name in (target, *references):
        if name not in s.index:
            raise InputError(f"relative_changes: no trials of controller {name!r} in the records")
    rows = [
        {
            "comparison": f"{target} vs {ref}",
            **{
                m: _percent(s.at[target, f"{m}_mean"], s.at[ref, f"{m}_mean"]) for m in METRIC_NAMES
            },
        }
        for ref in references
    ]
    return pd.DataFrame(rows)


def configuration_changes(
    records: pd.DataFrame,
    *,
    reference: str = "robot_ahead",
    other: str = "robot_behind",
    controllers: Sequence[str] = CONTROLLERS,
) -> pd.DataFrame:
    """Percent change of each metric, configuration ``other`` against ``reference``, across
    controllers: per configuration the mean over controllers of their across-user means (each
    controller weighs the same whatever its failures). One row."""
    s = summarize(records, split_by_configuration=True, controllers=controllers)
    for cfg in (reference, other):
        if cfg not in set(s["configuration"]):
            raise InputError(f"configuration_changes: no trials in configuration {cfg!r}")
    by_cfg = s.groupby("configuration")[[f"{m}_mean" for m in METRIC_NAMES]].mean()
    row = {
        "comparison": f"{other} vs {reference}",
        **{
            m: _percent(by_cfg.at[other, f"{m}_mean"], by_cfg.at[reference, f"{m}_mean"])
            for m in METRIC_NAMES
        },
    }
    return pd.DataFrame([row])


def _format_changes(changes: pd.DataFrame) -> pd.DataFrame:
    out = pd.DataFrame({"Comparison": changes["comparison"]})
    for name, col in METRIC_COLUMNS.items():
        out[col.header.rstrip(" ↑↓")] = [
            NA if not np.isfinite(v) else f"{v:+.1f} %" for v in changes[name]
        ]
    return out


def markdown_table(df: pd.DataFrame, n_label_columns: int = 1) -> str:
    """A GitHub Markdown table of `df` (cells as ``str``, NaN as "n/a"): the first
    ``n_label_columns`` left-aligned, the others right-aligned, as Table I's ``lrrr...``."""
    if df.columns.empty:
        raise ValueError("markdown_table: the DataFrame has no columns")
    if not 0 <= n_label_columns <= len(df.columns):
        raise ValueError(
            f"n_label_columns: must lie in [0, {len(df.columns)}], got {n_label_columns!r}"
        )

    def cell(v: object) -> str:
        if isinstance(v, float) and not np.isfinite(v):
            return NA
        return str(v).replace("|", "\\|")

    lines = [
        "| " + " | ".join(cell(c) for c in df.columns) + " |",
        "|"
        + "|".join([":---"] * n_label_columns + ["---:"] * (len(df.columns) - n_label_columns))
        + "|",
    ]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def study_report_markdown(
    records: pd.DataFrame, *, controllers: Sequence[str] = CONTROLLERS
) -> str:
    """Table I, its split by starting configuration and the relative changes, as Markdown."""
    df = validate_records(records, controllers)
    n_users = df["user"].nunique()
    parts = [
        f"Continuous metrics: mean (SD) across participant-level means (N = {n_users} users), "
        "failed trials excluded; success over all trials.",
        "",
        markdown_table(study_table(df, controllers=controllers)),
        "",
        "By starting configuration:",
        "",
        markdown_table(
            study_table(df, split_by_configuration=True, controllers=controllers), n_label_columns=2
        ),
    ]
    present = set(df["controller"])
    refs = [c for c in ("Compliance-only", "MPC") if c in present]
    if "PROACT" in present and refs:
        parts += [
            "",
            "Relative change of the across-user means (negative = lower):",
            "",
            markdown_table(
                _format_changes(relative_changes(df, references=refs, controllers=controllers))
            ),
        ]
    if {"robot_ahead", "robot_behind"} <= set(df.loc[df["success"], "configuration"]):
        parts += [
            "",
            "Robot behind vs robot ahead, mean over controllers:",
            "",
            markdown_table(_format_changes(configuration_changes(df, controllers=controllers))),
        ]
    return "\n".join(parts) + "\n"
