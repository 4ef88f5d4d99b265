"""The scene-graph model: exact round trip, structural parse errors, O(1) lookups."""

from __future__ import annotations

import copy
import json
import pickle

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenes.graph import Actor, Entity, Link, SceneGraph, SceneGraphError


def quirky_dict() -> dict:
    """Well-formed data exercising every round-trip subtlety: key orders, optional keys, extras."""
    return {
        "person": [{"name": "person_0", "location": "kitchen_1"}],
        "rooms": [{"states": {"is_clean": True}, "name": "kitchen_1", "floor": 0}],
        "furnitures": [
            {"states": {"is_clean": False, "is_open": True}, "name": "fridge_2", "type": "fridge"},
            {"name": "table_3", "type": None},
            {"name": "shelf_4", "extra_info": {"nested": [1, 2, {"x": None}]}, "type": "shelf", "states": {}},
        ],
        "objects": [{"type": "mug", "name": "mug_5", "states": {}}],
        "links": [["kitchen_1", "fridge_2", "in"], ["kitchen_1", "table_3", "in"],
                  ["kitchen_1", "shelf_4", "in"], ["table_3", "mug_5", "on"]],
        "agent": [{"object_in_hand": None, "name": "agent_0", "location": "kitchen_1", "battery": 0.5}],
        "metadata": {"source": "hand-written", "version": 2},
    }


def test_round_trip_is_exact_on_a_hand_written_graph():
    data = quirky_dict()
    original = copy.deepcopy(data)
    out = SceneGraph.from_dict(data).to_dict()
    assert out == original
    assert json.dumps(out) == json.dumps(original)  # same key order everywhere
    assert data == original  # the input is not modified


def test_round_trip_keeps_presence_of_optional_keys():
    data = quirky_dict()
    graph = SceneGraph.from_dict(data)
    assert "object_in_hand" in graph.to_dict()["agent"][0]          # read as null: written as null
    assert "object_in_hand" not in graph.to_dict()["person"][0]     # absent: stays absent
    assert graph.to_dict()["furnitures"][1] == {"name": "table_3", "type": None}  # no states key added
    assert graph.agents[0].extra == {"battery": 0.5}
    assert graph.extra == {"metadata": {"source": "hand-written", "version": 2}}


@pytest.mark.parametrize("data", [{}, {"agent": [{"name": "agent_0", "location": "x"}], "links": []}])
def test_round_trip_of_a_graph_without_some_sections(data):
    assert SceneGraph.from_dict(data).to_dict() == data


def test_set_values_are_written_even_when_the_key_was_absent():
    graph = SceneGraph.from_dict(quirky_dict())
    graph.persons[0].held = ("mug_5",)
    graph.furnitures[1].states["is_clean"] = True
    out = graph.to_dict()
    assert out["person"][0] == {"name": "person_0", "location": "kitchen_1", "object_in_hand": "mug_5"}
    assert out["furnitures"][1] == {"name": "table_3", "type": None, "states": {"is_clean": True}}


def test_a_person_holding_several_objects_round_trips_as_a_list():
    graph = SceneGraph.from_dict(quirky_dict())
    graph.persons[0].held = ("mug_5", "cup_3")
    out = graph.to_dict()
    assert out["person"][0]["object_in_hand"] == ["mug_5", "cup_3"]
    assert SceneGraph.from_dict(out).persons[0].held == ("mug_5", "cup_3")


def test_graph_built_in_code_writes_all_sections_and_reads_back_equal():
    graph = SceneGraph(
        rooms=[Entity("kitchen_1", states={"is_clean": True})],
        furnitures=[Entity("table_2", "table")],
        objects=[Entity("cup_3", "cup", {"is_clean": False})],
        agents=[Actor("agent_0", "kitchen_1", held=())],
        persons=[Actor("person_0", "kitchen_1", held=("cup_3",))],
        links=[Link("kitchen_1", "table_2", "in")],
    )
    out = graph.to_dict()
    assert list(out) == ["rooms", "furnitures", "objects", "agent", "person", "links"]
    assert out["furnitures"] == [{"name": "table_2", "type": "table", "states": {}}]
    assert out["agent"] == [{"name": "agent_0", "location": "kitchen_1"}]
    assert out["person"] == [{"name": "person_0", "location": "kitchen_1", "object_in_hand": "cup_3"}]
    assert out["links"] == [["kitchen_1", "table_2", "in"]]
    assert SceneGraph.from_dict(out) == graph
    assert SceneGraph.from_dict(out).to_dict() == out


