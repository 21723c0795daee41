"""The shipped default model (src/proact/models/default): a team at rest is predicted at rest.

Demonstrations record 3–7 s at rest before the team starts and 3–5 s after the goal
(`proact.sim.generate.REST_EXTRA_BEFORE_S`, `REST_EXTRA_AFTER_S`), so the model has seen histories
of rest; a model trained only on moving windows predicted 0.27 m/s from rest and, in the closed
loop, started the object before the person. The controller uses the first predicted twist
(§IV-B), so that is what must be rest. Later steps may rise: in the data many full-rest histories
end in the team's start within the next second (the default model of 2026-12-18 predicts
0.011 m/s at k = 1 rising to 0.052 m/s at k = 20 from the evaluation start; docs/model_card.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from proact.data.preprocess import WindowConfig
from proact.geometry.lie import planar_pose_matrix
from proact.learning.predictor import Predictor
from proact.study.config import default_checkpoint
from proact.workspace import builtin_workspace

#: "rest": slower than the dyads' motion threshold (`proact.sim.dyad.MOTION_SPEED`, 0.02 m/s) and
#: turning slower than 2 deg/s
REST_SPEED = 0.02  # m/s
REST_YAW_RATE = 0.035  # rad/s


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint(default_checkpoint(), backend="torch", num_threads=1)


@pytest.mark.parametrize("layout", ["evaluation", "evaluation_doorway"])
def test_a_team_at_rest_at_the_start_is_predicted_at_rest(
    predictor: Predictor, layout: str
) -> None:
    ws = builtin_workspace(layout)
    cfg = WindowConfig()
    rng = np.random.default_rng(0)
    T_rest = planar_pose_matrix(ws.start.x, ws.start.y, ws.start.yaw)
    T_rest[2, 3] = 0.95  # carry height of the study's container
    poses = np.repeat(T_rest[None], cfg.history + 1, axis=0)
    poses[:, :2, 3] += rng.normal(0.0, 0.0005, size=(cfg.history + 1, 2))  # mocap noise, 0.5 mm
    twist = predictor.predict_from_poses(poses, ws.reference_path_or_plan())
    first = twist[0]  # the twist the controller feeds forward
    assert np.hypot(first[0], first[1]) < REST_SPEED and abs(first[5]) < REST_YAW_RATE, first
