r"""Fit training into a wall-clock budget: measure throughput, then choose stride and epochs.

`proact train --time-budget 60m` uses it. The rule (`plan_budget`):

1. Measure this machine: a few full optimiser steps of the actual model and settings on the
   actual windows give training samples/s; one validation batch gives inference samples/s. The
   first steps (and a ``torch.compile``) are timed separately as start-up cost. Without a
   thread count given, 1 thread and all cores are measured and the faster is used
   (`choose_threads`).
2. An epoch at stride ``s`` takes ``n_train(s) / r_train + n_val(s) / r_val + overhead`` seconds,
   where ``n(s)`` counts the windows whose start is a multiple of ``s`` steps (the windows
   ``build_windows`` would cut at that stride).
3. Keep the paper's every-window stride (``s = 1``) if at least ``min_epochs`` epochs fit in the
   time left; otherwise raise the stride one step at a time until they do (at most
   ``max_stride``). Epochs = as many as fit at that stride, at most ``max_epochs`` (the paper's
   50). The cosine learning-rate schedule spans the chosen epochs.
4. If ``min_epochs`` do not fit even at ``max_stride``, plan ``min_epochs`` there anyway and say
   so (``fits = False``): the deadline then stops the run after the last epoch that fits.
   ``proact train`` refuses a budget in which not even one epoch fits (naming the time needed).

Stride before epochs: windows one step (50 ms) apart overlap in 59 of 60 history steps, so a
larger stride loses little information, while too few epochs leave the cosine schedule short
of convergence.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from proact.errors import InputError

_UNITS = {"s": 1.0, "m": 60.0, "h": 3600.0}
DEFAULT_MIN_EPOCHS = 10
DEFAULT_MAX_STRIDE = 20  # K: at this stride consecutive windows' predicted futures still touch
EPOCH_OVERHEAD_S = 2.0  # checkpoint, metrics, last.pt per epoch (measured < 1 s here)
SAFETY = 0.9  # plan for 90 % of the time left: throughput on a shared machine drifts (seen: +44 %)


def parse_duration(text: str) -> float:
    """'90s', '60m', '1.5h', '3600' (seconds) -> seconds; anything else is a ValueError."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*([smh]?)\s*", str(text))
    if not m:
        raise InputError(
            f"time budget {text!r}: expected a number with unit s, m or h (e.g. 90s, 60m, 1.5h)"
        )
    seconds = float(m.group(1)) * _UNITS[m.group(2) or "s"]
    if not seconds > 0:
        raise InputError(f"time budget {text!r} must be positive")
    return seconds