def test_extra_keys_cannot_shadow_modelled_keys():
    entity = Entity("cup_1", "cup", extra={"name": "other", "note": "x"})
    assert entity.to_dict() == {"name": "cup_1", "type": "cup", "states": {}, "note": "x"}


def test_every_fixture_round_trips_exactly(tgpo_demo_dir):
    files = sorted((tgpo_demo_dir / "scenes").glob("scene_graph_*.json"))
    assert len(files) == 20
    for path in files:
        text = path.read_text(encoding="utf-8")
        data = json.loads(text)
        out = SceneGraph.from_dict(data).to_dict()
        assert out == data, path.name
        assert json.dumps(out, indent=1) == text, path.name  # the files are json.dumps(indent=1)


# ---------------------------------------------------------------------- structural errors
def test_from_dict_lists_every_structural_problem():
    data = {
        "rooms": {"name": "kitchen_1"},
        "furnitures": [
            "table_1",
            {"type": "chair"},
            {"name": 7},
            {"name": "  "},
            {"name": "bed_2", "states": ["is_clean"]},
            {"name": "lamp_3", "type": 3},
        ],
        "objects": [{"name": "cup_4", "states": {"is_clean": True}}],
        "agent": [{"name": "agent_0"}, {"name": "agent_1", "location": 5, "object_in_hand": 1}],
        "person": "person_0",
        "links": [["a", "b"], ["a", "b", 3], "a b on", ["kitchen_1", "bed_2", "in"]],
    }
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(data)
    problems = info.value.problems
    expected = [
        "'rooms' must be an array, got object",
        "furnitures[0] must be an object, got string",
        "furnitures[1] has no 'name'",
        "furnitures[2]: 'name' must be a string, got number",
        "furnitures[3]: 'name' must not be empty",
        "furnitures[4] (bed_2): 'states' must be an object, got array",
        "furnitures[5] (lamp_3): 'type' must be a string or null, got number",
        "agent[0] (agent_0) has no 'location'",
        "agent[1] (agent_1): 'location' must be a string, got number",
        "agent[1] (agent_1): 'object_in_hand' must be a name, a non-empty list of names or null, got number",
        "'person' must be an array, got string",
        'links[0] must be an array of 3 strings [parent, child, kind], got ["a", "b"]',
        'links[1] must be an array of 3 strings [parent, child, kind], got ["a", "b", 3]',
        "links[2] must be an array of 3 strings [parent, child, kind], got 'a b on'",
    ]
    assert problems == expected
    assert str(info.value) == "\n".join(expected)


@pytest.mark.parametrize("data, kind", [([], "array"), ("rooms", "string"), (None, "null")])
def test_from_dict_rejects_a_non_object(data, kind):
    with pytest.raises(SceneGraphError, match=f"must be a JSON object, got {kind}"):
        SceneGraph.from_dict(data)  # type: ignore[arg-type]


def test_scene_graph_error_is_a_value_error_and_pickles():
    err = SceneGraphError(["first problem", "second problem"])
    assert isinstance(err, ValueError)
    assert str(err) == "first problem\nsecond problem"
    again = pickle.loads(pickle.dumps(err))
    assert again.problems == ["first problem", "second problem"]


# ---------------------------------------------------------------------- lookups
def test_lookups():
    graph = SceneGraph.from_dict(quirky_dict())
    assert graph.category("kitchen_1") == "room"
    assert graph.category("fridge_2") == "furniture"
    assert graph.category("mug_5") == "object"
    assert graph.category("agent_0") == "agent"
    assert graph.category("person_0") == "person"
    assert graph.category("nothing") is None
    assert graph.entity("mug_5").type == "mug"
    assert isinstance(graph.entity("agent_0"), Actor)
    with pytest.raises(KeyError):
        graph.entity("nothing")
    assert graph.parent("mug_5") == Link("table_3", "mug_5", "on")
    assert graph.parent("kitchen_1") is None
    assert [link.child for link in graph.children("kitchen_1")] == ["fridge_2", "table_3", "shelf_4"]
    assert graph.children("mug_5") == []
    assert graph.names() == ["kitchen_1", "fridge_2", "table_3", "shelf_4", "mug_5", "agent_0", "person_0"]
    assert str(graph.parent("mug_5")) == '["table_3", "mug_5", "on"]'


