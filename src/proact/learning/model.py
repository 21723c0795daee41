r"""The object-twist prediction model of paper §IV-A.

.. math::
    \hat{\xi}^o_{t+1:t+K} = F(T^o_{t-T+1:t}, \xi^o_{t-T+1:t}, \mathcal{P}_t)

Tokens (batch first):

- history: each 13-D state ``[x, y, z, qx, qy, qz, qw, v_x, v_y, v_z, w_x, w_y, w_z]`` (pose in the
  current object frame, body twist) -> ``Linear(13, d_model)`` + learned positional embedding,
- path: each 2-D point of the local reference path (current object frame, m)
  -> ``Linear(2, d_model)`` + its own learned positional embedding,
- query: ``K`` learned tokens, one per future step, + their own learned positional embedding.

The ``T + P + K`` tokens pass through ``n_layers`` transformer encoder layers (``n_heads`` heads,
``d_ff`` feedforward, post-norm, ReLU: ``nn.TransformerEncoderLayer``); a linear head maps the
``K`` encoded query tokens to ``K x 6`` twists
(linear m/s, angular rad/s; in the normalised units of `proact.learning.normalization`).
Paper values: d_model 256, 8 heads, 4 layers, 512-D feedforward.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any, cast

import torch
import torch.nn.functional as F
from torch import nn

from proact.errors import InputError

# Bump when a change to TwistTransformer makes older weights mean something else
# (token order, head layout, ...); checkpoints record it and refuse to load across versions.
MODEL_CODE_VERSION = 1


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the twist transformer. Defaults are the paper's model (§IV-A).

    history: T, number of past object states (20 Hz steps). horizon: K, predicted twists.
    path_points: P, points of the local reference path (0.1 m apart).
    """

    history: int = 60
    horizon: int = 20
    path_points: int = 30
    d_model: int = 256
    n_heads: int = 8
    n_layers: int = 4
    d_ff: int = 512
    dropout: float = 0.1
    state_dim: int = 13
    path_dim: int = 2
    out_dim: int = 6

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "dropout":
                if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
                    raise InputError(f"ModelConfig.dropout must be in [0, 1), got {value!r}")
            elif not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
                raise InputError(f"ModelConfig.{f.name} must be a positive integer, got {value!r}")
        if self.d_model % self.n_heads:
            raise InputError(
                f"ModelConfig.d_model ({self.d_model}) must be divisible by "
                f"n_heads ({self.n_heads})"
            )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        """Inverse of `to_dict`; unknown or missing keys are an error (config from other code)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        missing = sorted(names - set(d))
        if unknown or missing:
            raise InputError(
                f"model config does not match this code: unknown keys {unknown}, "
                f"missing keys {missing}"
            )
        return cls(**d)


class TwistTransformer(nn.Module):
    """Transformer encoder over history, path and query tokens -> K future body twists."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.state_proj = nn.Linear(cfg.state_dim, d)
        self.path_proj = nn.Linear(cfg.path_dim, d)
        self.query_tokens = nn.Parameter(torch.empty(cfg.horizon, d))
        # Separate learned positional embeddings per token group (paper: history, path, query).
        self.pos_history = nn.Parameter(torch.empty(cfg.history, d))
        self.pos_path = nn.Parameter(torch.empty(cfg.path_points, d))
        self.pos_query = nn.Parameter(torch.empty(cfg.horizon, d))
        # Independently initialised layers (nn.TransformerEncoder would start all from one copy).
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(
                d_model=d,
                nhead=cfg.n_heads,
                dim_feedforward=cfg.d_ff,
                dropout=cfg.dropout,
                batch_first=True,
            )
            for _ in range(cfg.n_layers)
        )
        self.head = nn.Linear(d, cfg.out_dim)
        # Training goes through `_layer_train` (same function, faster); False: the modules' own
        # forward (what `proact bench train --compare` measures as the baseline).
        self.fast_train = True
        # `_layer_train` re-implements exactly this layer kind: post-norm, batch first, ReLU.
        assert all(
            not lay.norm_first and lay.self_attn.batch_first and lay.activation is F.relu
            for lay in self.encoder_layers
        )
        for p in (self.query_tokens, self.pos_history, self.pos_path, self.pos_query):
            nn.init.normal_(p, std=0.02)

    @property
    def encoder_layers(self) -> Sequence[nn.TransformerEncoderLayer]:
        """`layers` as what they are (nn.ModuleList types its items as plain modules)."""
        return cast("Sequence[nn.TransformerEncoderLayer]", self.layers)

    def forward(self, state: torch.Tensor, path: torch.Tensor) -> torch.Tensor:
        """state (B, T, 13), path (B, P, 2) -> twists (B, K, 6)."""
        cfg = self.cfg
        if state.dim() != 3 or tuple(state.shape[1:]) != (cfg.history, cfg.state_dim):
            raise ValueError(
                f"state must be (B, {cfg.history}, {cfg.state_dim}), got {tuple(state.shape)}"
            )
        if path.dim() != 3 or tuple(path.shape[1:]) != (cfg.path_points, cfg.path_dim):
            raise ValueError(
                f"path must be (B, {cfg.path_points}, {cfg.path_dim}), got {tuple(path.shape)}"
            )
        batch = state.shape[0]
        history_tokens = self.state_proj(state) + self.pos_history
        path_tokens = self.path_proj(path) + self.pos_path
        query = (self.query_tokens + self.pos_query).unsqueeze(0).expand(batch, -1, -1)
        x = torch.cat((history_tokens, path_tokens, query), dim=1)
        layers = self.encoder_layers
        if self.fast_train and self.training and torch.is_grad_enabled():
            # Training: the same layers through `_layer_train` (same function, cheaper on CPU).
            for layer in layers[:-1]:
                x = _layer_train(layer, x)
            return self.head(_layer_train(layers[-1], x, cfg.horizon))
        for layer in layers[:-1]:
            x = layer(x)
        return self.head(_encode_queries(layers[-1], x, cfg.horizon))


