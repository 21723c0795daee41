"""The prediction benchmark's report: the issue's targets checked on the measured numbers
(`check_targets`) and ``prediction.md`` (`format_markdown`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from proact.study.prediction_eval import SOURCES

__all__ = ["ROTATION_GAIN_TARGET", "SOURCE_LABELS", "check_targets", "format_markdown"]

SOURCE_LABELS = {"learned": "Learned", "constant_twist": "Constant Twist", "mpc": "MPC"}
#: Target of the issue: at K = 20 the learned rotational MAE at least this fraction below Constant
#: Twist's.
ROTATION_GAIN_TARGET = 0.25


def check_targets(results: dict[str, Any]) -> dict[str, Any]:
    """The issue's targets, checked on the measured numbers."""
    per_k = {}
    for k, r in results.items():
        s = r["sources"]
        per_k[k] = {
            comp: bool(
                s["learned"][f"mae_{comp}"] < s["constant_twist"][f"mae_{comp}"]
                and s["learned"][f"mae_{comp}"] < s["mpc"][f"mae_{comp}"]
            )
            for comp in ("translation", "rotation")
        }
    out: dict[str, Any] = {
        "learned_below_baselines_every_horizon": all(
            v["translation"] and v["rotation"] for v in per_k.values()
        ),
        "learned_below_baselines": per_k,
    }
    if "20" in results:
        s = results["20"]["sources"]
        gain = 1.0 - s["learned"]["mae_rotation"] / s["constant_twist"]["mae_rotation"]
        out["k20_rotation_gain_vs_constant_twist"] = gain
        out["k20_rotation_gain_target"] = ROTATION_GAIN_TARGET
        out["k20_rotation_gain_met"] = bool(gain >= ROTATION_GAIN_TARGET)
    return out


def format_markdown(summary: dict[str, Any]) -> str:
    """The report: the MAE table per horizon, the targets, the budget."""
    lines = ["# Prediction benchmark (paper §V-A)", ""]
    if summary.get("command"):
        lines += [f"Command: `{summary['command']}`", ""]
    ds = summary["dataset"]
    held_out = (
        " (held out from training)"
        if ds["test_pairs_held_out"]
        else " (NOT held out: pairs overlap)"
    )
    lines += [
        f"Dataset `{ds['path']}` (fingerprint {ds['fingerprint']}): {ds['n_test_trials']} test "
        f"trials of pairs {', '.join(ds['test_pairs'])} in "
        f"{', '.join(ds['test_layouts'])}{held_out}.",
        "",
    ]
    lines += [
        "Mean absolute error over windows, steps and components: translation (v_x, v_y, v_z) in "
        "m/s, rotation (ω_x, ω_y, ω_z) in rad/s.",
        "",
    ]
    head = (
        "| K | horizon (s) | windows | "
        + " | ".join(f"{SOURCE_LABELS[s]} trans" for s in SOURCES)
        + " | "
        + " | ".join(f"{SOURCE_LABELS[s]} rot" for s in SOURCES)
        + " |"
    )
    lines += [head, "|" + "---|" * (3 + 2 * len(SOURCES))]
    for K in summary["horizons"]:
        r = summary["results"][str(K)]
        src = r["sources"]
        trans = [src[s]["mae_translation"] for s in SOURCES]
        rot = [src[s]["mae_rotation"] for s in SOURCES]
        cells = [_bold_min(trans), _bold_min(rot)]
        own = r.get("learned_horizon", K)
        mark = "" if own == K else f" ¹ (K = {own} model)"
        lines.append(
            f"| {K}{mark} | {r['horizon_s']:.2f} | {r['n_windows']} | "
            + " | ".join(cells[0])
            + " | "
            + " | ".join(cells[1])
            + " |"
        )
    if any(summary["results"][str(K)].get("learned_horizon", K) != K for K in summary["horizons"]):
        lines += [
            "",
            "¹ Learned: the first K steps of a model that predicts more steps (a loaded "
            "checkpoint); the paper trains one model per K.",
        ]
    tg = summary["targets"]
    lines += ["", "Targets:", ""]
    lines.append(
        f"- learned MAE below Constant Twist and MPC at every horizon (translation and rotation): "
        f"**{'met' if tg['learned_below_baselines_every_horizon'] else 'missed'}**"
        + "".join(
            f"; K={k}: trans {'yes' if v['translation'] else 'no'}, rot "
            f"{'yes' if v['rotation'] else 'no'}"
            for k, v in tg["learned_below_baselines"].items()
        )
    )
    if "k20_rotation_gain_vs_constant_twist" in tg:
        lines.append(
            "- K = 20: learned rotational MAE "
            f"{100 * tg['k20_rotation_gain_vs_constant_twist']:.1f} % below Constant Twist's "
            f"(target ≥ {100 * ROTATION_GAIN_TARGET:.0f} %): "
            f"**{'met' if tg['k20_rotation_gain_met'] else 'missed'}**"
        )
    b = summary["budget"]
    lines += [
        "",
        f"Training budget: {b['epochs']} epoch(s) per horizon (paper: {b['paper_epochs']}) on "
        f"{b['device']}, train stride {b['train_stride']}, eval stride {b['eval_stride']}; model "
        f"{_model_text(b['model'])}; {b['train_seconds_total'] / 60:.1f} min of training in all.",
        "",
    ]
    lines.append("| K | model | best epoch | val MAE trans | val MAE rot | train windows |")
    lines.append("|---|---|---|---|---|---|")
    for K in summary["horizons"]:
        t = summary["training"].get(str(K), {})
        lines.append(
            f"| {K} | {t.get('source', '?')} | {t.get('best_epoch')} | "
            f"{_fmt(t.get('val_mae_translation'))} | {_fmt(t.get('val_mae_rotation'))} | "
            f"{t.get('n_train_windows')} |"
        )
    mpc = [summary["results"][str(K)]["mpc_solver"] for K in summary["horizons"]]
    lines += [
        "",
        "MPC solver in the benchmark: "
        + "; ".join(
            f"K={K}: {m['fallbacks']} fallback(s), update p99 {_fmt(m['update_ms_p99'], 2)} ms"
            for K, m in zip(summary["horizons"], mpc, strict=True)
        )
        + ".",
        "",
    ]
    q = summary.get("qualitative") or {}
    if q.get("trial_id"):
        lines += [
            f"Qualitative window (`qualitative.png`, K = {q['horizon']}): trial {q['trial_id']} at "
            f"t = {q['t']:.2f} s (step {q['t_index']}), the test window with the largest changes "
            "in speed and yaw rate in its ground-truth future.",
            "",
        ]
    lines += [
        "Figures: `mae_vs_horizon.png` (MAE vs horizon, translation and rotation), "
        "`qualitative.png`.",
        "",
    ]
    return "\n".join(lines)


def _bold_min(values: list[float]) -> list[str]:
    i = int(np.argmin(values))
    return [f"**{v:.4f}**" if j == i else f"{v:.4f}" for j, v in enumerate(values)]


def _fmt(v: Any, digits: int = 4) -> str:
    return (
        "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"
    )


def _model_text(model: Any) -> str:
    if isinstance(model, dict):
        return (
            f"d_model {model.get('d_model')}, {model.get('n_layers')} layers, "
            f"{model.get('n_heads')} heads, d_ff {model.get('d_ff')}, T = {model.get('history')}"
        )
    return str(model)
