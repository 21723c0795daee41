"""A twist source that runs in a worker thread, so the 500 Hz loop on a robot never waits for it.

In the study, simulated time stands still while the learned model (7-13 ms per 20 Hz update on
this machine, docs/benchmarks.md) or the MPC solves; on a robot the clock runs on, and a
synchronous update inside `TransportController.step` misses several 2 ms deadlines each time.
`AsyncSource` wraps the study's source: `predict` hands the new input to a worker thread and
returns at once with the newest prediction the worker has finished -- the one for the previous
update, 50 ms older (a pipeline of one update). Torch and ONNX Runtime release the GIL while
they compute, so the loop keeps its rate.

Safety: a finished prediction older than `max_age_s` in input time (the worker stalls, or lags
more than it should) is returned as NaN, which the controller turns into a zero nominal
(Compliance-only, event ``non_finite_prediction``) -- never an old twist forever. Before the first
prediction is done the nominal is zero. An exception in the worker is raised by the next
`predict` (the controller logs ``source_error`` and keeps its previous prediction, which ages).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np

from proact.errors import InputError
from proact.planning.sources import SourceInput, TwistSource

__all__ = ["AsyncSource"]


class AsyncSource(TwistSource):
    """`inner` in a worker thread (see the module docstring). Attributes other than `predict`,
    `reset`, `name` and `horizon` are the inner source's (e.g. the learned model's ``history``)."""

    def __init__(self, inner: TwistSource, max_age_s: float = 0.15) -> None:
        if not isinstance(inner, TwistSource):
            raise ValueError(f"AsyncSource: expected a TwistSource, got {type(inner).__name__}")
        if not max_age_s > 0:
            raise InputError(f"AsyncSource: max_age_s must be > 0, got {max_age_s!r}")
        self.inner = inner
        self.horizon = inner.horizon
        self.name = f"{getattr(inner, 'name', type(inner).__name__)} (async)"
        self.max_age_s = float(max_age_s)
        self._cv = threading.Condition()
        self._pending: SourceInput | None = None
        self._busy = False
        self._result: tuple[float, np.ndarray] | None = None
        self._error: BaseException | None = None
        self._closed = False
        self.compute_s: list[float] = []  # the worker's time per update
        self.skipped = 0  # inputs replaced by a newer one before the worker took them
        self._thread = threading.Thread(target=self._work, name="proact-async-source", daemon=True)
        self._thread.start()

    def __getattr__(self, name: str) -> Any:
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _work(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._closed:
                    self._cv.wait()
                if self._closed:
                    return
                inp = self._pending
                if inp is None:  # not reached: the wait above ends with a pending input
                    continue
                self._pending, self._busy = None, True
            start = time.perf_counter()
            try:
                out = np.asarray(self.inner.predict(inp), dtype=np.float64)
                with self._cv:
                    self._result = (float(inp.t), out)
            except Exception as exc:
                with self._cv:
                    self._error = exc
            finally:
                self.compute_s.append(time.perf_counter() - start)
                with self._cv:
                    self._busy = False
                    self._cv.notify_all()

    def predict(self, obs: SourceInput) -> np.ndarray:
        with self._cv:
            if self._pending is not None:
                self.skipped += 1
            self._pending = obs
            self._cv.notify_all()
            error, self._error = self._error, None
            result = self._result
        if error is not None:
            raise error
        if result is None:
            return np.zeros((self.horizon, 6))
        t_input, twists = result
        if obs.t - t_input > self.max_age_s:
            return np.full((self.horizon, 6), np.nan)
        return twists

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """Block until the worker has nothing to do (tests, `reset`)."""
        end = time.monotonic() + timeout_s
        with self._cv:
            while self._pending is not None or self._busy:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def reset(self) -> None:
        self.wait_idle()
        with self._cv:
            self._pending, self._result, self._error = None, None, None
        self.inner.reset()

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()
        self._thread.join(timeout=5.0)
