"""The smallest twist transformer of the tests and its checkpoint, as plain functions: test
modules import them (module-scoped fixtures included), and conftest's `tiny_twist_model` fixture
hands out `tiny_twist_model`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from proact.learning.model import TwistTransformer


def tiny_twist_model(
    history: int = 12, horizon: int = 6, path_points: int = 10
) -> tuple[TwistTransformer, dict[str, Any]]:
    """``(model, window)``: the model (d_model 16, 2 heads, 1 layer, d_ff 32, no dropout)
    initialised after ``torch.manual_seed(0)`` and in eval mode, ``window`` its `WindowConfig` as
    a dict (for a checkpoint or `Predictor.from_model`)."""
    import torch

    from proact.data.preprocess import WindowConfig
    from proact.learning.model import ModelConfig, TwistTransformer

    torch.manual_seed(0)
    cfg = ModelConfig(
        history=history,
        horizon=horizon,
        path_points=path_points,
        d_model=16,
        n_heads=2,
        n_layers=1,
        d_ff=32,
        dropout=0.0,
    )
    window = WindowConfig(history=history, horizon=horizon, path_points=path_points)
    return TwistTransformer(cfg).eval(), window.to_dict()


def tiny_checkpoint(
    directory: Path, history: int = 12, horizon: int = 6, path_points: int = 10
) -> Path:
    """`tiny_twist_model`'s model and window saved as a checkpoint in `directory` with the
    identity normalisation; returns `directory`."""
    from proact.learning.checkpoint import save_checkpoint
    from proact.learning.normalization import Normalization

    model, window = tiny_twist_model(history, horizon, path_points)
    save_checkpoint(
        directory, model, {"normalization": Normalization.identity().to_dict(), "window": window}
    )
    return directory