def test_index_is_built_lazily_once(monkeypatch):
    graph = SceneGraph.from_dict(quirky_dict())
    builds = []
    original = SceneGraph._build_index

    def counting(self, lists):
        builds.append(1)
        return original(self, lists)

    monkeypatch.setattr(SceneGraph, "_build_index", counting)
    assert builds == []  # nothing built on construction
    for _ in range(100):
        graph.category("mug_5")
        graph.parent("mug_5")
        graph.children("kitchen_1")
        graph.entity("fridge_2")
    assert len(builds) == 1


def test_index_follows_appends_replacements_and_explicit_invalidation():
    graph = SceneGraph.from_dict(quirky_dict())
    assert graph.category("plate_6") is None
    graph.objects.append(Entity("plate_6", "plate"))
    graph.links.append(Link("table_3", "plate_6", "on"))
    assert graph.category("plate_6") == "object"
    assert graph.parent("plate_6") == Link("table_3", "plate_6", "on")
    graph.links = [link for link in graph.links if link.child != "plate_6"]
    assert graph.parent("plate_6") is None
    graph.objects[0].name = "cup_5"   # in-place edit: documented to need invalidate()
    graph.invalidate()
    assert graph.category("cup_5") == "object" and graph.category("mug_5") is None


def test_children_returns_a_copy():
    graph = SceneGraph.from_dict(quirky_dict())
    graph.children("kitchen_1").clear()
    assert len(graph.children("kitchen_1")) == 3


def test_equality_ignores_key_order():
    a = SceneGraph.from_dict({"rooms": [{"name": "r", "states": {}}], "agent": []})
    b = SceneGraph.from_dict({"agent": [], "rooms": [{"states": {}, "name": "r"}]})
    assert a == b
    assert json.dumps(a.to_dict()) != json.dumps(b.to_dict())


# ---------------------------------------------------------------------- property: any well-formed dict
_names = st.from_regex(r"[a-z]{1,6}_[0-9]{1,3}", fullmatch=True)
_json_leaf = st.none() | st.booleans() | st.integers(-5, 5) | st.text(max_size=4)
_json = st.recursive(_json_leaf, lambda inner: st.lists(inner, max_size=3)
                     | st.dictionaries(st.text(max_size=4), inner, max_size=3), max_leaves=6)


@st.composite
def _ordered_dict(draw, required: dict, optional: dict, reserved: tuple[str, ...]):
    items = list(required.items()) + [(k, v) for k, v in optional.items() if draw(st.booleans())]
    extras = draw(st.dictionaries(st.text(min_size=1, max_size=5).filter(lambda k: k not in reserved),
                                  _json, max_size=2))
    items += list(extras.items())
    return dict(draw(st.permutations(items)))


@st.composite
def _entity(draw):
    return draw(_ordered_dict(
        {"name": draw(_names)},
        {"type": draw(st.none() | st.text(max_size=5)),
         "states": draw(st.dictionaries(st.text(max_size=5), st.booleans(), max_size=3))},
        ("name", "type", "states")))


@st.composite
def _actor(draw):
    return draw(_ordered_dict({"name": draw(_names), "location": draw(_names)},
                              {"object_in_hand": draw(st.none() | _names)},
                              ("name", "location", "object_in_hand")))


@st.composite
def _graph(draw):
    sections = {
        "rooms": draw(st.lists(_entity(), max_size=3)),
        "furnitures": draw(st.lists(_entity(), max_size=3)),
        "objects": draw(st.lists(_entity(), max_size=3)),
        "agent": draw(st.lists(_actor(), max_size=2)),
        "person": draw(st.lists(_actor(), max_size=2)),
        "links": draw(st.lists(st.lists(st.text(max_size=5), min_size=3, max_size=3), max_size=4)),
    }
    return draw(_ordered_dict({}, sections, tuple(sections)))


@settings(max_examples=60, deadline=None)
@given(_graph())
def test_round_trip_is_exact_on_any_well_formed_dict(data):
    out = SceneGraph.from_dict(data).to_dict()
    assert out == data
    assert json.dumps(out) == json.dumps(data)
