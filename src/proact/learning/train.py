r"""Training the twist transformer (paper §IV-A, "Training").

Recipe: Smooth L1 (Huber) loss on normalised future twists, AdamW with initial learning rate
1e-3, 50 epochs, keep the checkpoint with the lowest validation loss. The learning rate follows a
cosine decay per optimiser step from ``lr`` to ``lr * min_lr_ratio`` (``lr_schedule="cosine"``;
``"constant"`` keeps 1e-3 throughout), gradients are clipped to a global norm of
``grad_clip_norm``. Both are additions the paper leaves open: it gives only the initial rate.

A run directory ``out_dir`` holds

- ``best.safetensors`` + ``config.json``: the best-validation checkpoint
  (`proact.learning.checkpoint`),
- ``last.pt``: resumable state after the last finished epoch (model, optimiser, RNG, metrics),
  loadable with ``torch.load(weights_only=True)``,
- ``metrics.csv``: one row per epoch (losses, validation MAE in SI units, lr, seconds),
- ``tb/``: TensorBoard scalars.

Every file is replaced atomically at the end of an epoch, so an interrupted run resumes from its
last finished epoch by rerunning the same call; a rerun whose configuration or data fingerprint
differs is refused with a message naming what changed.

Speed (docs/model.md, "Training speed"): the execution settings of `TrainConfig` (threads,
`torch.compile`, fused AdamW, the allocator tuning of `configure_cpu_runtime`) change how fast a
step runs, not what it computes; ``precision="bf16"`` (autocast) changes the arithmetic and is
part of a run's identity. A ``deadline`` makes `train` stop cleanly between epochs when the next
one would not fit (`proact.learning.budget` plans epochs and stride for a time budget).
"""

from __future__ import annotations

import csv
import ctypes
import io
import logging
import math
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn

from proact.errors import DataFileError, InputError
from proact.io_atomic import atomic_path, write_text
from proact.learning.checkpoint import save_checkpoint
from proact.learning.model import MODEL_CODE_VERSION, ModelConfig, TwistTransformer
from proact.learning.normalization import DEFAULT_STD_FLOOR, Normalization

LAST_FILE = "last.pt"
METRICS_FILE = "metrics.csv"
TENSORBOARD_DIR = "tb"
RESUME_FORMAT = 1
METRICS_COLUMNS = (
    "epoch",
    "train_loss",
    "val_loss",
    "val_mae_linear",
    "val_mae_angular",
    "lr",
    "seconds",
    "is_best",
)
# TrainConfig fields that change how fast a run goes, not what it computes: allowed to differ on
# resume.
# (fused AdamW and torch.compile round differently and compile draws other dropout masks: a run
# switched between them mid-way continues validly, not bit for bit.)
_EXECUTION_FIELDS = ("device", "num_threads", "compile", "fused_optimizer", "tune_allocator")
PRECISIONS = ("fp32", "bf16")

log = logging.getLogger(__name__)


