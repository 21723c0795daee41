"""The deployment predictor and ONNX export: SI in, SI out, every backend the same function."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import torch

from proact.learning.checkpoint import save_checkpoint
from proact.learning.export import export_onnx, onnx_bytes, read_onnx_metadata
from proact.learning.model import ModelConfig, TwistTransformer
from proact.learning.normalization import Normalization, NormalizedModel
from proact.learning.predictor import APPROXIMATE_BACKENDS, BACKENDS, Predictor, resolve_backend

TINY = ModelConfig(
    history=6, horizon=4, path_points=5, d_model=16, n_heads=2, n_layers=2, d_ff=32, dropout=0.1
)


pytestmark = pytest.mark.usefixtures("torch_threads_restored")


def _normalization(seed: int = 0) -> Normalization:
    rng = np.random.default_rng(seed)
    return Normalization.from_windows(
        rng.normal(0.3, 0.5, (40, TINY.history, 13)),
        rng.normal(1.0, 2.0, (40, TINY.path_points, 2)),
        rng.normal(0.2, 0.1, (40, TINY.horizon, 6)),
    )


def _inputs(batch: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(0.3, 0.5, (batch, TINY.history, 13)), rng.normal(
        1.0, 2.0, (batch, TINY.path_points, 2)
    )


@pytest.fixture
def checkpoint(tmp_path):
    torch.manual_seed(0)
    model = TwistTransformer(TINY).eval()
    norm = _normalization()
    save_checkpoint(
        tmp_path / "run",
        model,
        {"normalization": norm.to_dict(), "window": None, "data_fingerprint": "fp"},
    )
    return tmp_path / "run", model, norm


def _reference(
    model: TwistTransformer, norm: Normalization, state: np.ndarray, path: np.ndarray
) -> np.ndarray:
    """Normalise, run the network, de-normalise: what every backend must compute."""
    with torch.no_grad():
        out = model(
            torch.from_numpy(norm.normalize_state(state)),
            torch.from_numpy(norm.normalize_path(path)),
        )
    return norm.denormalize_twist(out.numpy().astype(np.float64))


@pytest.mark.parametrize("backend", BACKENDS)
def test_backends_compute_the_normalised_model_in_si_units(checkpoint, backend):
    directory, model, norm = checkpoint
    predictor = Predictor.from_checkpoint(directory, backend=backend)
    assert predictor.backend == backend and (predictor.history, predictor.horizon) == (6, 4)
    state, path = _inputs(3)
    ref = _reference(model, norm, state, path)
    first = predictor.predict(state[0], path[0])
    assert first.shape == (4, 6) and first.dtype == np.float64
    np.testing.assert_allclose(first, ref[0], atol=1e-5)
    second = predictor.predict(state[1], path[1])
    np.testing.assert_allclose(second, ref[1], atol=1e-5)
    np.testing.assert_allclose(first, ref[0], atol=1e-5)  # an earlier result is not overwritten
    np.testing.assert_allclose(predictor.predict_batch(state, path), ref, atol=1e-5)
    # dropout is off at inference: repeated calls agree exactly
    np.testing.assert_array_equal(
        predictor.predict(state[2], path[2]), predictor.predict(state[2], path[2])
    )


def test_onnx_file_agrees_with_pytorch(checkpoint, tmp_path):
    import onnxruntime as ort

    directory, model, norm = checkpoint
    path_onnx = export_onnx(directory, tmp_path / "m.onnx")
    session = ort.InferenceSession(str(path_onnx), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["state", "path"]
    for batch in (1, 5):  # dynamic batch axis
        state, path = _inputs(batch, seed=batch)
        out = session.run(
            None, {"state": state.astype(np.float32), "path": path.astype(np.float32)}
        )[0]
        assert out.shape == (batch, 4, 6)
        np.testing.assert_allclose(out, _reference(model, norm, state, path), atol=1e-4)
    meta = read_onnx_metadata(path_onnx)
    assert meta["model"] == TINY.to_dict() and meta["data_fingerprint"] == "fp"
    from_file = Predictor.from_onnx(path_onnx)
    state, path = _inputs(1, seed=9)
    np.testing.assert_allclose(
        from_file.predict(state[0], path[0]), _reference(model, norm, state, path)[0], atol=1e-4
    )


def test_export_refuses_old_opsets_and_files_without_metadata(checkpoint, tmp_path):
    directory, model, norm = checkpoint
    with pytest.raises(ValueError, match="opset must be >= 17"):
        export_onnx(directory, tmp_path / "old.onnx", opset=13)
    plain = tmp_path / "plain.onnx"
    plain.write_bytes(onnx_bytes(NormalizedModel(model, norm), TINY))
    with pytest.raises(ValueError, match=r"no 'proact\.config' metadata"):
        Predictor.from_onnx(plain)
    with pytest.raises(FileNotFoundError):
        Predictor.from_onnx(tmp_path / "missing.onnx")


def test_bad_inputs_are_refused(checkpoint):
    predictor = Predictor.from_checkpoint(checkpoint[0], backend="torch")
    state, path = _inputs(1)
    with pytest.raises(ValueError, match=r"state_tokens must have shape \(6, 13\)"):
        predictor.predict(state[0, :5], path[0])
    bad = path[0].copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="path_tokens contains NaN"):
        predictor.predict(state[0], bad)
    with pytest.raises(ValueError, match="backend must be one of"):
        Predictor.from_checkpoint(checkpoint[0], backend="tensorrt")


def test_auto_backend_is_onnx_runtime_where_installed():
    assert resolve_backend("auto") == "onnx"
    assert resolve_backend("torchscript") == "torchscript"
    # the int8 approximation is opt-in only, and not a backend a study config can name
    assert resolve_backend("onnx-int8") == "onnx-int8" and "onnx-int8" not in BACKENDS


def test_onnx_threads_and_spinning_do_not_change_a_prediction(checkpoint):
    directory = checkpoint[0]
    state, path = _inputs(6, seed=4)
    one = Predictor.from_checkpoint(directory, backend="onnx")
    for threads, spinning in ((2, False), (2, True)):
        other = Predictor.from_checkpoint(
            directory, backend="onnx", num_threads=threads, spinning=spinning
        )
        for i in range(len(state)):
            np.testing.assert_array_equal(
                other.predict(state[i], path[i]), one.predict(state[i], path[i])
            )


@pytest.mark.parametrize("backend", APPROXIMATE_BACKENDS)
def test_int8_backend_approximates_the_model(checkpoint, backend):
    pytest.importorskip("onnxruntime.quantization")
    directory, model, norm = checkpoint
    predictor = Predictor.from_checkpoint(directory, backend=backend)
    assert predictor.backend == backend
    state, path = _inputs(8, seed=5)
    ref = _reference(model, norm, state, path)
    out = np.stack([predictor.predict(state[i], path[i]) for i in range(len(state))])
    assert out.shape == ref.shape and out.dtype == np.float64
    assert 0 < np.abs(out - ref).max() < 0.05 * np.abs(ref).max()
    np.testing.assert_array_equal(
        predictor.predict(state[0], path[0]), predictor.predict(state[0], path[0])
    )


def test_predictor_uses_one_thread_by_default(checkpoint):
    torch.set_num_threads(2)
    Predictor.from_checkpoint(checkpoint[0], backend="torch")
    assert torch.get_num_threads() == 1


def test_predict_from_history_uses_the_training_token_builder(checkpoint):
    preprocess = pytest.importorskip("proact.data.preprocess")
    from proact.geometry.lie import planar_pose_matrix

    directory, model, norm = checkpoint
    predictor = Predictor.from_checkpoint(directory, backend="torch")
    # object driving along a gentle arc at 20 Hz, reference path along the same arc
    yaw = np.linspace(0.0, 0.3, TINY.history)
    T_hist = np.stack(
        [planar_pose_matrix(0.05 * k, 0.01 * k * k, yaw[k], z=0.8) for k in range(TINY.history)]
    )
    twists = np.tile([0.9, 0.0, 0.0, 0.0, 0.0, 0.1], (TINY.history, 1))
    ref_path = np.column_stack([np.linspace(-1.0, 3.0, 41), 0.05 * np.linspace(-1.0, 3.0, 41) ** 2])
    state_tokens, path_tokens = preprocess.make_model_inputs(
        T_hist, twists, ref_path, path_points=TINY.path_points
    )
    np.testing.assert_allclose(
        predictor.predict_from_history(T_hist, twists, ref_path),
        _reference(model, norm, state_tokens[None], path_tokens[None])[0],
        atol=1e-5,
    )


def test_checkpoint_window_config_must_match_the_model(tmp_path):
    pytest.importorskip("proact.data.preprocess")
    model = TwistTransformer(TINY)
    window = {"history": 60, "horizon": 4, "path_points": 5}
    save_checkpoint(
        tmp_path, model, {"normalization": _normalization().to_dict(), "window": window}
    )
    predictor = Predictor.from_checkpoint(tmp_path, backend="torch")
    with pytest.raises(
        ValueError, match=r"window config \(T, K, P\) = \(60, 4, 5\) does not match"
    ):
        predictor.predict_from_poses(np.tile(np.eye(4), (7, 1, 1)), np.zeros((5, 2)))


def test_bench_predictor_reports_percentiles(checkpoint, capsys):
    from proact.bench import predictor as bench_predictor

    parser = argparse.ArgumentParser()
    bench_predictor.add_arguments(parser)
    args = parser.parse_args(
        [
            "--checkpoint",
            str(checkpoint[0]),
            "--backend",
            "all",
            "--iters",
            "20",
            "--warmup",
            "2",
            "--json",
        ]
    )
    assert bench_predictor.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["threads"] == 1 and out["sizes"]["history"] == 6
    for backend in BACKENDS:
        r = out[backend]
        assert r["iters"] == 20 and 0 < r["p50_ms"] <= r["p99_ms"] <= r["max_ms"]


def test_bench_predictor_compare_checks_every_variant_against_the_default(checkpoint, capsys):
    from proact.bench import predictor as bench_predictor

    parser = argparse.ArgumentParser()
    bench_predictor.add_arguments(parser)
    common = ["--checkpoint", str(checkpoint[0]), "--compare", "--iters", "10", "--warmup", "1"]
    args = parser.parse_args([*common, "--rounds", "2", "--json"])
    assert bench_predictor.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    names = [v.name for v in bench_predictor.COMPARE_VARIANTS]
    assert names[0] == "onnx/1t" and all(name in out for name in names)
    for name in names:
        r = out[name]
        assert r["iters"] == 10 and 0 < r["p50_ms"] <= r["p99_ms"] <= r["max_ms"]
        assert r["cpu_ms_per_call"] > 0
    # more threads or spinning: the same bits; other kernels or int8: not
    assert out["onnx/1t"]["identical"] and out["onnx/2t"]["identical"]
    assert out["onnx/2t-spinning"]["identical"]
    assert not out["onnx-int8/1t"]["identical"]
    assert bench_predictor.run(parser.parse_args([*common, "--rounds", "1"])) == 0
    text = capsys.readouterr().out
    assert "onnx/2t-spinning" in text and "identical" in text
