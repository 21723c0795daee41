"""The twist transformer of paper §IV-A: sizes, token groups, shapes, the query-only last layer."""

from __future__ import annotations

import pytest
import torch

from proact.learning.model import ModelConfig, TwistTransformer, count_parameters

TINY = ModelConfig(
    history=7, horizon=4, path_points=5, d_model=16, n_heads=4, n_layers=2, d_ff=32, dropout=0.0
)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _inputs(cfg: ModelConfig, batch: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(batch, cfg.history, 13, generator=g), torch.randn(
        batch, cfg.path_points, 2, generator=g
    )


def test_paper_size_model_matches_section_iv_a():
    cfg = ModelConfig()
    assert (cfg.d_model, cfg.n_heads, cfg.n_layers, cfg.d_ff) == (256, 8, 4, 512)
    model = TwistTransformer(cfg)
    d, ff, L = cfg.d_model, cfg.d_ff, cfg.n_layers
    per_layer = (3 * d * d + 3 * d) + (d * d + d) + (d * ff + ff) + (ff * d + d) + 2 * (2 * d)
    expected = (
        L * per_layer
        + (13 * d + d)
        + (2 * d + d)  # state and path projections
        + (cfg.history + cfg.path_points + 2 * cfg.horizon) * d  # 3 positional groups + K queries
        + (d * 6 + 6)  # head
    )
    assert count_parameters(model) == expected == 2_147_590
    assert len(model.layers) == 4
    attn = model.layers[0].self_attn
    assert attn.num_heads == 8 and attn.batch_first
    assert model.layers[0].linear1.out_features == 512


def test_token_groups_have_their_own_embeddings_and_projections():
    model = TwistTransformer(TINY)
    assert model.state_proj.in_features == 13 and model.path_proj.in_features == 2
    assert tuple(model.pos_history.shape) == (TINY.history, TINY.d_model)
    assert tuple(model.pos_path.shape) == (TINY.path_points, TINY.d_model)
    assert tuple(model.pos_query.shape) == (TINY.horizon, TINY.d_model)
    assert tuple(model.query_tokens.shape) == (TINY.horizon, TINY.d_model)
    # layers are initialised independently (not clones of one layer)
    assert not torch.equal(model.layers[0].linear1.weight, model.layers[1].linear1.weight)


def test_forward_shape_and_bad_shapes():
    model = TwistTransformer(TINY).eval()
    state, path = _inputs(TINY, 3)
    assert tuple(model(state, path).shape) == (3, TINY.horizon, 6)
    with pytest.raises(ValueError, match=r"state must be \(B, 7, 13\)"):
        model(state[:, :-1], path)
    with pytest.raises(ValueError, match=r"path must be \(B, 5, 2\)"):
        model(state, path[..., :1])


def test_query_only_last_layer_equals_full_encoder():
    torch.manual_seed(3)
    model = TwistTransformer(TINY).eval()
    state, path = _inputs(TINY, 2)
    with torch.no_grad():
        x = torch.cat(
            (
                model.state_proj(state) + model.pos_history,
                model.path_proj(path) + model.pos_path,
                (model.query_tokens + model.pos_query).expand(2, -1, -1),
            ),
            dim=1,
        )
        for layer in model.layers:  # the plain encoder over all T + P + K tokens
            x = layer(x)
        reference = model.head(x[:, -TINY.horizon :])
        out = model(state, path)
    torch.testing.assert_close(out, reference, atol=1e-5, rtol=1e-5)


def test_every_input_token_and_position_matters():
    torch.manual_seed(0)
    model = TwistTransformer(TINY).eval()
    state, path = _inputs(TINY, 1)
    with torch.no_grad():
        base = model(state, path)
        swapped_history = state[:, [1, 0, *range(2, TINY.history)]]
        assert not torch.allclose(model(swapped_history, path), base)  # history order is seen
        moved_path = path.clone()
        moved_path[0, -1] += 1.0
        assert not torch.allclose(model(state, moved_path), base)  # far path point is seen
    # each future step has its own query: outputs differ across the horizon
    assert not torch.allclose(base[0, 0], base[0, 1])


def test_batch_rows_are_independent():
    model = TwistTransformer(TINY).eval()
    state, path = _inputs(TINY, 4)
    with torch.no_grad():
        batched = model(state, path)
        single = model(state[2:3], path[2:3])
    torch.testing.assert_close(batched[2:3], single, atol=1e-5, rtol=1e-5)


def test_config_validation_and_round_trip():
    assert ModelConfig.from_dict(TINY.to_dict()) == TINY
    with pytest.raises(ValueError, match="divisible"):
        ModelConfig(d_model=30, n_heads=8)
    with pytest.raises(ValueError, match="history"):
        ModelConfig(history=0)
    with pytest.raises(ValueError, match="dropout"):
        ModelConfig(dropout=1.0)
    with pytest.raises(ValueError, match=r"unknown keys \['n_experts'\]"):
        ModelConfig.from_dict({**TINY.to_dict(), "n_experts": 2})
    bad = TINY.to_dict()
    del bad["d_ff"]
    with pytest.raises(ValueError, match=r"missing keys \['d_ff'\]"):
        ModelConfig.from_dict(bad)