@dataclass(frozen=True)
class Throughput:
    """Measured speed of one configuration on this machine."""

    train_samples_per_s: float
    val_samples_per_s: float
    startup_s: float  # the untimed first steps (torch.compile's compilation included)
    probe_s: float  # wall time of the whole measurement

    def to_dict(self) -> dict[str, float]:
        return {k: round(v, 3) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class BudgetPlan:
    """What `plan_budget` chose, and why; stored in the run's config.json under ``time_budget``."""

    budget_s: float
    available_s: float  # budget left for the epochs when planned
    stride: int
    epochs: int
    epoch_s: float  # estimated seconds per epoch at `stride`
    n_train_windows: int
    n_val_windows: int
    fits: bool  # False: min_epochs do not fit even at max_stride; the deadline will cut the run
    min_epochs: int
    max_epochs: int
    max_stride: int
    rule: str

    @property
    def estimated_s(self) -> float:
        return self.epochs * self.epoch_s

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["estimated_s"] = round(self.estimated_s, 1)
        for k in ("budget_s", "available_s", "epoch_s"):
            d[k] = round(d[k], 2)
        return d

    def summary(self) -> str:
        head = (
            f"time budget {self.budget_s:.0f} s ({self.available_s:.0f} s left for epochs): stride "
            f"{self.stride}, {self.epochs} epochs of ~{self.epoch_s:.0f} s ({self.n_train_windows} "
            f"train + {self.n_val_windows} validation windows), ~{self.estimated_s:.0f} s"
        )
        if not self.fits:
            head += (
                f"; {self.min_epochs} epochs do not fit even at stride {self.max_stride}: the run "
                f"stops at the budget after ~{self.epochs_that_fit} epoch(s)"
            )
        return head

    @property
    def epochs_that_fit(self) -> int:
        return int(max(self.available_s, 0.0) * SAFETY // self.epoch_s)


def plan_budget(
    budget_s: float,
    available_s: float,
    n_train_at: Callable[[int], int],
    n_val_at: Callable[[int], int],
    throughput: Throughput,
    max_epochs: int = 50,
    min_epochs: int = DEFAULT_MIN_EPOCHS,
    max_stride: int = DEFAULT_MAX_STRIDE,
    overhead_s: float = EPOCH_OVERHEAD_S,
) -> BudgetPlan:
    """Stride and epochs for `available_s` seconds of training (the rule in the module
    docstring)."""
    if not (
        isinstance(min_epochs, int)
        and isinstance(max_epochs, int)
        and 1 <= min_epochs <= max_epochs
    ):
        raise InputError(f"need 1 <= min_epochs <= max_epochs, got {min_epochs}, {max_epochs}")
    if not (isinstance(max_stride, int) and max_stride >= 1):
        raise InputError(f"max_stride must be a positive integer, got {max_stride!r}")
    if not (throughput.train_samples_per_s > 0 and throughput.val_samples_per_s > 0):
        raise ValueError(f"throughput must be positive, got {throughput}")
    usable = max(available_s, 0.0) * SAFETY
    rule = (
        f"smallest stride in 1..{max_stride} at which >= {min_epochs} epochs fit in "
        f"{SAFETY:.0%} of the time left; epochs = as many as fit there, at most {max_epochs}"
    )

    def epoch_s(stride: int) -> float:
        return (
            n_train_at(stride) / throughput.train_samples_per_s
            + n_val_at(stride) / throughput.val_samples_per_s
            + overhead_s
        )

    for stride in range(1, max_stride + 1):
        per_epoch = epoch_s(stride)
        fit = int(usable // per_epoch)
        if fit >= min_epochs:
            return BudgetPlan(
                budget_s,
                available_s,
                stride,
                min(fit, max_epochs),
                per_epoch,
                n_train_at(stride),
                n_val_at(stride),
                True,
                min_epochs,
                max_epochs,
                max_stride,
                rule,
            )
    return BudgetPlan(
        budget_s,
        available_s,
        max_stride,
        min_epochs,
        epoch_s(max_stride),
        n_train_at(max_stride),
        n_val_at(max_stride),
        False,
        min_epochs,
        max_epochs,
        max_stride,
        rule,
    )


def windows_at_stride(t_index: np.ndarray, history: int, stride: int) -> np.ndarray:
    """Mask of the stride-1 windows (current steps `t_index`) that ``build_windows`` keeps at
    `stride`.

    Windows start at t = T, T + s, T + 2s, ... in every trial, so at stride s a stride-1 window
    is kept exactly when ``(t - T) % s == 0``.
    """
    return (np.asarray(t_index) - history) % stride == 0


def choose_threads(
    model_cfg: Any,
    train_cfg: Any,
    state: np.ndarray,
    path: np.ndarray,
    future: np.ndarray,
    candidates: tuple[int, ...] | None = None,
) -> tuple[int, dict[int, Throughput]]:
    """The thread count with the most training samples/s, measured, and every candidate's numbers.

    Candidates default to 1 and all cores. On a machine shared with other jobs one thread can be
    twice as fast as two (measured here at load 3-4: 25.0 vs 13.6 samples/s): an OpenMP team of
    two waits at every barrier for whichever thread the scheduler has preempted.
    """
    import os
    from dataclasses import replace

    if candidates is None:
        candidates = tuple(sorted({1, os.cpu_count() or 1}))
    rates = {
        t: measure_throughput(
            model_cfg, replace(train_cfg, num_threads=t), state, path, future, steps=3, warmup=1
        )
        for t in candidates
    }
    best = max(rates, key=lambda t: rates[t].train_samples_per_s)
    return best, rates


def measure_throughput(
    model_cfg: Any,
    train_cfg: Any,
    state: np.ndarray,
    path: np.ndarray,
    future: np.ndarray,
    steps: int = 4,
    warmup: int = 2,
) -> Throughput:
    """Samples/s of full training steps and of validation forwards, as `train` would run them.

    Uses `train_cfg`'s execution settings (threads, compile, fused AdamW, precision) on the
    first ``batch_size`` windows of the arrays (the values do not change the arithmetic); a
    fresh model, so the caller's RNG-seeded run is untouched apart from the global RNG, which
    `train` reseeds.
    """
    import torch
    from torch import nn

    from proact.learning.model import TwistTransformer
    from proact.learning.train import (
        configure_cpu_runtime,
        make_optimizer,
        make_step_fn,
        resolve_device,
    )

    t_probe = time.perf_counter()
    device = resolve_device(train_cfg.device)
    configure_cpu_runtime(train_cfg)
    n = min(train_cfg.batch_size, state.shape[0])
    reps = math.ceil(train_cfg.batch_size / n)  # a small set: repeat it to a full batch
    s, p, f = (
        torch.from_numpy(
            np.ascontiguousarray(np.concatenate([a[:n]] * reps)[: train_cfg.batch_size])
        ).to(device)
        for a in (state, path, future)
    )
    model = TwistTransformer(model_cfg).to(device)
    optimizer = make_optimizer(model, train_cfg)
    step = make_step_fn(model, optimizer, nn.SmoothL1Loss(beta=train_cfg.huber_beta), train_cfg)

    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    model.train()
    t0 = time.perf_counter()
    for _ in range(max(warmup, 1)):
        step(s, p, f)
    sync()
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(steps):
        step(s, p, f)
    sync()
    train_rate = steps * s.shape[0] / (time.perf_counter() - t0)
    model.eval()
    with torch.inference_mode():
        model(s, p)  # warm the inference path
        t0 = time.perf_counter()
        model(s, p)
        sync()
        val_rate = s.shape[0] / (time.perf_counter() - t0)
    return Throughput(train_rate, val_rate, startup, time.perf_counter() - t_probe)
