"""The powered study's power analysis (proact.study.power)."""

from __future__ import annotations

import numpy as np
import pytest

from proact.study.power import (
    HEADLINE_EFFECTS,
    Effect,
    effect_size,
    estimate_minutes,
    holm_rows,
    normal_approx_power,
    power_analysis,
    power_curve,
    power_markdown,
    required_users,
    sd_diff,
)
from proact.study.stats import holm

TIME = Effect("time_s", "Compliance-only")


def _table(delta: float, sd: float = 1.0) -> dict:
    """A Table I with one metric: PROACT shifted by `delta` against two equal baselines."""
    t = {c: {"time_s": (10.0, sd)} for c in ("Compliance-only", "MPC", "PROACT")}
    t["PROACT"]["time_s"] = (10.0 + delta, sd)
    return t


def test_effect_sizes_from_the_papers_table() -> None:
    assert sd_diff(2.2, 2.2, 0.5) == pytest.approx(2.2)
    assert sd_diff(3.0, 4.0, 0.0) == pytest.approx(5.0)
    work_mpc = effect_size(Effect("interaction_work", "MPC"))
    assert work_mpc["delta"] == pytest.approx(47.1 - 59.2)
    assert work_mpc["percent"] == pytest.approx(-20.44, abs=0.01)
    assert work_mpc["d_z"] == pytest.approx(-12.1 / np.sqrt(13.3**2 + 16.6**2 - 13.3 * 16.6))
    assert effect_size(TIME)["d_z"] == pytest.approx(-2.6 / 2.2)
    with pytest.raises(ValueError, match="rho"):
        effect_size(TIME, rho=1.0)
    with pytest.raises(ValueError, match="metric"):
        Effect("speed", "MPC")


def test_vectorised_holm_matches_the_studys_holm() -> None:
    p = np.random.default_rng(3).uniform(0, 0.2, (50, 3))
    p[0] = [0.01, 0.01, 0.04]
    expected = np.array([holm(row) for row in p])
    np.testing.assert_allclose(holm_rows(p), expected)


def test_power_grows_with_the_number_of_users() -> None:
    ns = [4, 8, 12, 16, 24, 32]
    curve = power_curve(Effect("interaction_work", "MPC"), ns, n_sim=600, seed=1)
    assert np.all(
        np.diff(curve) >= -0.02
    )  # nested draws: monotone up to the exact test's discreteness
    assert curve[0] < 0.2 and curve[-1] > 0.85
    assert power_curve(TIME, [1], n_sim=10)[0] == 0.0
    # nested draws: the power at N does not depend on which other N are asked for
    assert power_curve(TIME, [10], n_sim=300)[0] == power_curve(TIME, [5, 10, 20], n_sim=300)[1]


def test_a_huge_effect_needs_only_the_exact_tests_floor() -> None:
    huge = _table(-50.0)
    # all signs alike gives p = 2/2^N; Holm over three pairs whose p are all at the floor needs
    # 3 * 2 / 2^N < 0.05, i.e. N = 7; a single test 2 / 2^N < 0.05, N = 6
    assert required_users(TIME, table=huge, n_sim=200)[0] == 7
    assert required_users(TIME, table=huge, n_sim=200, holm=False)[0] == 6


@pytest.mark.parametrize(("d_z", "n"), [(0.5, 30), (0.4, 40)])
def test_monte_carlo_agrees_with_the_analytic_normal_approximation(d_z: float, n: int) -> None:
    # rho = 0.5 and equal SDs 1: SD_diff = 1, so the shift is d_z
    mc = power_curve(TIME, [n], table=_table(d_z), holm=False, n_sim=4000, seed=2)[0]
    assert mc == pytest.approx(normal_approx_power(d_z, n), abs=0.03)


def test_power_analysis_chooses_n_over_the_headline_effects() -> None:
    a = power_analysis(n_sim=400, seed=0)
    df = a.effects
    assert list(df["headline"]) == [True, True, True, False]
    head = df[df["headline"]]
    assert a.n == int(head["n_required"].max()) and a.n > 6
    assert (head["power_at_n"] >= 0.75).all()
    time_mpc = df[~df["headline"]].iloc[0]
    assert time_mpc["comparison"] == "PROACT vs MPC" and time_mpc["n_required"] > a.n
    md = power_markdown(a, n_used=a.n)
    assert f"Chosen N = {a.n}" in md and "ρ = 0.5" in md and "d_z" in md
    inflated = power_analysis(HEADLINE_EFFECTS[:1], (), n_sim=200, attrition=0.5)
    assert inflated.n == 2 * int(inflated.effects["n_required"].iloc[0])
    assert a.to_dict()["n"] == a.n


def test_time_estimate_scales_with_workers() -> None:
    assert estimate_minutes(90) == pytest.approx(10.0)
    assert estimate_minutes(90, workers=4) == pytest.approx(5.0)
