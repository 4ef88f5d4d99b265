"""Depth expansion: where the copies go, the grown model's outputs equal the original's, and it trains."""

from __future__ import annotations

import pytest
import torch

from tgpo_embodied.policy.models import build_tiny_model
from tgpo_embodied.training.depth_expansion import ExpansionError, expand_depth, layer_sources

SMALL = {"hidden_size": 32, "num_hidden_layers": 2, "num_attention_heads": 2, "num_key_value_heads": 1,
         "intermediate_size": 64}


def test_each_group_of_layers_is_followed_by_a_copy_of_its_last():
    assert layer_sources(4, 8) == [(0, False), (0, True), (1, False), (1, True), (2, False), (2, True),
                                   (3, False), (3, True)]
    assert layer_sources(4, 6) == [(0, False), (1, False), (1, True), (2, False), (3, False), (3, True)]
    assert layer_sources(2, 5) == [(0, False), (0, True), (1, False), (1, True), (1, True)]
    assert layer_sources(3, 3) == [(0, False), (1, False), (2, False)]
    with pytest.raises(ExpansionError, match="fewer than the model's 4 layers"):
        layer_sources(4, 3)


def _small_model(tokenizer):
    return build_tiny_model(tokenizer, seed=3, **SMALL).eval()


def test_the_grown_model_computes_the_same_logits(tokenizer, scene):
    model = _small_model(tokenizer)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    grown = expand_depth(model, 4)
    assert grown.config.num_hidden_layers == 4 and len(grown.model.layers) == 4
    assert len(grown.config.layer_types) == 4
    ids = torch.tensor([tokenizer("in kitchen_1: mug_12 is_clean")["input_ids"]])
    with torch.no_grad():
        torch.testing.assert_close(grown(ids).logits, model(ids).logits, rtol=1e-5, atol=1e-5)
    # the copies start silent: both output projections zero, their other weights their source layer's
    for j in (1, 3):
        layer = grown.model.layers[j]
        assert not layer.self_attn.o_proj.weight.any() and not layer.mlp.down_proj.weight.any()
        torch.testing.assert_close(layer.self_attn.q_proj.weight, model.model.layers[j // 2].self_attn.q_proj.weight)
    for key, value in model.state_dict().items():  # the original is left as it was
        torch.testing.assert_close(value, before[key])
    assert expand_depth(model, 2) is model
    with pytest.raises(ExpansionError, match="only Qwen2"):
        expand_depth(torch.nn.Linear(2, 2), 4)


def test_training_the_grown_model_moves_its_copies_and_lowers_the_loss(tokenizer, reference):
    torch.manual_seed(0)
    grown = expand_depth(_small_model(tokenizer), 4).train()
    ids = torch.tensor([tokenizer(reference)["input_ids"][:96]])
    optimiser = torch.optim.AdamW(grown.parameters(), lr=3e-3)
    losses = []
    for _ in range(12):
        loss = grown(ids, labels=ids).loss
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0]
    assert grown.model.layers[1].self_attn.o_proj.weight.abs().sum() > 0
    assert grown.model.layers[3].mlp.down_proj.weight.abs().sum() > 0