def _encode_queries(
    layer: nn.TransformerEncoderLayer, x: torch.Tensor, n_query: int
) -> torch.Tensor:
    """``layer(x)[:, -n_query:]`` computed only where it is used.

    Only the query tokens' outputs of the last layer reach the head, so its attention queries,
    feedforward and norms run on the K query positions while keys and values still cover all
    T + P + K tokens: the same function as the full layer (post-norm, ReLU, the layer's own
    weights and dropouts) at about 40 % of the last layer's cost.
    """
    q = x[:, -n_query:]
    h = layer.norm1(q + layer.dropout1(layer.self_attn(q, x, x, need_weights=False)[0]))
    ff = layer.linear2(layer.dropout(layer.activation(layer.linear1(h))))
    return layer.norm2(h + layer.dropout2(ff))


def _dropout(x: torch.Tensor, p: float) -> torch.Tensor:
    """Training dropout: keep each element with probability 1 − p, scaled by 1 / (1 − p).

    The distribution of ``F.dropout`` (a uniform draw u >= p keeps, P = 1 − p), from
    ``torch.rand_like`` instead of ``bernoulli_``, which on CPU is ~2x slower per element here;
    the masks differ from F.dropout's for the same seed, not in distribution.
    """
    if p == 0.0:
        return x
    return x * torch.rand_like(x).ge_(p).mul_(1.0 / (1.0 - p))


def _layer_train(
    layer: nn.TransformerEncoderLayer, x: torch.Tensor, n_query: int | None = None
) -> torch.Tensor:
    """Training forward of a post-norm ReLU encoder layer, ``layer(x)`` (or its last `n_query`
    rows).

    The same function as ``nn.TransformerEncoderLayer.forward`` in training mode -- packed
    q/k/v projection with the layer's ``in_proj`` weights, softmax(q k^T / sqrt(d_head)) with
    dropout on the attention weights, ``out_proj``, residual + norm1, ReLU feedforward,
    residual + norm2, the layer's dropout probabilities -- without the generic
    ``nn.MultiheadAttention`` path, which on CPU with attention dropout falls back to SDPA's
    math kernel and its masked-softmax checks, and with `_dropout`'s cheaper masks. Measured
    ~20 % less CPU time per training step of the paper-size model (docs/model.md, "Training
    speed"); `tests/test_training.py` checks it equals the module's forward (values and gradients)
    without dropout, and `_dropout`'s keep rate and scale.
    With `n_query`, only the last `n_query` tokens are queried (see `_encode_queries`).
    """
    attn = layer.self_attn
    batch, length, d = x.shape
    heads = attn.num_heads
    d_head = d // heads
    w_in, b_in = attn.in_proj_weight, attn.in_proj_bias
    if n_query is None:
        residual = x
        qkv = F.linear(x, w_in, b_in).view(batch, length, 3, heads, d_head).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]  # (B, H, L, d_head)
    else:
        residual = x[:, -n_query:]
        q = (
            F.linear(residual, w_in[:d], b_in[:d])
            .view(batch, n_query, heads, d_head)
            .transpose(1, 2)
        )
        kv = (
            F.linear(x, w_in[d:], b_in[d:])
            .view(batch, length, 2, heads, d_head)
            .permute(2, 0, 3, 1, 4)
        )
        k, v = kv[0], kv[1]
    weights = torch.matmul(q * (1.0 / math.sqrt(d_head)), k.transpose(-2, -1)).softmax(dim=-1)
    o = torch.matmul(_dropout(weights, attn.dropout), v).transpose(1, 2).reshape(batch, -1, d)
    h = layer.norm1(residual + _dropout(attn.out_proj(o), layer.dropout1.p))
    ff = layer.linear2(_dropout(layer.activation(layer.linear1(h)), layer.dropout.p))
    return layer.norm2(h + _dropout(ff, layer.dropout2.p))


def count_parameters(model: nn.Module) -> int:
    """Number of trainable scalars."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
