r"""Significance tests of the pilot study: Friedman, pairwise Wilcoxon signed-rank, Holm.

The unit of analysis is the participant, as in Table I: each test runs on the participant-level
means :math:`\bar m_{u,c}` (`proact.study.table.participant_means`, failed trials excluded), a
repeated-measures design with the controllers as the within-subject factor.

- **Friedman** (`scipy.stats.friedmanchisquare`), one per metric, over the users with a success
  under every controller; the metrics' Friedman p-values are Holm-corrected together (6 tests).
- **Wilcoxon signed-rank** (`scipy.stats.wilcoxon`, two-sided, zero differences dropped:
  ``zero_method="wilcox"``), per metric for each controller pair, over the users with a success
  under both (pairwise deletion: a user missing one controller still counts for the other pair);
  the three pairs of a metric are Holm-corrected together.
- **Holm–Bonferroni** (`holm`): sort the m p-values, :math:`p_{(i)}^{adj} = \max_{j \le i}
  \min(1, (m - j + 1)\,p_{(j)})`; NaN p-values are left out of the family.

Small samples: with N users and no ties the exact signed-rank test cannot go below
:math:`p = 2/2^N` (`min_wilcoxon_p`): 0.03125 for N = 6, so after Holm over three pairs the
smallest reachable adjusted p is 0.094, and no pairwise difference can be significant at 0.05
with six participants. The Friedman test's χ² approximation is coarse at N = 6 as well.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from proact.errors import InputError
from proact.study.metrics import METRIC_NAMES
from proact.study.table import CONTROLLERS, markdown_table, participant_means, validate_records

__all__ = [
    "TEST_COLUMNS",
    "holm",
    "min_wilcoxon_p",
    "significance_markdown",
    "study_tests",
]

TEST_COLUMNS = (
    "metric",
    "test",
    "comparison",
    "n_users",
    "dropped_users",
    "statistic",
    "p_value",
    "p_holm",
    "significant",
    "median_diff",
    "note",
)


def holm(p_values: ArrayLike) -> NDArray[np.float64]:
    """Holm–Bonferroni adjusted p-values, in the input's order; NaN entries stay NaN and are not
    counted in the family size."""
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1:
        raise ValueError(f"p_values: expected a 1-D sequence, got shape {p.shape}")
    finite = np.isfinite(p)
    if np.any((p[finite] < 0) | (p[finite] > 1)):
        raise ValueError(
            f"p_values: must lie in [0, 1], got {p[finite][(p[finite] < 0) | (p[finite] > 1)][0]!r}"
        )
    out = np.full_like(p, np.nan)
    idx = np.flatnonzero(finite)
    order = idx[np.argsort(p[idx], kind="stable")]
    m = order.size
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(scaled)  # adjusted p-values never decrease with rank
    return out


def min_wilcoxon_p(n: int) -> float:
    """The smallest two-sided p-value of the exact signed-rank test with n non-zero, untied
    differences: all signs alike, probability 2 / 2^n."""
    if n < 1:
        raise ValueError(f"n: need at least one difference, got {n}")
    return 2.0 / 2.0**n


def _wide(pm: pd.DataFrame, metric: str, controllers: Sequence[str]) -> pd.DataFrame:
    """users × controllers table of one metric's participant means (NaN: no success)."""
    return pm.pivot(index="user", columns="controller", values=metric).reindex(
        columns=list(controllers)
    )


def _users(index: pd.Index) -> str:
    return ", ".join(str(u) for u in index)


def _friedman(wide: pd.DataFrame, metric: str) -> dict[str, Any]:
    complete = wide.dropna()
    row: dict[str, Any] = {
        "metric": metric,
        "test": "friedman",
        "comparison": " / ".join(wide.columns),
        "n_users": len(complete),
        "dropped_users": _users(wide.index.difference(complete.index)),
        "statistic": np.nan,
        "p_value": np.nan,
        "median_diff": np.nan,
        "note": "",
    }
    if wide.shape[1] < 3:
        row["note"] = "Friedman needs at least 3 controllers"
    elif len(complete) < 2:
        row["note"] = f"{len(complete)} user(s) with every controller: too few"
    elif np.all(complete.to_numpy() == complete.to_numpy()[:, :1]):
        row["note"] = "every user ties across controllers"
    else:
        res = stats.friedmanchisquare(*(complete[c].to_numpy() for c in complete.columns))
        row["statistic"], row["p_value"] = float(res.statistic), float(res.pvalue)
    return row


def _wilcoxon(wide: pd.DataFrame, metric: str, a: str, b: str, method: str) -> dict[str, Any]:
    pair = wide[[a, b]].dropna()
    diff = (pair[a] - pair[b]).to_numpy()
    row: dict[str, Any] = {
        "metric": metric,
        "test": "wilcoxon",
        "comparison": f"{a} vs {b}",
        "n_users": len(pair),
        "dropped_users": _users(wide.index.difference(pair.index)),
        "statistic": np.nan,
        "p_value": np.nan,
        "median_diff": float(np.median(diff)) if diff.size else np.nan,
        "note": "",
    }
    if len(pair) == 0:
        row["note"] = "no user with a success under both controllers"
    elif not np.any(diff != 0):
        row["note"] = "no user with a non-zero difference"
    else:
        res = stats.wilcoxon(
            pair[a].to_numpy(),
            pair[b].to_numpy(),
            zero_method="wilcox",
            alternative="two-sided",
            method=method,
        )
        row["statistic"], row["p_value"] = float(res.statistic), float(res.pvalue)
        n_zero = int(np.count_nonzero(diff == 0))
        if n_zero:
            row["note"] = f"{n_zero} zero difference(s) dropped"
    return row


