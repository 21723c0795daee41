r"""How many simulated users the study needs: a Monte-Carlo power analysis of its paired tests.

The study's pairwise tests (`proact.study.stats`) are Wilcoxon signed-rank tests on
participant-level means, two-sided, the three controller pairs of a metric Holm-corrected together.
With the paper's N = 6 users none of them can reach p < 0.05 (docs/metrics.md). This module chooses
N for the powered variant (``proact study --power``) from the paper's Table I:

- **Effect.** For a metric and a pair (PROACT vs a baseline) the paper's across-user means give
  :math:`\Delta = \mu_{PROACT} - \mu_{ref}`; its SDs :math:`s_1, s_2` and an assumed within-user
  correlation :math:`\rho` of two controllers' participant means (the paper reports none; default
  0.5) give the SD of the paired differences
  :math:`s_{diff} = \sqrt{s_1^2 + s_2^2 - 2\rho s_1 s_2}` and the standardized paired effect
  :math:`d_z = \Delta / s_{diff}`.
- **Model.** A user's participant means under the three controllers are normal with Table I's
  means and SDs and pairwise correlation :math:`\rho` (equicorrelated; the same ρ for all pairs).
- **Power** at N: the fraction of `n_sim` simulated studies of N users in which the pair's test,
  exactly as `proact.study.stats` runs it (``scipy.stats.wilcoxon``, ``method="auto"``: exact for
  N <= 50, the normal approximation above; Holm over the metric's three pairs), gives an adjusted
  p < α *with the sign of Δ*. The draws are nested (the first N users of one seeded sample of
  `n_max` users), so the curve over N is smooth; every N uses the same `seed`.
- **Choice.** `required_users` is the smallest N whose power reaches the target (0.8) at
  α = 0.05; `power_analysis` takes the maximum over the headline effects (`HEADLINE_EFFECTS`:
  interaction work vs both baselines, time vs Compliance-only) and reports the others it is given
  (`REPORTED_EFFECTS` adds time vs MPC) without letting them set N.

What it does not model: failed trials (a user without a success under a controller drops out of
that pair; `attrition` inflates N for an expected fraction), a simulation whose SDs or effects
differ from the paper's (the simulated study's own effects are in the report's effect sizes), and
per-configuration tests (the paper gives no per-configuration SDs).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from proact.errors import InputError
from proact.study.table import CONTROLLERS, METRIC_COLUMNS, PAPER_TABLE_I

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_N_SIM",
    "DEFAULT_POWER",
    "DEFAULT_RHO",
    "DEFAULT_TRIALS_PER_MINUTE",
    "HEADLINE_EFFECTS",
    "REPORTED_EFFECTS",
    "Effect",
    "PowerAnalysis",
    "default_power_analysis",
    "effect_size",
    "estimate_minutes",
    "holm_rows",
    "normal_approx_power",
    "power_analysis",
    "power_curve",
    "power_markdown",
    "powered_config",
    "required_users",
    "sd_diff",
]

DEFAULT_RHO = 0.5
DEFAULT_POWER = 0.8
DEFAULT_ALPHA = 0.05
DEFAULT_N_SIM = 2000
DEFAULT_SEED = 0
DEFAULT_N_MAX = 120
#: Measured study throughput on the 2-core development machine (docs/study.md), per 2 workers.
DEFAULT_TRIALS_PER_MINUTE = 9.0
DEFAULT_WORKERS_OF_RATE = 2
#: Where `proact study --power` writes unless --out is given (its trials never mix with the
#: paper's).
POWER_OUT = "runs/study_power"


@dataclass(frozen=True)
class Effect:
    """One paired comparison: `target` vs `reference` on `metric` (a `METRIC_COLUMNS` key)."""

    metric: str
    reference: str
    target: str = "PROACT"

    def __post_init__(self) -> None:
        if self.metric not in METRIC_COLUMNS:
            raise InputError(f"Effect: metric {self.metric!r} not in {list(METRIC_COLUMNS)}")
        for name in (self.reference, self.target):
            if name not in CONTROLLERS:
                raise InputError(f"Effect: controller {name!r} not in {list(CONTROLLERS)}")
        if self.reference == self.target:
            raise InputError(f"Effect: target and reference are both {self.target!r}")

    @property
    def label(self) -> str:
        return f"{self.metric}: {self.target} vs {self.reference}"


HEADLINE_EFFECTS: tuple[Effect, ...] = (
    Effect("interaction_work", "Compliance-only"),
    Effect("interaction_work", "MPC"),
    Effect("time_s", "Compliance-only"),
)
#: What the analysis reports: the headline effects (they set N) and time vs MPC (reported only).
REPORTED_EFFECTS: tuple[Effect, ...] = (*HEADLINE_EFFECTS, Effect("time_s", "MPC"))


def sd_diff(sd_a: float, sd_b: float, rho: float) -> float:
    """SD of a paired difference of two normal variables with SDs `sd_a`, `sd_b`, correlation
    `rho`."""
    _check_rho(rho)
    return math.sqrt(max(0.0, sd_a**2 + sd_b**2 - 2.0 * rho * sd_a * sd_b))


def _check_rho(rho: float) -> None:
    # three equicorrelated controllers: the correlation matrix is PSD for rho in [-1/2, 1]
    if not (isinstance(rho, (int, float)) and -0.5 <= rho < 1.0):
        raise InputError(f"rho: the within-user correlation must lie in [-0.5, 1), got {rho!r}")


def effect_size(
    effect: Effect, rho: float = DEFAULT_RHO, table: Mapping[str, Mapping[str, Any]] = PAPER_TABLE_I
) -> dict[str, float]:
    """Δ (target − reference), the SD of the paired differences and d_z = Δ / SD_diff from
    Table I's means and SDs."""
    (m_t, s_t), (m_r, s_r) = (
        table[effect.target][effect.metric],
        table[effect.reference][effect.metric],
    )
    delta = float(m_t - m_r)
    sdd = sd_diff(float(s_t), float(s_r), rho)
    return {
        "delta": delta,
        "percent": 100.0 * delta / m_r,
        "sd_diff": sdd,
        "d_z": delta / sdd if sdd > 0 else math.copysign(math.inf, delta),
    }


