r"""Per-metric effect sizes of the study with paired bootstrap confidence intervals over users.

For each metric and each comparison PROACT vs a baseline (Compliance-only, MPC), from the
participant-level means :math:`\bar m_{u,c}` of successful trials (`proact.study.table`):

- **Percent change of the across-user means**, :math:`100\,(\mu_{PROACT} - \mu_{ref})/\mu_{ref}`,
  each mean over the users with a success under that controller: the relative changes of Table I's
  text (`proact.study.table.relative_changes`).
- **Paired median difference**, the median over the users with a success under both controllers of
  :math:`\bar m_{u,PROACT} - \bar m_{u,ref}`: the ``median_diff`` of the Wilcoxon tests
  (`proact.study.stats`).

**Paired bootstrap.** One seeded matrix of B resamples of the users (with replacement) is drawn per
scope and used for every metric and comparison, so a user's controllers stay together (paired) and
the metrics share their resamples. A resample's statistics are computed exactly as the point
estimate (NaN-aware: a resampled user without a success under a controller counts only where he
has one). The interval is the percentile interval (default 95 %, B = 2000); with fewer than two
users it is NaN. Scopes: all trials and each starting configuration.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import pandas as pd

from proact.errors import InputError
from proact.study.metrics import METRIC_NAMES
from proact.study.table import (
    CONTROLLERS,
    METRIC_COLUMNS,
    markdown_table,
    participant_means,
    validate_records,
)

__all__ = [
    "DEFAULT_B",
    "EFFECT_COLUMNS",
    "effect_sizes",
    "effect_sizes_markdown",
    "study_effect_sizes",
]

DEFAULT_B = 2000
DEFAULT_SEED = 0
EFFECT_COLUMNS = (
    "scope",
    "metric",
    "comparison",
    "n_users",
    "n_paired",
    "mean_target",
    "mean_reference",
    "pct_change",
    "pct_low",
    "pct_high",
    "median_diff",
    "median_low",
    "median_high",
)


def _pct(target: np.ndarray, reference: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(reference != 0, 100.0 * (target - reference) / reference, np.nan)


def effect_sizes(
    records: pd.DataFrame,
    *,
    configuration: str | None = None,
    target: str = "PROACT",
    references: Sequence[str] = ("Compliance-only", "MPC"),
    controllers: Sequence[str] = CONTROLLERS,
    n_boot: int = DEFAULT_B,
    seed: int = DEFAULT_SEED,
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Effect sizes of `target` against each of `references` (those with trials), every metric, with
    paired bootstrap percentile intervals; one row per (metric, comparison), `EFFECT_COLUMNS`.

    Args:
        records: the study's records (`proact.study.table`).
        configuration: only this starting configuration's trials (None: all; ``scope`` "all").
        n_boot: bootstrap resamples B.
        seed: the resampling seed (the same records and seed give the same intervals).
        confidence: the interval's level.
    """
    if not 0 < confidence < 1:
        raise InputError(f"confidence: must lie in (0, 1), got {confidence!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise InputError(f"n_boot: must be a positive integer, got {n_boot!r}")
    df = validate_records(records, controllers)
    if configuration is not None:
        if configuration not in set(df["configuration"]):
            raise InputError(
                f"configuration: {configuration!r} not in the records "
                f"({sorted(set(df['configuration']))})"
            )
        df = df[df["configuration"] == configuration]
    present = set(df["controller"])
    refs = [r for r in references if r in present and r != target]
    columns = list(EFFECT_COLUMNS)
    if target not in present or not refs:
        return pd.DataFrame(columns=columns)
    users = pd.Index(sorted(df["user"].astype(str).unique()), name="user")
    pm = participant_means(df, controllers=controllers)
    pm["user"] = pm["user"].astype(str)
    n = len(users)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 2000]))
    idx = rng.integers(0, n, size=(int(n_boot), n)) if n >= 2 else None
    lo_q, hi_q = 100 * (1 - confidence) / 2, 100 * (1 + confidence) / 2
    rows = []
    for ref in refs:  # grouped by comparison, metrics in Table I's order
        for metric in METRIC_NAMES:
            wide = pm.pivot(index="user", columns="controller", values=metric).reindex(
                index=users, columns=list(controllers)
            )
            t = wide[target].to_numpy(float)
            r = wide[ref].to_numpy(float)
            d = t - r
            paired = np.isfinite(d)
            row = {
                "scope": configuration or "all",
                "metric": metric,
                "comparison": f"{target} vs {ref}",
                "n_users": n,
                "n_paired": int(paired.sum()),
                "mean_target": float(np.nanmean(t)) if np.isfinite(t).any() else np.nan,
                "mean_reference": float(np.nanmean(r)) if np.isfinite(r).any() else np.nan,
                "median_diff": float(np.median(d[paired])) if paired.any() else np.nan,
            }
            row["pct_change"] = float(
                _pct(np.asarray(row["mean_target"]), np.asarray(row["mean_reference"]))
            )
            row.update(pct_low=np.nan, pct_high=np.nan, median_low=np.nan, median_high=np.nan)
            if idx is not None and paired.sum() >= 2:
                with warnings.catch_warnings():
                    warnings.simplefilter(
                        "ignore", RuntimeWarning
                    )  # a resample without any success: NaN
                    bt, br, bd = t[idx], r[idx], d[idx]
                    pct = _pct(np.nanmean(bt, axis=1), np.nanmean(br, axis=1))
                    med = np.nanmedian(bd, axis=1)
                row["pct_low"], row["pct_high"] = (
                    float(v) for v in np.nanpercentile(pct, [lo_q, hi_q])
                )
                row["median_low"], row["median_high"] = (
                    float(v) for v in np.nanpercentile(med, [lo_q, hi_q])
                )
            rows.append(row)
    return pd.DataFrame(rows)[columns]


