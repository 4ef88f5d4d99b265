"""Symbolic state from a scene graph, and Construct's pruning rules."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.atoms import Literal, SymbolicState
from planner.construct import construct, relevant_objects
from planner.state import is_container_type, pddl_type, state_from_scene, unmapped_states
from scenes.reader import load_scene

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "coffee_scene.json"


@pytest.fixture(scope="module")
def graph():
    return load_scene(EXAMPLE)


def lit(text: str, positive: bool = True) -> Literal:
    return Literal(tuple(text.strip("()").split()), positive)


def test_types_follow_category_and_capabilities(graph):
    assert pddl_type(graph, "kitchen_1") == "room"
    assert pddl_type(graph, "refrigerator_5") == "device"      # powerable furniture
    assert pddl_type(graph, "couch_7") == "furniture"
    assert pddl_type(graph, "mug_12") == "container"           # holds liquid
    assert pddl_type(graph, "book_16") == "item"
    assert pddl_type(graph, "reading_glasses_18") == "item"    # 'glasses' are not a glass
    assert pddl_type(graph, "agent_0") == "agent"
    assert pddl_type(graph, "person_0") == "person"
    assert is_container_type("water_bottle") and not is_container_type("bottle_opener")


def test_state_atoms_from_links_states_and_actors(graph):
    atoms = state_from_scene(graph).atoms
    assert ("device_in_room", "refrigerator_5", "kitchen_1") in atoms
    assert ("furniture_in_room", "couch_7", "living_room_2") in atoms
    assert ("item_on_surface", "mug_12", "kitchen_counter_4") in atoms
    assert ("item_in_receptacle", "milk_carton_14", "refrigerator_5") in atoms
    assert ("agent_at", "agent_0", "bedroom_3") in atoms
    assert ("handempty", "agent_0") in atoms
    assert ("person_at", "person_0", "living_room_2") in atoms
    assert ("is_powered_on", "refrigerator_5") in atoms
    assert ("is_open", "refrigerator_5") not in atoms           # false states are absent (closed world)
    assert not unmapped_states(graph)


def test_construct_keeps_goal_objects_their_parents_and_the_agent(graph):
    state = state_from_scene(graph)
    problem = construct(state, [lit("(item_on_surface milk_carton_14 coffee_table_9)")])
    names = {n for n, _ in problem.objects}
    assert names == {"milk_carton_14", "refrigerator_5", "kitchen_1", "coffee_table_9", "living_room_2",
                     "agent_0", "bedroom_3"}
    assert all(all(arg in names for arg in atom[1:]) for atom in problem.init)
    assert ("can_be_opened", "refrigerator_5") in problem.init
    assert [str(g) for g in problem.goal] == ["(item_on_surface milk_carton_14 coffee_table_9)"]


def test_construct_adds_related_objects_and_what_the_agent_holds(graph):
    state = state_from_scene(graph)
    atoms = (state.atoms - {("handempty", "agent_0"), ("item_on_surface", "mug_12", "kitchen_counter_4"),
                            ("agent_at", "agent_0", "bedroom_3")}) | {("holding", "agent_0", "mug_12"),
                                                                      ("agent_at", "agent_0", "mug_12")}
    held = SymbolicState(state.objects, frozenset(atoms))
    kept = relevant_objects(held, [lit("(is_filled mug_12)")], ["sink_6"])
    assert {"mug_12", "sink_6", "kitchen_1", "agent_0"} <= kept
    assert "couch_7" not in kept


def test_construct_goal_empty_when_already_true_and_cumulative_otherwise(graph):
    state = state_from_scene(graph)
    done = lit("(item_on_surface mug_12 kitchen_counter_4)")
    assert construct(state, [done]).goal == ()
    todo = lit("(is_powered_on floor_lamp_8)")
    assert set(construct(state, [done, todo]).goal) == {done, todo}   # the held literal stays protected


def test_construct_keeps_occupants_of_a_one_object_surface(graph):
    state = state_from_scene(graph)
    full = state.with_atoms(state.atoms | {("can_only_place_one_object", "coffee_table_9")})
    kept = relevant_objects(full, [lit("(item_on_surface book_16 coffee_table_9)")], [])
    assert "table_lamp_15" in kept


def test_construct_rejects_unknown_objects(graph):
    with pytest.raises(KeyError, match="ghost_1"):
        construct(state_from_scene(graph), [lit("(is_open ghost_1)")])
