"""`proact eval prediction`: the prediction benchmark's command line
(`proact.study.prediction.run_prediction_benchmark`).
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from proact.study.prediction import (
    CPU_EPOCHS,
    DEFAULT_HORIZONS,
    PAPER_EPOCHS,
    PredictionConfig,
    run_prediction_benchmark,
)
from proact.study.prediction_report import format_markdown

__all__ = ["add_arguments", "run"]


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
        help=(
            "load models from this directory pattern with {K}, e.g. runs/model_k{K}; without {K} "
            "one model for every horizon (a model that predicts more steps is scored on its "
            "first K, and the report marks it)"
        ),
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
            f"wrote {Path(out) / 'prediction.json'}, prediction.md, mae_vs_horizon.png, "
            "qualitative.png"
        )
    return 0
