"""`proact bench train`: training throughput (windows per second) of the twist transformer.

Runs full optimiser steps (forward, Smooth L1 loss, backward, gradient clipping, AdamW) of the
paper-size model on synthetic windows of the paper's shapes -- the arithmetic does not depend on
the values -- and reports samples/s after a few untimed warm-up steps. CPU here; ``--device
cuda`` where a GPU is available.

The settings are `proact train`'s (`TrainConfig`'s execution fields): the training fast path of
the encoder layers, fused AdamW and the glibc allocator tuning by default, ``--compile`` and
``--precision bf16`` on request. ``--compare`` measures the configuration before issue 11
(eager ``nn.TransformerEncoderLayer`` forward, for-loop AdamW, default allocator) against
the chosen one on the same data, each in its own process (thread count and allocator are
process-wide) and in alternating rounds, so that a shared machine's load drift hits both alike.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from proact.bench.report import machine_info, print_result
from proact.errors import InputError


@dataclass(frozen=True)
class SyntheticWindows:
    """Arrays shaped like `proact.data.preprocess.WindowSet`.

    state (N,T,13), path (N,P,2), future (N,K,6)."""

    state: np.ndarray
    path: np.ndarray
    future: np.ndarray


def synthetic_windows(
    n: int, history: int, horizon: int, path_points: int, seed: int = 0
) -> SyntheticWindows:
    """Random windows at plausible SI scales (positions ~1 m, speeds ~0.5 m/s), float32."""
    rng = np.random.default_rng(seed)
    state = rng.normal(0.0, 0.5, (n, history, 13)).astype(np.float32)
    path = rng.normal(0.0, 1.0, (n, path_points, 2)).astype(np.float32)
    future = rng.normal(0.0, 0.3, (n, horizon, 6)).astype(np.float32)
    return SyntheticWindows(state, path, future)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--batch-size", type=int, default=256, help="windows per optimiser step (default 256)"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=20,
        help="timed optimiser steps (per round with --compare; default 20)",
    )
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps first (default 3)")
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:N] (default cpu)")
    parser.add_argument(
        "--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)"
    )
    parser.add_argument(
        "--compile", action="store_true", help="torch.compile the step (compile time reported)"
    )
    parser.add_argument(
        "--precision", choices=("fp32", "bf16"), default="fp32", help="default fp32"
    )
    parser.add_argument(
        "--baseline",
        action="store_true",
        help="measure the configuration before issue 11 instead (the modules' own "
        "forward, for-loop AdamW, default allocator)",
    )
    parser.add_argument(
        "--compare",
        action="store_true",
        help="baseline and chosen configuration in alternating rounds, one process each",
    )
    parser.add_argument("--rounds", type=int, default=3, help="rounds with --compare (default 3)")
    parser.add_argument("--history", type=int, default=60, help="T (default 60)")
    parser.add_argument("--horizon", type=int, default=20, help="K (default 20)")
    parser.add_argument("--path-points", type=int, default=30, help="P (default 30)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _settings(args: argparse.Namespace, baseline: bool) -> dict[str, Any]:
    """TrainConfig execution fields of the baseline (before issue 11) or the chosen
    configuration."""
    if baseline:
        return {
            "name": "baseline",
            "threads": args.threads,
            "compile": False,
            "fused_optimizer": False,
            "tune_allocator": False,
            "precision": "fp32",
            "fast_train_layers": False,
        }
    return {
        "name": "chosen",
        "threads": args.threads,
        "compile": args.compile,
        "fused_optimizer": True,
        "tune_allocator": True,
        "precision": args.precision,
        "fast_train_layers": True,
    }


class _Runner:
    """One configuration's model, optimiser and step on fixed synthetic windows."""

    def __init__(
        self,
        settings: dict[str, Any],
        batch_size: int,
        device_name: str,
        history: int,
        horizon: int,
        path_points: int,
    ) -> None:
        import torch
        from torch import nn

        from proact.learning.model import ModelConfig, TwistTransformer, count_parameters
        from proact.learning.train import (
            TrainConfig,
            configure_cpu_runtime,
            make_optimizer,
            make_step_fn,
            resolve_device,
        )

        self.device = resolve_device(device_name)
        cfg = TrainConfig(
            batch_size=batch_size,
            device=device_name,
            num_threads=settings["threads"],
            compile=settings["compile"],
            fused_optimizer=settings["fused_optimizer"],
            tune_allocator=settings["tune_allocator"],
            precision=settings["precision"],
        )
        self.runtime = configure_cpu_runtime(cfg)
        model_cfg = ModelConfig(history=history, horizon=horizon, path_points=path_points)
        torch.manual_seed(0)
        model = TwistTransformer(model_cfg).to(self.device).train()
        model.fast_train = settings["fast_train_layers"]
        self.parameters = count_parameters(model)
        self.step = make_step_fn(
            model, make_optimizer(model, cfg), nn.SmoothL1Loss(beta=cfg.huber_beta), cfg
        )
        w = synthetic_windows(batch_size, history, horizon, path_points)
        self.batch = tuple(torch.from_numpy(a).to(self.device) for a in (w.state, w.path, w.future))
        self.batch_size = batch_size

    def sync(self) -> None:
        import torch

        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    def warmup(self, n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(max(n, 1)):  # compile (if any) happens in the first step
            self.step(*self.batch)
        self.sync()
        return time.perf_counter() - t0

    def timed(self, n: int) -> tuple[list[float], float]:
        """Wall seconds of each of `n` steps, and the process CPU seconds of all of them."""
        out = []
        c0 = time.process_time()
        for _ in range(n):
            t0 = time.perf_counter()
            self.step(*self.batch)
            self.sync()
            out.append(time.perf_counter() - t0)
        return out, time.process_time() - c0


def _worker(conn: Any, settings: dict[str, Any], runner_args: tuple[Any, ...], warmup: int) -> None:
    """--compare child: build, warm up, then time `n` steps per request until told to stop
    (None)."""
    runner = _Runner(settings, *runner_args)
    conn.send(
        {
            "warmup_s": runner.warmup(warmup),
            "runtime": runner.runtime,
            "parameters": runner.parameters,
        }
    )
    while (n := conn.recv()) is not None:
        conn.send(runner.timed(n))
    conn.close()


def _summary(step_s: list[float], cpu_s: float, batch_size: int) -> dict[str, Any]:
    """samples/s (wall), step times, and CPU ms per sample: on a shared machine the CPU time of a
    1-thread run is the steadier measure of the work a configuration does."""
    return {
        "samples_per_s": round(batch_size * len(step_s) / float(np.sum(step_s)), 1),
        "step_ms": {
            "median": round(1e3 * float(np.median(step_s)), 1),
            "max": round(1e3 * float(np.max(step_s)), 1),
        },
        "cpu_ms_per_sample": round(1e3 * cpu_s / (batch_size * len(step_s)), 2),
    }


def run(args: argparse.Namespace) -> int:
    import torch

    if args.steps < 1 or args.warmup < 0 or args.batch_size < 1 or args.rounds < 1:
        raise InputError(
            f"--steps >= 1, --warmup >= 0, --batch-size >= 1, --rounds >= 1 needed, got "
            f"{args.steps}, {args.warmup}, {args.batch_size}, {args.rounds}"
        )
    runner_args = (args.batch_size, args.device, args.history, args.horizon, args.path_points)
    load_before = os.getloadavg()
    if args.compare:
        result = _compare(args, runner_args)
    else:
        settings = _settings(args, args.baseline)
        runner = _Runner(settings, *runner_args)
        warmup_s = runner.warmup(args.warmup)
        step_s, cpu_s = runner.timed(args.steps)
        result = {
            "benchmark": "training throughput (paper-size model)",
            "device": str(runner.device)
            if runner.device.type == "cpu"
            else torch.cuda.get_device_name(runner.device),
            "torch_threads": torch.get_num_threads(),
            "parameters": runner.parameters,
            "batch_size": args.batch_size,
            "steps": args.steps,
            "settings": {**settings, **runner.runtime},
            "warmup_s": round(warmup_s, 1),
            **_summary(step_s, cpu_s, args.batch_size),
        }
    result["load_average_1min"] = {
        "before": round(load_before[0], 2),
        "after": round(os.getloadavg()[0], 2),
    }
    result["machine"] = machine_info()
    print_result(result, args.json)
    return 0


def _compare(args: argparse.Namespace, runner_args: tuple[Any, ...]) -> dict[str, Any]:
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # fresh processes: threads and allocator settings are per process
    configs = [_settings(args, True), _settings(args, False)]
    workers, info = [], []
    try:
        for settings in configs:
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker, args=(child, settings, runner_args, args.warmup), daemon=True
            )
            proc.start()
            info.append(parent.recv())  # one at a time: warm-up (and compile) not contending
            workers.append((parent, proc))
        steps: list[list[float]] = [[], []]
        cpu = [0.0, 0.0]
        per_round: list[list[float]] = [[], []]
        for r in range(args.rounds):
            order = (0, 1) if r % 2 == 0 else (1, 0)  # ABBA: neither always goes first
            for i in order:
                workers[i][0].send(args.steps)
                got, cpu_s = workers[i][0].recv()
                steps[i] += got
                cpu[i] += cpu_s
                per_round[i].append(round(args.batch_size * len(got) / sum(got), 1))
    finally:
        for conn, proc in workers:
            try:
                conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            proc.join(timeout=30)
            if proc.is_alive():
                proc.terminate()
    out: dict[str, Any] = {
        "benchmark": "training throughput (paper-size model), baseline vs chosen",
        "parameters": info[0]["parameters"],
        "batch_size": args.batch_size,
        "steps_per_round": args.steps,
        "rounds": args.rounds,
    }
    for i, settings in enumerate(configs):
        out[settings["name"]] = {
            "settings": {**settings, **info[i]["runtime"]},
            "warmup_s": round(info[i]["warmup_s"], 1),
            **_summary(steps[i], cpu[i], args.batch_size),
            "per_round_samples_per_s": per_round[i],
            "median_round_samples_per_s": statistics.median(per_round[i]),
        }
    out["speedup"] = round(out["chosen"]["samples_per_s"] / out["baseline"]["samples_per_s"], 2)
    return out
