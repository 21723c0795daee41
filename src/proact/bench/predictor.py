"""`proact bench predictor`: batch-1 latency of `Predictor.predict`.

Times the whole call the 20 Hz loop makes (input checks, copy into the preallocated buffers,
the network, copy out) for a trained checkpoint or, without ``--checkpoint``, the paper-size
model with random weights (latency does not depend on the weight values).
Target (issue 13 §2): p99 <= 3.5 ms for the paper-size model (the 20 Hz budget is 50 ms).

``--compare`` times every inference variant (`COMPARE_VARIANTS`: backend, threads, ONNX
Runtime's thread spinning) in alternating rounds of the same inputs, so that a shared
machine's load falls on all of them alike, and reports for each its CPU time per call and
whether its predictions are bit for bit those of the default (``onnx``, one thread).

Both modes also time the tokens the loop builds before each call (`time_tokens`: the
``tokens`` row, µs in the JSON).
"""

from __future__ import annotations

import argparse
import time
from typing import Any, NamedTuple

import numpy as np

from proact.bench.report import machine_info, print_result
from proact.control.latency import latency_summary
from proact.errors import InputError

TARGET_P99_MS = 3.5


class Variant(NamedTuple):
    backend: str
    threads: int
    spinning: bool = False

    @property
    def name(self) -> str:
        spin = "-spinning" if self.spinning else ""
        return f"{self.backend}/{self.threads}t{spin}"