class Windows(Protocol):
    """What training needs of a window set (proact.data.preprocess.WindowSet satisfies it)."""

    state: np.ndarray  # (N, T, 13) float32
    path: np.ndarray  # (N, P, 2) float32
    future: np.ndarray  # (N, K, 6) float32


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings. Paper: AdamW, initial lr 1e-3, 50 epochs, Smooth L1 loss."""

    epochs: int = 50
    lr: float = 1e-3
    weight_decay: float = 1e-2  # AdamW's default decoupled weight decay
    batch_size: int = 256
    seed: int = 0
    device: str = "cpu"
    num_threads: int | None = None  # torch CPU threads; None leaves torch's default
    compile: bool = False  # torch.compile (inductor) the training forward/backward
    fused_optimizer: bool = True  # AdamW(fused=True): one kernel for all parameters, same update
    tune_allocator: bool = True  # glibc malloc keeps freed blocks (configure_cpu_runtime)
    precision: str = "fp32"  # "bf16": forward under CPU/CUDA bf16 autocast (changes the arithmetic)
    lr_schedule: str = "cosine"  # "cosine" | "constant"
    min_lr_ratio: float = 0.01  # cosine floor as a fraction of lr
    grad_clip_norm: float | None = 1.0
    huber_beta: float = 1.0  # Smooth L1 transition point, in normalised units
    std_floor: float = DEFAULT_STD_FLOOR

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v > 0):
                raise InputError(f"TrainConfig.{name} must be a positive integer, got {v!r}")
        for name in ("lr", "huber_beta", "std_floor"):
            if not getattr(self, name) > 0:
                raise InputError(
                    f"TrainConfig.{name} must be positive, got {getattr(self, name)!r}"
                )
        if self.weight_decay < 0:
            raise InputError(f"TrainConfig.weight_decay must be >= 0, got {self.weight_decay!r}")
        if self.lr_schedule not in ("cosine", "constant"):
            raise InputError(
                f"TrainConfig.lr_schedule must be 'cosine' or 'constant', got {self.lr_schedule!r}"
            )
        if not 0 <= self.min_lr_ratio <= 1:
            raise InputError(
                f"TrainConfig.min_lr_ratio must be in [0, 1], got {self.min_lr_ratio!r}"
            )
        if self.grad_clip_norm is not None and not self.grad_clip_norm > 0:
            raise InputError(
                f"TrainConfig.grad_clip_norm must be positive or None, got {self.grad_clip_norm!r}"
            )
        if self.num_threads is not None and not self.num_threads > 0:
            raise InputError(
                f"TrainConfig.num_threads must be positive or None, got {self.num_threads!r}"
            )
        if not (self.device == "cpu" or self.device.startswith("cuda")):
            raise InputError(f"TrainConfig.device must be 'cpu' or 'cuda[:N]', got {self.device!r}")
        if self.precision not in PRECISIONS:
            raise InputError(
                f"TrainConfig.precision must be one of {PRECISIONS}, got {self.precision!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class TrainResult:
    out_dir: Path
    best_epoch: int
    best_val_loss: float
    last_epoch: int  # last finished epoch (== epochs when complete)
    resumed_from: int | None  # finished epoch this call resumed after, None for a fresh run
    metrics: list[dict[str, float]] = field(default_factory=list)
    stopped_at_deadline: bool = False  # stopped before `epochs` because the deadline came


def resolve_device(device: str) -> torch.device:
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise InputError(
            f"device {device!r} requested but CUDA is not available (torch {torch.__version__})"
        )
    return torch.device(device)


def lr_at(step: int, total_steps: int, cfg: TrainConfig) -> float:
    r"""Learning rate at optimiser step `step` (0-based): ``lr`` at step 0, cosine to
    ``lr * min_lr_ratio``."""
    if cfg.lr_schedule == "constant" or total_steps <= 1:
        return cfg.lr
    progress = min(step / (total_steps - 1), 1.0)
    return cfg.lr * (
        cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))
    )


def make_optimizer(model: nn.Module, cfg: TrainConfig) -> torch.optim.AdamW:
    """AdamW; ``fused_optimizer`` runs the same update as one fused kernel (differs in rounding
    only)."""
    return torch.optim.AdamW(
        model.parameters(),
        lr=cfg.lr,
        weight_decay=cfg.weight_decay,
        fused=True if cfg.fused_optimizer else None,
    )


# glibc mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD, _M_MMAP_MAX = -1, -3, -4
_GLIBC_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024  # the largest value glibc accepts on 64-bit


def tune_glibc_allocator() -> bool:
    """Let glibc malloc reuse freed activation buffers instead of returning them to the kernel.

    Each training step allocates and frees many activation tensors of several MB (at batch 256
    the attention weights are 99 MB a layer). By default glibc serves blocks above its mmap
    threshold (at most 32 MiB) with fresh ``mmap`` pages and trims freed heap memory, so every
    step pays page faults that zero-fill those pages again: measured 1.4-1.9 s of system time per
    step of the paper-size model at batch 256 (0.1 s at batch 64), ~20 % of the step. With mmap
    off (``M_MMAP_MAX = 0``; glibc still falls back to mmap if the heap cannot grow) and no
    trimming, the heap keeps the memory and the next step reuses it: no page faults, about the
    same peak memory. Process-wide and irreversible: the process keeps its peak heap until it
    exits, right for a training process. Returns False (and changes nothing) where the C
    library is not glibc.
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        libc = ctypes.CDLL(None)
        # a fixed (maximal) threshold also stops glibc's dynamic threshold from lowering the
        # trim threshold again; measured: without it ~26k page faults per step remain at batch 256
        ok = libc.mallopt(_M_MMAP_THRESHOLD, _GLIBC_MMAP_THRESHOLD_MAX) == 1
        ok = libc.mallopt(_M_MMAP_MAX, 0) == 1 and ok
        ok = libc.mallopt(_M_TRIM_THRESHOLD, 2**31 - 1) == 1 and ok
    except (OSError, AttributeError):
        return False
    return ok


