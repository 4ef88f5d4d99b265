"""Teacher-forced accuracy by token class (`teacher_forcing`): which characters are names, which mention is
first, how tokens are classed, and a report over a model that reports a perfect and a poor policy apart."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from planner.goals import GoalSpec
from scenes.reader import load_scene
from tgpo_embodied.policy.models import build_tiny_model, train_tokenizer
from tgpo_embodied.policy.prompt import corpus_texts
from tgpo_embodied.policy.teacher_forcing import TOKEN_CLASSES, name_spans, teacher_forced_report, token_classes
from tgpo_embodied.task import Task

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "coffee_scene.json"
OUTPUT = (ROOT / "examples" / "coffee_output.txt").read_text(encoding="utf-8")
SMALL = {"hidden_size": 32, "num_hidden_layers": 2, "num_attention_heads": 2, "num_key_value_heads": 1,
         "intermediate_size": 64, "max_position_embeddings": 1024}


def test_name_spans_find_glued_names_longest_first_and_mark_first_mentions():
    text = "1. Pick_up_mug_12_from_kitchen_counter_4\n   Subtask goal: ['(holding agent_0 mug_12)'] mug_1"
    spans = name_spans(text, ["mug_12", "mug_1", "kitchen_counter_4", "counter_4", "agent_0", "sink"])
    found = [(text[s.start:s.end], text[s.number_start:s.end], s.first) for s in spans]
    assert found == [("mug_12", "_12", True), ("kitchen_counter_4", "_4", True), ("agent_0", "_0", True),
                     ("mug_12", "_12", False), ("mug_1", "_1", True)]


def test_token_classes_by_last_character():
    text = "Pick_up_mug_12 mug_12"
    spans = name_spans(text, ["mug_12"])
    offsets = [(0, 8), (8, 11), (11, 14), (14, 15), (15, 18), (18, 21), (21, 21)]
    assert token_classes(offsets, spans) == ["format", "first type", "first number", "format", "repeat type",
                                             "repeat number", "format"]


@pytest.fixture(scope="module")
def task() -> Task:
    return Task(id="t", category="complex", instruction="Bring my book and glasses, make me a coffee.",
                scene=load_scene(SCENE), goal=GoalSpec.from_json({"conditions": []}), reference_output=OUTPUT)


def test_report_rises_when_the_model_has_learned_the_task(task):
    tokenizer = train_tokenizer(corpus_texts([(task.instruction, task.scene, OUTPUT)]), vocab_size=600)
    torch.manual_seed(0)
    model = build_tiny_model(tokenizer, **SMALL)
    before = teacher_forced_report(model, tokenizer, [task])
    assert set(before["classes"]) == set(TOKEN_CLASSES) and before["tasks"] == 1
    assert before["classes"]["first type"]["tokens"] > 0 and before["classes"]["repeat number"]["tokens"] > 0
    # memorise the one example: every class's accuracy must then rise to (nearly) 1
    from tgpo_embodied.policy.prompt import build_prompt, completion_text, encode_example

    prompt_ids, completion_ids = encode_example(tokenizer, build_prompt(task.instruction, task.scene, tokenizer),
                                                completion_text(OUTPUT))
    ids = torch.tensor([prompt_ids + completion_ids])
    labels = torch.tensor([[-100] * len(prompt_ids) + completion_ids])
    optimiser = torch.optim.AdamW(model.parameters(), lr=3e-3)
    model.train()
    for _ in range(120):
        optimiser.zero_grad()
        model(input_ids=ids, labels=labels).loss.backward()
        optimiser.step()
    after = teacher_forced_report(model, tokenizer, [task])
    assert after["first_mentions_exact"] > before["first_mentions_exact"]
    for cls in ("format", "first type", "repeat type"):
        assert after["classes"][cls]["accuracy"] >= 0.8 > before["classes"][cls]["accuracy"], cls
        assert after["classes"][cls]["nll"] < before["classes"][cls]["nll"] / 5, cls
    assert model.training  # the report leaves the mode as it found it
