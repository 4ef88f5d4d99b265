"""The validator: one graph per problem kind, and all problems reported together."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from scenes.graph import Entity, SceneGraph
from scenes.validate import find_cycles, validate


def valid_dict() -> dict:
    """A small valid scene: two rooms, furniture in them, objects on/in furniture, both actors."""
    return {
        "rooms": [{"name": "kitchen_1", "states": {"is_clean": True}},
                  {"name": "bedroom_2", "states": {"is_clean": False}}],
        "furnitures": [{"name": "table_3", "type": "table", "states": {"is_clean": True}},
                       {"name": "fridge_4", "type": "fridge", "states": {"is_open": False}},
                       {"name": "bed_5", "type": "bed", "states": {}}],
        "objects": [{"name": "cup_6", "type": "cup", "states": {"is_clean": True}},
                    {"name": "milk_7", "type": "milk", "states": {}},
                    {"name": "box_8", "type": "box", "states": {}},
                    {"name": "book_9", "type": "book", "states": {}}],
        "agent": [{"name": "agent_0", "location": "kitchen_1", "object_in_hand": None}],
        "person": [{"name": "person_0", "location": "bedroom_2", "object_in_hand": None}],
        "links": [["kitchen_1", "table_3", "in"], ["kitchen_1", "fridge_4", "in"],
                  ["bedroom_2", "bed_5", "in"], ["table_3", "cup_6", "on"], ["fridge_4", "milk_7", "in"],
                  ["bed_5", "box_8", "on"], ["box_8", "book_9", "in"]],
    }


def problems_after(change: Callable[[dict], None]) -> list[str]:
    data = valid_dict()
    change(data)
    return validate(SceneGraph.from_dict(data))


def test_the_base_graph_is_valid():
    assert validate(SceneGraph.from_dict(valid_dict())) == []


def _set(path: str, value) -> Callable[[dict], None]:
    """A change that sets data[section][index][key] = value, path "section.index.key"."""
    section, index, key = path.split(".")

    def change(data: dict) -> None:
        data[section][int(index)][key] = value
    return change


def _links(*links: list[str]) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        data["links"].extend(links)
    return change


def _drop_links_to(child: str) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        data["links"] = [link for link in data["links"] if link[1] != child]
    return change


def _both(*changes: Callable[[dict], None]) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        for c in changes:
            c(data)
    return change


def _add(section: str, item: dict) -> Callable[[dict], None]:
    def change(data: dict) -> None:
        data[section].append(item)
    return change


CASES = {
    "no agent": (lambda d: d.update(agent=[]),
                 ["the scene has no agent; exactly one is required"]),
    "two agents": (_add("agent", {"name": "agent_1", "location": "kitchen_1"}),
                   ["the scene has 2 agents (agent_0, agent_1); exactly one is required"]),
    "duplicate name across sections": (
        _add("person", {"name": "bed_5", "location": "kitchen_1"}),
        ["name bed_5 is used by 2 entities (furniture, person); names must be unique"]),
    "duplicate name in one section": (
        _both(_add("objects", {"name": "cup_6", "type": "cup", "states": {}}),
              _links(["bed_5", "cup_6", "on"])),
        ["name cup_6 is used by 2 entities (object, object); names must be unique",
         "object cup_6 has 2 parents (on table_3, on bed_5); an entity is in or on exactly one thing"]),
    "missing parent": (_links(["garage_9", "bed_5", "in"]),
                       ['link ["garage_9", "bed_5", "in"]: parent garage_9 does not exist',
                        "furniture bed_5 has 2 parents (in bedroom_2, in garage_9); "
                        "an entity is in or on exactly one thing"]),
    "missing child": (_links(["table_3", "spoon_99", "on"]),
                      ['link ["table_3", "spoon_99", "on"]: child spoon_99 does not exist']),
    "unknown kind": (_both(_drop_links_to("cup_6"), _links(["table_3", "cup_6", "under"])),
                     ['link ["table_3", "cup_6", "under"]: unknown kind \'under\'; expected "in" or "on"']),
    "self link": (_links(["box_8", "box_8", "in"]),
                  ['link ["box_8", "box_8", "in"]: object box_8 cannot be its own parent']),
    "two parents": (_links(["bed_5", "cup_6", "on"]),
                    ["object cup_6 has 2 parents (on table_3, on bed_5); "
                     "an entity is in or on exactly one thing"]),
    "cycle": (_both(_drop_links_to("box_8"), _links(["book_9", "box_8", "in"])),
              ["cycle in the in/on hierarchy: book_9 -> box_8 -> book_9 (each contains the next)"]),
    "room as child": (_links(["kitchen_1", "bedroom_2", "in"]),
                      ['link ["kitchen_1", "bedroom_2", "in"]: room bedroom_2 cannot be inside anything; '
                       "rooms are the top of the in/on hierarchy"]),
    "actor in links": (_links(["kitchen_1", "agent_0", "in"]),
                       ['link ["kitchen_1", "agent_0", "in"]: agent agent_0 cannot be in a link; '
                        "actors are placed by 'location' and hold via 'object_in_hand'"]),
    "non-boolean state": (_set("objects.0.states", {"is_clean": "yes"}),
                          ['object cup_6: state is_clean must be true or false, got "yes" (string)']),
    "numeric state": (_set("rooms.1.states", {"is_clean": 1}),
                      ["room bedroom_2: state is_clean must be true or false, got 1 (number)"]),
    "object without parent": (_drop_links_to("milk_7"),
                              ["object milk_7 has no parent: "
                               "it is not in or on anything and nobody holds it"]),
    "object directly in a room": (_both(_drop_links_to("milk_7"), _links(["kitchen_1", "milk_7", "in"])),
                                  ["object milk_7 is directly in room kitchen_1; "
                                   "objects must be on or in furniture or another object"]),
    "furniture on furniture": (_both(_drop_links_to("bed_5"), _links(["table_3", "bed_5", "on"])),
                               ["furniture bed_5 is on furniture table_3; furniture must be in a room "
                                "(things that sit on furniture are objects)"]),
    "location missing": (_set("agent.0.location", "garage_9"),
                         ["agent agent_0: location garage_9 does not exist"]),
    "location is an actor": (_set("person.0.location", "agent_0"),
                             ["person person_0: location agent_0 is an actor; "
                              "it must be a room, furniture or object"]),
    "holding missing": (_set("agent.0.object_in_hand", "spoon_99"),
                        ["agent agent_0 holds spoon_99, which does not exist"]),
    "holding furniture": (_set("agent.0.object_in_hand", "table_3"),
                          ["agent agent_0 holds furniture table_3; only objects can be held",
                           'object table_3 is held by agent_0 but is also in kitchen_1 '
                           '(link ["kitchen_1", "table_3", "in"]); a held object is nowhere else']),
    "held object also on furniture": (_set("person.0.object_in_hand", "cup_6"),
                                      ['object cup_6 is held by person_0 but is also on table_3 '
                                       '(link ["table_3", "cup_6", "on"]); a held object is nowhere else']),
    "agent with two objects": (_both(_drop_links_to("cup_6"), _drop_links_to("milk_7"),
                                     _set("agent.0.object_in_hand", ["cup_6", "milk_7"])),
                               ["agent agent_0 holds 2 objects (cup_6, milk_7); the robot has one hand"]),
    "held by two actors": (_both(_drop_links_to("cup_6"), _set("agent.0.object_in_hand", "cup_6"),
                                 _set("person.0.object_in_hand", "cup_6")),
                           ["object cup_6 is held by 2 actors at once (agent_0, person_0)"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_problem_kind_is_reported_exactly(case):
    change, expected = CASES[case]
    assert problems_after(change) == expected


def test_several_problems_are_all_listed_at_once():
    change = _both(*(CASES[c][0] for c in ("no agent", "missing child", "cycle", "non-boolean state",
                                           "room as child", "object without parent")))
    problems = problems_after(change)
    assert len(problems) == 6
    for name in ("no agent", "spoon_99", "cycle", "cup_6", "bedroom_2", "milk_7"):
        assert any(name in p for p in problems), name


def test_allowed_shapes():
    """Empty rooms, furniture without a room, a held object without a parent, actors at furniture."""
    data = {
        "rooms": [],
        "furnitures": [{"name": "table_1", "type": "table", "states": {}}],
        "objects": [{"name": "cup_2", "type": "cup", "states": {}}, {"name": "pen_3", "type": "pen"}],
        "agent": [{"name": "agent_0", "location": "table_1", "object_in_hand": "pen_3"}],
        "person": [],
        "links": [["table_1", "cup_2", "on"]],
    }
    assert validate(SceneGraph.from_dict(data)) == []


def test_empty_names_are_reported_for_graphs_built_in_code():
    graph = SceneGraph.from_dict(valid_dict())
    graph.furnitures.append(Entity(""))
    assert validate(graph) == ["a furniture has an empty or non-string name ('')"]


def test_find_cycles_reports_each_cycle_once_from_its_least_name():
    graph = SceneGraph.from_dict({"links": [["c", "a", "on"], ["a", "b", "on"], ["b", "c", "on"],
                                            ["x", "y", "in"], ["y", "x", "in"], ["x", "x", "in"]]})
    assert sorted(find_cycles(graph.links)) == [("a", "b", "c"), ("x", "y")]


def test_find_cycles_handles_deep_hierarchies_without_recursion():
    chain = [[f"n{i}", f"n{i + 1}", "in"] for i in range(5000)]
    graph = SceneGraph.from_dict({"links": [*chain, ["n5000", "n0", "in"]]})
    [cycle] = find_cycles(graph.links)
    assert len(cycle) == 5001 and cycle[0] == "n0"
