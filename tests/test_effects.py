"""Effect sizes with paired bootstrap intervals (proact.study.effects) on synthetic records."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from proact.study.effects import (
    EFFECT_COLUMNS,
    effect_sizes,
    effect_sizes_markdown,
    study_effect_sizes,
)
from proact.study.metrics import METRIC_NAMES
from proact.study.table import CONTROLLERS, relative_changes


def synthetic_records(
    n_users: int = 30,
    shift: float = -10.0,
    seed: int = 0,
    sd_user: float = 10.0,
    sd_noise: float = 2.0,
) -> pd.DataFrame:
    """Every metric: a user level ~ N(100, sd_user), each trial level + noise; PROACT's trials
    shifted by `shift`, the baselines not. Two configurations, two trials each."""
    rng = np.random.default_rng(seed)
    rows = []
    for u in range(n_users):
        level = 100.0 + rng.normal(0, sd_user)
        for ctrl in CONTROLLERS:
            for cfg in ("robot_ahead", "robot_behind"):
                for rep in (1, 2):
                    value = level + (shift if ctrl == "PROACT" else 0.0) + rng.normal(0, sd_noise)
                    rows.append(
                        {
                            "user": f"u{u:02d}",
                            "controller": ctrl,
                            "configuration": cfg,
                            "trial": f"u{u:02d}_{cfg}_r{rep}_{ctrl}",
                            "success": True,
                            **dict.fromkeys(METRIC_NAMES, value),
                        }
                    )
    return pd.DataFrame(rows)


def test_a_known_shift_is_covered_and_zero_is_not() -> None:
    eff = effect_sizes(synthetic_records(shift=-10.0), n_boot=1000, seed=1)
    assert list(eff.columns) == list(EFFECT_COLUMNS) and len(eff) == 2 * len(METRIC_NAMES)
    for row in eff.itertuples():
        assert row.n_users == 30 and row.n_paired == 30
        assert row.median_low <= -10.0 <= row.median_high, row
        assert row.pct_low <= -10.0 <= row.pct_high, row  # the population means are 90 vs 100
        assert row.median_high < 0 and row.pct_high < 0
    # the point estimate is Table I's relative change
    rel = relative_changes(synthetic_records(shift=-10.0)).set_index("comparison")
    for row in eff.itertuples():
        assert row.pct_change == pytest.approx(rel.at[row.comparison, row.metric])


def test_a_zero_effect_gives_an_interval_covering_zero() -> None:
    eff = study_effect_sizes(synthetic_records(shift=0.0, seed=4), n_boot=1000, seed=2)
    assert set(eff["scope"]) == {"all", "robot_ahead", "robot_behind"}
    assert ((eff["median_low"] <= 0) & (eff["median_high"] >= 0)).all()
    assert ((eff["pct_low"] <= 0) & (eff["pct_high"] >= 0)).all()


def test_seeded_paired_and_robust_to_missing_users() -> None:
    rec = synthetic_records(n_users=8, shift=-5.0)
    a = effect_sizes(rec, n_boot=300, seed=7)
    pd.testing.assert_frame_equal(a, effect_sizes(rec, n_boot=300, seed=7))
    assert not a.equals(effect_sizes(rec, n_boot=300, seed=8))
    # a user without any PROACT success drops out of the pair, not out of the baselines' means
    fail = rec.copy()
    fail.loc[(fail["user"] == "u00") & (fail["controller"] == "PROACT"), "success"] = False
    b = effect_sizes(fail, n_boot=300, seed=7)
    assert (b["n_paired"] == 7).all() and (b["n_users"] == 8).all()
    assert np.isfinite(b[["pct_low", "pct_high", "median_low", "median_high"]].to_numpy()).all()
    # the paired bootstrap: a shift that is the same for every user has a zero-width interval
    exact = synthetic_records(n_users=6, shift=-3.0, sd_noise=0.0)
    e = effect_sizes(exact, n_boot=200)
    np.testing.assert_allclose(e[["median_diff", "median_low", "median_high"]].to_numpy(), -3.0)


def test_degenerate_cases_and_markdown() -> None:
    one = synthetic_records(n_users=1)
    e = effect_sizes(one, n_boot=50)
    assert e["pct_low"].isna().all() and np.isfinite(e["pct_change"]).all()
    no_proact = synthetic_records(n_users=3)
    assert effect_sizes(no_proact[no_proact["controller"] != "PROACT"]).empty
    only_mpc = no_proact[no_proact["controller"] != "Compliance-only"]
    assert set(effect_sizes(only_mpc, n_boot=50)["comparison"]) == {"PROACT vs MPC"}
    with pytest.raises(ValueError, match="configuration"):
        effect_sizes(no_proact, configuration="sideways")
    md = effect_sizes_markdown(study_effect_sizes(synthetic_records(n_users=4), n_boot=100))
    assert md.startswith("| Scope | Comparison | Metric |") and "Int. Work (J)" in md and "[" in md