def configure_cpu_runtime(cfg: TrainConfig) -> dict[str, Any]:
    """Apply the process-wide execution settings of `cfg`; returns what is in effect."""
    if cfg.num_threads is not None:
        torch.set_num_threads(cfg.num_threads)
    allocator = tune_glibc_allocator() if cfg.tune_allocator else False
    return {
        "torch_threads": torch.get_num_threads(),
        "allocator_tuned": allocator,
        "compile": cfg.compile,
        "fused_optimizer": cfg.fused_optimizer,
        "precision": cfg.precision,
    }


StepFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def make_step_fn(
    model: nn.Module, optimizer: torch.optim.Optimizer, loss_fn: nn.Module, cfg: TrainConfig
) -> StepFn:
    """``step(state, path, target) -> detached loss`` with `cfg`'s compile and precision settings.

    With ``compile`` the model's forward (and, through AOTAutograd, its backward) is compiled by
    inductor on the first call; the parameters stay `model`'s. With ``precision="bf16"`` the
    forward runs under bf16 autocast and the loss is taken in float32.
    """
    forward: nn.Module = torch.compile(model) if cfg.compile else model  # type: ignore[assignment]
    device_type = next(model.parameters()).device.type
    bf16 = cfg.precision == "bf16"
    clip = cfg.grad_clip_norm

    def step(state: torch.Tensor, path: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        optimizer.zero_grad(set_to_none=True)
        if bf16:
            with torch.autocast(device_type, dtype=torch.bfloat16):
                pred = forward(state, path)
            loss = loss_fn(pred.float(), target)
        else:
            loss = loss_fn(forward(state, path), target)
        loss.backward()
        if clip is not None:
            nn.utils.clip_grad_norm_(model.parameters(), clip)
        optimizer.step()
        return loss.detach()

    return step


def _check_windows(name: str, w: Windows, cfg: ModelConfig) -> None:
    expect = {
        "state": (cfg.history, cfg.state_dim),
        "path": (cfg.path_points, cfg.path_dim),
        "future": (cfg.horizon, cfg.out_dim),
    }
    n = None
    for attr, tail in expect.items():
        a = getattr(w, attr, None)
        if a is None:
            raise ValueError(f"{name} windows have no {attr!r} array")
        if a.ndim != 3 or tuple(a.shape[1:]) != tail:
            raise ValueError(
                f"{name} windows: {attr} must be (N, {tail[0]}, {tail[1]}), got {tuple(a.shape)}"
            )
        if n is not None and a.shape[0] != n:
            raise ValueError(f"{name} windows: {attr} has {a.shape[0]} windows, state has {n}")
        n = a.shape[0]
    if not n:
        raise ValueError(f"{name} windows are empty")


@dataclass
class _Tensors:
    state: torch.Tensor
    path: torch.Tensor
    target: torch.Tensor  # normalised future twists
    future_si: torch.Tensor  # raw future twists (validation MAE)

    @property
    def n(self) -> int:
        return self.state.shape[0]


def _to_tensors(w: Windows, norm: Normalization, device: torch.device) -> _Tensors:
    return _Tensors(
        state=torch.from_numpy(norm.normalize_state(w.state)).to(device),
        path=torch.from_numpy(norm.normalize_path(w.path)).to(device),
        target=torch.from_numpy(norm.normalize_twist(w.future)).to(device),
        future_si=torch.as_tensor(np.asarray(w.future, dtype=np.float32)).to(device),
    )


def _validate(
    model: nn.Module, data: _Tensors, loss_fn: nn.Module, norm: Normalization, batch_size: int
) -> tuple[float, float, float]:
    """(val loss in normalised units, MAE linear m/s, MAE angular rad/s) over all windows and
    steps."""
    model.eval()
    std = torch.as_tensor(norm.twist_std, dtype=torch.float32, device=data.state.device)
    mean = torch.as_tensor(norm.twist_mean, dtype=torch.float32, device=data.state.device)
    loss_sum = 0.0
    abs_sum = torch.zeros(6, dtype=torch.float64, device=data.state.device)
    with torch.inference_mode():
        for i in range(0, data.n, batch_size):
            sl = slice(i, i + batch_size)
            pred = model(data.state[sl], data.path[sl])
            loss_sum += float(loss_fn(pred, data.target[sl])) * pred.shape[0]
            abs_sum += (pred * std + mean - data.future_si[sl]).abs().sum(dim=(0, 1)).double()
    model.train()
    per_component = abs_sum / (data.n * data.future_si.shape[1])
    return loss_sum / data.n, float(per_component[:3].mean()), float(per_component[3:].mean())


def _signature(
    model_cfg: ModelConfig, train_cfg: TrainConfig, data_fingerprint: str
) -> dict[str, Any]:
    """What must be equal for a resumed run to be the same run."""
    train = {k: v for k, v in train_cfg.to_dict().items() if k not in _EXECUTION_FIELDS}
    return {
        "model": model_cfg.to_dict(),
        "train": train,
        "data_fingerprint": data_fingerprint,
        "model_code_version": MODEL_CODE_VERSION,
    }


def _signature_diff(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    out = []
    for section in sorted(set(old) | set(new)):
        a, b = old.get(section), new.get(section)
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                if a.get(k) != b.get(k):
                    out.append(f"{section}.{k}: {a.get(k)!r} -> {b.get(k)!r}")
        elif a != b:
            out.append(f"{section}: {a!r} -> {b!r}")
    return out


def _write_metrics(path: Path, rows: list[dict[str, float]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=METRICS_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buf.getvalue())


def _rng_state() -> dict[str, Any]:
    state: dict[str, Any] = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _load_resume(path: Path, signature: dict[str, Any]) -> dict[str, Any]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a corrupt or foreign file: say which one
        raise DataFileError(f"cannot read resume state {path}: {exc}") from exc
    if not isinstance(state, dict) or state.get("resume_format") != RESUME_FORMAT:
        raise DataFileError(f"{path} is not a PROACT resume state of format {RESUME_FORMAT}")
    # runs saved before `precision` existed were float32 runs
    state["signature"].get("train", {}).setdefault("precision", "fp32")
    diff = _signature_diff(state["signature"], signature)
    if diff:
        raise InputError(
            f"{path.parent} holds a run with a different configuration or data "
            f"({'; '.join(diff)}); "
            "use another output directory or start over with resume disabled (--no-resume)"
        )
    return state


def train(
    windows_train: Windows,
    windows_val: Windows,
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    out_dir: str | Path,
    data_fingerprint: str,
    resume: bool = True,
    progress: bool = True,
    window_cfg: dict[str, Any] | None = None,
    tensorboard: bool = True,
    extra_config: dict[str, Any] | None = None,
    deadline: float | None = None,
) -> TrainResult:
    """Train `TwistTransformer(model_cfg)` on `windows_train`, select by loss on `windows_val`.

    Normalisation statistics come from `windows_train` only. `data_fingerprint` identifies the
    data (dataset + windowing + split); it is stored in the checkpoint and checked on resume.
    `window_cfg` (the windowing parameters) is stored in config.json for the predictor, as is
    `extra_config` (JSON-serialisable provenance, e.g. the dataset and the pairs of each split).
    With `resume`, an existing ``last.pt`` in `out_dir` continues that run; without, the run
    starts over and overwrites it.

    `deadline` (a `time.monotonic()` value): after each epoch, stop if the next epoch (estimated
    as the slowest epoch of this call) would end after it; during an epoch, abandon the epoch
    once the deadline has passed, unless no epoch of the run has finished yet (a run always
    leaves a checkpoint). Either way the files are those of the last finished epoch, so
    rerunning with a later deadline resumes.
    """
    from tqdm.auto import tqdm

    out_dir = Path(out_dir)
    _check_windows("training", windows_train, model_cfg)
    _check_windows("validation", windows_val, model_cfg)
    device = resolve_device(train_cfg.device)
    configure_cpu_runtime(train_cfg)

    norm = Normalization.from_windows(
        windows_train.state, windows_train.path, windows_train.future, std_floor=train_cfg.std_floor
    )
    data_train = _to_tensors(windows_train, norm, device)
    data_val = _to_tensors(windows_val, norm, device)

    torch.manual_seed(train_cfg.seed)
    model = TwistTransformer(model_cfg).to(device)
    optimizer = make_optimizer(model, train_cfg)
    loss_fn = nn.SmoothL1Loss(beta=train_cfg.huber_beta)
    step_fn = make_step_fn(model, optimizer, loss_fn, train_cfg)
    signature = _signature(model_cfg, train_cfg, data_fingerprint)

    start_epoch, best_val, best_epoch = 0, math.inf, 0
    rows: list[dict[str, float]] = []
    resumed_from = None
    last_path = out_dir / LAST_FILE
    if resume and last_path.is_file():
        state = _load_resume(last_path, signature)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        _set_rng_state(state["rng"])
        start_epoch, best_val, best_epoch = (
            int(state["epoch"]),
            float(state["best_val_loss"]),
            int(state["best_epoch"]),
        )
        rows = [dict(r) for r in state["metrics"]]
        resumed_from = start_epoch

    steps_per_epoch = math.ceil(data_train.n / train_cfg.batch_size)
    total_steps = steps_per_epoch * train_cfg.epochs
    checkpoint_extra = {
        "window": window_cfg,
        "normalization": norm.to_dict(),
        "data_fingerprint": data_fingerprint,
        "train": train_cfg.to_dict(),
        "n_train_windows": data_train.n,
        "n_val_windows": data_val.n,
        **(extra_config or {}),
    }

    writer = None
    if tensorboard and start_epoch < train_cfg.epochs:
        from torch.utils.tensorboard import SummaryWriter

        # purge_step hides events an interrupted attempt logged after its last finished epoch.
        writer = SummaryWriter(str(out_dir / TENSORBOARD_DIR), purge_step=start_epoch + 1)
    bar = tqdm(
        total=total_steps,
        initial=start_epoch * steps_per_epoch,
        disable=not progress,
        unit="step",
        desc="train",
        dynamic_ncols=True,
    )
    stopped = False
    # epoch-time estimate for the deadline: this call's slowest epoch, at first the last
    # recorded one
    slowest_epoch_s = float(rows[-1]["seconds"]) if rows else 0.0
    try:
        model.train()
        for epoch in range(start_epoch + 1, train_cfg.epochs + 1):
            if deadline is not None and rows and time.monotonic() + slowest_epoch_s > deadline:
                log.info(
                    "deadline: stopping after epoch %d of %d (an epoch takes ~%.0f s)",
                    epoch - 1,
                    train_cfg.epochs,
                    slowest_epoch_s,
                )
                stopped = True
                break
            t0 = time.perf_counter()
            # Shuffling from (seed, epoch) alone makes a resumed epoch see the same order.
            gen = torch.Generator().manual_seed(train_cfg.seed * 1_000_003 + epoch)
            order = torch.randperm(data_train.n, generator=gen).to(device)
            loss_sum = torch.zeros((), dtype=torch.float64, device=device)
            lr = train_cfg.lr
            abandoned = False
            for b in range(steps_per_epoch):
                step = (epoch - 1) * steps_per_epoch + b
                lr = lr_at(step, total_steps, train_cfg)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                idx = order[b * train_cfg.batch_size : (b + 1) * train_cfg.batch_size]
                loss = step_fn(data_train.state[idx], data_train.path[idx], data_train.target[idx])
                loss_sum += loss.double() * idx.numel()
                bar.update(1)
                if (
                    deadline is not None
                    and rows
                    and b < steps_per_epoch - 1
                    and time.monotonic() > deadline
                ):
                    abandoned = True
                    break
            if abandoned:  # the files stay those of the last finished epoch
                log.info(
                    "deadline passed during epoch %d: it is dropped, the run stays at epoch %d",
                    epoch,
                    epoch - 1,
                )
                stopped = True
                break
            train_loss = float(loss_sum) / data_train.n
            val_loss, mae_lin, mae_ang = _validate(
                model, data_val, loss_fn, norm, max(train_cfg.batch_size, 1024)
            )
            if not math.isfinite(train_loss) or not math.isfinite(val_loss):
                raise ValueError(
                    f"training diverged at epoch {epoch}: train loss {train_loss}, "
                    f"val loss {val_loss}"
                )
            is_best = val_loss < best_val
            if is_best:
                best_val, best_epoch = val_loss, epoch
                save_checkpoint(
                    out_dir,
                    model,
                    {
                        **checkpoint_extra,
                        "epoch": epoch,
                        "val_loss": val_loss,
                        "val_mae_linear": mae_lin,
                        "val_mae_angular": mae_ang,
                    },
                )
            row = {
                "epoch": epoch,
                "train_loss": train_loss,
                "val_loss": val_loss,
                "val_mae_linear": mae_lin,
                "val_mae_angular": mae_ang,
                "lr": lr,
                "seconds": time.perf_counter() - t0,
                "is_best": int(is_best),
            }
            rows.append(row)
            _write_metrics(out_dir / METRICS_FILE, rows)
            if writer is not None:
                for key in ("train_loss", "val_loss", "val_mae_linear", "val_mae_angular", "lr"):
                    writer.add_scalar(key, row[key], epoch)
                writer.flush()
            with atomic_path(last_path) as tmp:
                torch.save(
                    {
                        "resume_format": RESUME_FORMAT,
                        "signature": signature,
                        "epoch": epoch,
                        "model": model.state_dict(),
                        "optimizer": optimizer.state_dict(),
                        "rng": _rng_state(),
                        "best_val_loss": best_val,
                        "best_epoch": best_epoch,
                        "metrics": rows,
                    },
                    tmp,
                )
            bar.set_postfix(epoch=epoch, train=f"{train_loss:.4f}", val=f"{val_loss:.4f}")
            slowest_epoch_s = max(slowest_epoch_s, time.perf_counter() - t0)
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    return TrainResult(
        out_dir=out_dir,
        best_epoch=best_epoch,
        best_val_loss=best_val,
        last_epoch=int(rows[-1]["epoch"]) if rows else 0,
        resumed_from=resumed_from,
        metrics=rows,
        stopped_at_deadline=stopped,
    )
