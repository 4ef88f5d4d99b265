"""The compact scene format (`prompt.serialize_scene(..., "compact")`): every node by its exact name, what it
keeps read back by `parse_compact_scene` and by an independent reader written here, the prompt plumbing and the
model card key (all fast, CPU; no timings)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from scenes.graph import Actor, Entity, Link, SceneGraph
from scenes.procedural import generate_household
from scenes.reader import load_scene
from tgpo_embodied.policy.models import CARD_FILE, SMOLLM2_NAME, cache_dir, load_tokenizer
from tgpo_embodied.policy.prompt import (
    COMPACT_WORDS,
    SCENE_FORMATS,
    build_messages,
    build_prompt,
    card_mentions,
    card_scene_format,
    count_nodes,
    encode_prompt,
    parse_compact_scene,
    plain_prompt,
    serialize_scene,
    split_prompt,
    tokens_per_node,
    user_message,
)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_SCENE = ROOT / "examples" / "coffee_scene.json"
SHIPPED = ROOT / "checkpoints" / "tgpo-tiny-sft"
INSTRUCTION = "Bring my book and glasses, make me a coffee, and give me some light."
DEMO_SCENE = "scene_graph_3"  # types that differ from the names, objects without is_clean, object-in-object


@pytest.fixture(scope="module")
def coffee() -> SceneGraph:
    return load_scene(EXAMPLE_SCENE)


@pytest.fixture(scope="module")
def demo_scene(tgpo_demo_dir) -> SceneGraph:
    return load_scene(tgpo_demo_dir / "scenes" / f"{DEMO_SCENE}.json")


@pytest.fixture(scope="module")
def houses() -> list[SceneGraph]:
    return [generate_household(seed, nodes) for seed, nodes in ((1, 60), (2, 150), (3, 300))]


def _stem(name: str) -> str:
    return re.sub(r"_[0-9]+$", "", name)


def _facts(graph: SceneGraph) -> dict[str, object]:
    """What the compact format keeps, order-free: nodes (category, type unless the name's stem, states), each
    node's first link, actors."""
    nodes, parents = {}, {}
    for category, section in (("room", graph.rooms), ("furniture", graph.furnitures), ("object", graph.objects)):
        for e in section:
            kind = e.type if e.type is not None and e.type != _stem(e.name) else None
            nodes.setdefault(e.name, (category, kind, dict(e.states)))
    for link in graph.links:
        if link.child in nodes:
            parents.setdefault(link.child, (link.parent, link.kind))
    actors = sorted([(a.name, "agent", a.location, tuple(a.held)) for a in graph.agents]
                    + [(p.name, "person", p.location, tuple(p.held)) for p in graph.persons])
    return {"nodes": nodes, "parents": parents, "actors": actors}


def _true_states(graph: SceneGraph) -> dict[str, set[str]]:
    return {e.name: {k for k, v in e.states.items() if v is True}
            for e in (*graph.rooms, *graph.furnitures, *graph.objects)}


def _structure(text: str) -> dict[str, tuple[str, str] | None]:
    """An independent reader of the structure only: node -> (parent, link kind), None at a root. Names are the
    tokens that are neither a state word nor sigil-marked nor a bracket (this data has no quoted names)."""
    words = {w for w, _ in COMPACT_WORDS} | {"dirty", "unclean"}
    out: dict[str, tuple[str, str] | None] = {}
    for line in text.splitlines():
        tokens = line.split()
        if len(tokens) > 1 and tokens[1] == "at":
            continue  # an actor
        groups: list[tuple[str, str]] = []
        owner: list[str] = []  # the node each open group belongs to
        root, last, after_colon = tokens[0].rstrip(":"), None, False
        for token in tokens:
            colon = not after_colon and token.endswith(":")
            token = token[:-1] if colon else token
            if token.endswith("["):
                groups.append((last, token[:-1]))
                owner.append(last)
            elif token == "]":
                groups.pop()
                last = owner.pop()
            elif token and token not in words and token[0] not in "@:^+!-":
                out[token] = groups[-1] if groups else ((root, "in") if after_colon else None)
                last = token
            after_colon = after_colon or colon
    return out


# --------------------------------------------------------------------------- every node, by its exact name

def test_every_node_once_by_its_exact_name(coffee, houses):
    for graph in (coffee, *houses):
        tokens = serialize_scene(graph, "compact").split()
        names = [e.name for e in (*graph.rooms, *graph.furnitures, *graph.objects, *graph.agents, *graph.persons)]
        for name in names:
            assert tokens.count(name) + tokens.count(name + ":") >= 1, name
        structure = _structure(serialize_scene(graph, "compact"))
        assert set(structure) == {e.name for e in (*graph.rooms, *graph.furnitures, *graph.objects)}


def test_every_demo_node_present(tgpo_demo_dir):
    for path in sorted((tgpo_demo_dir / "scenes").glob("*.json")):
        graph = load_scene(path)
        text = serialize_scene(graph, "compact")
        assert set(_structure(text)) == {e.name for e in (*graph.rooms, *graph.furnitures, *graph.objects)}, path
        assert _facts(parse_compact_scene(text)) == _facts(graph), path


def test_independent_reader_gets_parents_and_kinds(coffee, houses):
    for graph in (coffee, *houses):
        structure = _structure(serialize_scene(graph, "compact"))
        for name, link in structure.items():
            parent = graph.parent(name)
            assert link == ((parent.parent, parent.kind) if parent is not None else None), name


def test_independent_reader_on_a_demo_scene(demo_scene):
    structure = _structure(serialize_scene(demo_scene, "compact"))
    for name, link in structure.items():
        parent = demo_scene.parent(name)
        assert link == ((parent.parent, parent.kind) if parent is not None else None), name


# --------------------------------------------------------------------------- read back: parse_compact_scene

def test_round_trip_coffee_scene(coffee):
    back = parse_compact_scene(serialize_scene(coffee, "compact"))
    assert _facts(back) == _facts(coffee)
    assert _true_states(back) == _true_states(coffee)


def test_round_trip_demo_scene(demo_scene):
    back = parse_compact_scene(serialize_scene(demo_scene, "compact"))
    assert _facts(back) == _facts(demo_scene)
    assert _true_states(back) == _true_states(demo_scene)


def test_round_trip_generated_houses(houses):
    for graph in houses:
        assert _facts(parse_compact_scene(serialize_scene(graph, "compact"))) == _facts(graph)


def test_coffee_scene_text(coffee):
    lines = serialize_scene(coffee, "compact").splitlines()
    assert lines[0].startswith("kitchen_1: kitchen_counter_4 :counter on[ mug_12 ")
    assert "refrigerator_5 closed powered in[ milk_carton_14 openable ]" in lines[0]
    assert lines[-2:] == ["agent_0 at bedroom_3", "person_0 at living_room_2"]
    assert serialize_scene(load_scene(EXAMPLE_SCENE), "compact") == "\n".join(lines)  # deterministic


def _odd_graph() -> SceneGraph:
    """Everything the format has a rule for: names that must be quoted, odd types and states, a room without
    the room default, an orphan, a cycle, a root's `on` children, an object straight in a room, held things."""
    rooms = [Entity("hall_1", None, {"is_clean": True, "require_floor_cleaner": True}),
             Entity("cellar 2", "cellar", {"is_clean": False}),          # a space; no require_floor_cleaner
             Entity("open", None, {"require_floor_cleaner": False})]       # a reserved word; no is_clean
    furniture = [Entity("shelf_3", "bookshelf", {"is_clean": True, "can_be_opened": True, "is_open": True}),
                 Entity("-bench_4", "bench [old]", {}),                   # a leading sigil, brackets in the type
                 Entity("desk_5:", None, {"is_clean": True, "is_powered_on": False, "colour": "red"}),
                 Entity("ghost_6", None, {"is_clean": True}),             # parent not in the graph
                 Entity("loop_a_7", None, {"is_clean": 1}), Entity("loop_b_8", None, {"is_clean": True})]
    objects = [Entity("cup_9", "mug", {"is_clean": True, "is_filled": True, "odd=key": True}),
               Entity('say "hi"_10', None, {"is_clean": True}),
               Entity("lamp_11", None, {"is_clean": True, "is_powerable": True}),
               Entity("rug_12", None, {"is_clean": True}),                # an object straight in a room
               Entity("box_13", None, {"is_clean": True, "is_receptacle": True}),
               Entity("pen_14", None, {"is_clean": True}), Entity("coin_15", None, {"is_clean": True})]
    links = [Link("hall_1", "shelf_3", "in"), Link("hall_1", "-bench_4", "on"), Link("cellar 2", "desk_5:", "in"),
             Link("attic_99", "ghost_6", "in"), Link("loop_b_8", "loop_a_7", "in"), Link("loop_a_7", "loop_b_8", "on"),
             Link("shelf_3", "cup_9", "on"), Link("shelf_3", 'say "hi"_10', "in"), Link("shelf_3", "lamp_11", "on"),
             Link("open", "rug_12", "in"), Link("desk_5:", "box_13", "on"), Link("box_13", "pen_14", "in"),
             Link("box_13", "coin_15", "odd kind"), Link("hall_1", "shelf_3", "on")]  # a second link: dropped
    return SceneGraph(rooms=rooms, furnitures=furniture, objects=objects,
                      agents=[Actor("agent_0", "hall_1", ("pen_14",)), Actor("person_bot", "hall_1")],
                      persons=[Actor("guest", "shelf_3", ("cup_9", "coin_15"))], links=links)


def test_round_trip_of_everything_the_format_has_a_rule_for():
    graph = _odd_graph()
    text = serialize_scene(graph, "compact")
    back = parse_compact_scene(text)
    assert _facts(back) == _facts(graph)
    assert '"cellar 2"' in text and '"open"' in text and '"-bench_4"' in text and '"desk_5:"' in text
    assert "^in:attic_99" in text and "rug_12 @object" in text and '"odd kind"[' in text
    assert "guest @person at shelf_3 holds cup_9 coin_15" in text and "person_bot @agent at hall_1" in text
    assert "[ ]" not in text  # the cycle: loop_a_7 starts the line, so loop_b_8 has no children left


def test_deep_tree_does_not_recurse():
    depth = 5000
    objects = [Entity(f"box_{i}", None, {"is_clean": True}) for i in range(depth)]
    links = [Link("room_0", "box_0", "in"), *(Link(f"box_{i}", f"box_{i + 1}", "in") for i in range(depth - 1))]
    graph = SceneGraph(rooms=[Entity("room_0", None, {"is_clean": True, "require_floor_cleaner": True})],
                       objects=objects, links=links)
    text = serialize_scene(graph, "compact")
    assert text.count("in[") == depth - 1
    assert _facts(parse_compact_scene(text)) == _facts(graph)


def test_malformed_text_raises():
    for text in ("kitchen_1: a on[ b", "kitchen_1 a", "kitchen_1: ] a", "on[ a ]:", "kitchen_1: a @agent"):
        with pytest.raises(ValueError):
            parse_compact_scene(text)


# --------------------------------------------------------------------------- the prompt and the model card

def test_tree_stays_the_default(coffee):
    assert serialize_scene(coffee) == serialize_scene(coffee, "tree") != serialize_scene(coffee, "compact")
    assert user_message(INSTRUCTION, coffee) == user_message(INSTRUCTION, coffee, scene_format="tree")
    assert plain_prompt(INSTRUCTION, coffee) == plain_prompt(INSTRUCTION, coffee, scene_format="tree")
    assert SCENE_FORMATS == ("tree", "compact")
    with pytest.raises(ValueError, match="tree, compact"):
        serialize_scene(coffee, "json")


def test_compact_prompts_share_the_house_prefix(coffee, tokenizer):
    compact = serialize_scene(coffee, "compact")
    messages = build_messages(INSTRUCTION, coffee, scene_format="compact")
    assert compact in messages[1]["content"] and messages[1]["content"].endswith(INSTRUCTION)
    for tok in (None, tokenizer):
        first = build_prompt(INSTRUCTION, coffee, tok, scene_format="compact")
        second = build_prompt("Turn on the lamp.", coffee, tok, scene_format="compact")
        (p1, t1), (p2, _) = split_prompt(first), split_prompt(second)
        assert p1 == p2 and p1.rstrip("\n").endswith(compact) and p1 + t1 == first and INSTRUCTION in t1
        mentioned = build_prompt(INSTRUCTION, coffee, tok, mentions=True, scene_format="compact")
        assert split_prompt(mentioned)[0] == p1
    ids = encode_prompt(tokenizer, build_prompt(INSTRUCTION, coffee, tokenizer, scene_format="compact"))
    prefix, task = split_prompt(build_prompt(INSTRUCTION, coffee, tokenizer, scene_format="compact"))
    assert ids == (tokenizer(prefix, add_special_tokens=False)["input_ids"]
                   + tokenizer(task, add_special_tokens=False)["input_ids"])


def test_card_scene_format():
    assert card_scene_format({}) == "tree"
    assert card_scene_format({"prompt": {"mentions": True}}) == "tree"
    assert card_scene_format({"prompt": None}) == "tree"
    assert card_scene_format({"prompt": {"scene_format": "compact", "mentions": True}}) == "compact"
    assert card_mentions({"prompt": {"scene_format": "compact", "mentions": True}}) is True
    with pytest.raises(ValueError, match="tree, compact"):
        card_scene_format({"prompt": {"scene_format": "yaml"}})


def test_shipped_card_reads_tree():
    card = json.loads((SHIPPED / CARD_FILE).read_text(encoding="utf-8"))
    assert card_scene_format(card) == "tree"


# --------------------------------------------------------------------------- tokens (counts, no timings)

def test_compact_is_not_longer_for_the_tiny_tokenizer(coffee, houses):
    tiny = load_tokenizer(SHIPPED)
    for graph in (coffee, *houses):
        assert tokens_per_node(graph, tiny, "compact") <= tokens_per_node(graph, tiny, "tree")


def test_compact_reaches_8_tokens_per_node_with_smollm2(houses):
    path = cache_dir() / SMOLLM2_NAME
    if not (path / CARD_FILE).is_file():
        pytest.skip(f"no converted SmolLM2 checkpoint in {path} (models.smollm2_checkpoint() makes it)")
    smol = load_tokenizer(path)
    graphs = list(houses)
    demo = Path(os.environ.get("TGPO_DEMO_DIR", ROOT.parent / "shared" / "fixtures" / "tgpo-demo")) / "scenes"
    graphs += [load_scene(p) for p in sorted(demo.glob("*.json"))]  # none when the demo data is absent
    per_node = [tokens_per_node(g, smol, "compact") for g in graphs]
    assert sum(per_node) / len(per_node) <= 8
    assert all(tokens_per_node(g, smol, "compact") < 0.6 * tokens_per_node(g, smol, "tree") for g in graphs)
    assert all(count_nodes(g) >= 60 for g in houses)
