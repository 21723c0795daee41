"""`proact bench predictor`: batch-1 latency of `Predictor.predict` on one CPU thread.

Times the whole call the 20 Hz loop makes (input checks, copy into the preallocated buffers,
the network, copy out) for a trained checkpoint or, without ``--checkpoint``, the paper-size
model with random weights (latency does not depend on the weight values).
Target: p99 <= 5 ms for the paper-size model (the 20 Hz budget is 50 ms).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from proact.bench.report import latency_summary, machine_info, print_result
from proact.errors import InputError

TARGET_P99_MS = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--checkpoint",
        default=None,
        help="training run directory (default: paper-size model, random weights)",
    )
    parser.add_argument(
        "--backend",
        default="auto",
        choices=("auto", "torch", "torchscript", "onnx", "all"),
        help="inference backend, or 'all' to compare them (default auto)",
    )
    parser.add_argument(
        "--iters", type=int, default=1000, help="timed calls per backend (default 1000)"
    )
    parser.add_argument("--warmup", type=int, default=50, help="untimed calls first (default 50)")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="inference threads (default 1, the deployment setting)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _build(backend: str, checkpoint: str | None, threads: int):
    from proact.learning.model import ModelConfig, TwistTransformer
    from proact.learning.normalization import Normalization
    from proact.learning.predictor import Predictor

    if checkpoint:
        return Predictor.from_checkpoint(checkpoint, backend=backend, num_threads=threads)
    import torch

    torch.manual_seed(0)
    model = TwistTransformer(ModelConfig()).eval()
    return Predictor.from_model(
        model,
        Normalization.identity(),
        backend=backend,
        num_threads=threads,
        source="paper-size model, random weights",
    )


def time_predictor(predictor, iters: int, warmup: int, seed: int = 0) -> np.ndarray:
    """Seconds per `predict` call on fresh random inputs of the predictor's shapes."""
    rng = np.random.default_rng(seed)
    cfg = predictor.cfg
    states = rng.normal(0.0, 0.5, (8, cfg.history, cfg.state_dim))
    paths = rng.normal(0.0, 1.0, (8, cfg.path_points, cfg.path_dim))
    for i in range(warmup):
        predictor.predict(states[i % 8], paths[i % 8])
    times = np.empty(iters)
    for i in range(iters):
        t0 = time.perf_counter()
        predictor.predict(states[i % 8], paths[i % 8])
        times[i] = time.perf_counter() - t0
    return times


def run(args: argparse.Namespace) -> int:
    from proact.learning.predictor import BACKENDS, resolve_backend

    if args.iters < 10 or args.warmup < 0 or args.threads < 1:
        raise InputError(
            f"--iters >= 10, --warmup >= 0, --threads >= 1 needed, got {args.iters}, "
            f"{args.warmup}, {args.threads}"
        )
    backends = BACKENDS if args.backend == "all" else (resolve_backend(args.backend),)
    results = {}
    predictor = None
    for backend in backends:
        predictor = _build(backend, args.checkpoint, args.threads)
        summary = latency_summary(time_predictor(predictor, args.iters, args.warmup))
        results[backend] = {
            "iters": summary["n"],
            "p50_ms": summary["p50_us"] / 1e3,
            "p99_ms": summary["p99_us"] / 1e3,
            "max_ms": summary["max_us"] / 1e3,
            "mean_ms": summary["mean_us"] / 1e3,
            "target_met": summary["p99_us"] / 1e3 <= TARGET_P99_MS,
        }
    assert predictor is not None
    result = {
        "benchmark": "predictor batch-1 latency",
        "model": predictor.source,
        "sizes": {
            k: predictor.cfg.to_dict()[k]
            for k in ("history", "horizon", "path_points", "d_model", "n_layers")
        },
        "threads": args.threads,
        **results,
        "target_p99_ms": TARGET_P99_MS,
        "machine": machine_info(),
    }
    print_result(result, args.json)
    return 0
