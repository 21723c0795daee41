r"""The prediction benchmark of §V-A: learned model vs Constant Twist vs MPC on the test split.

For every horizon :math:`K` (default 5, 10, 20, 30, 40 steps at 20 Hz) one learned model is
trained on the dataset's ``train`` split (windows of :func:`proact.data.preprocess.build_windows`,
75/25 split by pair, the recipe of `proact.learning.train`) or loaded from a checkpoint, "as the
paper does: for each value of K we train a separate model". All three twist sources then predict
at every window of every ``test`` trial (held-out pairs in the evaluation layout) through the
one interface of `proact.planning.sources` -- the inputs the robot would have at 20 Hz, built
from the trial's poses -- and are scored against the twists the dyad actually produced:

.. math::
    \mathrm{MAE}_{trans} = \frac{1}{3 N K} \sum_{n=1}^{N} \sum_{k=1}^{K} \sum_{j=1}^{3}
        \big|\hat\xi_{n,k,j} - \xi_{n,k,j}\big| \ \text{(m/s)}, \qquad
    \mathrm{MAE}_{rot} \ \text{the same over the angular components } j = 4..6 \ \text{(rad/s)}.

The MPC plans a planar motion; the components it does not model count as its prediction 0.
Windows are the training windows' definition (current step :math:`T \le t \le N-1-K`, every
``eval_stride`` steps); MPC runs in receding horizon along each trial (warm start from the previous
window, reset at each trial's start), as it would in the closed loop.

A run directory holds ``prediction.json``, ``prediction.md``, ``mae_vs_horizon.png``,
``qualitative.png``, ``models/K<K>/`` (trained models) and ``results/K<K>.json`` (one horizon's
evaluation; a rerun skips every horizon whose result matches its inputs, and training resumes
from the last finished epoch).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import string
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CPU_EPOCHS",
    "DEFAULT_HORIZONS",
    "PredictionConfig",
    "add_arguments",
    "evaluate_horizon",
    "format_markdown",
    "run",
    "run_prediction_benchmark",
]

DEFAULT_HORIZONS = (5, 10, 20, 30, 40)
#: The paper's 50 epochs on a GPU; on CPU the default budget is reduced to this (stated in the report).
CPU_EPOCHS = 10
PAPER_EPOCHS = 50
RESULT_FORMAT = 1
SOURCES = ("learned", "constant_twist", "mpc")
SOURCE_LABELS = {"learned": "Learned", "constant_twist": "Constant Twist", "mpc": "MPC"}
#: Target of the issue: at K = 20 the learned rotational MAE at least this fraction below Constant Twist's.
ROTATION_GAIN_TARGET = 0.25
#: OSQP time limit per QP (s) in the offline benchmark (the closed loop uses MPCParams' 20 ms).
OFFLINE_QP_TIME_LIMIT_S = 1.0
#: Qualitative window: moving at least this fast (m/s) at the current step.
QUALITATIVE_MIN_SPEED = 0.2


@dataclass(frozen=True)
class PredictionConfig:
    """Settings of one benchmark run.

    ``model`` overrides `proact.learning.model.ModelConfig` sizes (``d_model``, ``n_heads``,
    ``n_layers``, ``d_ff``, ``dropout``); empty: the paper's model. ``epochs`` None: the paper's
    50 on CUDA, `CPU_EPOCHS` on CPU. ``train_stride``/``eval_stride``: steps between window
    starts (1: every window, as the paper).
    """

    horizons: tuple[int, ...] = DEFAULT_HORIZONS
    history: int = 60
    epochs: int | None = None
    train_stride: int = 1
    eval_stride: int = 1
    batch_size: int = 256
    lr: float = 1e-3
    seed: int = 0
    train_frac: float = 0.75
    device: str = "cpu"
    threads: int | None = None
    backend: str = "auto"
    model: dict[str, Any] = field(default_factory=dict)
    qualitative_horizon: int = 20

    def __post_init__(self) -> None:
        hs = tuple(int(k) for k in self.horizons)
        if not hs or any(k < 1 for k in hs) or len(set(hs)) != len(hs):
            raise ValueError(
                f"horizons: expected distinct positive integers, got {self.horizons!r}"
            )
        object.__setattr__(self, "horizons", tuple(sorted(hs)))
        for name in ("history", "train_stride", "eval_stride", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}: must be a positive integer, got {getattr(self, name)!r}")
        if self.epochs is not None and self.epochs < 1:
            raise ValueError(f"epochs: must be a positive integer, got {self.epochs!r}")
        allowed = {"d_model", "n_heads", "n_layers", "d_ff", "dropout"}
        unknown = sorted(set(self.model) - allowed)
        if unknown:
            raise ValueError(
                f"model: unknown ModelConfig overrides {unknown}; allowed {sorted(allowed)}"
            )

    @property
    def epochs_used(self) -> int:
        if self.epochs is not None:
            return int(self.epochs)
        return PAPER_EPOCHS if self.device.startswith("cuda") else CPU_EPOCHS

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["horizons"] = list(self.horizons)
        d["epochs_used"] = self.epochs_used
        return d


# --------------------------------------------------------------------------- metrics


@dataclass
class _ErrorSums:
    """Running sums of |prediction − truth| over windows, per step and component."""

    horizon: int
    abs_sum: np.ndarray = field(init=False)  # (K, 6)
    n: int = 0

    def __post_init__(self) -> None:
        self.abs_sum = np.zeros((self.horizon, 6))

    def add(self, pred: np.ndarray, truth: np.ndarray) -> None:
        self.abs_sum += np.abs(pred - truth).sum(axis=0)
        self.n += pred.shape[0]

    def summary(self) -> dict[str, Any]:
        if self.n == 0:
            raise ValueError("no test windows were evaluated")
        per_step = self.abs_sum / self.n  # (K, 6)
        comp = per_step.mean(axis=0)
        return {
            "mae_translation": float(comp[:3].mean()),
            "mae_rotation": float(comp[3:].mean()),
            "mae_per_component": comp.tolist(),
            "mae_first_step_translation": float(per_step[0, :3].mean()),
            "mae_first_step_rotation": float(per_step[0, 3:].mean()),
            "mae_per_step_translation": per_step[:, :3].mean(axis=1).tolist(),
            "mae_per_step_rotation": per_step[:, 3:].mean(axis=1).tolist(),
        }


def _qualitative_score(future: np.ndarray) -> np.ndarray:
    """Changes in speed and curvature within each window's ground-truth future (B,): range of
    the planar speed (m/s) plus range of the yaw rate (rad/s), unit-weighted."""
    speed = np.hypot(future[..., 0], future[..., 1])
    return np.ptp(speed, axis=1) + np.ptp(future[..., 5], axis=1)


def rollout_xy(T_start: np.ndarray, twists: np.ndarray, dt: float) -> np.ndarray:
    """Planar positions (K+1, 2) of :math:`T_{k+1} = T_k \\exp(\\Delta t\\, \\hat\\xi_k)` from ``T_start``."""
    from proact.geometry.lie import se3_exp

    steps = se3_exp(np.asarray(twists, dtype=float) * dt)
    T = np.asarray(T_start, dtype=float)
    out = [T[:2, 3].copy()]
    for S in steps:
        T = T @ S
        out.append(T[:2, 3].copy())
    return np.array(out)


# --------------------------------------------------------------------------- one horizon


def evaluate_horizon(
    test_trials: Sequence[Any],
    reference_paths: dict[str, np.ndarray],
    goals: dict[str, Any],
    horizon: int,
    learned: Any,
    eval_stride: int = 1,
    mpc_params: Any = None,
    progress: bool = True,
    qualitative: bool = False,
) -> dict[str, Any]:
    """Score the three sources at every window of ``test_trials`` (already at 20 Hz).

    ``learned`` is a `proact.planning.sources.Learned` (its history T sets the windows).
    Returns the per-source summaries, the window count, MPC solver statistics and, with
    ``qualitative``, the window with the largest changes in speed and yaw rate of its
    ground-truth future (moving at the current step), with everything needed to draw it.
    """
    from tqdm.auto import tqdm

    from proact.planning.mpc import MPC, MPCParams
    from proact.planning.sources import ConstantTwist, trial_inputs

    K, T = int(horizon), int(learned.history)
    if learned.horizon != K:
        raise ValueError(
            f"learned model predicts K = {learned.horizon} steps, the benchmark horizon is {K}"
        )
    base = mpc_params or MPCParams()
    mpc = MPC(MPCParams(**{**base.to_dict(), "horizon": K}))
    sources = {"learned": learned, "constant_twist": ConstantTwist(K), "mpc": mpc}
    sums = {name: _ErrorSums(K) for name in SOURCES}
    mpc_times, mpc_fallbacks, n_windows = [], 0, 0
    best: dict[str, Any] | None = None
    for trial in tqdm(
        test_trials, desc=f"evaluate K={K}", unit="trial", disable=not progress, leave=False
    ):
        layout = str(trial.meta["layout"])
        steps = np.arange(T, trial.n_samples - K, eval_stride)
        if steps.size == 0:
            continue
        pairs = list(trial_inputs(trial, steps, T, reference_paths[layout], goals.get(layout), K))
        obs = [o for o, _ in pairs]
        truth = np.stack([f for _, f in pairs])
        preds = {}
        for name, src in sources.items():
            src.reset()
            if name == "mpc":
                out = np.zeros((len(obs), K, 6))
                for i, o in enumerate(obs):
                    out[i] = src.predict(o)
                    mpc_times.append(src.last_info.total_time_s)
                    mpc_fallbacks += int(src.last_info.fallback)
                preds[name] = out
            else:
                preds[name] = src.predict_many(obs)
            sums[name].add(preds[name], truth)
        n_windows += len(obs)
        if qualitative:
            score = _qualitative_score(truth)
            moving = (
                np.hypot(*np.stack([o.twist_obj_body[:2] for o in obs]).T) >= QUALITATIVE_MIN_SPEED
            )
            score = np.where(moving, score, -np.inf)
            i = int(np.argmax(score))
            if np.isfinite(score[i]) and (best is None or score[i] > best["score"]):
                best = _qualitative_window(
                    trial,
                    steps[i],
                    obs[i],
                    truth[i],
                    {n: p[i] for n, p in preds.items()},
                    float(score[i]),
                )
    times = np.array(mpc_times) * 1e3
    out: dict[str, Any] = {
        "horizon": K,
        "horizon_s": K / 20.0,
        "history": T,
        "n_windows": n_windows,
        "n_trials": len(test_trials),
        "sources": {name: sums[name].summary() for name in SOURCES},
        "mpc_solver": {
            "fallbacks": mpc_fallbacks,
            "update_ms_p50": float(np.percentile(times, 50)) if times.size else None,
            "update_ms_p99": float(np.percentile(times, 99)) if times.size else None,
            "update_ms_max": float(times.max()) if times.size else None,
        },
    }
    if qualitative:
        out["qualitative"] = best
    return out


def _qualitative_window(
    trial: Any,
    t_index: int,
    obs: Any,
    truth: np.ndarray,
    preds: dict[str, np.ndarray],
    score: float,
) -> dict[str, Any]:
    """Everything the qualitative figure draws, as JSON-ready lists (world frame, SI)."""
    from proact.geometry.lie import pose7_to_matrix

    K = truth.shape[0]
    dt = obs.dt
    T_now = obs.T_world_obj
    future_T = pose7_to_matrix(trial.pose7[t_index : t_index + K + 1])
    return {
        "trial_id": trial.trial_id,
        "layout": str(trial.meta["layout"]),
        "t_index": int(t_index),
        "t": float(obs.t),
        "score": score,
        "dt": dt,
        "history_xy": obs.T_world_obj_hist[:, :2, 3].tolist(),
        "future_xy": future_T[:, :2, 3].tolist(),
        "rollout_xy": {name: rollout_xy(T_now, p, dt).tolist() for name, p in preds.items()},
        "history_twists": obs.twists_hist.tolist(),
        "future_twists": truth.tolist(),
        "predicted_twists": {name: np.asarray(p).tolist() for name, p in preds.items()},
    }


# --------------------------------------------------------------------------- models


def _model_dir(run_dir: Path, K: int) -> Path:
    return run_dir / "models" / f"K{K:02d}"


def _train_horizon(
    get_train_trials: Callable[[], list[Any]],
    reference_paths: dict[str, np.ndarray],
    dataset_fp: str,
    K: int,
    cfg: PredictionConfig,
    out_dir: Path,
    progress: bool,
    data_dir: str,
) -> dict[str, Any]:
    """Train (or resume) the K-step model on the train split; returns training provenance.

    A model in ``out_dir`` that finished this very training (same data fingerprint, model and
    training configuration, all epochs) is kept without reading the training data again."""
    from proact.data.preprocess import WindowConfig, build_windows
    from proact.learning.cli import data_fingerprint
    from proact.learning.model import ModelConfig
    from proact.learning.train import TrainConfig, train

    window_cfg = WindowConfig(history=cfg.history, horizon=K, stride=cfg.train_stride)
    split = {"split": "train", "by": "pair", "frac_train": cfg.train_frac, "seed": cfg.seed}
    fingerprint = data_fingerprint(dataset_fp, window_cfg.to_dict(), split)
    model_cfg = ModelConfig(
        history=cfg.history, horizon=K, path_points=window_cfg.path_points, **cfg.model
    )
    train_cfg = TrainConfig(
        epochs=cfg.epochs_used,
        lr=cfg.lr,
        batch_size=cfg.batch_size,
        seed=cfg.seed,
        device=cfg.device,
        num_threads=cfg.threads,
    )
    done = _finished_training(out_dir, fingerprint, model_cfg.to_dict(), train_cfg.to_dict())
    if done is not None:
        return {
            **_checkpoint_info(out_dir),
            "source": "trained",
            "epochs": done,
            "train_seconds_this_call": 0.0,
        }
    windows = build_windows(get_train_trials(), reference_paths=reference_paths, cfg=window_cfg)
    if len(windows) == 0:
        raise ValueError(
            f"{data_dir}: no training windows for K = {K} (train trials need "
            f"{window_cfg.min_samples} samples at 20 Hz)"
        )
    w_train, w_val = windows.split_by_pair(frac_train=cfg.train_frac, seed=cfg.seed)
    t0 = time.perf_counter()
    result = train(
        w_train,
        w_val,
        model_cfg,
        train_cfg,
        out_dir,
        fingerprint,
        resume=True,
        progress=progress,
        window_cfg=window_cfg.to_dict(),
        tensorboard=False,
        extra_config={
            "data": {
                "dataset": data_dir,
                "dataset_fingerprint": dataset_fp,
                **split,
                "train_pairs": w_train.pairs(),
                "val_pairs": w_val.pairs(),
            }
        },
    )
    return {
        **_checkpoint_info(out_dir),
        "source": "trained",
        "epochs": result.last_epoch,
        "train_seconds_this_call": time.perf_counter() - t0,
    }


def _finished_training(
    out_dir: Path, fingerprint: str, model: dict[str, Any], train_cfg: dict[str, Any]
) -> int | None:
    """The number of epochs when ``out_dir`` holds a finished run of exactly this training, else None."""
    import csv

    from proact.learning.checkpoint import read_config
    from proact.learning.train import METRICS_FILE

    metrics = out_dir / METRICS_FILE
    if not (out_dir / "config.json").is_file() or not metrics.is_file():
        return None
    try:
        config = read_config(out_dir)
        rows = list(csv.DictReader(metrics.open()))
    except (ValueError, OSError):
        return None
    same_train = {
        k: v for k, v in (config.get("train") or {}).items() if k not in ("device", "num_threads")
    } == {k: v for k, v in train_cfg.items() if k not in ("device", "num_threads")}
    if (
        config.get("data_fingerprint") != fingerprint
        or config.get("model") != model
        or not same_train
    ):
        return None
    epochs = int(train_cfg["epochs"])
    return epochs if rows and int(float(rows[-1]["epoch"])) == epochs else None


def _checkpoint_info(directory: Path) -> dict[str, Any]:
    """Provenance of a checkpoint directory (its config.json and metrics.csv)."""
    import csv

    from proact.learning.checkpoint import read_config
    from proact.learning.train import METRICS_FILE

    config = read_config(directory)
    metrics = directory / METRICS_FILE
    seconds = None
    if metrics.is_file():
        seconds = float(sum(float(r["seconds"]) for r in csv.DictReader(metrics.open())))
    return {
        "source": "loaded",
        "checkpoint": str(directory),
        "epochs": (config.get("train") or {}).get("epochs"),
        "best_epoch": config.get("epoch"),
        "val_loss": config.get("val_loss"),
        "val_mae_translation": config.get("val_mae_linear"),
        "val_mae_rotation": config.get("val_mae_angular"),
        "n_train_windows": config.get("n_train_windows"),
        "n_val_windows": config.get("n_val_windows"),
        "model": config.get("model"),
        "weights_sha256": config.get("weights_sha256"),
        "train_seconds_total": seconds,
        "train_stride": (config.get("window") or {}).get("stride"),
        "device": (config.get("train") or {}).get("device"),
    }


# --------------------------------------------------------------------------- the whole benchmark


def run_prediction_benchmark(
    data_dir: str | Path,
    out_dir: str | Path,
    cfg: PredictionConfig | None = None,
    train: bool = False,
    checkpoints: str | None = None,
    progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) the benchmark; writes the run directory and returns the JSON result.

    Models: ``train`` trains one per horizon into ``out_dir/models/K<K>`` (resuming);
    ``checkpoints`` is a directory pattern with ``{K}`` (e.g. ``runs/model_k{K}``) to load;
    neither: the models already in ``out_dir/models``.
    """
    from tqdm.auto import tqdm

    from proact.data.preprocess import downsample, reference_paths_by_layout
    from proact.data.trial import open_dataset
    from proact.io_atomic import write_json, write_text
    from proact.planning.mpc import MPCParams
    from proact.planning.sources import Learned
    from proact.study.prediction_figures import plot_mae_vs_horizon, plot_qualitative

    cfg = cfg or PredictionConfig()
    if train and checkpoints:
        raise ValueError("pass either --train or --checkpoints, not both")
    if checkpoints is not None and "K" not in _format_fields(checkpoints):
        raise ValueError(
            f"--checkpoints {checkpoints!r}: the pattern must contain {{K}} (e.g. runs/model_k{{K}} "
            "or runs/K{K:02d})"
        )
    run_dir = Path(out_dir)
    dataset = open_dataset(data_dir)
    md = dataset.metadata
    test_ids = dataset.trial_ids("test")
    if not test_ids:
        raise ValueError(f"{data_dir}: the dataset has no 'test' trials (metadata split == 'test')")
    train_pairs = sorted(set(md[md["split"] == "train"]["pair"]))
    test_pairs = sorted(set(md[md["split"] == "test"]["pair"]))
    dataset_fp = dataset.fingerprint()
    reference_paths = reference_paths_by_layout(dataset)
    goals = {
        name: dataset.layout(name).goal
        for name in dataset.layout_names()
        if (dataset.root / "layouts" / f"{name}.yaml").is_file()
    }
    test_trials = [downsample(tr) for tr in dataset.trials("test")]
    train_trials: list[Any] = []

    def get_train_trials() -> list[Any]:  # read once, and only if some model needs training
        if not train_trials:
            train_trials.extend(dataset.trials("train"))
            if not train_trials:
                raise ValueError(f"{data_dir}: the dataset has no 'train' trials to train on")
        return train_trials

    # Offline, a slow moment of a shared machine must not turn a solve into a fallback: the
    # benchmark scores what the MPC computes (its real-time budget is `proact bench mpc`'s).
    mpc_params = MPCParams(time_limit_s=OFFLINE_QP_TIME_LIMIT_S)
    q_horizon = min(cfg.horizons, key=lambda k: (abs(k - cfg.qualitative_horizon), k))

    results: dict[str, Any] = {}
    training: dict[str, Any] = {}
    for K in tqdm(cfg.horizons, desc="horizons", unit="K", disable=not progress):
        if train:
            ckpt = _model_dir(run_dir, K)
            training[str(K)] = _train_horizon(
                get_train_trials, reference_paths, dataset_fp, K, cfg, ckpt, progress, str(data_dir)
            )
        else:
            ckpt = Path(checkpoints.format(K=K)) if checkpoints else _model_dir(run_dir, K)
            if not (ckpt / "config.json").is_file():
                raise FileNotFoundError(
                    f"no model for K = {K} at {ckpt}: pass --train to train one, or "
                    "--checkpoints PATTERN with {K}"
                )
            training[str(K)] = _checkpoint_info(ckpt)
        info = training[str(K)]
        signature = {
            "format": RESULT_FORMAT,
            "dataset_fingerprint": dataset_fp,
            "horizon": K,
            "eval_stride": cfg.eval_stride,
            "weights_sha256": info["weights_sha256"],
            "mpc": mpc_params.to_dict(),
            "qualitative": K == q_horizon,
        }
        res_path = run_dir / "results" / f"K{K:02d}.json"
        cached = _read_json(res_path)
        if cached is not None and cached.get("signature") == signature:
            results[str(K)] = cached["result"]
            continue
        learned = Learned.from_checkpoint(ckpt, backend=cfg.backend)
        if learned.horizon != K:
            raise ValueError(
                f"checkpoint {ckpt} predicts K = {learned.horizon} steps, expected {K}"
            )
        res = evaluate_horizon(
            test_trials,
            reference_paths,
            goals,
            K,
            learned,
            cfg.eval_stride,
            mpc_params,
            progress,
            qualitative=K == q_horizon,
        )
        write_json(res_path, {"signature": signature, "result": res})
        results[str(K)] = res

    summary = {
        "benchmark": "prediction (paper §V-A)",
        "format_version": RESULT_FORMAT,
        "command": command,
        "run_dir": str(run_dir),
        "dataset": {
            "path": str(data_dir),
            "fingerprint": dataset_fp,
            "preset": dataset.info.get("preset"),
            "n_test_trials": len(test_ids),
            "test_pairs": test_pairs,
            "train_pairs": train_pairs,
            "test_pairs_held_out": not (set(test_pairs) & set(train_pairs)),
            "test_layouts": sorted(set(md[md["split"] == "test"]["layout"])),
        },
        "config": cfg.to_dict(),
        "budget": _budget(cfg, training),
        "training": training,
        "mpc_params": mpc_params.to_dict(),
        "horizons": list(cfg.horizons),
        "results": {
            k: {kk: vv for kk, vv in v.items() if kk != "qualitative"} for k, v in results.items()
        },
        "targets": _targets(results),
        "qualitative": {"horizon": q_horizon, **(results[str(q_horizon)].get("qualitative") or {})},
        "files": {
            "json": "prediction.json",
            "markdown": "prediction.md",
            "mae_vs_horizon": "mae_vs_horizon.png",
            "qualitative": "qualitative.png",
        },
    }
    plot_mae_vs_horizon(summary, run_dir / "mae_vs_horizon.png")
    workspace = (
        dataset.layout(summary["qualitative"]["layout"])
        if summary["qualitative"].get("layout")
        else None
    )
    plot_qualitative(
        summary["qualitative"],
        run_dir / "qualitative.png",
        workspace=workspace,
        reference_path=reference_paths.get(summary["qualitative"].get("layout", "")),
    )
    write_json(run_dir / "prediction.json", summary)
    write_text(run_dir / "prediction.md", format_markdown(summary))
    return summary


