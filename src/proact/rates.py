"""The paper's rates, defined once.

- `CONTROL_RATE_HZ` (`CONTROL_DT`): the admittance layer and the whole-body QP run at 500 Hz, the
  UR10e's control rate (§V); the simulated episodes step at it (`proact.sim.episode`).
- `SOURCE_RATE_HZ` (`SOURCE_DT`): the twist sources and the model, 20 Hz: "MPC and PROACT run at
  20 Hz" (§V), on trajectories downsampled to 20 Hz (§IV-A).
- `DEMONSTRATION_RATE_HZ`: the human-human demonstrations, recorded at 200 Hz ("We downsample
  trajectories from 200 Hz to 20 Hz", §IV-A); the dyad simulator (`proact.sim.dyad`) records and
  updates its persons at this rate.

A base module: it imports no proact layer, so every layer may use it.
"""

from __future__ import annotations

__all__ = [
    "CONTROL_DT",
    "CONTROL_RATE_HZ",
    "DEMONSTRATION_RATE_HZ",
    "SOURCE_DT",
    "SOURCE_RATE_HZ",
]

#: Hz: admittance + QP (§V), the simulated robot's control period
CONTROL_RATE_HZ = 500.0
CONTROL_DT = 1.0 / CONTROL_RATE_HZ
#: Hz: twist sources and the model, "MPC and PROACT run at 20 Hz" (§V; §IV-A's 20 Hz data)
SOURCE_RATE_HZ = 20.0
SOURCE_DT = 1.0 / SOURCE_RATE_HZ
#: Hz: the recorded (and the simulated) human-human demonstrations (§IV-A)
DEMONSTRATION_RATE_HZ = 200.0
