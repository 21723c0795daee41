"""Where study trials run: a local process pool, or Ray for a cluster. One interface:

``executor.map(fn, jobs)`` yields ``fn(job)`` for every job **as it completes** (not in job
order); ``fn`` and the jobs must be picklable (a module-level function and dataclasses). An
exception in a job is re-raised in the caller when its result is reached, and the remaining jobs
are cancelled. Both executors are context managers (``close`` releases the workers).

- `LocalExecutor(workers)`: ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` start
  method (MuJoCo, PyTorch and ONNX Runtime hold threads and native state that ``fork`` would
  copy mid-flight); ``workers=1`` runs inline in this process, no pool.
- `RayExecutor(num_cpus, address)`: ``ray.init`` of a local instance with ``num_cpus`` (no
  dashboard, worker logs not forwarded) or a connection to a running cluster at ``address``
  (``"auto"`` or ``"ray://host:10001"``); each job is a ``ray.remote`` task of one CPU;
  ``ray.shutdown`` on close. Ray is an optional dependency (``pip install 'proact[ray]'``).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Protocol, TypeVar

from proact.errors import InputError

__all__ = ["Executor", "LocalExecutor", "RayExecutor", "make_executor"]

J = TypeVar("J")
R = TypeVar("R")


class Executor(Protocol):
    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> Iterator[R]: ...

    def close(self) -> None: ...


def _worker_init() -> None:
    # One BLAS / OpenMP thread per worker (set before numpy's and torch's native libraries start
    # their pools in this fresh process): the trials are the parallelism, and the 20 Hz model runs
    # single-threaded as deployed.
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")


class LocalExecutor:
    """Trials in ``workers`` local processes (``workers=1``: inline, in this process)."""

    def __init__(self, workers: int = 1) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError(f"workers: must be a positive integer, got {workers!r}")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> Iterator[R]:
        jobs = list(jobs)
        if self.workers == 1 or len(jobs) <= 1:
            for job in jobs:
                yield fn(job)
            return
        if self._pool is None:
            ctx = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(
                max_workers=min(self.workers, len(jobs)), mp_context=ctx, initializer=_worker_init
            )
        pending: set[Future[R]] = {self._pool.submit(fn, job) for job in jobs}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _package_root() -> str:
    """The directory holding the `proact` package (for Ray workers' PYTHONPATH)."""
    return str(Path(__file__).resolve().parents[2])


class RayExecutor:
    """Trials as Ray tasks: a local instance with ``num_cpus`` CPUs, or the cluster at
    ``address``."""

    def __init__(self, num_cpus: int | None = None, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise InputError("executor 'ray' needs Ray: pip install 'proact[ray]'") from None
        if num_cpus is not None and (
            isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1
        ):
            raise InputError(f"num_cpus: must be a positive integer, got {num_cpus!r}")
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            # Workers import `proact` from where this process found it (a source checkout is not
            # necessarily installed); the environment reaches local and remote workers alike.
            root = _package_root()
            path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
            runtime_env = {"env_vars": {"PYTHONPATH": path, "OMP_NUM_THREADS": "1"}}
            kwargs: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "runtime_env": runtime_env,
                "configure_logging": False,
            }
            if address is not None:
                ray.init(address=address, **kwargs)
            else:
                ray.init(num_cpus=num_cpus or max(1, os.cpu_count() or 1), **kwargs)

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> Iterator[R]:
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        pending = [remote.remote(job) for job in jobs]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def make_executor(
    kind: str, workers: int, address: str | None = None
) -> LocalExecutor | RayExecutor:
    """``"local"`` → `LocalExecutor(workers)`; ``"ray"`` → `RayExecutor(workers, address)`."""
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(num_cpus=workers, address=address)
    raise InputError(f"executor: must be 'local' or 'ray', got {kind!r}")