def _format_fields(pattern: str) -> set[str]:
    try:
        return {name for _, name, _, _ in string.Formatter().parse(pattern) if name is not None}
    except ValueError as exc:
        raise ValueError(f"--checkpoints {pattern!r}: not a valid pattern ({exc})") from None


def _read_json(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None  # a damaged result is recomputed


def _budget(cfg: PredictionConfig, training: dict[str, Any]) -> dict[str, Any]:
    """What the models were trained with, read from their checkpoints (loaded ones included)."""

    def shared(key: str) -> Any:
        values = [t.get(key) for t in training.values()]
        return values[0] if values and all(v == values[0] for v in values) else values

    epochs = sorted({t.get("epochs") for t in training.values() if t.get("epochs") is not None})
    # The model sizes shared by every horizon (history and horizon differ per K).
    models = [
        {k: v for k, v in t["model"].items() if k != "horizon"}
        for t in training.values()
        if t.get("model")
    ]
    return {
        "epochs": epochs,
        "paper_epochs": PAPER_EPOCHS,
        "reduced": any(e < PAPER_EPOCHS for e in epochs),
        "device": shared("device"),
        "train_stride": shared("train_stride"),
        "eval_stride": cfg.eval_stride,
        "model": models[0] if models and all(m == models[0] for m in models) else models,
        "train_seconds_total": float(
            sum(t.get("train_seconds_total") or 0.0 for t in training.values())
        ),
    }


def _targets(results: dict[str, Any]) -> dict[str, Any]:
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
    lines += [
        f"Dataset `{ds['path']}` (fingerprint {ds['fingerprint']}): {ds['n_test_trials']} test trials of pairs "
        f"{', '.join(ds['test_pairs'])} in {', '.join(ds['test_layouts'])}"
        f"{' (held out from training)' if ds['test_pairs_held_out'] else ' (NOT held out: pairs overlap)'}.",
        "",
    ]
    lines += [
        "Mean absolute error over windows, steps and components: translation (v_x, v_y, v_z) in m/s, "
        "rotation (ω_x, ω_y, ω_z) in rad/s.",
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
        lines.append(
            f"| {K} | {r['horizon_s']:.2f} | {r['n_windows']} | "
            + " | ".join(cells[0])
            + " | "
            + " | ".join(cells[1])
            + " |"
        )
    tg = summary["targets"]
    lines += ["", "Targets:", ""]
    lines.append(
        f"- learned MAE below Constant Twist and MPC at every horizon (translation and rotation): "
        f"**{'met' if tg['learned_below_baselines_every_horizon'] else 'missed'}**"
        + "".join(
            f"; K={k}: trans {'yes' if v['translation'] else 'no'}, rot {'yes' if v['rotation'] else 'no'}"
            for k, v in tg["learned_below_baselines"].items()
        )
    )
    if "k20_rotation_gain_vs_constant_twist" in tg:
        lines.append(
            f"- K = 20: learned rotational MAE {100 * tg['k20_rotation_gain_vs_constant_twist']:.1f} % below "
            f"Constant Twist's (target ≥ {100 * ROTATION_GAIN_TARGET:.0f} %): "
            f"**{'met' if tg['k20_rotation_gain_met'] else 'missed'}**"
        )
    b = summary["budget"]
    lines += [
        "",
        f"Training budget: {b['epochs']} epoch(s) per horizon (paper: {b['paper_epochs']}) on {b['device']}, "
        f"train stride {b['train_stride']}, eval stride {b['eval_stride']}; model {_model_text(b['model'])}; "
        f"{b['train_seconds_total'] / 60:.1f} min of training in all.",
        "",
    ]
    lines.append("| K | model | best epoch | val MAE trans | val MAE rot | train windows |")
    lines.append("|---|---|---|---|---|---|")
    for K in summary["horizons"]:
        t = summary["training"].get(str(K), {})
        lines.append(
            f"| {K} | {t.get('source', '?')} | {t.get('best_epoch')} | {_fmt(t.get('val_mae_translation'))} | "
            f"{_fmt(t.get('val_mae_rotation'))} | {t.get('n_train_windows')} |"
        )
    mpc = [summary["results"][str(K)]["mpc_solver"] for K in summary["horizons"]]
    lines += [
        "",
        "MPC solver in the benchmark: "
        + "; ".join(
            f"K={K}: {m['fallbacks']} fallback(s), update p99 {_fmt(m['update_ms_p99'], 2)} ms"
            for K, m in zip(summary["horizons"], mpc)
        )
        + ".",
        "",
    ]
    q = summary.get("qualitative") or {}
    if q.get("trial_id"):
        lines += [
            f"Qualitative window (`qualitative.png`, K = {q['horizon']}): trial {q['trial_id']} at t = "
            f"{q['t']:.2f} s (step {q['t_index']}), the test window with the largest changes in speed and "
            "yaw rate in its ground-truth future.",
            "",
        ]
    lines += [
        "Figures: `mae_vs_horizon.png` (MAE vs horizon, translation and rotation), `qualitative.png`.",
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
            f"d_model {model.get('d_model')}, {model.get('n_layers')} layers, {model.get('n_heads')} heads, "
            f"d_ff {model.get('d_ff')}, T = {model.get('history')}"
        )
    return str(model)


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data", required=True, help="dataset directory (proact data generate / import)"
    )
    parser.add_argument(
        "--horizons",
        type=int,
        nargs="+",
        default=list(DEFAULT_HORIZONS),
        help="prediction horizons K in 20 Hz steps (default 5 10 20 30 40)",
    )
    parser.add_argument(
        "--train", action="store_true", help="train one model per horizon into RUN/models (resumes)"
    )
    parser.add_argument(
        "--checkpoints",
        default=None,
        help="load models from this directory pattern with {K}, e.g. runs/model_k{K}",
    )
    parser.add_argument(
        "--out",
        default=None,
        help="run directory (default runs/eval_prediction/<dataset>-<fingerprint>)",
    )
    parser.add_argument(
        "--history", type=int, default=60, help="T, history steps of trained models (default 60)"
    )
    parser.add_argument(
        "--epochs",
        type=int,
        default=None,
        help=f"epochs per model (default {PAPER_EPOCHS} on CUDA, {CPU_EPOCHS} on CPU)",
    )
    parser.add_argument(
        "--train-stride", type=int, default=1, help="steps between training windows (default 1)"
    )
    parser.add_argument(
        "--eval-stride", type=int, default=1, help="steps between test windows (default 1)"
    )
    parser.add_argument(
        "--batch-size", type=int, default=256, help="training batch size (default 256)"
    )
    parser.add_argument(
        "--d-model", type=int, default=None, help="model width (default: the paper's 256)"
    )
    parser.add_argument(
        "--n-layers", type=int, default=None, help="encoder layers (default: the paper's 4)"
    )
    parser.add_argument(
        "--n-heads", type=int, default=None, help="attention heads (default: the paper's 8)"
    )
    parser.add_argument(
        "--d-ff", type=int, default=None, help="feedforward width (default: the paper's 512)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the pair split, init and shuffling (default 0)"
    )
    parser.add_argument(
        "--device", default="cpu", help="training device: cpu or cuda[:N] (default cpu)"
    )
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads for training")
    parser.add_argument(
        "--backend", default="auto", help="predictor backend for evaluation (default auto)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--json", action="store_true", help="print the JSON result")


def _config_from_args(args: argparse.Namespace) -> PredictionConfig:
    model = {
        k: getattr(args, k)
        for k in ("d_model", "n_layers", "n_heads", "d_ff")
        if getattr(args, k) is not None
    }
    return PredictionConfig(
        horizons=tuple(args.horizons),
        history=args.history,
        epochs=args.epochs,
        train_stride=args.train_stride,
        eval_stride=args.eval_stride,
        batch_size=args.batch_size,
        seed=args.seed,
        device=args.device,
        threads=args.threads,
        backend=args.backend,
        model=model,
    )


def _command_line(args: argparse.Namespace, out: str) -> str:
    parts = [
        "proact",
        "eval",
        "prediction",
        "--data",
        str(args.data),
        "--horizons",
        *map(str, args.horizons),
    ]
    if args.train:
        parts.append("--train")
    if args.checkpoints:
        parts += ["--checkpoints", args.checkpoints]
    parts += ["--out", out]
    defaults = {
        "history": 60,
        "epochs": None,
        "train_stride": 1,
        "eval_stride": 1,
        "batch_size": 256,
        "d_model": None,
        "n_layers": None,
        "n_heads": None,
        "d_ff": None,
        "seed": 0,
        "device": "cpu",
        "threads": None,
        "backend": "auto",
    }
    for name, default in defaults.items():
        value = getattr(args, name)
        if value != default:
            parts += [f"--{name.replace('_', '-')}", str(value)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    from proact.data.trial import open_dataset

    cfg = _config_from_args(args)
    out = args.out
    if out is None:
        ds = open_dataset(args.data)
        out = str(
            Path("runs")
            / "eval_prediction"
            / f"{Path(args.data).resolve().name}-{ds.fingerprint()}"
        )
    if not args.json:
        print(f"run directory: {out}")
    summary = run_prediction_benchmark(
        args.data,
        out,
        cfg,
        train=args.train,
        checkpoints=args.checkpoints,
        progress=not args.no_progress,
        command=_command_line(args, out),
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_markdown(summary))
        print(
            f"wrote {Path(out) / 'prediction.json'}, prediction.md, mae_vs_horizon.png, qualitative.png"
        )
    return 0
