"""The mentions line: which scene nodes an instruction names, and the prompts and checkpoints that carry it."""

from __future__ import annotations

from pathlib import Path

from scenes.graph import Entity, SceneGraph
from scenes.reader import load_scene
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.learned import LearnedPolicy
from tgpo_embodied.policy.mentions import instruction_words, mentioned_names, mentions_line, type_words
from tgpo_embodied.policy.models import build_tiny_model, save_checkpoint
from tgpo_embodied.policy.prompt import build_prompt, card_mentions, split_prompt

ROOT = Path(__file__).resolve().parents[2]
SMALL = {"hidden_size": 32, "num_hidden_layers": 2, "num_attention_heads": 2, "num_key_value_heads": 1,
         "intermediate_size": 64, "max_position_embeddings": 1024}


def house() -> SceneGraph:
    scene = load_scene(ROOT / "examples" / "coffee_scene.json")
    extra = [Entity(name=n) for n in ("desk_lamp_159", "lamp_333", "wall_lamp_36", "wall_lamp_42", "desk_28",
                                      "slippers_95", "glass_7")]
    return SceneGraph(rooms=scene.rooms, furnitures=scene.furnitures, objects=[*scene.objects, *extra],
                      agents=scene.agents, persons=scene.persons, links=scene.links)


def test_words_are_lowercase_singular_and_lose_apostrophes():
    assert instruction_words("Put the Slippers in the child's room, glass?") == [
        "put", "the", "slipper", "in", "the", "child", "room", "glass"]
    assert type_words("slippers_95") == ["slipper"] and type_words("glass_7") == ["glass"]
    assert type_words("desk_lamp_159") == ["desk", "lamp"]


def test_every_node_of_a_named_type_is_listed_and_a_longer_match_hides_the_shorter():
    scene = house()
    assert mentioned_names("Do me a favour and get the desk lamp lit.", scene) == ["desk_lamp_159"]
    assert mentioned_names("Some light from the lamp would be nice.", scene) == ["lamp_333"]
    both = mentioned_names("Turn on the wall lamp, then the lamp on the desk.", scene)
    assert set(both) == {"wall_lamp_36", "wall_lamp_42", "lamp_333", "desk_28"}
    assert mentioned_names("Bring me my slippers and a glass.", scene) == ["slippers_95", "glass_7"]


def test_an_instruction_that_names_no_type_gets_none():
    scene = house()
    assert mentioned_names("I'm thirsty.", scene) == []
    assert mentions_line("I'm thirsty.", scene) == "Mentioned: none"
    assert mentions_line("Light the lamp.", scene) == "Mentioned: lamp_333"


def test_the_line_comes_before_the_instruction_and_the_house_prefix_is_unchanged(tokenizer):
    scene = house()
    plain = build_prompt("Light the lamp.", scene, tokenizer)
    with_line = build_prompt("Light the lamp.", scene, tokenizer, mentions=True)
    assert "Mentioned:" not in plain
    assert with_line.count("\nMentioned: lamp_333\nInstruction: Light the lamp.<|im_end|>") == 1
    assert split_prompt(plain)[0] == split_prompt(with_line)[0]   # tasks of one house still share the scene
    assert "Mentioned: lamp_333" in split_prompt(with_line)[1]
    bare = build_prompt("Light the lamp.", scene, None, mentions=True)
    assert "\nMentioned: lamp_333\n### Instruction ###\nLight the lamp.\n" in bare
    assert split_prompt(bare)[1].startswith("Mentioned: lamp_333")


def test_a_checkpoint_is_prompted_as_its_card_says(tmp_path, tokenizer):
    assert card_mentions({}) is False and card_mentions({"prompt": {"mentions": True}}) is True
    assert card_mentions({"prompt": "odd"}) is False
    model = build_tiny_model(tokenizer, **SMALL)
    request = PolicyRequest(instruction="Light the lamp.", scene=house())
    old = save_checkpoint(model, tokenizer, tmp_path / "old", {"tier": "tiny"})
    new = save_checkpoint(model, tokenizer, tmp_path / "new", {"tier": "tiny", "prompt": {"mentions": True}})
    assert "Mentioned:" not in LearnedPolicy(old, max_new_tokens=4).prompt(request)
    assert "Mentioned: lamp_333" in LearnedPolicy(new, max_new_tokens=4).prompt(request)
    in_memory = LearnedPolicy.from_model(model, tokenizer, "m", mentions=True)
    assert "Mentioned: lamp_333" in in_memory.prompt(request)
