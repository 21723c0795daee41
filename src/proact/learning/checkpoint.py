"""Model checkpoints: weights in safetensors plus a JSON config.

A checkpoint is a directory (a training run's output) holding

- ``best.safetensors``: the TwistTransformer's state dict (float32, no pickle),
- ``config.json``: ``format``/``format_version``, ``model_code_version``, the model config, the
  SHA-256 of the weights file, ``torch_version``, ``proact_version``, and whatever the trainer
  adds (window config, normalisation statistics, data fingerprint, epoch, validation loss, ...).

Both files are written atomically, weights first; the config names the weights' hash, so a pair
torn apart by an interrupted save is detected instead of loaded. Loading checks format, code
version, history T / horizon K against what the caller expects, and every tensor's name and
shape, and says exactly what does not match.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

from proact import __version__ as proact_version
from proact.errors import DataFileError, InputError
from proact.io_atomic import atomic_path, write_json
from proact.learning.model import MODEL_CODE_VERSION, ModelConfig, TwistTransformer

CHECKPOINT_FORMAT = "proact-twist-model"
FORMAT_VERSION = 1
WEIGHTS_FILE = "best.safetensors"
CONFIG_FILE = "config.json"
# Keys save_checkpoint owns; a caller's cfg_dict may not set them.
_RESERVED = (
    "format",
    "format_version",
    "model_code_version",
    "model",
    "weights_file",
    "weights_sha256",
    "torch_version",
    "proact_version",
    "n_parameters",
)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checkpoint(
    directory: str | Path, model: TwistTransformer, cfg_dict: dict[str, Any]
) -> Path:
    """Write `model`'s weights and config (model config + `cfg_dict`) into `directory`.

    Returns the config path. `cfg_dict` must be JSON-serialisable.
    """
    from safetensors.torch import save_file

    directory = Path(directory)
    clash = sorted(set(cfg_dict) & set(_RESERVED))
    if clash:
        raise ValueError(f"save_checkpoint: cfg_dict may not set reserved keys {clash}")
    weights = directory / WEIGHTS_FILE
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in model.state_dict().items()}
    with atomic_path(weights) as tmp:
        save_file(tensors, str(tmp), metadata={"format": CHECKPOINT_FORMAT})
    config = {
        "format": CHECKPOINT_FORMAT,
        "format_version": FORMAT_VERSION,
        "model_code_version": MODEL_CODE_VERSION,
        "model": model.cfg.to_dict(),
        "n_parameters": sum(t.numel() for t in tensors.values()),
        "weights_file": WEIGHTS_FILE,
        "weights_sha256": _sha256(weights),
        "torch_version": torch.__version__,
        "proact_version": proact_version,
        **cfg_dict,
    }
    write_json(directory / CONFIG_FILE, config)
    return directory / CONFIG_FILE


def read_config(directory: str | Path) -> dict[str, Any]:
    """The checkpoint's config.json, with format and version checked."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"checkpoint directory {directory} does not exist")
    path = directory / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(
            f"checkpoint {directory} has no {CONFIG_FILE} (not a finished training run?)"
        )
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(config, dict) or config.get("format") != CHECKPOINT_FORMAT:
        raise DataFileError(
            f"{path}: 'format' must be {CHECKPOINT_FORMAT!r}, got {config.get('format')!r}"
        )
    if config.get("format_version") != FORMAT_VERSION:
        raise DataFileError(
            f"{path}: checkpoint format version {config.get('format_version')!r}, "
            f"this code reads version {FORMAT_VERSION}"
        )
    if config.get("model_code_version") != MODEL_CODE_VERSION:
        raise DataFileError(
            f"{path}: checkpoint was written by model code version "
            f"{config.get('model_code_version')!r}, "
            f"this code is version {MODEL_CODE_VERSION}; retrain or use the matching proact version"
        )
    if "model" not in config:
        raise DataFileError(f"{path}: missing the 'model' config")
    return config


def _check_expected(
    directory: Path, cfg: ModelConfig, expect_history: int | None, expect_horizon: int | None
) -> None:
    problems = []
    if expect_history is not None and expect_history != cfg.history:
        problems.append(f"history T: requested {expect_history}, checkpoint has {cfg.history}")
    if expect_horizon is not None and expect_horizon != cfg.horizon:
        problems.append(f"horizon K: requested {expect_horizon}, checkpoint has {cfg.horizon}")
    if problems:
        raise InputError(
            f"checkpoint {directory} does not match the request: " + "; ".join(problems)
        )


def load_checkpoint(
    directory: str | Path,
    expect_history: int | None = None,
    expect_horizon: int | None = None,
) -> tuple[TwistTransformer, dict[str, Any]]:
    """Load a checkpoint written by `save_checkpoint`: (model in eval mode on CPU, config dict)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    directory = Path(directory)
    config = read_config(directory)
    try:
        cfg = ModelConfig.from_dict(config["model"])
    except (TypeError, ValueError) as exc:
        raise DataFileError(f"{directory / CONFIG_FILE}: {exc}") from exc
    _check_expected(directory, cfg, expect_history, expect_horizon)

    weights = directory / config.get("weights_file", WEIGHTS_FILE)
    if not weights.is_file():
        raise FileNotFoundError(f"checkpoint {directory} has no weights file {weights.name}")
    if config.get("weights_sha256") != _sha256(weights):
        raise DataFileError(
            f"{weights} does not match the hash in {CONFIG_FILE} (interrupted save or files from "
            f"different runs)"
        )
    try:
        tensors = load_file(str(weights))
    except SafetensorError as exc:
        raise DataFileError(f"{weights} is not a readable safetensors file: {exc}") from exc

    model = TwistTransformer(cfg)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    if missing or unexpected:
        raise DataFileError(
            f"{weights}: tensors do not match the model code: missing {missing}, "
            f"unexpected {unexpected}"
        )
    for name, ref in expected.items():
        if tuple(tensors[name].shape) != tuple(ref.shape):
            raise DataFileError(
                f"{weights}: tensor {name!r} has shape {tuple(tensors[name].shape)}, "
                f"the model config needs {tuple(ref.shape)}"
            )
    model.load_state_dict(tensors)
    model.eval()
    return model, config
