"""The encoder's relevance fused into the types a learned policy writes (`policy/relevance.py`)."""

from __future__ import annotations

import math
import re

import pytest
import torch

from tgpo_embodied.policy.relevance import (
    RelevanceTable,
    fuse_relevance,
    instruction_phrases,
    scene_types,
    type_relevance,
)

#: A toy vocabulary: token text -> id.
TOKENS = {"Turn_on_": 0, "Open_": 1, "tv": 2, "table_lamp": 3, "table": 4, "_lamp": 5, "_97": 6, "dish": 7,
          "washer": 8, "wall_lamp": 9}


def table(relevance: dict[str, float], weight: float = 3.0) -> RelevanceTable:
    return RelevanceTable(relevance, weight, TOKENS)


def test_instruction_phrases_keep_content_words_pairs_and_the_sentence() -> None:
    assert instruction_phrases("Turn on the TV, please.") == ["turn", "tv", "turn tv", "Turn on the TV, please."]
    assert instruction_phrases("") == []


def test_scene_types_are_the_names_without_numbers() -> None:
    assert scene_types(["tv_97", "table_lamp_87", "table_lamp_88", "agent_0", "kitchen"]) == ["tv", "table_lamp",
                                                                                              "agent"]


def test_type_relevance_is_the_best_phrase_similarity() -> None:
    vectors = {"tv": [1.0, 0.0], "table lamp": [0.0, 1.0]}

    def encode(texts: list[str]) -> torch.Tensor:
        return torch.tensor([vectors.get(t, [0.0, 0.0]) for t in texts])

    rel = type_relevance("tv", ["tv", "table_lamp"], encode)
    assert rel == pytest.approx({"tv": 1.0, "table_lamp": 0.0})


def test_candidates_after_a_glued_verb_are_the_tokens_that_start_a_type() -> None:
    ids, values = table({"tv": 0.9, "table_lamp": 0.2}).candidates("1. Turn_on_")
    got = dict(zip(ids, values, strict=True))
    assert got == pytest.approx({TOKENS["tv"]: 0.9, TOKENS["table_lamp"]: 0.2, TOKENS["table"]: 0.2})


def test_candidates_inside_a_type_continue_it() -> None:
    ids, values = table({"table_lamp": 0.2, "tv": 0.9}).candidates("1. Turn_on_table")
    assert dict(zip(ids, values, strict=True)) == pytest.approx({TOKENS["_lamp"]: 0.2})
    # an argument position (after a space) starts a name from scratch
    ids, _ = table({"dishwasher": 0.9}).candidates("['(is_open ")
    assert ids == [TOKENS["dish"]]


def test_fusion_moves_mass_between_types_and_keeps_the_rest() -> None:
    scores = torch.full((len(TOKENS),), float("-inf"))
    scores[TOKENS["tv"]], scores[TOKENS["table_lamp"]], scores[TOKENS["_97"]] = 0.0, 2.0, 1.0
    rel = table({"tv": 1.0, "table_lamp": 0.0}, weight=3.0)
    fused = fuse_relevance(scores, "1. Turn_on_", rel)
    before = torch.log_softmax(scores, dim=-1)
    # the types' total probability is unchanged, the other token's log-probability too
    names = [TOKENS["tv"], TOKENS["table_lamp"]]
    assert torch.logsumexp(fused[names], 0).item() == pytest.approx(torch.logsumexp(before[names], 0).item())
    assert fused[TOKENS["_97"]].item() == pytest.approx(before[TOKENS["_97"]].item())
    # and within the types, the encoder's weight x relevance is added: 3 nats towards the tv
    gap_before = (before[TOKENS["table_lamp"]] - before[TOKENS["tv"]]).item()
    gap_after = (fused[TOKENS["table_lamp"]] - fused[TOKENS["tv"]]).item()
    assert gap_before - gap_after == pytest.approx(3.0)
    assert int(torch.argmax(fused)) == TOKENS["tv"]
    assert math.isinf(fused[TOKENS["wall_lamp"]].item())  # masked tokens stay masked


def test_zero_weight_or_no_type_here_leaves_the_scores_alone() -> None:
    scores = torch.randn(len(TOKENS))
    assert torch.equal(fuse_relevance(scores, "1. Turn_on_", table({"tv": 1.0}, weight=0.0)), scores)
    assert torch.equal(fuse_relevance(scores, "1. Turn_on_tv_9", table({"tv": 1.0})), scores)


def test_decoding_with_a_strong_opinion_writes_the_relevant_type(scene, tokenizer):
    """An untrained model under the layout and the scene's names writes whatever types; with the encoder's
    opinion weighted heavily every object it names in a goal atom where a mug may stand is a mug, greedy and
    sampled, and the same call without relevance does not."""
    from tgpo_embodied.policy.generation import generate
    from tgpo_embodied.policy.models import build_tiny_model
    from tgpo_embodied.policy.name_constraint import SceneNames
    from tgpo_embodied.policy.prompt import build_prompt
    from tgpo_embodied.policy.relevance import relevance_table

    torch.manual_seed(0)
    model = build_tiny_model(tokenizer, hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
                             num_key_value_heads=1, intermediate_size=64, max_position_embeddings=4096)
    names = SceneNames.of_scene(scene)
    assert "mug_12" in names.names

    def encode(texts: list[str]) -> torch.Tensor:   # the type "mug" is the one like the instruction's words
        like = {"mug", "bring", "bring mug", "bring me the mug"}
        return torch.tensor([[1.0, 0.0] if t in like else [0.0, 1.0] for t in texts]).reshape(len(texts), 2)

    table = relevance_table("bring me the mug", sorted(names.names), tokenizer, 1000.0, encode=encode)
    assert table.relevance["mug"] == pytest.approx(1.0) and table.relevance["sink"] == pytest.approx(0.0)
    prompt = build_prompt("bring me the mug", scene, tokenizer)
    # decoding reaches the slot of the object held (the layout and the scene's items leave the model the choice)
    forced = ("### Task Decomposition ###\n1. Pick_up_mug_12\n\n### Subgoal Grounding ###\n1. Pick_up_mug_12\n"
              "   Subtask goal: ['(holding agent_0 ")

    def held(**kwargs: object) -> list[str]:
        outs = generate(model, tokenizer, [prompt], forced_prefixes=[forced], num_samples=8, seed=3,
                        max_new_tokens=12, scene_names=[names], follow_format=True, **kwargs)
        return [re.match(r"[a-z_]*[a-z]", out.generated_text).group(0) for out in outs]

    assert set(held(greedy=False, relevance=[table])) == {"mug"}
    assert set(held(greedy=True, relevance=[table])) == {"mug"}
    assert set(held(greedy=False)) - {"mug"}   # the untrained model alone holds other items too


def test_a_space_merged_into_the_next_argument_starts_a_type_inside_an_atom() -> None:
    """SmolLM2 writes `(is_powered_on table_lamp_87)` as `... on`, ` table`, ...: inside an atom, ` table` after
    the predicate chooses a type; in a trace step it does not."""
    rel = RelevanceTable({"table_lamp": 0.7, "tv": 0.9}, 3.0, TOKENS, spaced={"table": 20, "tv": 21})
    ids, values = rel.candidates("   Subtask goal: ['(is_powered_on")
    assert dict(zip(ids, values, strict=True)) == pytest.approx({20: 0.7, 21: 0.9})
    assert not {20, 21} & set(rel.candidates("1. Turn_on")[0])