def holm_rows(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Holm-adjusted p-values along the last axis (each row one family), vectorised; the same
    values as `proact.study.stats.holm` row by row (no NaN entries)."""
    p = np.asarray(p, dtype=np.float64)
    m = p.shape[-1]
    order = np.argsort(p, axis=-1, kind="stable")
    sorted_p = np.take_along_axis(p, order, axis=-1)
    scaled = np.minimum(1.0, (m - np.arange(m)) * sorted_p)
    adj_sorted = np.maximum.accumulate(scaled, axis=-1)
    out = np.empty_like(p)
    np.put_along_axis(out, order, adj_sorted, axis=-1)
    return out


def _pairs(controllers: Sequence[str]) -> list[tuple[str, str]]:
    """The pairs of `proact.study.stats.study_tests`: (later, earlier) in Table I's order."""
    return [
        (controllers[j], controllers[i])
        for i in range(len(controllers))
        for j in range(i + 1, len(controllers))
    ]


def _draws(
    effect: Effect,
    n_max: int,
    rho: float,
    n_sim: int,
    seed: int,
    table: Mapping[str, Mapping[str, Any]],
    controllers: Sequence[str],
) -> NDArray[np.float64]:
    """Participant means, shape (n_sim, n_max, len(controllers)): Table I's means and SDs,
    equicorrelated with `rho`."""
    _check_rho(rho)
    mu = np.array([table[c][effect.metric][0] for c in controllers], dtype=np.float64)
    sd = np.array([table[c][effect.metric][1] for c in controllers], dtype=np.float64)
    k = len(controllers)
    corr = np.full((k, k), float(rho)) + (1.0 - float(rho)) * np.eye(k)
    chol = np.linalg.cholesky(corr + 1e-12 * np.eye(k))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 15]))
    # user by user: the first N users are the same whatever n_max is (nested in N across calls)
    z = rng.standard_normal((n_max, n_sim, k)).transpose(1, 0, 2) @ chol.T
    return mu + z * sd


