"""Depth expansion: a trained Qwen2 policy with more layers that starts out computing the same function.

A trained model may be too small for its task; training a larger one from scratch costs the whole recipe
again (hours on 2 CPU cores). (For the tiny tier it was not the limit: grown from 4 to 8 layers, its training
loss stayed the 4-layer run's, and most of its test gap is unseen wording; README, "The learned policy".)
Block expansion (LLaMA Pro, Wu et al. 2024) keeps what was learned instead: each added decoder layer is a
copy of the layer before it whose two output projections (attention `o_proj`, MLP `down_proj`) are zero, so
it adds nothing to the residual stream until training moves them. The expanded model's logits equal the
original's, and continued SFT can put the new layers to use.
"""

from __future__ import annotations

from typing import Any

import torch

#: The projections whose output is added to the residual stream; zero in a fresh copy.
_OUTPUT_PROJECTIONS = ("self_attn.o_proj.weight", "mlp.down_proj.weight")


class ExpansionError(ValueError):
    """The model cannot be expanded to the requested depth."""


def layer_sources(layers: int, target: int) -> list[tuple[int, bool]]:
    """For each layer of the expanded model, (the original layer it copies, whether it is an added copy).

    The `added = target - layers` copies are spread evenly: original layer `i` is followed by
    `(i + 1) * added // layers - i * added // layers` copies of itself, so each of `added` equal groups of
    layers ends in a copy of its last (for `target = 2 * layers`, every layer is followed by its own).
    """
    if layers < 1:
        raise ExpansionError(f"the model has {layers} layers")
    if target < layers:
        raise ExpansionError(f"expand_layers: {target} is fewer than the model's {layers} layers")
    added = target - layers
    sources: list[tuple[int, bool]] = []
    for i in range(layers):
        sources.append((i, False))
        sources.extend([(i, True)] * ((i + 1) * added // layers - i * added // layers))
    return sources


def expanded_state(state: dict[str, torch.Tensor], sources: list[tuple[int, bool]]) -> dict[str, torch.Tensor]:
    """The expanded model's state dict from the original's: layer `j` takes its source layer's tensors,
    with the output projections zeroed where it is an added copy; every other tensor is kept."""
    prefix = "model.layers."
    out = {k: v for k, v in state.items() if not k.startswith(prefix)}
    for j, (i, added) in enumerate(sources):
        source = f"{prefix}{i}."
        for key, value in state.items():
            if key.startswith(source):
                name = key[len(source):]
                copy = value.clone()
                if added and name in _OUTPUT_PROJECTIONS:
                    copy.zero_()
                out[f"{prefix}{j}.{name}"] = copy
    return out


def expand_depth(model: Any, target: int) -> Any:
    """A new Qwen2 causal LM with `target` decoder layers made from `model` by block expansion (see the module
    docstring); `model` itself is left as it is. A model that already has `target` layers is returned as is."""
    from transformers import Qwen2ForCausalLM

    if not isinstance(model, Qwen2ForCausalLM):
        raise ExpansionError(f"expand_layers: only Qwen2 models can be expanded, not {type(model).__name__}")
    layers = model.config.num_hidden_layers
    sources = layer_sources(layers, target)
    if target == layers:
        return model
    config = model.config.__class__.from_dict(model.config.to_dict())
    config.num_hidden_layers = target
    if getattr(config, "layer_types", None):
        config.layer_types = [model.config.layer_types[i] for i, _ in sources]
    parameter = next(model.parameters())
    with torch.device(parameter.device):
        grown = Qwen2ForCausalLM(config).to(parameter.dtype)
    grown.load_state_dict(expanded_state(model.state_dict(), sources), strict=True)
    grown.generation_config = model.generation_config
    grown.train(model.training)
    return grown
