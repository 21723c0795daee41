"""Planning layer: nominal twist sources behind one interface (`TwistSource`).

`Zero` (Compliance-only), `ConstantTwist`, `MPC` (goal-directed receding-horizon planning, the
paper's MPC baseline) and `Learned` (the transformer's predictor) all map a `SourceInput` (object
pose history, body twists, reference path, goal) to K future object body twists. The closed loop
sends the first one to the admittance layer; the prediction benchmark (`proact.study.prediction`)
compares all K with what the dyad did. Knows nothing of robot joints or the simulator.
See docs/planning.md.
"""

from __future__ import annotations

from proact.planning.mpc import MPC, MPCInfo
from proact.planning.mpc_problem import MPCParams
from proact.planning.sources import (
    CompliantOnly,
    ConstantTwist,
    Learned,
    SourceInput,
    TwistSource,
    Zero,
    trial_inputs,
)

__all__ = [
    "MPC",
    "CompliantOnly",
    "ConstantTwist",
    "Learned",
    "MPCInfo",
    "MPCParams",
    "SourceInput",
    "TwistSource",
    "Zero",
    "trial_inputs",
]
