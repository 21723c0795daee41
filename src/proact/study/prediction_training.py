"""The prediction benchmark's models: train (or resume) one per horizon on the train split, or
read a checkpoint's provenance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from proact.errors import DataFileError

if TYPE_CHECKING:
    from proact.study.prediction import PredictionConfig

__all__ = ["checkpoint_info", "model_dir", "train_horizon"]


def model_dir(run_dir: Path, K: int) -> Path:
    return run_dir / "models" / f"K{K:02d}"


def train_horizon(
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
            **checkpoint_info(out_dir),
            "source": "trained",
            "epochs": done,
            "train_seconds_this_call": 0.0,
        }
    windows = build_windows(get_train_trials(), reference_paths=reference_paths, cfg=window_cfg)
    if len(windows) == 0:
        raise DataFileError(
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
        **checkpoint_info(out_dir),
        "source": "trained",
        "epochs": result.last_epoch,
        "train_seconds_this_call": time.perf_counter() - t0,
    }


def _finished_training(
    out_dir: Path, fingerprint: str, model: dict[str, Any], train_cfg: dict[str, Any]
) -> int | None:
    """The number of epochs when ``out_dir`` holds a finished run of exactly this training, else
    None."""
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


def checkpoint_info(directory: Path) -> dict[str, Any]:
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
