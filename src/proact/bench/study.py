"""`proact bench study`: throughput of the closed-loop study and the real-time factor of PROACT.

Two measurements:

1. **Trials per minute**: a small study batch (default 1 user x the 6 conditions, trials up to
   ``--max-time`` s) with the local executor on ``--workers`` processes (default 2), from the
   executor's start to the last trial (worker start-up and model loading included), no report.
2. **Real-time factor of one PROACT trial** with the paper-size model (T = 60, K = 20, d = 256,
   4 layers): the default checkpoint, ``--checkpoint DIR``, or a random-init paper-size model where
   neither exists (its motion is meaningless, only its timing counts; collisions are then logged
   without ending the trial). In this process, single-threaded: simulated s / wall s and
   simulated s / CPU s (per core), and where the time of a 2 ms tick goes: controller (source
   excluded), source (the model at 20 Hz, per tick and per update), simulator.

Targets (issue 13, "one clean, fast core"): >= 6x real time per core for one PROACT trial and
>= 25 trials per minute for the 6-condition batch on 2 workers. On a machine shared with other jobs
the wall clock includes waiting for a CPU; the CPU-time factor is the per-core figure.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from proact.bench.report import machine_info, print_result
from proact.errors import InputError

TARGET_REALTIME_FACTOR = 6.0
TARGET_TRIALS_PER_MINUTE = 25.0  # the 6-condition batch on 2 workers


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workers", type=int, default=2, help="worker processes for the batch (default 2)"
    )
    parser.add_argument(
        "--max-time",
        type=float,
        default=20.0,
        dest="max_time_s",
        help="timeout of each batch trial in s (default 20)",
    )
    parser.add_argument(
        "--rtf-seconds",
        type=float,
        default=20.0,
        help="simulated length (timeout) of the PROACT real-time-factor trial (default 20)",
    )
    parser.add_argument(
        "--configuration",
        default="robot_behind",
        choices=("robot_ahead", "robot_behind"),
        help="starting configuration of the real-time-factor trial (default robot_behind)",
    )
    parser.add_argument(
        "--checkpoint", default=None, help="paper-size model (default: the shipped default model)"
    )
    parser.add_argument("--skip-batch", action="store_true", help="only the real-time factor")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _paper_size_source(checkpoint: str | None) -> tuple[Any, str]:
    """The PROACT source and where its weights come from."""
    from proact.data.preprocess import WindowConfig
    from proact.learning.model import ModelConfig, TwistTransformer
    from proact.learning.normalization import Normalization
    from proact.learning.predictor import Predictor
    from proact.planning.sources import Learned
    from proact.study.config import default_checkpoint

    path = Path(checkpoint) if checkpoint is not None else default_checkpoint()
    if (path / "config.json").is_file():
        source = Learned.from_checkpoint(path, backend="auto", num_threads=1)
        cfg = source.predictor.cfg
        if (cfg.history, cfg.horizon, cfg.d_model, cfg.n_layers, cfg.n_heads, cfg.d_ff) != (
            60,
            20,
            256,
            4,
            8,
            512,
        ):
            raise InputError(
                f"checkpoint {path}: not the paper-size model (T={cfg.history}, K={cfg.horizon}, "
                f"d={cfg.d_model}, layers={cfg.n_layers}, heads={cfg.n_heads}, ff={cfg.d_ff})"
            )
        return source, str(path)
    if checkpoint is not None:
        raise FileNotFoundError(f"checkpoint {path}: no config.json")
    import torch

    torch.manual_seed(0)
    model = TwistTransformer(ModelConfig()).eval()  # the paper-size defaults
    predictor = Predictor.from_model(
        model,
        Normalization.identity(),
        backend="auto",
        num_threads=1,
        window_cfg=WindowConfig().to_dict(),
        source="random init",
    )
    return Learned(predictor), "random-init paper-size model (no default checkpoint)"


def _rtf_trial(args: argparse.Namespace) -> dict[str, Any]:
    from proact.control.factory import make_controller
    from proact.sim.cohort import study_cohort
    from proact.sim.episode import Episode
    from proact.study.plan import OBJECT, study_users
    from proact.study.trial import drive_episode
    from proact.workspace import builtin_workspace

    t0 = time.perf_counter()
    source, weights = _paper_size_source(args.checkpoint)
    load_s = time.perf_counter() - t0
    workspace = builtin_workspace("evaluation")
    person = study_users(study_cohort(), 1, seed=0)[0]
    random_init = weights.startswith("random-init")
    episode = Episode(
        workspace,
        person,
        args.configuration,
        OBJECT,
        seed=0,
        max_time_s=args.rtf_seconds,
        controller_name="PROACT",
        terminate_on_collision=not random_init,
    )
    controller = make_controller(
        "PROACT", workspace, source=source, robot=episode.robot_model, object_size=episode.obj.size
    )
    tm = drive_episode(episode, controller)
    ticks = max(1, tm["ticks"])
    us = 1e6 / ticks
    return {
        "model": weights,
        "backend": source.predictor.backend,
        "model_load_s": round(load_s, 2),
        "configuration": args.configuration,
        "termination": episode.termination,
        "simulated_s": round(tm["simulated_s"], 3),
        "wall_s": round(tm["wall_s"], 3),
        "realtime_factor": round(tm["real_time_factor"], 2),
        "realtime_factor_cpu": round(tm["real_time_factor_cpu"], 2),
        "per_tick_us": {
            "controller": round((tm["controller_s"] - tm["source_s"]) * us, 1),
            "low_level_tick": round(tm["low_level_s"] * us, 1),
            "source": round(tm["source_s"] * us, 1),
            "simulator": round(tm["simulator_s"] * us, 1),
            "total": round(tm["wall_s"] * us, 1),
        },
        "source_per_update_ms": {
            "mean": round(1e3 * tm["source_s"] / max(1, tm["source_updates"]), 2),
            "p99": round(1e3 * tm["source_p99_s"], 2),
            "max": round(1e3 * tm["source_max_s"], 2),
        },
    }


def _batch(args: argparse.Namespace) -> dict[str, Any]:
    from proact.study.config import StudyConfig, default_checkpoint
    from proact.study.runner import run_study

    checkpoint = args.checkpoint
    with tempfile.TemporaryDirectory(prefix="proact-bench-study-") as tmp:
        if checkpoint is None and not (default_checkpoint() / "config.json").is_file():
            # no shipped model: a random-init paper-size checkpoint, so PROACT costs what it will
            checkpoint = _random_checkpoint(Path(tmp) / "model")
        cfg = StudyConfig(
            users=1,
            trials_per_condition=1,
            max_time_s=args.max_time_s,
            workers=args.workers,
            checkpoint=checkpoint,
            out=str(Path(tmp) / "study"),
        )
        t0 = time.perf_counter()
        result = run_study(cfg, progress=False, report=False)
        wall = time.perf_counter() - t0
    sim = sum(r["simulated_s"] for r in result.ran)
    return {
        "trials": len(result.ran),
        "workers": args.workers,
        "trial_timeout_s": args.max_time_s,
        "wall_s": round(wall, 2),
        "trials_per_minute": round(60.0 * len(result.ran) / wall, 2),
        "simulated_s_per_trial": round(sim / max(1, len(result.ran)), 2),
        "outcomes": {
            o: sum(r["outcome"] == o for r in result.ran)
            for o in sorted({r["outcome"] for r in result.ran})
        },
        "trial_realtime_factors": [round(r["real_time_factor"], 2) for r in result.ran],
        "target_trials_per_minute": TARGET_TRIALS_PER_MINUTE,
    }


def _random_checkpoint(directory: Path) -> str:
    import torch

    from proact.data.preprocess import WindowConfig
    from proact.learning.checkpoint import save_checkpoint
    from proact.learning.model import ModelConfig, TwistTransformer
    from proact.learning.normalization import Normalization

    torch.manual_seed(0)
    save_checkpoint(
        directory,
        TwistTransformer(ModelConfig()).eval(),
        {"normalization": Normalization.identity().to_dict(), "window": WindowConfig().to_dict()},
    )
    return str(directory)


def run(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if not (args.max_time_s > 0 and args.rtf_seconds > 0):
        raise InputError("--max-time and --rtf-seconds must be > 0")
    result: dict[str, Any] = {
        "benchmark": "closed-loop study: trials per minute, real-time factor of PROACT"
    }
    if not args.skip_batch:
        result["batch"] = _batch(args)
    rtf = _rtf_trial(args)
    result["proact_trial"] = rtf
    result["target_realtime_factor_per_core"] = TARGET_REALTIME_FACTOR
    result["target_met"] = rtf["realtime_factor_cpu"] >= TARGET_REALTIME_FACTOR
    result["machine"] = machine_info()
    if args.json:
        print_result(result, True)
    else:
        _print_text(result)
    return 0


def _print_text(result: dict[str, Any], indent: int = 0) -> None:
    pad = "  " * indent
    for key, value in result.items():
        if isinstance(value, dict):
            print(f"{pad}{key}:")
            _print_text(value, indent + 1)
        else:
            print(f"{pad}{key:<26} {value}")
