"""``proact train`` and ``proact export onnx``.

Register in ``proact.cli.COMMAND_MODULES`` as ``"proact.learning.cli"``; `add_parser` adds both
top-level commands. torch and the data layer are imported inside the command functions so
``proact --help`` stays fast.

``proact train --data DIR --out RUN`` reads the dataset's "train" split, cuts it into windows
with `proact.data.preprocess.build_windows` (reference path per layout from the layout files),
splits them by participant pair 75/25 (paper §IV-A) and trains; rerunning the same command
resumes an interrupted run. Without ``--threads`` a few steps with 1 thread and with all cores
choose the faster (on a shared machine one thread often wins). ``--time-budget 60m`` measures
this machine's throughput and picks stride and epochs to fit (`proact.learning.budget`), records
the plan in RUN/plan.json and the checkpoint's config.json, and stops cleanly at the budget;
rerunning resumes the same plan.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from proact.errors import InputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    _add_train(subparsers)
    _add_export(subparsers)


def _add_train(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train the twist-prediction transformer on a dataset",
        description="Train the paper's object-twist transformer (Smooth L1, AdamW, lr 1e-3, "
        "keep the lowest validation loss). Rerunning the same command resumes an interrupted run.",
    )
    p.add_argument(
        "--data", required=True, help="dataset directory (proact data generate / import)"
    )
    p.add_argument(
        "--out", required=True, help="run directory: checkpoint, metrics.csv, tb/, last.pt"
    )
    # Window defaults (T 60, K 20, P 30) belong to proact.data.preprocess.WindowConfig; None
    # takes them.
    p.add_argument(
        "--history", type=int, default=None, help="T, history steps at 20 Hz (default 60)"
    )
    p.add_argument("--horizon", type=int, default=None, help="K, predicted steps (default 20)")
    p.add_argument(
        "--path-points", type=int, default=None, help="P, local reference-path points (default 30)"
    )
    p.add_argument(
        "--stride",
        type=int,
        default=None,
        help="steps between window starts (default 1; with --time-budget: chosen)",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=50,
        help="epochs (default 50; with --time-budget: the most it may choose)",
    )
    p.add_argument(
        "--time-budget",
        default=None,
        metavar="DURATION",
        help="wall-clock budget, e.g. 90s, 60m, 1.5h: measure throughput, choose stride and "
        "epochs to fit, stop at the budget (rerun to resume)",
    )
    p.add_argument(
        "--min-epochs",
        type=int,
        default=None,
        help="with --time-budget: raise the stride until this many epochs fit (default 10)",
    )
    p.add_argument(
        "--max-stride",
        type=int,
        default=None,
        help="with --time-budget: the largest stride it may choose (default 20)",
    )
    p.add_argument("--batch-size", type=int, default=256, help="windows per step (default 256)")
    p.add_argument("--lr", type=float, default=1e-3, help="initial learning rate (default 1e-3)")
    p.add_argument(
        "--weight-decay", type=float, default=1e-2, help="AdamW weight decay (default 1e-2)"
    )
    p.add_argument(
        "--lr-schedule", choices=("cosine", "constant"), default="cosine", help="default cosine"
    )
    p.add_argument(
        "--train-frac",
        type=float,
        default=0.75,
        help="fraction of pairs for training (default 0.75)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the pair split, init and shuffling (default 0)"
    )
    p.add_argument("--device", default="cpu", help="cpu or cuda[:N] (default cpu)")
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads (default: the faster of 1 and all cores, measured with a few "
        "steps at the start)",
    )
    p.add_argument(
        "--compile",
        action="store_true",
        help="torch.compile the training step (inductor; compiles for a minute or more first)",
    )
    p.add_argument(
        "--precision",
        choices=("fp32", "bf16"),
        default="fp32",
        help="bf16: forward under bf16 autocast (changes the arithmetic; default fp32)",
    )
    p.add_argument(
        "--no-resume", action="store_true", help="start over even if RUN holds an interrupted run"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard logs")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run_train)


def _add_export(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="export a trained model", description="Export a trained model."
    )
    formats = p.add_subparsers(dest="format", metavar="FORMAT", required=True)
    onnx = formats.add_parser(
        "onnx",
        help="ONNX (SI inputs and outputs, normalisation inside)",
        description="Export a checkpoint to ONNX: inputs state (B,T,13), path (B,P,2); "
        "output twist (B,K,6); SI units.",
    )
    onnx.add_argument("--checkpoint", required=True, help="training run directory")
    onnx.add_argument("--out", required=True, help="output .onnx file")
    onnx.add_argument("--opset", type=int, default=None, help="ONNX opset (>= 17, default 17)")
    onnx.add_argument(
        "--check", action="store_true", help="compare ONNX Runtime with PyTorch on random inputs"
    )
    onnx.set_defaults(func=run_export_onnx)


def data_fingerprint(
    dataset_fingerprint: str, window_cfg: dict[str, Any], split: dict[str, Any]
) -> str:
    """Short hash of what defines the training data: dataset, windowing and pair split."""
    blob = json.dumps(
        {"dataset": dataset_fingerprint, "window": window_cfg, "split": split}, sort_keys=True
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


PLAN_FILE = "plan.json"


def run_train(args: argparse.Namespace) -> int:
    import time

    from proact.data.preprocess import WindowConfig, build_windows
    from proact.data.trial import open_dataset
    from proact.learning.model import ModelConfig
    from proact.learning.train import TrainConfig, train

    t_start = time.monotonic()
    budget_s = None
    if args.time_budget is not None:
        from proact.learning.budget import parse_duration

        budget_s = parse_duration(args.time_budget)
        if args.stride is not None:
            raise InputError(
                "--stride and --time-budget exclude each other: the budget chooses the stride"
            )
    elif args.min_epochs is not None or args.max_stride is not None:
        raise InputError("--min-epochs and --max-stride apply to --time-budget only")
    dataset = open_dataset(args.data)
    given = {"history": args.history, "horizon": args.horizon, "path_points": args.path_points}
    window_cfg = WindowConfig(
        **{k: v for k, v in given.items() if v is not None}, stride=args.stride or 1
    )
    train_cfg = TrainConfig(
        epochs=args.epochs,
        lr=args.lr,
        weight_decay=args.weight_decay,
        batch_size=args.batch_size,
        seed=args.seed,
        device=args.device,
        num_threads=args.threads,
        lr_schedule=args.lr_schedule,
        compile=args.compile,
        precision=args.precision,
    )
    windows = build_windows(dataset, cfg=window_cfg, split="train")
    if len(windows) == 0:
        raise InputError(
            f"{args.data}: no training windows (no 'train' trials with at least "
            f"{window_cfg.min_samples} samples at {window_cfg.rate_hz:g} Hz)"
        )
    w_train, w_val = windows.split_by_pair(frac_train=args.train_frac, seed=args.seed)
    model_cfg = ModelConfig(
        history=window_cfg.history, horizon=window_cfg.horizon, path_points=window_cfg.path_points
    )
    measured = None
    if (
        args.threads is None
        and train_cfg.device == "cpu"
        and (os.cpu_count() or 1) > 1
        and not _finished(args, budget_s is not None)
    ):
        from proact.learning.budget import choose_threads

        threads, rates = choose_threads(
            model_cfg, train_cfg, w_train.state, w_train.path, w_train.future
        )
        if not args.json:
            print(
                "threads: "
                + ", ".join(f"{t}: {r.train_samples_per_s:.1f} samples/s" for t, r in rates.items())
                + f" -> {threads} (measured; --threads N fixes it)"
            )
        train_cfg = replace(train_cfg, num_threads=threads)
        measured = rates[threads]
    plan = None
    if budget_s is not None:
        plan = _budget_plan(args, budget_s, t_start, model_cfg, train_cfg, w_train, w_val, measured)
        window_cfg = replace(window_cfg, stride=plan["stride"])
        train_cfg = replace(train_cfg, epochs=plan["epochs"])
        if plan["stride"] > 1:
            from proact.learning.budget import windows_at_stride

            w_train = w_train.subset(
                windows_at_stride(w_train.t_index, window_cfg.history, plan["stride"])
            )
            w_val = w_val.subset(
                windows_at_stride(w_val.t_index, window_cfg.history, plan["stride"])
            )
            w_train, w_val = (replace(w, cfg=window_cfg) for w in (w_train, w_val))
    split = {"split": "train", "by": "pair", "frac_train": args.train_frac, "seed": args.seed}
    fingerprint = data_fingerprint(dataset.fingerprint(), window_cfg.to_dict(), split)
    data_info = {
        "dataset": str(args.data),
        "dataset_fingerprint": dataset.fingerprint(),
        **split,
        "train_pairs": w_train.pairs(),
        "val_pairs": w_val.pairs(),
    }
    extra: dict[str, Any] = {"data": data_info}
    if plan is not None:
        extra["time_budget"] = plan
    if not args.json:
        print(
            f"windows: {len(w_train)} train ({len(w_train.pairs())} pairs), "
            f"{len(w_val)} validation ({len(w_val.pairs())} pairs); data fingerprint {fingerprint}"
        )
    result = train(
        w_train,
        w_val,
        model_cfg,
        train_cfg,
        args.out,
        fingerprint,
        resume=not args.no_resume,
        progress=not args.no_progress,
        window_cfg=window_cfg.to_dict(),
        tensorboard=not args.no_tensorboard,
        extra_config=extra,
        deadline=None if budget_s is None else t_start + budget_s,
    )
    best = next((r for r in result.metrics if r["epoch"] == result.best_epoch), {})
    summary = {
        "out": str(result.out_dir),
        "epochs": result.last_epoch,
        "resumed_from": result.resumed_from,
        "best_epoch": result.best_epoch,
        "best_val_loss": result.best_val_loss,
        "val_mae_linear": best.get("val_mae_linear"),
        "val_mae_angular": best.get("val_mae_angular"),
        "n_train_windows": len(w_train),
        "n_val_windows": len(w_val),
        "data_fingerprint": fingerprint,
        "stopped_at_budget": result.stopped_at_deadline,
        "wall_s": round(time.monotonic() - t_start, 1),
        "time_budget": plan,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        stop = (
            f" (stopped at the time budget after epoch {result.last_epoch} of {train_cfg.epochs}; "
            "rerun to continue)"
            if result.stopped_at_deadline
            else ""
        )
        print(
            f"best epoch {summary['best_epoch']}: val loss {summary['best_val_loss']:.5f}, MAE "
            f"{summary['val_mae_linear']:.4f} m/s, {summary['val_mae_angular']:.4f} rad/s -> "
            f"{result.out_dir}{stop}; {summary['wall_s']:.0f} s"
        )
    return 0


def _finished(args: argparse.Namespace, budgeted: bool) -> bool:
    """Whether RUN already holds the finished run this call would resume (nothing to measure)."""
    from proact.learning.train import LAST_FILE

    out = Path(args.out)
    if args.no_resume or not (out / LAST_FILE).is_file():
        return False
    epochs = args.epochs
    if budgeted:
        if not (out / PLAN_FILE).is_file():
            return False
        epochs = int(json.loads((out / PLAN_FILE).read_text())["epochs"])
    import torch

    try:
        state = torch.load(out / LAST_FILE, map_location="cpu", weights_only=True)
    except Exception:  # unreadable: let train() report it
        return False
    return isinstance(state, dict) and int(state.get("epoch", 0)) >= epochs


def _budget_plan(
    args: argparse.Namespace,
    budget_s: float,
    t_start: float,
    model_cfg: Any,
    train_cfg: Any,
    w_train: Any,
    w_val: Any,
    throughput: Any = None,
) -> dict[str, Any]:
    """The stride/epochs plan of a --time-budget run: RUN/plan.json when resuming, else from
    `throughput` (already measured with `train_cfg`'s settings) or a measurement."""
    import time

    from proact.io_atomic import write_text
    from proact.learning.budget import (
        DEFAULT_MAX_STRIDE,
        DEFAULT_MIN_EPOCHS,
        SAFETY,
        measure_throughput,
        plan_budget,
        windows_at_stride,
    )
    from proact.learning.train import LAST_FILE

    out = Path(args.out)
    plan_path = out / PLAN_FILE
    if not args.no_resume and (out / LAST_FILE).is_file() and plan_path.is_file():
        plan = json.loads(plan_path.read_text())
        if not args.json:
            print(
                f"resuming the plan of {plan_path}: stride {plan['stride']}, "
                f"{plan['epochs']} epochs (this call stops {budget_s:.0f} s after it started)"
            )
        return plan
    if throughput is None:
        throughput = measure_throughput(
            model_cfg, train_cfg, w_train.state, w_train.path, w_train.future
        )
    # train() starts up again (model, compile from inductor's cache): reserve the probe's start-up.
    available = budget_s - (time.monotonic() - t_start) - throughput.startup_s
    T = model_cfg.history
    chosen = plan_budget(
        budget_s,
        available,
        n_train_at=lambda s: int(windows_at_stride(w_train.t_index, T, s).sum()),
        n_val_at=lambda s: int(windows_at_stride(w_val.t_index, T, s).sum()),
        throughput=throughput,
        max_epochs=args.epochs,
        min_epochs=min(args.min_epochs or DEFAULT_MIN_EPOCHS, args.epochs),
        max_stride=args.max_stride or DEFAULT_MAX_STRIDE,
    )
    if chosen.epochs_that_fit < 1:
        raise InputError(
            f"--time-budget {args.time_budget}: one epoch at stride {chosen.stride} takes "
            f"~{chosen.epoch_s:.0f} s "
            f"({throughput.train_samples_per_s:.1f} training samples/s measured) but only "
            f"{max(available, 0):.0f} s are left after loading and measuring; give at least "
            f"~{budget_s - available + chosen.epoch_s / SAFETY:.0f} s, or a larger --max-stride"
        )
    plan = {
        **chosen.to_dict(),
        "throughput": throughput.to_dict(),
        "settings": {
            "threads": train_cfg.num_threads,
            "compile": train_cfg.compile,
            "fused_optimizer": train_cfg.fused_optimizer,
            "precision": train_cfg.precision,
            "batch_size": train_cfg.batch_size,
        },
    }
    out.mkdir(parents=True, exist_ok=True)
    write_text(plan_path, json.dumps(plan, indent=2) + "\n")
    if not args.json:
        print(
            f"measured {throughput.train_samples_per_s:.1f} training samples/s, "
            f"{throughput.val_samples_per_s:.1f} validation samples/s "
            f"(start-up {throughput.startup_s:.1f} s)"
        )
        print(chosen.summary())
    return plan


def run_export_onnx(args: argparse.Namespace) -> int:
    from proact.learning.export import ONNX_OPSET, export_onnx

    path = export_onnx(args.checkpoint, args.out, opset=args.opset or ONNX_OPSET)
    print(f"wrote {path}")
    if args.check:
        err = check_onnx_against_torch(args.checkpoint, path)
        print(f"ONNX Runtime vs PyTorch: max |difference| {err:.2e} (m/s, rad/s)")
    return 0


def check_onnx_against_torch(
    checkpoint: str | Path, onnx_path: str | Path, n: int = 8, seed: int = 0
) -> float:
    """Max abs difference of an exported file and the checkpoint's torch model on random inputs."""
    import numpy as np

    from proact.learning.predictor import Predictor

    ref = Predictor.from_checkpoint(checkpoint, backend="torch")
    ort = Predictor.from_onnx(onnx_path)
    rng = np.random.default_rng(seed)
    cfg = ref.cfg
    state = rng.normal(0.0, 0.5, (n, cfg.history, cfg.state_dim))
    path = rng.normal(0.0, 1.0, (n, cfg.path_points, cfg.path_dim))
    return float(np.abs(ref.predict_batch(state, path) - ort.predict_batch(state, path)).max())