def _power_at(
    x: NDArray[np.float64],
    n: int,
    pairs: Sequence[tuple[str, str]],
    index: Mapping[str, int],
    target_pair: int,
    sign: float,
    alpha: float,
    holm: bool,
) -> float:
    sub = x[:, :n, :]
    use = range(len(pairs)) if holm else [target_pair]
    p = np.empty((sub.shape[0], len(use)))
    med = None
    for col, i in enumerate(use):
        a, b = pairs[i]
        d = sub[:, :, index[a]] - sub[:, :, index[b]]
        p[:, col] = stats.wilcoxon(
            d, axis=-1, zero_method="wilcox", alternative="two-sided", method="auto"
        ).pvalue
        if i == target_pair:
            med = np.median(d, axis=-1)
    if med is None:  # `use` always holds the target pair
        raise RuntimeError("the target pair was not tested")
    p_adj = holm_rows(p) if holm else p
    hit = (p_adj[:, list(use).index(target_pair)] < alpha) & (np.sign(med) == sign)
    return float(np.mean(hit))


def power_curve(
    effect: Effect,
    ns: Sequence[int],
    *,
    rho: float = DEFAULT_RHO,
    alpha: float = DEFAULT_ALPHA,
    n_sim: int = DEFAULT_N_SIM,
    seed: int = DEFAULT_SEED,
    holm: bool = True,
    table: Mapping[str, Mapping[str, Any]] = PAPER_TABLE_I,
    controllers: Sequence[str] = CONTROLLERS,
) -> NDArray[np.float64]:
    """Monte-Carlo power of `effect`'s paired Wilcoxon test for each N in `ns` (see the module
    docstring). ``holm=False``: the pair alone, uncorrected (a single test at `alpha`)."""
    ns = [int(n) for n in ns]
    if not ns or min(ns) < 1:
        raise InputError(f"ns: need user counts >= 1, got {ns!r}")
    if not 0 < alpha < 1:
        raise InputError(f"alpha: must lie in (0, 1), got {alpha!r}")
    if n_sim < 1:
        raise InputError(f"n_sim: must be >= 1, got {n_sim!r}")
    pairs = _pairs(controllers)
    index = {c: i for i, c in enumerate(controllers)}
    target_pair = (
        pairs.index((effect.target, effect.reference))
        if (effect.target, effect.reference) in pairs
        else pairs.index((effect.reference, effect.target))
    )
    a, b = pairs[target_pair]
    delta = table[a][effect.metric][0] - table[b][effect.metric][0]
    x = _draws(effect, max(ns), rho, n_sim, seed, table, controllers)
    out = np.zeros(len(ns))
    for k, n in enumerate(ns):
        out[k] = (
            0.0
            if n < 2
            else _power_at(x, n, pairs, index, target_pair, float(np.sign(delta)), alpha, holm)
        )
    return out


def required_users(
    effect: Effect,
    *,
    power: float = DEFAULT_POWER,
    alpha: float = DEFAULT_ALPHA,
    rho: float = DEFAULT_RHO,
    n_sim: int = DEFAULT_N_SIM,
    seed: int = DEFAULT_SEED,
    n_max: int = DEFAULT_N_MAX,
    holm: bool = True,
    table: Mapping[str, Mapping[str, Any]] = PAPER_TABLE_I,
) -> tuple[int | None, float]:
    """The smallest N (2..n_max) whose Monte-Carlo power reaches `power`, and that power; (None,
    the power at n_max) if none does. Scans in blocks, so a small N costs little."""
    if not 0 < power < 1:
        raise InputError(f"power: must lie in (0, 1), got {power!r}")
    lo, block = 2, 16
    last = 0.0
    while lo <= n_max:
        ns = list(range(lo, min(n_max, lo + block - 1) + 1))
        curve = power_curve(
            effect, ns, rho=rho, alpha=alpha, n_sim=n_sim, seed=seed, holm=holm, table=table
        )
        hit = np.flatnonzero(curve >= power)
        if hit.size:
            return ns[int(hit[0])], float(curve[hit[0]])
        last = float(curve[-1])
        lo, block = ns[-1] + 1, 2 * block
    return None, last


