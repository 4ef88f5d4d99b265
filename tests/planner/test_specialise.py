"""Domain specialisation: equivalent per problem, and free of the axioms that slow lama-first down."""

from __future__ import annotations

import random

from planner.atoms import Literal, SymbolicState
from planner.domain import load_domain, parse_domain
from planner.problem import PlanningProblem
from planner.simulator import Simulator
from planner.specialise import DomainSpecialiser, specialise_text, static_predicates

DOMAIN = load_domain()


def test_static_predicates_are_those_no_action_changes():
    static = static_predicates(DOMAIN)
    assert {"can_only_place_one_object", "can_be_opened", "is_powerable", "has_faucet"} <= static
    assert not static & {"is_open", "holding", "item_on_surface", "is_heated", "is_powered_on"}


def test_the_one_object_guard_vanishes_when_no_surface_needs_it():
    plain = parse_domain(specialise_text(DOMAIN, {"can_only_place_one_object"}))
    assert "exists" not in str(plain.actions["place_on_surface"].precondition)
    assert "exists" in str(DOMAIN.actions["place_on_surface"].precondition)
    # Fixing nothing reproduces the original schemas.
    same = parse_domain(specialise_text(DOMAIN, ()))
    assert same.actions == DOMAIN.actions


def test_specialised_domain_has_the_same_successors_on_its_problems():
    """Random states without the fixed-false predicates: same applicable actions, same successors."""
    rng = random.Random(3)
    objects = {"agent_0": "agent", "person_0": "person", "kitchen_1": "room", "hall_2": "room",
               "table_3": "furniture", "fridge_4": "device", "sink_5": "furniture", "mug_6": "container",
               "book_7": "item", "stove_8": "device"}
    flags = ["can_be_opened", "is_open", "is_powerable", "is_powered_on", "has_faucet", "is_heating_device",
             "is_filled", "is_clean", "is_cleaning_tool", "can_dispense", "can_be_moved"]
    for _ in range(25):
        atoms = {("agent_at", "agent_0", rng.choice(["kitchen_1", "table_3", "mug_6"])), ("handempty", "agent_0"),
                 ("item_on_surface", "mug_6", "table_3"), ("item_in_receptacle", "book_7", "fridge_4"),
                 ("furniture_in_room", "table_3", "kitchen_1"), ("device_in_room", "fridge_4", "kitchen_1")}
        atoms |= {(f, o) for f in flags for o in ("fridge_4", "sink_5", "mug_6", "stove_8", "book_7")
                  if rng.random() < 0.3}
        state = SymbolicState(objects, frozenset(atoms))
        specialiser = DomainSpecialiser(DOMAIN)
        problem = PlanningProblem.build(objects, atoms, [Literal(("is_open", "fridge_4"))])
        special = Simulator(parse_domain(specialiser.text_for(problem)))
        full = Simulator(DOMAIN)
        for _step in range(6):
            expected = full.applicable_actions(state)
            assert special.applicable_actions(state) == expected
            if not expected:
                break
            action = rng.choice(expected)
            nxt = full.apply(state, action)
            assert special.apply(state, action) == nxt
            state = nxt