#: What ``--compare`` times; the first is the default the others are checked against.
COMPARE_VARIANTS = (
    Variant("onnx", 1),
    Variant("onnx", 2),
    Variant("onnx", 2, spinning=True),
    Variant("onnx-int8", 1),
    Variant("onnx-int8", 2),
    Variant("torch", 1),
    Variant("torchscript", 1),
    Variant("deterministic", 1),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--checkpoint",
        default=None,
        help="training run directory (default: paper-size model, random weights)",
    )
    parser.add_argument(
        "--backend",
        default="auto",
        choices=("auto", "torch", "torchscript", "onnx", "onnx-int8", "deterministic", "all"),
        help="inference backend, or 'all' to time the faithful ones one after the other "
        "(default auto)",
    )
    parser.add_argument(
        "--compare",
        action="store_true",
        help="time every variant (backend, threads, spinning) in alternating rounds and check "
        "each one's predictions against the default's",
    )
    parser.add_argument(
        "--iters", type=int, default=1000, help="timed calls per backend (default 1000)"
    )
    parser.add_argument("--warmup", type=int, default=50, help="untimed calls first (default 50)")
    parser.add_argument(
        "--rounds",
        type=int,
        default=10,
        help="with --compare: alternating rounds the calls are split into (default 10)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="inference threads (default 1, the deployment setting)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _build(backend: str, checkpoint: str | None, threads: int, spinning: bool = False) -> Any:
    from proact.learning.model import ModelConfig, TwistTransformer
    from proact.learning.normalization import Normalization
    from proact.learning.predictor import Predictor

    if checkpoint:
        return Predictor.from_checkpoint(
            checkpoint, backend=backend, num_threads=threads, spinning=spinning
        )
    import torch

    torch.manual_seed(0)
    model = TwistTransformer(ModelConfig()).eval()
    return Predictor.from_model(
        model,
        Normalization.identity(),
        backend=backend,
        num_threads=threads,
        source="paper-size model, random weights",
        spinning=spinning,
    )


def _inputs(predictor: Any, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    cfg = predictor.cfg
    states = rng.normal(0.0, 0.5, (8, cfg.history, cfg.state_dim))
    paths = rng.normal(0.0, 1.0, (8, cfg.path_points, cfg.path_dim))
    return states, paths


def time_predictor(predictor: Any, iters: int, warmup: int, seed: int = 0) -> np.ndarray:
    """Seconds per `predict` call on fresh random inputs of the predictor's shapes."""
    states, paths = _inputs(predictor, seed)
    for i in range(warmup):
        predictor.predict(states[i % 8], paths[i % 8])
    times = np.empty(iters)
    for i in range(iters):
        t0 = time.perf_counter()
        predictor.predict(states[i % 8], paths[i % 8])
        times[i] = time.perf_counter() - t0
    return times


def time_tokens(predictor: Any, iters: int, warmup: int, seed: int = 0) -> dict[str, Any]:
    """The 20 Hz loop's token building before `predict` (`make_model_inputs_from_poses`: twists
    from the last T + 1 poses, pose and path tokens) on a planar carrying trajectory (0.8 m/s, a
    wandering heading) whose history shifts by one pose per call, as in the loop: wall-clock
    percentiles and process CPU time per call."""
    from proact.data.preprocess import make_model_inputs_from_poses
    from proact.geometry.lie import planar_pose_matrix

    w = predictor.window_config()
    rng = np.random.default_rng(seed)
    n = warmup + iters + w.history + 1
    yaw = np.cumsum(rng.uniform(-0.05, 0.05, n))
    x, y = np.cumsum(0.04 * np.cos(yaw)), np.cumsum(0.04 * np.sin(yaw))
    poses = planar_pose_matrix(x, y, yaw, 0.95)
    path = np.column_stack([x[::5], y[::5]])
    for i in range(warmup):
        make_model_inputs_from_poses(poses[i : i + w.history + 1], path, w)
    times = np.empty(iters)
    c0 = time.process_time()
    for k in range(iters):
        i = warmup + k
        t0 = time.perf_counter()
        make_model_inputs_from_poses(poses[i : i + w.history + 1], path, w)
        times[k] = time.perf_counter() - t0
    cpu = time.process_time() - c0
    summary = latency_summary(times)
    return {
        "iters": summary["n"],
        "p50_us": summary["p50_us"],
        "p99_us": summary["p99_us"],
        "cpu_us_per_call": 1e6 * cpu / iters,
    }


def _row(times_s: np.ndarray) -> dict[str, Any]:
    summary = latency_summary(times_s)
    return {
        "iters": summary["n"],
        "p50_ms": summary["p50_us"] / 1e3,
        "p99_ms": summary["p99_us"] / 1e3,
        "max_ms": summary["max_us"] / 1e3,
        "mean_ms": summary["mean_us"] / 1e3,
        "target_met": summary["p99_us"] / 1e3 <= TARGET_P99_MS,
    }


def compare(
    checkpoint: str | None,
    iters: int,
    warmup: int,
    rounds: int,
    variants: tuple[Variant, ...] = COMPARE_VARIANTS,
) -> tuple[dict[str, dict[str, Any]], Any]:
    """Every variant timed in `rounds` alternating rounds of ``iters / rounds`` calls.

    Per variant: the latency percentiles, the process CPU time per call (all threads, spinning
    included) and the largest difference of its predictions from the first variant's on the
    timing inputs (``identical``: bit for bit)."""
    # the torch backends set torch's (process-wide) thread count when built: the last one wins
    torch_threads = {v.threads for v in variants if not v.backend.startswith("onnx")}
    if len(torch_threads) > 1:
        raise ValueError(f"torch variants need one thread count, got {sorted(torch_threads)}")
    built = [(v, _build(v.backend, checkpoint, v.threads, v.spinning)) for v in variants]
    states, paths = _inputs(built[0][1])
    reference = [built[0][1].predict(s, p) for s, p in zip(states, paths, strict=True)]
    per_round = max(1, iters // rounds)
    walls: dict[str, list[float]] = {v.name: [] for v, _ in built}
    cpu: dict[str, float] = dict.fromkeys(walls, 0.0)
    for _, predictor in built:
        for i in range(warmup):
            predictor.predict(states[i % 8], paths[i % 8])
    for _ in range(rounds):
        for v, predictor in built:
            c0 = time.process_time()
            walls[v.name].extend(time_predictor(predictor, per_round, warmup=2))
            cpu[v.name] += time.process_time() - c0
    results = {}
    for v, predictor in built:
        diff = max(
            float(np.max(np.abs(predictor.predict(s, p) - r)))
            for s, p, r in zip(states, paths, reference, strict=True)
        )
        n = len(walls[v.name])
        results[v.name] = {
            **_row(np.asarray(walls[v.name])),
            "cpu_ms_per_call": 1e3 * cpu[v.name] / (n + 2 * rounds),
            "max_abs_diff_vs_default": diff,
            "identical": diff == 0.0,
        }
    return results, built[0][1]


def _print_table(result: dict[str, Any], names: list[str]) -> None:
    """--compare as text: one line per variant."""
    print(f"{result['benchmark']}: {result['model']}, sizes {result['sizes']}")
    print(
        f"{'variant':<20} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'mean ms':>7} "
        f"{'CPU ms':>7}  max |diff| vs default"
    )
    for name in names:
        r = result[name]
        same = "identical" if r["identical"] else f"{r['max_abs_diff_vs_default']:.2g}"
        print(
            f"{name:<20} {r['p50_ms']:7.2f} {r['p99_ms']:7.2f} {r['max_ms']:7.2f} "
            f"{r['mean_ms']:7.2f} {r['cpu_ms_per_call']:7.2f}  {same}"
        )
    tok = result["tokens"]
    print(
        f"{'tokens':<20} {tok['p50_us'] / 1e3:7.2f} {tok['p99_us'] / 1e3:7.2f} {'':>7} {'':>7} "
        f"{tok['cpu_us_per_call'] / 1e3:7.2f}  inputs of one update (make_model_inputs_from_poses)"
    )
    print(f"target p99 <= {result['target_p99_ms']} ms; machine {result['machine']}")


def run(args: argparse.Namespace) -> int:
    from proact.learning.predictor import BACKENDS, resolve_backend

    if args.iters < 10 or args.warmup < 0 or args.threads < 1 or args.rounds < 1:
        raise InputError(
            f"--iters >= 10, --warmup >= 0, --threads >= 1, --rounds >= 1 needed, got "
            f"{args.iters}, {args.warmup}, {args.threads}, {args.rounds}"
        )
    if args.compare:
        results, predictor = compare(args.checkpoint, args.iters, args.warmup, args.rounds)
        threads: Any = "per variant"
    else:
        backends = BACKENDS if args.backend == "all" else (resolve_backend(args.backend),)
        results = {}
        predictor = None
        for backend in backends:
            predictor = _build(backend, args.checkpoint, args.threads)
            results[backend] = _row(time_predictor(predictor, args.iters, args.warmup))
        threads = args.threads
    assert predictor is not None
    result = {
        "benchmark": "predictor batch-1 latency",
        "model": predictor.source,
        "sizes": {
            k: predictor.cfg.to_dict()[k]
            for k in ("history", "horizon", "path_points", "d_model", "n_layers")
        },
        "threads": threads,
        **results,
        "tokens": time_tokens(predictor, args.iters, args.warmup),
        "target_p99_ms": TARGET_P99_MS,
        "machine": machine_info(),
    }
    if args.compare and not args.json:
        _print_table(result, list(results))
    else:
        print_result(result, args.json)
    return 0