def normal_approx_power(d_z: float, n: int, alpha: float = DEFAULT_ALPHA) -> float:
    """Analytic power of a single two-sided signed-rank test (no multiplicity) of n paired
    differences ~ N(d_z, 1): the normal approximation of W+ with its mean and variance under the
    alternative (Lehmann, *Nonparametrics*, 1975, §4.2: p₁ = Φ(d_z), p₂ = Φ(√2 d_z), p₃ = P(X₁+X₂ >
    0, X₁+X₃ > 0)) against the null's critical values n(n+1)/4 ± z_{1−α/2} √(n(n+1)(2n+1)/24)."""
    if n < 2:
        raise InputError(f"n: need at least 2 users, got {n!r}")
    d = float(d_z)
    p1, p2 = stats.norm.cdf(d), stats.norm.cdf(math.sqrt(2.0) * d)
    p3 = float(
        stats.multivariate_normal(mean=[0.0, 0.0], cov=[[1.0, 0.5], [0.5, 1.0]]).cdf(
            [math.sqrt(2.0) * d] * 2
        )
    )
    mean = n * (n - 1) / 2 * p2 + n * p1
    var = (
        n * (n - 1) * (n - 2) * (p3 - p2**2)
        + n * (n - 1) / 2 * (2 * (p1 - p2) ** 2 + 3 * p2 * (1 - p2))
        + n * p1 * (1 - p1)
    )
    mean0, sd0 = n * (n + 1) / 4, math.sqrt(n * (n + 1) * (2 * n + 1) / 24)
    z = stats.norm.ppf(1 - alpha / 2)
    sd = math.sqrt(max(var, 1e-300))
    return float(
        stats.norm.sf((mean0 + z * sd0 - mean) / sd) + stats.norm.cdf((mean0 - z * sd0 - mean) / sd)
    )


def estimate_minutes(
    n_trials: int,
    workers: int = DEFAULT_WORKERS_OF_RATE,
    trials_per_minute: float = DEFAULT_TRIALS_PER_MINUTE,
) -> float:
    """Wall time of `n_trials` at the measured rate (`trials_per_minute` on 2 workers), scaled
    linearly with the workers."""
    rate = trials_per_minute * max(1, int(workers)) / DEFAULT_WORKERS_OF_RATE
    return n_trials / rate


@dataclass(frozen=True)
class PowerAnalysis:
    """The result of `power_analysis`: `n` (the chosen N), one row per effect in `effects`
    (``headline``: whether it sets N) and the assumptions."""

    n: int | None
    effects: pd.DataFrame
    assumptions: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        rows = [
            {
                k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in r.items()
            }
            for r in self.effects.to_dict(orient="records")
        ]
        return {"n": self.n, "effects": rows, "assumptions": dict(self.assumptions)}


def power_analysis(
    headline: Sequence[Effect] = HEADLINE_EFFECTS,
    reported: Sequence[Effect] = REPORTED_EFFECTS,
    *,
    power: float = DEFAULT_POWER,
    alpha: float = DEFAULT_ALPHA,
    rho: float = DEFAULT_RHO,
    n_sim: int = DEFAULT_N_SIM,
    seed: int = DEFAULT_SEED,
    n_max: int = DEFAULT_N_MAX,
    attrition: float = 0.0,
    table: Mapping[str, Mapping[str, Any]] = PAPER_TABLE_I,
) -> PowerAnalysis:
    """N for the powered study: the largest `required_users` over the `headline` effects, divided
    by (1 − `attrition`) and rounded up; every effect of `headline` and `reported` gets a row."""
    if not 0 <= attrition < 1:
        raise InputError(f"attrition: must lie in [0, 1), got {attrition!r}")
    if not headline:
        raise InputError("headline: need at least one effect to choose N")
    effects = list(dict.fromkeys([*headline, *reported]))
    rows = []
    for e in effects:
        es = effect_size(e, rho, table)
        n_req, p_req = required_users(
            e, power=power, alpha=alpha, rho=rho, n_sim=n_sim, seed=seed, n_max=n_max, table=table
        )
        rows.append(
            {
                "metric": e.metric,
                "comparison": f"{e.target} vs {e.reference}",
                "headline": e in headline,
                "delta": es["delta"],
                "percent": es["percent"],
                "sd_diff": es["sd_diff"],
                "d_z": es["d_z"],
                "n_required": n_req,
                "power_at_n_required": p_req,
            }
        )
    df = pd.DataFrame(rows)
    head = df[df["headline"]]
    if head["n_required"].isna().any():
        n = None
    else:
        n = math.ceil(int(head["n_required"].max()) / (1.0 - attrition))
    if n is not None:
        df["power_at_n"] = [
            float(power_curve(e, [n], rho=rho, alpha=alpha, n_sim=n_sim, seed=seed, table=table)[0])
            for e in effects
        ]
    else:
        df["power_at_n"] = np.nan
    assumptions = {
        "source": "paper Table I (means, SDs across participant-level means)",
        "rho": rho,
        "power": power,
        "alpha": alpha,
        "test": "Wilcoxon signed-rank, two-sided, scipy method='auto' "
        "(exact for N <= 50), Holm over the 3 controller pairs of a metric",
        "n_sim": n_sim,
        "seed": seed,
        "n_max": n_max,
        "attrition": attrition,
        "headline": [e.label for e in headline],
    }
    return PowerAnalysis(n, df, assumptions)


