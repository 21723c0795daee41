"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from proact.learning.model import TwistTransformer
    from proact.workspace import Workspace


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
    ``reference_path``, ``clearance``, ...); see `rooms.rect_room`."""
    from rooms import rect_room

    return rect_room


@pytest.fixture
def tiny_twist_model() -> Callable[..., tuple[TwistTransformer, dict[str, Any]]]:
    """A factory of the smallest twist transformer of the tests: ``tiny_twist_model(history=12,
    horizon=6, path_points=10)`` is ``(model, window)``, the model (d_model 16, 2 heads, 1 layer,
    d_ff 32, no dropout) initialised after ``torch.manual_seed(0)`` and in eval mode, ``window``
    its `WindowConfig` as a dict (for a checkpoint or `Predictor.from_model`); see
    `tiny_model.tiny_twist_model`."""
    from tiny_model import tiny_twist_model

    return tiny_twist_model
