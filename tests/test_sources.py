"""Nominal twist sources (proact.planning.sources): the interface, Zero, ConstantTwist, Learned."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from proact.data.preprocess import WindowConfig, build_windows, make_model_inputs_from_poses
from proact.data.trial import Trial
from proact.geometry.lie import matrix_to_pose7, planar_pose_matrix, quat_make_continuous, se3_exp
from proact.learning.normalization import Normalization
from proact.learning.predictor import Predictor
from proact.planning import (
    CompliantOnly,
    ConstantTwist,
    Learned,
    SourceInput,
    TwistSource,
    Zero,
    trial_inputs,
)
from proact.workspace import Pose2D

RATE = 20.0
PATH = np.column_stack([np.linspace(0.0, 6.0, 61), 0.3 * np.sin(np.linspace(0.0, 3.0, 61))])


def curved_trial(n: int = 140, seed: int = 0) -> Trial:
    """20 Hz object motion along PATH with a varying speed and a roll/pitch wobble."""
    rng = np.random.default_rng(seed)
    s = np.cumsum(0.02 + 0.015 * np.sin(np.arange(n) / 9.0) ** 2)
    x = np.interp(s, np.linspace(0, 6, 61), PATH[:, 0])
    y = np.interp(s, np.linspace(0, 6, 61), PATH[:, 1])
    yaw = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
    rot = Rotation.from_euler(
        "zyx", np.column_stack([yaw, 0.02 * np.sin(np.arange(n) / 3.0), rng.normal(0, 0.01, n)])
    )
    q = quat_make_continuous(rot.as_quat())
    pose7 = np.column_stack([x, y, 0.8 + 0.01 * np.sin(np.arange(n) / 4.0), q])
    meta = {
        "pair": "pairA",
        "persons": [],
        "layout": "lab",
        "behaviour": "normal",
        "object": "container",
        "seed": 0,
        "rate_hz": RATE,
        "split": "test",
        "source": "test",
    }
    return Trial("curved", np.arange(n) / RATE, pose7, meta)


def constant_twist_input(xi: np.ndarray, history: int = 10) -> SourceInput:
    T = se3_exp(np.arange(history + 1)[:, None] * xi / RATE)
    return SourceInput.from_poses(T, PATH, Pose2D(6.0, 0.0), t=1.0)


def test_constant_twist_returns_the_last_twist_k_times() -> None:
    rng = np.random.default_rng(1)
    T = planar_pose_matrix(np.arange(6) * 0.03, 0.0, 0.0)
    twists = rng.normal(size=(5, 6))
    obs = SourceInput(T, twists, PATH)
    for K in (1, 7, 20):
        out = ConstantTwist(K).predict(obs)
        assert out.shape == (K, 6) and out.dtype == np.float64
        np.testing.assert_array_equal(out, np.repeat(twists[-1:], K, axis=0))
    batch = ConstantTwist(4).predict_many([obs, SourceInput(T, twists[::-1].copy(), PATH)])
    np.testing.assert_array_equal(batch[0], np.repeat(twists[-1:], 4, axis=0))
    np.testing.assert_array_equal(batch[1], np.repeat(twists[:1], 4, axis=0))
    twists[-1] = 0.0  # the output is a copy, not a view of the input
    assert np.any(out != 0.0)


def test_zero_is_the_compliance_only_source() -> None:
    obs = constant_twist_input(np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.2]))
    assert CompliantOnly is Zero
    out = Zero(12).predict(obs)
    assert out.shape == (12, 6) and not out.any()
    assert isinstance(Zero(3), TwistSource) and Zero(3).name == "compliance_only"
    with pytest.raises(ValueError, match="horizon"):
        Zero(0)


def test_source_input_twists_from_poses_match_the_training_definition() -> None:
    xi = np.array([0.6, -0.05, 0.0, 0.0, 0.0, 0.4])
    obs = constant_twist_input(xi, history=8)
    assert obs.history == 8 and obs.dt == pytest.approx(0.05)
    np.testing.assert_allclose(obs.twists_hist, np.repeat(xi[None], 8, axis=0), atol=1e-12)
    np.testing.assert_allclose(obs.twist_obj_body, xi, atol=1e-12)
    same = SourceInput.from_pose7(matrix_to_pose7(obs.T_world_obj_hist), PATH, t=1.0)
    np.testing.assert_allclose(same.twists_hist, obs.twists_hist, atol=1e-12)
    np.testing.assert_allclose(obs.goal_xy(), [6.0, 0.0])
    assert np.allclose(SourceInput(obs.T_world_obj_hist, obs.twists_hist, PATH).goal_xy(), PATH[-1])


@pytest.mark.parametrize(
    "field, kwargs, match",
    [
        ("twists", {"twists_hist": np.zeros((3, 6))}, "twists_hist"),
        ("poses", {"T_world_obj_hist": np.zeros((5, 3, 3))}, "T_world_obj_hist"),
        ("path", {"reference_path": np.zeros((1, 2))}, "reference_path"),
        ("nan", {"twists_hist": np.full((4, 6), np.nan)}, "non-finite"),
        ("rate", {"rate_hz": 0.0}, "rate_hz"),
        ("goal", {"goal": (1.0, 2.0)}, "goal"),
    ],
)
def test_source_input_rejects_bad_fields(field: str, kwargs: dict, match: str) -> None:
    args = {
        "T_world_obj_hist": planar_pose_matrix(np.arange(5) * 0.1, 0.0, 0.0),
        "twists_hist": np.zeros((4, 6)),
        "reference_path": PATH,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        SourceInput(**args)


def test_trial_inputs_are_the_training_windows() -> None:
    trial = curved_trial()
    cfg = WindowConfig(history=12, horizon=6, path_points=10)
    windows = build_windows([trial], reference_paths={"lab": PATH}, cfg=cfg)
    pairs = list(trial_inputs(trial, windows.t_index, cfg.history, PATH, horizon=cfg.horizon))
    assert len(pairs) == len(windows) > 100
    for i in (0, 57, len(windows) - 1):
        obs, future = pairs[i]
        assert obs.T_world_obj_hist.shape == (13, 4, 4) and obs.t == pytest.approx(
            trial.t[windows.t_index[i]]
        )
        np.testing.assert_allclose(future, windows.future[i], atol=1e-5)
        np.testing.assert_allclose(obs.twists_hist, windows.state[i, :, 7:], atol=1e-5)
        # The online path (poses only) gives the same tokens as the training windows.
        state, path = make_model_inputs_from_poses(obs.T_world_obj_hist, PATH, cfg)
        np.testing.assert_allclose(state, windows.state[i], atol=1e-5)
        np.testing.assert_allclose(path, windows.path[i], atol=1e-5)
    with pytest.raises(ValueError, match="steps must lie"):
        next(trial_inputs(trial, [5], cfg.history, PATH, horizon=cfg.horizon))


@pytest.fixture
def tiny_predictor(tiny_twist_model) -> Predictor:
    model, window = tiny_twist_model()
    return Predictor.from_model(model, Normalization.identity(), backend="torch", window_cfg=window)


def test_learned_uses_the_training_tokens(tiny_predictor: Predictor) -> None:
    trial = curved_trial()
    cfg = WindowConfig(history=12, horizon=6, path_points=10)
    windows = build_windows([trial], reference_paths={"lab": PATH}, cfg=cfg)
    predictor = tiny_predictor
    learned = Learned(predictor, batch_size=16)
    assert learned.horizon == 6 and learned.history == 12
    obs_list = [o for o, _ in trial_inputs(trial, windows.t_index, 12, PATH, horizon=6)]
    expected = predictor.predict_batch(windows.state, windows.path)
    many = learned.predict_many(obs_list)
    np.testing.assert_allclose(many, expected, atol=1e-5)
    np.testing.assert_allclose(learned.predict(obs_list[40]), expected[40], atol=1e-5)
    # A longer history than the model's T is fine: the last T steps are used.
    longer = next(trial_inputs(trial, [windows.t_index[40]], 30, PATH, horizon=6))[0]
    np.testing.assert_allclose(learned.predict(longer), expected[40], atol=1e-5)
    short = next(trial_inputs(trial, [windows.t_index[40]], 5, PATH, horizon=6))[0]
    with pytest.raises(ValueError, match="history"):
        learned.predict(short)
