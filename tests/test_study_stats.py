"""Study table (`proact.study.table`) and tests (`proact.study.stats`) on hand-made records."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from proact.study.metrics import METRIC_NAMES
from proact.study.stats import holm, min_wilcoxon_p, significance_markdown, study_tests
from proact.study.table import (
    CONTROLLERS,
    configuration_changes,
    markdown_table,
    participant_means,
    relative_changes,
    study_report_markdown,
    study_table,
    summarize,
)


def record(user, controller, trial, success=True, configuration="robot_ahead", **metrics) -> dict:
    row = {
        "user": user,
        "controller": controller,
        "configuration": configuration,
        "trial": trial,
        "success": success,
    }
    return row | {m: metrics.get(m, 1.0) for m in METRIC_NAMES}


def three_user_records() -> pd.DataFrame:
    """PROACT trials of users A, B, C: times A 10, 12 (+ a failed 30), B 14, C 16, 18, 20.
    Participant means 11, 14, 18: mean 43/3, SD √(37/3)."""
    rows = [
        record("A", "PROACT", "a1", time_s=10),
        record("A", "PROACT", "a2", time_s=12),
        record("A", "PROACT", "a3", success=False, time_s=30, avg_force=math.nan),
        record("B", "PROACT", "b1", time_s=14),
        record("C", "PROACT", "c1", time_s=16),
        record("C", "PROACT", "c2", time_s=18),
        record("C", "PROACT", "c3", time_s=20),
    ]
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- Table I


def test_mean_sd_across_participant_means() -> None:
    s = summarize(three_user_records())
    row = s.iloc[0]
    assert row["controller"] == "PROACT" and row["n_users"] == 3
    assert (row["n_success"], row["n_trials"]) == (6, 7)
    assert row["time_s_mean"] == pytest.approx(43 / 3)  # the trial-level mean would be 15
    assert row["time_s_sd"] == pytest.approx(math.sqrt(37 / 3))
    table = study_table(three_user_records())
    assert table.loc[0, "Success Rate ↑"] == "6/7"
    assert table.loc[0, "Time (s) ↓"] == "14.3 (3.5)"
    assert table.loc[0, "Avg. Force (N) ↓"] == "1.0 (0.0)"  # the failed trial's NaN is not used


def test_failed_trials_are_excluded_from_the_means() -> None:
    base = three_user_records()
    more = pd.concat([base, pd.DataFrame([record("B", "PROACT", "b2", success=False, time_s=1e6)])])
    pd.testing.assert_frame_equal(
        summarize(base).drop(columns="n_trials"), summarize(more).drop(columns="n_trials")
    )
    assert summarize(more).loc[0, "n_trials"] == 8
    pm = participant_means(more)
    assert pm.set_index("user")["time_s"].to_dict() == {"A": 11.0, "B": 14.0, "C": 18.0}
    assert pm.set_index("user")["n_trials"].to_dict() == {"A": 2, "B": 1, "C": 3}


def test_user_without_success_is_left_out_and_controllers_keep_paper_order() -> None:
    rows = [
        record("A", "MPC", "1", time_s=5),
        record("B", "MPC", "2", success=False, time_s=9),
        record("A", "Compliance-only", "3", time_s=7),
        record("B", "Compliance-only", "4", time_s=9),
    ]
    s = summarize(pd.DataFrame(rows))
    assert s["controller"].tolist() == ["Compliance-only", "MPC"]
    assert s["n_users"].tolist() == [2, 1]
    assert s.loc[1, "time_s_mean"] == 5.0 and math.isnan(s.loc[1, "time_s_sd"])
    assert study_table(pd.DataFrame(rows)).loc[1, "Time (s) ↓"] == "5.0 (n/a)"


def test_split_by_configuration() -> None:
    rows = [
        record("A", "PROACT", "1", time_s=10, configuration="robot_ahead"),
        record("A", "PROACT", "2", time_s=8, configuration="robot_behind"),
        record("B", "PROACT", "3", time_s=12, configuration="robot_ahead"),
        record("B", "PROACT", "4", time_s=6, configuration="robot_behind"),
    ]
    s = summarize(pd.DataFrame(rows), split_by_configuration=True)
    assert s["configuration"].tolist() == ["robot_ahead", "robot_behind"]
    np.testing.assert_allclose(s["time_s_mean"], [11.0, 7.0])
    np.testing.assert_allclose(s["time_s_sd"], [math.sqrt(2), math.sqrt(2)])
    t = study_table(pd.DataFrame(rows), split_by_configuration=True)
    assert list(t.columns[:3]) == ["Configuration", "Algorithm", "Success Rate ↑"]


#: Table I's means (Compliance-only, MPC, PROACT), to check the relative changes of §V-B's text.
TABLE_I = {
    "time_s": (20.1, 18.8, 17.5),
    "avg_speed": (0.445, 0.478, 0.520),
    "avg_accel": (0.50, 0.84, 0.84),
    "avg_force": (13.4, 9.3, 8.2),
    "avg_torque": (3.06, 2.56, 2.53),
    "interaction_work": (115.4, 59.2, 47.1),
}


def test_relative_changes_reproduce_the_papers_percentages() -> None:
    """Two users at ±10 % around each of Table I's means: the across-user means are Table I's,
    and the changes are §V-B's "12.9 % shorter than Compliance-only and 6.9 % shorter than MPC",
    force/torque/work −38.8/−17.3/−59.2 % and −11.8/−1.2/−20.4 %."""
    rows = []
    for i, c in enumerate(CONTROLLERS):
        for user, f in (("A", 0.9), ("B", 1.1)):
            rows.append(record(user, c, f"{user}{i}", **{m: f * v[i] for m, v in TABLE_I.items()}))
    ch = relative_changes(pd.DataFrame(rows)).set_index("comparison").round(1)
    assert ch.loc[
        "PROACT vs Compliance-only", ["time_s", "avg_force", "avg_torque", "interaction_work"]
    ].tolist() == [-12.9, -38.8, -17.3, -59.2]
    assert ch.loc[
        "PROACT vs MPC", ["time_s", "avg_force", "avg_torque", "interaction_work"]
    ].tolist() == [-6.9, -11.8, -1.2, -20.4]


def test_configuration_change_averages_the_controllers() -> None:
    """Ahead: MPC 10, PROACT 20 (mean 15); behind: MPC 9, PROACT 15 (mean 12): −20 %. The extra
    PROACT-ahead trial of user B changes B's mean only, not the controllers' weights."""
    rows = [
        record("A", "MPC", "1", time_s=10),
        record("A", "PROACT", "2", time_s=20),
        record("A", "MPC", "3", time_s=9, configuration="robot_behind"),
        record("A", "PROACT", "4", time_s=15, configuration="robot_behind"),
    ]
    ch = configuration_changes(pd.DataFrame(rows))
    assert ch.loc[0, "comparison"] == "robot_behind vs robot_ahead"
    assert ch.loc[0, "time_s"] == pytest.approx(-20.0)
    rows += [record("B", "PROACT", "5", time_s=18), record("B", "PROACT", "6", time_s=22)]
    assert configuration_changes(pd.DataFrame(rows)).loc[0, "time_s"] == pytest.approx(-20.0)


def test_records_are_validated() -> None:
    good = three_user_records()
    with pytest.raises(ValueError, match="missing column"):
        summarize(good.drop(columns="avg_torque"))
    with pytest.raises(ValueError, match="'Human'"):
        summarize(pd.concat([good, pd.DataFrame([record("A", "Human", "h")])]))
    with pytest.raises(ValueError, match="duplicate trial"):
        summarize(pd.concat([good, good.iloc[:1]]))
    bad = good.copy()
    bad.loc[0, "avg_speed"] = np.nan
    with pytest.raises(ValueError, match=r"'avg_speed'.*successful"):
        summarize(bad)


def test_markdown_table_layout() -> None:
    md = markdown_table(pd.DataFrame({"Algorithm": ["MPC"], "x": ["1.0 (0.1)"], "y": [math.nan]}))
    assert md.splitlines() == [
        "| Algorithm | x | y |",
        "|:---|---:|---:|",
        "| MPC | 1.0 (0.1) | n/a |",
    ]


# ----------------------------------------------------------------------------- statistics


def test_holm_hand_example() -> None:
    """p = (0.01, 0.04, 0.03, 0.005): sorted 0.005·4 = 0.02, 0.01·3 = 0.03, 0.03·2 = 0.06,
    0.04·1 = 0.04 → raised to 0.06 (monotone)."""
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm([0.5, 0.6]), [1.0, 1.0])  # clipped at 1, then monotone
    out = holm([0.02, np.nan, 0.04])  # NaN not in the family: m = 2
    np.testing.assert_allclose(out[[0, 2]], [0.04, 0.04])
    assert np.isnan(out[1])
    with pytest.raises(ValueError):
        holm([0.5, 1.5])


def study_records(seed: int = 0, n_users: int = 6) -> pd.DataFrame:
    """Six users × three controllers × two configurations × three trials, PROACT faster."""
    rng = np.random.default_rng(seed)
    rows = []
    for u in range(n_users):
        for i, c in enumerate(CONTROLLERS):
            for cfg in ("robot_ahead", "robot_behind"):
                for k in range(3):
                    metrics = {m: 10.0 + rng.normal() for m in METRIC_NAMES}
                    metrics["time_s"] = 20.0 - 1.5 * i + rng.normal(scale=0.3)
                    rows.append(
                        record(f"u{u}", c, f"{u}-{c}-{cfg}-{k}", configuration=cfg, **metrics)
                    )
    return pd.DataFrame(rows)


def test_friedman_and_wilcoxon_match_scipy_on_participant_means() -> None:
    rec = study_records()
    res = study_tests(rec)
    wide = participant_means(rec).pivot(index="user", columns="controller", values="avg_force")
    fr = res[(res["metric"] == "avg_force") & (res["test"] == "friedman")].iloc[0]
    ref = stats.friedmanchisquare(*(wide[c] for c in CONTROLLERS))
    assert fr["statistic"] == pytest.approx(ref.statistic) and fr["p_value"] == pytest.approx(
        ref.pvalue
    )
    assert fr["n_users"] == 6 and fr["dropped_users"] == ""
    wil = res[(res["metric"] == "avg_force") & (res["test"] == "wilcoxon")].set_index("comparison")
    assert wil.index.tolist() == [
        "MPC vs Compliance-only",
        "PROACT vs Compliance-only",
        "PROACT vs MPC",
    ]
    ps = []
    for a, b in (("MPC", "Compliance-only"), ("PROACT", "Compliance-only"), ("PROACT", "MPC")):
        ref = stats.wilcoxon(wide[a], wide[b])
        row = wil.loc[f"{a} vs {b}"]
        assert row["statistic"] == pytest.approx(ref.statistic) and row["p_value"] == pytest.approx(
            ref.pvalue
        )
        assert row["median_diff"] == pytest.approx(np.median(wide[a] - wide[b]))
        ps.append(ref.pvalue)
    np.testing.assert_allclose(wil["p_holm"], holm(ps))
    friedman_p = res.loc[res["test"] == "friedman", "p_value"].to_numpy()
    np.testing.assert_allclose(res.loc[res["test"] == "friedman", "p_holm"], holm(friedman_p))


def test_six_users_hit_the_exact_wilcoxon_floor() -> None:
    """Every user faster with each later controller: each pair has p = 2/2⁶ = 0.03125, Holm over
    three pairs 0.09375 — not significant at 0.05 with N = 6."""
    res = study_tests(study_records())
    wil = res[(res["metric"] == "time_s") & (res["test"] == "wilcoxon")]
    np.testing.assert_allclose(wil["p_value"], min_wilcoxon_p(6))
    assert min_wilcoxon_p(6) == 0.03125
    np.testing.assert_allclose(wil["p_holm"], 0.09375)
    assert not wil["significant"].any()
    fr = res[(res["metric"] == "time_s") & (res["test"] == "friedman")].iloc[0]
    assert fr["statistic"] == pytest.approx(12.0)  # perfectly consistent ranks: χ² = N·(k − 1)
    assert "2/2^N (N = 6: p ≥ 0.03125; after Holm over 3 pairs ≥ 0.0938)" in significance_markdown(
        res
    )


def test_user_without_successes_is_dropped_from_the_paired_tests() -> None:
    rec = study_records()
    mpc_u2 = (rec["user"] == "u2") & (rec["controller"] == "MPC")
    rec.loc[mpc_u2, "success"] = False
    res = study_tests(rec).set_index(["metric", "test", "comparison"])
    fr = res.loc[("avg_torque", "friedman", "Compliance-only / MPC / PROACT")]
    assert fr["n_users"] == 5 and fr["dropped_users"] == "u2"
    assert res.loc[("avg_torque", "wilcoxon", "PROACT vs MPC"), "dropped_users"] == "u2"
    assert res.loc[("avg_torque", "wilcoxon", "PROACT vs Compliance-only"), "n_users"] == 6
    wide = (
        participant_means(rec)
        .pivot(index="user", columns="controller", values="avg_torque")
        .dropna()
    )
    assert fr["p_value"] == pytest.approx(
        stats.friedmanchisquare(*(wide[c] for c in CONTROLLERS)).pvalue
    )


def test_tests_per_configuration_and_degenerate_cases() -> None:
    rec = study_records()
    ahead = study_tests(rec, configuration="robot_ahead")
    only = study_tests(rec[rec["configuration"] == "robot_ahead"])
    pd.testing.assert_frame_equal(ahead, only)
    with pytest.raises(ValueError, match="configuration"):
        study_tests(rec, configuration="sideways")
    tied = rec.copy()
    tied["avg_speed"] = 0.5  # no differences at all
    res = study_tests(tied)
    sp = res[res["metric"] == "avg_speed"]
    assert sp["p_value"].isna().all() and not sp["significant"].any()
    assert (sp["note"] != "").all()


def test_report_markdown_has_all_tables() -> None:
    md = study_report_markdown(study_records())
    lines = md.splitlines()
    assert sum(line.startswith("| Algorithm |") for line in lines) == 1
    assert sum(line.startswith("| Configuration | Algorithm |") for line in lines) == 1
    assert "| PROACT vs Compliance-only |" in md and "| robot_behind vs robot_ahead |" in md
    assert "| Compliance-only | 36/36 |" in md
