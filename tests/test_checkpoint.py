"""Checkpoint save/load round trip and the errors for checkpoints that do not fit."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from proact.learning.checkpoint import (
    CONFIG_FILE,
    WEIGHTS_FILE,
    load_checkpoint,
    read_config,
    save_checkpoint,
)
from proact.learning.model import ModelConfig, TwistTransformer
from proact.learning.normalization import Normalization

TINY = ModelConfig(
    history=6, horizon=3, path_points=4, d_model=16, n_heads=2, n_layers=1, d_ff=24, dropout=0.0
)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture
def saved(tmp_path):
    torch.manual_seed(0)
    model = TwistTransformer(TINY).eval()
    norm = Normalization.identity()
    save_checkpoint(
        tmp_path, model, {"normalization": norm.to_dict(), "data_fingerprint": "abc123", "epoch": 4}
    )
    return tmp_path, model


def _edit_config(directory, **changes):
    path = directory / CONFIG_FILE
    config = json.loads(path.read_text())
    for key, value in changes.items():
        if key.startswith("model."):
            config["model"][key[len("model.") :]] = value
        else:
            config[key] = value
    path.write_text(json.dumps(config))


def test_round_trip_restores_weights_and_config(saved):
    directory, model = saved
    loaded, config = load_checkpoint(directory, expect_history=6, expect_horizon=3)
    assert loaded.cfg == TINY and not loaded.training
    for name, tensor in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], tensor), name
    state, path = torch.randn(2, 6, 13), torch.randn(2, 4, 2)
    with torch.no_grad():
        torch.testing.assert_close(loaded(state, path), model(state, path))
    assert config["data_fingerprint"] == "abc123" and config["epoch"] == 4
    assert config["torch_version"] == torch.__version__
    assert config["n_parameters"] == sum(p.numel() for p in model.parameters())
    assert Normalization.from_dict(config["normalization"]).dims() == (13, 2, 6)
    # weights are plain safetensors (no pickle)
    from safetensors.torch import load_file

    assert set(load_file(str(directory / WEIGHTS_FILE))) == set(model.state_dict())


def test_missing_files(tmp_path, saved):
    directory, _ = saved
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_checkpoint(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FileNotFoundError, match=r"no config\.json"):
        load_checkpoint(empty)
    (directory / WEIGHTS_FILE).unlink()
    with pytest.raises(FileNotFoundError, match=r"no weights file best\.safetensors"):
        load_checkpoint(directory)


def test_history_horizon_mismatch_says_requested_and_stored(saved):
    directory, _ = saved
    with pytest.raises(ValueError, match="history T: requested 60, checkpoint has 6"):
        load_checkpoint(directory, expect_history=60)
    with pytest.raises(ValueError, match="horizon K: requested 20, checkpoint has 3"):
        load_checkpoint(directory, expect_horizon=20)


def test_format_and_code_version_mismatch(saved):
    directory, _ = saved
    _edit_config(directory, format_version=99)
    with pytest.raises(ValueError, match="format version 99, this code reads version 1"):
        load_checkpoint(directory)
    _edit_config(directory, format_version=1, model_code_version=0)
    with pytest.raises(ValueError, match="model code version 0"):
        load_checkpoint(directory)
    _edit_config(directory, model_code_version=1, format="something-else")
    with pytest.raises(ValueError, match="'format' must be 'proact-twist-model'"):
        read_config(directory)


def test_config_from_other_code_is_refused(saved):
    directory, _ = saved
    _edit_config(directory, **{"model.rotary": True})
    with pytest.raises(ValueError, match=r"unknown keys \['rotary'\]"):
        load_checkpoint(directory)


def test_parameter_shape_mismatch_names_the_tensor(saved):
    directory, _ = saved
    _edit_config(directory, **{"model.d_ff": 48})  # weights still for d_ff = 24
    with pytest.raises(
        ValueError, match=r"tensor 'layers.0.linear1.weight' has shape \(24, 16\).*\(48, 16\)"
    ):
        load_checkpoint(directory)


def test_missing_tensor_is_named(saved):
    directory, _model = saved
    _edit_config(directory, **{"model.n_layers": 2})
    with pytest.raises(ValueError, match=r"missing \['layers.1.linear1.bias'"):
        load_checkpoint(directory)


def test_weights_not_matching_config_hash(saved):
    directory, _ = saved
    other = TwistTransformer(TINY)
    from safetensors.torch import save_file

    save_file(
        {k: v.contiguous() for k, v in other.state_dict().items()}, str(directory / WEIGHTS_FILE)
    )
    with pytest.raises(ValueError, match="does not match the hash"):
        load_checkpoint(directory)


def test_invalid_json_and_reserved_keys(tmp_path, saved):
    directory, model = saved
    (directory / CONFIG_FILE).write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_checkpoint(directory)
    with pytest.raises(ValueError, match=r"reserved keys \['model'\]"):
        save_checkpoint(tmp_path / "x", model, {"model": {}})


def test_normalization_round_trip_and_floor(monkeypatch):
    import proact.learning.normalization as normalization

    monkeypatch.setattr(normalization, "_CHUNK_ROWS", 7)  # statistics accumulate over many chunks
    rng = np.random.default_rng(0)
    state = rng.normal(1.0, 2.0, (50, 6, 13))
    state[..., 2] = 0.0  # a constant feature (z in a planar carry)
    norm = Normalization.from_windows(
        state, rng.normal(size=(50, 4, 2)), rng.normal(size=(50, 3, 6))
    )
    assert norm.state_std[2] == pytest.approx(1e-3)  # floored, not 0
    np.testing.assert_allclose(
        norm.state_mean, state.reshape(-1, 13).mean(0), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(norm.state_std[3:], state.reshape(-1, 13).std(0)[3:], rtol=1e-12)
    back = Normalization.from_dict(json.loads(json.dumps(norm.to_dict())))
    np.testing.assert_array_equal(back.state_std, norm.state_std)
    twist = rng.normal(size=(3, 6))
    np.testing.assert_allclose(
        norm.denormalize_twist(norm.normalize_twist(twist)), twist, atol=1e-5
    )
    with pytest.raises(ValueError, match="twist_std"):
        Normalization.from_dict({**norm.to_dict(), "twist_std": [0.0] * 6})
