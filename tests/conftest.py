"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from proact.learning.model import TwistTransformer
    from proact.workspace import Pose2D, Workspace


@pytest.fixture
def torch_threads_restored() -> Iterator[None]:
    """Restore torch's CPU thread count after a test that may change it (training and
    predictors set it)."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def one_torch_thread(torch_threads_restored: None) -> None:
    """Run the test with one torch thread: deterministic kernels, and no oversubscription when
    pytest-xdist runs two workers on two cores."""
    import torch

    torch.set_num_threads(1)


@pytest.fixture
def rect_room() -> Callable[..., Workspace]:
    """A factory of rectangular rooms: ``rect_room(width, height, start, goal, **kwargs)`` is
    the layout ``name`` (default "room") with the boundary ``[0, width] x [0, height]`` (m),
    built by `Workspace.from_geometry` (``kwargs``: ``obstacles``, ``walls``,
    ``reference_path``, ``clearance``, ...)."""
    from proact.workspace import Workspace

    def make(
        width: float,
        height: float,
        start: Pose2D,
        goal: Pose2D,
        *,
        name: str = "room",
        obstacles: Sequence[ArrayLike] = (),
        **kwargs: Any,
    ) -> Workspace:
        boundary = [[0, 0], [width, 0], [width, height], [0, height]]
        return Workspace.from_geometry(name, boundary, start, goal, obstacles=obstacles, **kwargs)

    return make


@pytest.fixture
def tiny_twist_model() -> Callable[..., tuple[TwistTransformer, dict[str, Any]]]:
    """A factory of the smallest twist transformer of the tests: ``tiny_twist_model(history=12,
    horizon=6, path_points=10)`` is ``(model, window)``, the model (d_model 16, 2 heads, 1 layer,
    d_ff 32, no dropout) initialised after ``torch.manual_seed(0)`` and in eval mode, ``window``
    its `WindowConfig` as a dict (for a checkpoint or `Predictor.from_model`)."""

    def make(
        history: int = 12, horizon: int = 6, path_points: int = 10
    ) -> tuple[TwistTransformer, dict[str, Any]]:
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

    return make
