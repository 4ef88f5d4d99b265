"""Attention over one shared prompt prefix for every row of a decoding batch, without a copy per row.

When the decoder samples N answers to one prompt, every row starts from the same prompt cache. Padding those
caches into one batch gives each row its own copy of the prompt's keys and values, and on a CPU most of a step
then goes into attending over (and, with grouped-query attention, re-copying) N identical copies of a
thousand-token house. Here the prompt's keys and values stay one `[1, kv_heads, P, dim]` tensor per layer
(`SharedPrefix`), the batch's cache holds only what each row wrote after it, and attention is computed over both
at once: scores against the prefix (one matrix product for all rows, the rows' queries stacked) and against the
row's own suffix (masked as usual), one softmax over the two, and the two weighted sums added. It is the same
attention, so the same logits up to float rounding (tests/tgpo_embodied/test_fast_decoding.py).

It runs as a transformers attention function (`ATTENTION_NAME`, registered on import with the SDPA mask
builder) that the decoder switches on for the steps of a shared batch (`use_shared_prefix`) and that falls
back to SDPA for any call without a `shared_prefix` argument.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import torch
from transformers import AttentionInterface
from transformers.integrations.sdpa_attention import sdpa_attention_forward
from transformers.masking_utils import AttentionMaskInterface, sdpa_mask

ATTENTION_NAME = "tgpo_shared_prefix"


@dataclass(frozen=True)
class SharedPrefix:
    """A prompt's keys and values per layer, `[1, kv_heads, P, dim]` each, positions 0..P-1."""

    keys: tuple[torch.Tensor, ...]
    values: tuple[torch.Tensor, ...]

    @staticmethod
    def of_cache(cache: Any) -> SharedPrefix:
        """The layers of a one-row `DynamicCache` (not copied: the prefix is only read)."""
        return SharedPrefix(tuple(layer.keys for layer in cache.layers), tuple(layer.values for layer in cache.layers))


def _suffix_allowed(attention_mask: torch.Tensor | None, q_len: int, kv_len: int,
                    device: torch.device) -> torch.Tensor | None:
    """Which suffix positions each query may attend to, [rows or 1, 1, q, kv] bool (None: all)."""
    if attention_mask is None:   # the mask builder skipped it: plain causal within the suffix
        if q_len == 1:
            return None
        query = torch.arange(kv_len - q_len, kv_len, device=device)[:, None]
        return (torch.arange(kv_len, device=device)[None, :] <= query)[None, None]
    mask = attention_mask[..., -q_len:, -kv_len:]
    if mask.dtype == torch.bool:
        return mask
    return mask > torch.finfo(mask.dtype).min / 2   # an additive mask: 0 where allowed


def shared_prefix_attention(module: torch.nn.Module, query: torch.Tensor, key: torch.Tensor, value: torch.Tensor,
                            attention_mask: torch.Tensor | None, dropout: float = 0.0, scaling: float | None = None,
                            shared_prefix: SharedPrefix | None = None, **kwargs: Any) -> tuple[torch.Tensor, None]:
    """Attention of `query` [B, heads, q, dim] over the shared prefix and the rows' own `key`/`value`
    [B, kv_heads, S, dim]; without `shared_prefix`, SDPA as usual."""
    if shared_prefix is None:
        return sdpa_attention_forward(module, query, key, value, attention_mask, dropout=dropout, scaling=scaling,
                                      **kwargs)
    rows, heads, q_len, dim = query.shape
    layer = int(module.layer_idx)
    prefix_keys, prefix_values = shared_prefix.keys[layer][0], shared_prefix.values[layer][0]   # [g, P, dim]
    groups = prefix_keys.shape[0]
    grouped = query.reshape(rows, groups, heads // groups, q_len, dim)
    scale = scaling if scaling is not None else dim ** -0.5
    on_prefix = torch.einsum("bgrqd,gpd->bgrqp", grouped, prefix_keys) * scale
    on_suffix = torch.einsum("bgrqd,bgsd->bgrqs", grouped, key) * scale
    allowed = _suffix_allowed(attention_mask, q_len, key.shape[2], query.device)
    if allowed is not None:
        on_suffix = on_suffix.masked_fill(~allowed[:, :, None], float("-inf"))
    weights = torch.softmax(torch.cat([on_prefix, on_suffix], dim=-1).float(), dim=-1).to(query.dtype)
    n = prefix_keys.shape[1]
    out = (torch.einsum("bgrqp,gpd->bgrqd", weights[..., :n], prefix_values)
           + torch.einsum("bgrqs,bgsd->bgrqd", weights[..., n:], value))
    return out.reshape(rows, heads, q_len, dim).transpose(1, 2).contiguous(), None


AttentionInterface.register(ATTENTION_NAME, shared_prefix_attention)
AttentionMaskInterface.register(ATTENTION_NAME, sdpa_mask)


def supports_shared_prefix(model: Any) -> bool:
    """Whether the model runs its attention through transformers' attention functions (SDPA now), so that the
    shared-prefix function can stand in for it."""
    return getattr(model.config, "_attn_implementation", None) in ("sdpa", ATTENTION_NAME)


@contextlib.contextmanager
def use_shared_prefix(model: Any) -> Iterator[None]:
    """The model's attention is `shared_prefix_attention` inside the block (SDPA for calls without a prefix)."""
    config = model.config
    before = config._attn_implementation
    config._attn_implementation = ATTENTION_NAME
    try:
        yield
    finally:
        config._attn_implementation = before


__all__ = ["ATTENTION_NAME", "SharedPrefix", "shared_prefix_attention", "supports_shared_prefix",
           "use_shared_prefix"]
