"""ONNX export of a trained twist model, normalisation included.

The exported graph is `NormalizedModel`: inputs ``state`` (B, T, 13) and ``path`` (B, P, 2) in SI
units (float32), output ``twist`` (B, K, 6) in m/s and rad/s, with a dynamic batch axis. The
checkpoint's config (model sizes, window config, normalisation, data fingerprint, weights hash)
is stored as the ONNX metadata property ``proact.config`` so the file is self-describing.

PyTorch 2.13's default exporter (``dynamo=True``) needs the ``onnxscript`` package, which PROACT
does not depend on; the TorchScript-based exporter (``dynamo=False``) is used instead. Its
deprecation and tracer warnings are expected for this fixed-shape graph and are silenced here;
`tests/test_predictor.py` checks ONNX Runtime against PyTorch on several batch sizes.

`quantize_int8` turns such a graph into ONNX Runtime's dynamically quantised int8 form (the
``onnx-int8`` predictor backend, an approximation: docs/model.md gives its measured accuracy).
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import nn

from proact.errors import DataFileError, InputError
from proact.io_atomic import write_bytes
from proact.learning.model import ModelConfig

ONNX_OPSET = 17
METADATA_KEY = "proact.config"
INPUT_NAMES = ("state", "path")
OUTPUT_NAME = "twist"


def onnx_bytes(
    model: nn.Module,
    cfg: ModelConfig,
    opset: int = ONNX_OPSET,
    metadata: dict[str, Any] | None = None,
) -> bytes:
    """Serialise `model` (forward(state, path) -> twists, e.g. a NormalizedModel) to ONNX."""
    import onnx

    if opset < 17:
        raise InputError(f"ONNX opset must be >= 17 (LayerNormalization), got {opset}")
    was_training = model.training
    model.eval()
    example = (
        torch.zeros(1, cfg.history, cfg.state_dim),
        torch.zeros(1, cfg.path_points, cfg.path_dim),
    )
    buf = io.BytesIO()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=DeprecationWarning)
            warnings.simplefilter("ignore", category=torch.jit.TracerWarning)
            torch.onnx.export(
                model,
                example,
                # torch annotates f as a path, but the TorchScript exporter (dynamo=False) writes
                # to any binary file object (torch.onnx.utils.export's documented use).
                buf,  # type: ignore[arg-type]
                dynamo=False,
                opset_version=opset,
                input_names=list(INPUT_NAMES),
                output_names=[OUTPUT_NAME],
                dynamic_axes={
                    "state": {0: "batch"},
                    "path": {0: "batch"},
                    OUTPUT_NAME: {0: "batch"},
                },
            )
    finally:
        model.train(was_training)
    proto = onnx.load_from_string(buf.getvalue())
    if metadata is not None:
        entry = proto.metadata_props.add()
        entry.key, entry.value = METADATA_KEY, json.dumps(metadata, allow_nan=False)
    onnx.checker.check_model(proto)
    return proto.SerializeToString()


def quantize_int8(model_bytes: bytes) -> bytes:
    """ONNX Runtime's dynamic int8 quantisation of a float32 graph from `onnx_bytes`.

    The weights of every MatMul/Gemm with a constant weight become int8, one scale per output
    channel (``per_channel``) on 7 bits (``reduce_range``); activations are quantised to uint8
    per call. Without reduce_range, CPUs without AVX-512 VNNI saturate the int8 products
    (u8 x s8 pairs summed in 16 bits) and the model's test MAE rose 27 % here; per-channel
    scales without it, 114 %. Attention products of two activations stay float32.
    """
    import logging
    import tempfile

    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    class _NoPreprocessHint(logging.Filter):
        # quantize_dynamic logs a hint to run ONNX Runtime's shape pre-processing on the root
        # logger; it does not apply to this graph (all shapes are known) and is not a warning
        # for PROACT's user.
        def filter(self, record: logging.LogRecord) -> bool:
            return "pre-processing before quantization" not in record.getMessage()

    hint_filter = _NoPreprocessHint()
    root = logging.getLogger()
    root.addFilter(hint_filter)
    try:
        with tempfile.TemporaryDirectory(prefix="proact-int8-") as tmp:
            out = Path(tmp) / "int8.onnx"
            quantize_dynamic(
                onnx.load_from_string(model_bytes),
                out,
                per_channel=True,
                reduce_range=True,
                weight_type=QuantType.QInt8,
            )
            return out.read_bytes()
    finally:
        root.removeFilter(hint_filter)


def export_onnx(checkpoint_dir: str | Path, out_path: str | Path, opset: int = ONNX_OPSET) -> Path:
    """Export the checkpoint in `checkpoint_dir` (a training run) to the ONNX file `out_path`."""
    from proact.learning.checkpoint import load_checkpoint
    from proact.learning.normalization import Normalization, NormalizedModel

    model, config = load_checkpoint(checkpoint_dir)
    if "normalization" not in config:
        raise DataFileError(
            f"checkpoint {checkpoint_dir} has no normalisation statistics in its config.json"
        )
    wrapped = NormalizedModel(model, Normalization.from_dict(config["normalization"]))
    data = onnx_bytes(wrapped, model.cfg, opset=opset, metadata=config)
    out_path = Path(out_path)
    write_bytes(out_path, data)
    return out_path


def read_onnx_metadata(path: str | Path) -> dict[str, Any]:
    """The ``proact.config`` metadata of an exported file."""
    import onnx

    proto = onnx.load(str(path), load_external_data=False)
    for entry in proto.metadata_props:
        if entry.key == METADATA_KEY:
            return json.loads(entry.value)
    raise DataFileError(
        f"{path} has no {METADATA_KEY!r} metadata (not exported by proact export onnx)"
    )
