"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Iterator

import pytest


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
