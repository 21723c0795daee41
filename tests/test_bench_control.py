"""`proact bench control --stages`: the stage split replays the real tick's commands."""

from __future__ import annotations

import numpy as np
import pytest


def test_stage_split_replays_the_tick_and_times_every_stage():
    from proact.bench.control import container_grasp
    from proact.bench.control_stages import STAGES, staged_run
    from proact.control.scripted import DEFAULT_PHASES, run_scripted
    from proact.demo import demo_start

    def make():
        controller, _ = demo_start()
        controller.set_carried_object(*container_grasp())
        return controller

    _, start = demo_start()
    phases = DEFAULT_PHASES[2:3]  # pushed toward the wall: footprint and robot-part rows
    log = run_scripted(make(), start, phases)
    stages = staged_run(make, start, phases, log.u, slice(50, None))
    assert set(stages) == set(STAGES) | {"rows"}
    for name, summary in stages.items():
        assert summary["n"] == log.u.shape[0] - 50 and summary["p50_us"] > 0.0, name
    # a replica that drifted from the tick is an error, not a split of something else
    with pytest.raises(RuntimeError, match="differs"):
        staged_run(make, start, phases, log.u + np.eye(1, 9), slice(50, None))
