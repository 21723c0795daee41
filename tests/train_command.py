"""A small dataset and the `proact train` command line, for the tests that run the command
(test_training, test_time_budget)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def write_dataset(root: Path, n_pairs: int = 4, n: int = 90, rate: float = 20.0) -> None:
    """One trial per pair: straight along x, then a left quarter turn of radius 1.5 m, 20 Hz."""
    from scipy.spatial.transform import Rotation

    from proact.data.trial import Trial, write_dataset_index, write_trial
    from proact.geometry.lie import quat_make_continuous

    trials = []
    for i in range(n_pairs):
        speed = 0.6 + 0.1 * i
        s = speed * np.arange(n) / rate
        straight, r = 1.5, 1.5
        phi = np.clip((s - straight) / r, 0.0, np.pi / 2)
        x = np.where(s < straight, s, straight + r * np.sin(phi))
        y = np.where(s < straight, 0.0, r * (1.0 - np.cos(phi)))
        q = quat_make_continuous(Rotation.from_euler("z", phi[:, None]).as_quat())
        pose = np.column_stack([x, y, np.full(n, 0.8), q])
        meta = {
            "pair": f"pair{i:02d}",
            "persons": [f"a{i}", f"b{i}"],
            "layout": "lab",
            "behaviour": "normal",
            "object": "stretcher",
            "seed": i,
            "rate_hz": rate,
            "split": "train",
            "source": "test",
        }
        trial = Trial(f"p{i:02d}_t01", np.arange(n) / rate, pose, meta)
        write_trial(root / "trials" / f"{trial.trial_id}.parquet", trial)
        trials.append(trial)
    write_dataset_index(root, trials, {"preset": "test", "seed": 0, "created_by": "test_training"})


def train_parser() -> argparse.ArgumentParser:
    """The parser with `proact train` (and `proact export`) as its subcommands."""
    from proact.learning import cli

    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="command"))
    return parser


def train_argv(data: Path, run: Path, *options: str) -> list[str]:
    """``proact train`` on `data` into `run` with T = 8, K = 4, P = 10, `options`, no progress bar,
    no TensorBoard and the JSON summary (``--json`` last)."""
    return [
        "train",
        "--data",
        str(data),
        "--out",
        str(run),
        "--history",
        "8",
        "--horizon",
        "4",
        "--path-points",
        "10",
        *options,
        "--no-progress",
        "--no-tensorboard",
        "--json",
    ]