def study_effect_sizes(
    records: pd.DataFrame,
    *,
    controllers: Sequence[str] = CONTROLLERS,
    n_boot: int = DEFAULT_B,
    seed: int = DEFAULT_SEED,
    confidence: float = 0.95,
) -> pd.DataFrame:
    """`effect_sizes` for all trials and for each starting configuration, concatenated."""
    df = validate_records(records, controllers)
    scopes: list[str | None] = [None, *sorted(set(df["configuration"]))]
    parts = [
        effect_sizes(
            df,
            configuration=s,
            controllers=controllers,
            n_boot=n_boot,
            seed=seed,
            confidence=confidence,
        )
        for s in scopes
    ]
    parts = [p for p in parts if len(p)]
    return (
        pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=list(EFFECT_COLUMNS))
    )


def _ci(value: float, low: float, high: float, fmt: str) -> str:
    if not np.isfinite(value):
        return "n/a"
    if not (np.isfinite(low) and np.isfinite(high)):
        return f"{value:{fmt}} (n/a)"
    return f"{value:{fmt}} [{low:{fmt}}, {high:{fmt}}]"


def effect_sizes_markdown(effects: pd.DataFrame) -> str:
    """One scope's (or several scopes') effect sizes as a Markdown table: the percent change of the
    means and the paired median difference (in the metric's unit), each with its interval."""
    missing = [c for c in EFFECT_COLUMNS if c not in effects.columns]
    if missing:
        raise ValueError(f"effects: missing column(s) {missing}")
    table = pd.DataFrame(
        {
            "Comparison": effects["comparison"],
            "Metric": [METRIC_COLUMNS[m].header.rstrip(" ↑↓") for m in effects["metric"]],
            "N (paired)": effects["n_paired"],
            "Change of means (%)": [
                _ci(v, lo, hi, "+.1f")
                for v, lo, hi in zip(
                    effects["pct_change"], effects["pct_low"], effects["pct_high"], strict=True
                )
            ],
            "Median paired diff.": [
                _ci(v, lo, hi, f"+.{METRIC_COLUMNS[m].decimals + 1}f")
                for m, v, lo, hi in zip(
                    effects["metric"],
                    effects["median_diff"],
                    effects["median_low"],
                    effects["median_high"],
                    strict=True,
                )
            ],
        }
    )
    if "scope" in effects.columns and effects["scope"].nunique() > 1:
        table.insert(0, "Scope", effects["scope"])
    return markdown_table(table, n_label_columns=len(table.columns) - 3)
