r"""The deployment predictor: raw SI inputs in, K future body twists out, batch 1 at 20 Hz.

.. math::
    \hat{\xi}^o_{t+1:t+K} = F(s_{t-T+1:t}, \mathcal{P}_t)

``predict(state_tokens (T, 13), path_tokens (P, 2)) -> (K, 6)`` with the state tokens
``[x, y, z, qx, qy, qz, qw, v, w]`` and path points in the current object frame (m, m/s, rad/s)
exactly as `proact.data.preprocess.make_model_inputs` builds them (also for training windows).
Normalisation happens inside the graph (`NormalizedModel`), so every backend computes the same
function:

- ``"torch"``: eager PyTorch under ``torch.inference_mode`` (uses the fused encoder fast path),
- ``"torchscript"``: the same graph traced and frozen with TorchScript,
- ``"onnx"``: exported in memory and run by ONNX Runtime (CPU execution provider),
- ``"deterministic"``: eager PyTorch in float64, the output rounded to float32. The float32
  backends give predictions that differ between CPUs in the last bits (~6e-7 between ONNX Runtime
  and torch here: kernels are chosen per instruction set), and the closed loop amplifies such
  differences until a trial's outcome can flip (docs/study.md, "Machine independence"). In float64
  the kernels differ by ~1e-16 relative, far below float32's resolution (6e-8 relative), so the
  rounded prediction is the same on any x86-64 CPU unless a value falls within ~1e-16 of a
  rounding boundary (probability ~1e-9 per value). About 2.4x the cost of eager float32 torch.
- ``"auto"``: the fastest faithful one measured at batch 1 (docs/model.md): ONNX Runtime, or
  eager torch where onnxruntime is not installed.

An approximation, never chosen by ``auto`` and not in `BACKENDS` (so a study cannot select it):

- ``"onnx-int8"``: the ONNX graph with ONNX Runtime's dynamic int8 quantisation
  (`proact.learning.export.quantize_int8`): ~20 % less CPU time per call than ``"onnx"``,
  test-split MAE at K = 20 within 0.1 % of the float32 model's, single predictions differing by
  up to ~0.09 m/s (docs/model.md, "Batch-1 latency").

Input buffers are allocated once; the loop pays one copy in and one copy out. ``num_threads``
(default 1, the deployment setting) is applied with ``torch.set_num_threads`` for the torch
backends -- a process-wide setting -- and as ONNX Runtime's intra-op thread count. With more
than one ONNX Runtime thread the pool's threads sleep between calls instead of spinning
(``spinning=False``, the default): on a shared machine spinning workers take the cores the
other processes need, which doubled the latency here. Thread count and spinning do not change
a prediction (ONNX Runtime splits the work, not the sums).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from proact.errors import DataFileError, InputError
from proact.learning.model import ModelConfig, TwistTransformer
from proact.learning.normalization import Normalization, NormalizedModel

BACKENDS = ("torch", "torchscript", "onnx", "deterministic")
# Approximations of the model: opt-in only, with their measured accuracy (docs/model.md).
APPROXIMATE_BACKENDS = ("onnx-int8",)
# Fastest first, from `proact bench predictor --compare` (docs/model.md).
AUTO_PREFERENCE = ("onnx", "torch")

Runner = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _onnxruntime_available() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: str) -> str:
    if backend == "auto":
        for name in AUTO_PREFERENCE:
            if name != "onnx" or _onnxruntime_available():
                return name
    if backend not in BACKENDS + APPROXIMATE_BACKENDS:
        raise InputError(
            f"backend must be one of {(*BACKENDS, *APPROXIMATE_BACKENDS, 'auto')}, got {backend!r}"
        )
    return backend


def _torch_runner(module: torch.nn.Module) -> Runner:
    def run(state: np.ndarray, path: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return module(torch.from_numpy(state), torch.from_numpy(path)).numpy()

    return run


def _deterministic_runner(module: torch.nn.Module) -> Runner:
    """float64 evaluation of a float32 model, rounded to float32 (module docstring)."""
    import copy

    module64 = copy.deepcopy(module).double().eval()

    def run(state: np.ndarray, path: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            out = module64(
                torch.from_numpy(state.astype(np.float64)),
                torch.from_numpy(path.astype(np.float64)),
            )
        return out.numpy().astype(np.float32)

    return run


def _torchscript_module(module: torch.nn.Module, cfg: ModelConfig) -> torch.jit.ScriptModule:
    example = (
        torch.zeros(1, cfg.history, cfg.state_dim),
        torch.zeros(1, cfg.path_points, cfg.path_dim),
    )
    # Traced without autograd so the encoder's fused inference kernels are what gets recorded;
    # the sanity re-trace would differ only in that choice, hence check_trace=False. The tracer
    # warns about the shape checks in forward(): shapes other than the batch are fixed anyway.
    # torch 2.13 marks TorchScript deprecated; it stays as a measured alternative (docs/model.md).
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", category=torch.jit.TracerWarning)
        warnings.simplefilter("ignore", category=DeprecationWarning)
        traced = torch.jit.trace(module, example, check_trace=False)
        return torch.jit.freeze(traced)


def _onnx_runner(model_bytes: bytes, num_threads: int, spinning: bool = False) -> Runner:
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = num_threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Only a pool of more than one thread spins (one thread runs on the caller's thread).
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    session = ort.InferenceSession(model_bytes, options, providers=["CPUExecutionProvider"])

    def run(state: np.ndarray, path: np.ndarray) -> np.ndarray:
        return session.run(None, {"state": state, "path": path})[0]

    return run


class Predictor:
    """Batch-1 twist prediction in SI units for the 20 Hz loop. Build with a `from_*` factory."""

    def __init__(
        self,
        cfg: ModelConfig,
        runner: Runner,
        backend: str,
        window_cfg: dict[str, Any] | None = None,
        source: str = "",
    ) -> None:
        self.cfg = cfg
        self.backend = backend
        self.window_cfg = dict(window_cfg) if window_cfg else None
        self.source = source
        self._run = runner
        self._window: Any = None  # WindowConfig, built on first use (imports the data layer)
        self._state = np.zeros((1, cfg.history, cfg.state_dim), dtype=np.float32)
        self._path = np.zeros((1, cfg.path_points, cfg.path_dim), dtype=np.float32)

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_model(
        cls,
        model: TwistTransformer,
        normalization: Normalization,
        backend: str = "torch",
        num_threads: int = 1,
        window_cfg: dict[str, Any] | None = None,
        source: str = "in-memory model",
        spinning: bool = False,
    ) -> Predictor:
        """Wrap a model trained on data normalised with `normalization`. `spinning`: ONNX
        Runtime's pool threads busy-wait between calls (module docstring; off by default)."""
        if num_threads < 1:
            raise InputError(f"num_threads must be >= 1, got {num_threads}")
        cfg = model.cfg
        if normalization.dims() != (cfg.state_dim, cfg.path_dim, cfg.out_dim):
            raise DataFileError(
                f"normalisation has dims {normalization.dims()}, the model needs "
                f"{(cfg.state_dim, cfg.path_dim, cfg.out_dim)}"
            )
        backend = resolve_backend(backend)
        wrapped = NormalizedModel(model, normalization).eval()
        if backend in ("onnx", "onnx-int8"):
            from proact.learning.export import onnx_bytes, quantize_int8

            graph = onnx_bytes(wrapped, cfg)
            if backend == "onnx-int8":
                graph = quantize_int8(graph)
            runner = _onnx_runner(graph, num_threads, spinning)
        elif backend == "deterministic":
            torch.set_num_threads(num_threads)
            runner = _deterministic_runner(wrapped)
        else:
            torch.set_num_threads(num_threads)
            module = _torchscript_module(wrapped, cfg) if backend == "torchscript" else wrapped
            runner = _torch_runner(module)
        return cls(cfg, runner, backend, window_cfg, source)

    @classmethod
    def from_checkpoint(
        cls,
        directory: str | Path,
        backend: str = "auto",
        num_threads: int = 1,
        expect_history: int | None = None,
        expect_horizon: int | None = None,
        spinning: bool = False,
    ) -> Predictor:
        """Load a training run's best checkpoint (see `proact.learning.checkpoint`)."""
        from proact.learning.checkpoint import load_checkpoint

        model, config = load_checkpoint(directory, expect_history, expect_horizon)
        if "normalization" not in config:
            raise DataFileError(
                f"checkpoint {directory} has no normalisation statistics in its config.json"
            )
        norm = Normalization.from_dict(config["normalization"])
        return cls.from_model(
            model,
            norm,
            backend=backend,
            num_threads=num_threads,
            window_cfg=config.get("window"),
            source=str(directory),
            spinning=spinning,
        )

    @classmethod
    def from_onnx(cls, path: str | Path, num_threads: int = 1) -> Predictor:
        """Load a file written by `proact export onnx` (ONNX Runtime only, no torch model
        needed)."""
        from proact.learning.export import read_onnx_metadata

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"ONNX model {path} does not exist")
        config = read_onnx_metadata(path)
        cfg = ModelConfig.from_dict(config["model"])
        return cls(
            cfg,
            _onnx_runner(path.read_bytes(), num_threads),
            "onnx",
            config.get("window"),
            str(path),
        )

    # ---- inference ----------------------------------------------------------------------
    @property
    def history(self) -> int:
        return self.cfg.history

    @property
    def horizon(self) -> int:
        return self.cfg.horizon

    @property
    def path_points(self) -> int:
        return self.cfg.path_points

    def _check(self, name: str, a: np.ndarray, shape: tuple[int, ...]) -> None:
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains NaN or inf")

    def predict(self, state_tokens: np.ndarray, path_tokens: np.ndarray) -> np.ndarray:
        """state_tokens (T, 13), path_tokens (P, 2), SI, current object frame -> twists (K, 6)
        float64.

        Row k is the predicted body twist (v m/s, w rad/s) for step t+1+k (20 Hz)."""
        state_tokens = np.asarray(state_tokens)
        path_tokens = np.asarray(path_tokens)
        self._check("state_tokens", state_tokens, self._state.shape[1:])
        self._check("path_tokens", path_tokens, self._path.shape[1:])
        np.copyto(self._state[0], state_tokens, casting="same_kind")
        np.copyto(self._path[0], path_tokens, casting="same_kind")
        return self._run(self._state, self._path)[0].astype(np.float64)

    def predict_batch(self, state: np.ndarray, path: np.ndarray) -> np.ndarray:
        """state (B, T, 13), path (B, P, 2) -> (B, K, 6) float64 (offline evaluation)."""
        state = np.ascontiguousarray(state, dtype=np.float32)
        path = np.ascontiguousarray(path, dtype=np.float32)
        if state.ndim != 3 or path.ndim != 3 or state.shape[0] != path.shape[0]:
            raise ValueError(
                f"state (B,T,13) and path (B,P,2) need one batch size, got {state.shape}, "
                f"{path.shape}"
            )
        self._check("state", state, (state.shape[0], *self._state.shape[1:]))
        self._check("path", path, (path.shape[0], *self._path.shape[1:]))
        return self._run(state, path).astype(np.float64)

    def window_config(self):
        """The `proact.data.preprocess.WindowConfig` the model was trained with (defaults with
        this model's T, K, P where the checkpoint does not record one)."""
        from proact.data.preprocess import WindowConfig

        if self._window is not None:
            return self._window
        if self.window_cfg:
            wcfg = WindowConfig.from_dict(self.window_cfg)
        else:
            wcfg = WindowConfig(
                history=self.cfg.history, horizon=self.cfg.horizon, path_points=self.cfg.path_points
            )
        got = (wcfg.history, wcfg.horizon, wcfg.path_points)
        if got != (self.cfg.history, self.cfg.horizon, self.cfg.path_points):
            raise DataFileError(
                f"{self.source}: window config (T, K, P) = {got} does not match the model's "
                f"{(self.cfg.history, self.cfg.horizon, self.cfg.path_points)}"
            )
        self._window = wcfg
        return wcfg

    def predict_from_history(
        self, T_world_obj_hist: np.ndarray, twists_hist: np.ndarray, reference_path: np.ndarray
    ) -> np.ndarray:
        """Raw history -> twists (K, 6): object poses (T, 4, 4) in the world, oldest first, their
        body twists (T, 6), the layout's reference path (M, 2) in the world (m). Tokens come from
        the same `make_model_inputs` that built the training windows, with the checkpoint's
        local-path settings."""
        from proact.data.preprocess import make_model_inputs

        w = self.window_config()
        state_tokens, path_tokens = make_model_inputs(
            T_world_obj_hist,
            twists_hist,
            reference_path,
            w.path_points,
            w.path_spacing,
            w.path_behind,
        )
        return self.predict(state_tokens, path_tokens)

    def predict_from_poses(self, T_world_obj: np.ndarray, reference_path: np.ndarray) -> np.ndarray:
        """The 20 Hz loop's call: the last T + 1 object poses (T+1, 4, 4) at the model rate ->
        twists (K, 6); history twists from consecutive poses exactly as in training."""
        from proact.data.preprocess import make_model_inputs_from_poses

        state_tokens, path_tokens = make_model_inputs_from_poses(
            T_world_obj, reference_path, self.window_config()
        )
        return self.predict(state_tokens, path_tokens)

    def describe(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "source": self.source,
            "model": self.cfg.to_dict(),
            "window": self.window_cfg,
        }
