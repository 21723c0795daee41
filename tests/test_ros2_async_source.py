"""`AsyncSource`: the 20 Hz update off the 500 Hz loop — predict returns at once with the previous
update's result, a stale or failed worker never leaves an old twist in charge."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from proact.planning.sources import SourceInput, TwistSource
from proact.ros2.async_source import AsyncSource


class Slow(TwistSource):
    """Returns its input's time as every twist component, after `delay_s`."""

    name = "slow"
    history = 7

    def __init__(self, delay_s: float) -> None:
        self.horizon = 3
        self.delay_s = delay_s
        self.gate = threading.Event()
        self.gate.set()
        self.fail = False

    def predict(self, obs: SourceInput) -> np.ndarray:
        self.gate.wait(10)
        time.sleep(self.delay_s)
        if self.fail:
            raise RuntimeError("model broke")
        return np.full((self.horizon, 6), obs.t)


def _inp(t: float) -> SourceInput:
    poses = np.repeat(np.eye(4)[None], 2, axis=0)
    return SourceInput(poses, np.zeros((1, 6)), np.array([[0.0, 0.0], [1.0, 0.0]]), None, t, 20.0)


def test_predict_returns_at_once_with_the_previous_update():
    inner = Slow(0.03)
    src = AsyncSource(inner)
    try:
        assert src.history == 7 and src.horizon == 3  # the inner source's attributes
        inner.gate.clear()  # the model cannot finish: a blocking predict would hang here
        first = src.predict(_inp(0.0))
        assert np.all(first == 0.0)  # nothing finished yet: zero nominal
        inner.gate.set()
        assert src.wait_idle()
        assert np.all(src.predict(_inp(0.05)) == 0.0)  # the result of t = 0 (one update late)
        assert src.wait_idle()
        assert np.all(src.predict(_inp(0.10)) == 0.05)
    finally:
        src.close()


def test_a_stalled_worker_gives_nan_not_an_old_twist():
    inner = Slow(0.0)
    src = AsyncSource(inner, max_age_s=0.15)
    try:
        src.predict(_inp(0.0))
        assert src.wait_idle()
        inner.gate.clear()  # the model hangs from now on
        assert np.all(src.predict(_inp(0.05)) == 0.0)
        assert np.all(src.predict(_inp(0.10)) == 0.0)
        assert np.all(np.isnan(src.predict(_inp(0.20))))  # the newest result is 0.2 s old
        assert src.skipped >= 1
        inner.gate.set()
    finally:
        src.close()


def test_a_worker_error_reaches_the_caller_once():
    inner = Slow(0.0)
    src = AsyncSource(inner)
    try:
        inner.fail = True
        src.predict(_inp(0.0))
        assert src.wait_idle()
        with pytest.raises(RuntimeError, match="model broke"):
            src.predict(_inp(0.05))
        inner.fail = False
        assert src.wait_idle()
        src.predict(_inp(0.10))  # the error was handed over once
        src.reset()
        assert np.all(src.predict(_inp(0.15)) == 0.0)  # reset forgets the results
    finally:
        src.close()


def test_the_controller_runs_with_it():
    """The study's MPC through `build_controller(async_source=True)` keeps the study's interface."""
    from proact.ros2.robot_cli import build_controller
    from proact.workspace import builtin_workspace

    c = build_controller("MPC", builtin_workspace("evaluation"), async_source=True)
    assert isinstance(c.source, AsyncSource) and c.source.name.endswith("(async)")
    c.source.close()