def study_tests(
    records: pd.DataFrame,
    *,
    configuration: str | None = None,
    controllers: Sequence[str] = CONTROLLERS,
    alpha: float = 0.05,
    method: str = "auto",
) -> pd.DataFrame:
    """Friedman and pairwise Wilcoxon tests of every metric, tidy (`TEST_COLUMNS`).

    Args:
        records: the study's records (`proact.study.table`).
        configuration: test only the trials of this starting configuration (None: all).
        controllers: the within-subject levels, in order; pairs are (later vs earlier), e.g.
            "PROACT vs Compliance-only", and ``median_diff`` is the median over users of
            (later − earlier).
        alpha: the level for ``significant`` (on the Holm-adjusted p).
        method: `scipy.stats.wilcoxon`'s ``method`` ("auto": exact for n <= 50 untied).
    """
    if not 0 < alpha < 1:
        raise InputError(f"alpha: must lie in (0, 1), got {alpha!r}")
    df = validate_records(records, controllers)
    if configuration is not None:
        if configuration not in set(df["configuration"]):
            raise InputError(
                f"configuration: {configuration!r} not in the records "
                f"({sorted(set(df['configuration']))})"
            )
        df = df[df["configuration"] == configuration]
    pm = participant_means(df, controllers=controllers)
    all_users = pd.Index(sorted(df["user"].unique()), name="user")
    friedman_rows, wilcoxon_rows = [], []
    pairs = [(b, a) for a, b in itertools.combinations(controllers, 2)]
    for metric in METRIC_NAMES:
        wide = _wide(pm, metric, controllers).reindex(
            all_users
        )  # a user with no success at all: all NaN
        friedman_rows.append(_friedman(wide, metric))
        rows = [_wilcoxon(wide, metric, a, b, method) for a, b in pairs]
        for row, p_adj in zip(rows, holm([r["p_value"] for r in rows]), strict=True):
            row["p_holm"] = p_adj
        wilcoxon_rows += rows
    for row, p_adj in zip(friedman_rows, holm([r["p_value"] for r in friedman_rows]), strict=True):
        row["p_holm"] = p_adj
    out = pd.DataFrame(friedman_rows + wilcoxon_rows)
    out["significant"] = out["p_holm"] < alpha  # NaN compares False
    out = out.sort_values(
        ["metric", "test"],
        key=lambda s: s.map(
            {**{m: i for i, m in enumerate(METRIC_NAMES)}, "friedman": 0, "wilcoxon": 1}
        ),
        kind="stable",
    )
    return out.reset_index(drop=True)[list(TEST_COLUMNS)]


def _p(p: float) -> str:
    return "n/a" if not np.isfinite(p) else (f"{p:.3f}" if p >= 0.001 else f"{p:.1e}")


def significance_markdown(tests: pd.DataFrame) -> str:
    """The tests of `study_tests` as a Markdown table with a note on the exact-test floor."""
    missing = [c for c in TEST_COLUMNS if c not in tests.columns]
    if missing:
        raise ValueError(f"tests: missing column(s) {missing}")
    table = pd.DataFrame(
        {
            "Metric": tests["metric"],
            "Test": tests["test"],
            "Comparison": tests["comparison"],
            "N": tests["n_users"],
            "Statistic": ["n/a" if not np.isfinite(s) else f"{s:.3g}" for s in tests["statistic"]],
            "p": [_p(p) for p in tests["p_value"]],
            "p (Holm)": [_p(p) for p in tests["p_holm"]],
            "Median diff.": [
                "n/a" if not np.isfinite(d) else f"{d:+.3g}" for d in tests["median_diff"]
            ],
            "Dropped users": [u or "–" for u in tests["dropped_users"]],
            "Note": [n or "–" for n in tests["note"]],
        }
    )
    wil = tests[tests["test"] == "wilcoxon"]
    floor = ""
    if len(wil) and wil["n_users"].max() >= 1:
        n, m = int(wil["n_users"].max()), int(wil.groupby("metric").size().max())
        floor = (
            f" (N = {n}: p ≥ {min_wilcoxon_p(n):.4g}; after Holm over {m} pairs "
            f"≥ {min(1.0, m * min_wilcoxon_p(n)):.3g})"
        )
    return (
        markdown_table(table, n_label_columns=3)
        + "\n\nFriedman p-values are Holm-corrected across the metrics, "
        "Wilcoxon p-values across the controller pairs of each metric. With N users the exact "
        f"signed-rank test cannot give p below 2/2^N{floor}.\n"
    )