def power_markdown(analysis: PowerAnalysis, *, n_used: int | None = None) -> str:
    """The analysis as Markdown: assumptions, a table of the effects, and the chosen N."""
    from proact.study.table import markdown_table

    a = analysis.assumptions
    df = analysis.effects
    table = pd.DataFrame(
        {
            "Metric": df["metric"],
            "Comparison": df["comparison"],
            "Sets N": ["yes" if h else "no" for h in df["headline"]],
            "Δ (paper)": [
                f"{d:+.3g} ({p:+.1f} %)" for d, p in zip(df["delta"], df["percent"], strict=True)
            ],
            "SD diff.": [f"{s:.3g}" for s in df["sd_diff"]],
            "d_z": [f"{d:+.2f}" for d in df["d_z"]],
            f"N for power {a['power']:g}": [
                "> " + str(a["n_max"]) if n is None or not np.isfinite(n) else str(int(n))
                for n in df["n_required"]
            ],
            "Power at chosen N": [
                "n/a" if not np.isfinite(p) else f"{p:.2f}" for p in df["power_at_n"]
            ],
        }
    )
    chosen = (
        analysis.n if analysis.n is not None else "none (a headline effect needs more than n_max)"
    )
    lines = [
        "Assumptions: Table I's means and SDs (across participant-level means) are the "
        "population's; a user's participant means under the three controllers are normal with "
        f"within-user correlation ρ = {a['rho']:g} (equicorrelated; the paper reports none), so "
        "SD_diff = √(s₁² + s₂² − 2ρ s₁ s₂) and d_z = Δ / SD_diff. Power: Monte Carlo "
        f"({a['n_sim']} simulated studies, seed {a['seed']}) of the study's test ({a['test']}), "
        f"significant at α = {a['alpha']:g} after Holm with the paper's sign. N = the smallest "
        f"number of users with power ≥ {a['power']:g} for every effect marked 'sets N'"
        + (f", inflated for {100 * a['attrition']:.0f} % attrition" if a.get("attrition") else "")
        + ".",
        "",
        markdown_table(table, n_label_columns=3),
        "",
        f"**Chosen N = {chosen}**"
        + (f"; this run has {n_used} user(s)" if n_used is not None else "")
        + ".",
    ]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=4)
def default_power_analysis(rho: float = DEFAULT_RHO) -> PowerAnalysis:
    """`power_analysis` with the defaults (cached: the CLI and the report share it)."""
    return power_analysis(rho=rho)


def powered_config(config: Any, *, explicit: Collection[str] = ()) -> Any:
    """`config` (a `proact.study.config.StudyConfig`) as the powered variant: ``power`` on, and
    ``users`` = the power analysis' N, ``trials_per_condition`` = 1 and ``out`` = `POWER_OUT`
    unless their names are in `explicit` (given by a flag or the study file)."""
    changes: dict[str, Any] = {"power": True}
    if "users" not in explicit:
        n = default_power_analysis().n
        if n is None:
            raise InputError(
                "power analysis: a headline effect needs more users than n_max; pass --users"
            )
        changes["users"] = n
    if "trials_per_condition" not in explicit:
        changes["trials_per_condition"] = 1
    if "out" not in explicit:
        changes["out"] = POWER_OUT
    return config.replace(**changes)
