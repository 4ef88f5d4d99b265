"""From a scene graph to a symbolic state: typed objects and true atoms.

The mapping is the one the paper's pipeline implies (Listing 1 and the published plans):
room→furniture `in` links become `furniture_in_room` (or `device_in_room` for powerable
furniture), furniture→object `on`/`in` links become `item_on_surface` /
`item_in_receptacle`, true boolean states whose key is a unary predicate of the domain
become atoms, and the actors' `location` / `object_in_hand` become `agent_at`,
`handempty`/`holding`, `person_at` and `p_holding`.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.atoms import Atom, SymbolicState
from planner.domain import Domain, load_domain
from scenes.catalog import lookup
from scenes.graph import SceneGraph

# Head nouns of object types that hold liquid: these objects get the PDDL type
# `container`, which the filling and pouring actions require. The head noun is the
# last `_`-separated word of the type (`coffee_cup` -> `cup`, `bottle_opener` -> `opener`).
CONTAINER_NOUNS = frozenset({
    "beaker", "bottle", "bowl", "bucket", "can", "canteen", "carafe", "cup", "decanter",
    "flask", "glass", "goblet", "jar", "jug", "kettle", "mug", "pitcher", "pot", "saucepan",
    "tankard", "teacup", "teapot", "thermos", "tumbler", "vase", "wineglass",
})


def is_container_type(type_name: str | None) -> bool:
    """True for object types that hold liquid (`water_bottle`, `mug`), judged by the head noun."""
    if not type_name:
        return False
    return type_name.lower().rsplit("_", 1)[-1] in CONTAINER_NOUNS


def pddl_type(graph: SceneGraph, name: str) -> str:
    """The PDDL type of a scene-graph entity.

    Rooms are `room`; furniture is `device` when powerable (appliances, lamps), else
    `furniture`; objects are `container` when their type holds liquid, else `item`.
    """
    category = graph.category(name)
    if category == "room":
        return "room"
    if category == "agent":
        return "agent"
    if category == "person":
        return "person"
    entity = graph.entity(name)
    if category == "furniture":
        return "device" if entity.states.get("is_powerable") is True else "furniture"  # type: ignore[union-attr]
    if category == "object":
        return "container" if is_container_type(entity.type) else "item"  # type: ignore[union-attr]
    raise KeyError(f"unknown entity {name!r}")


@dataclass(frozen=True)
class UnmappedState:
    """A state key with no unary predicate in the domain: kept in the graph, not planned over."""

    entity: str
    key: str


def receptacles(graph: SceneGraph) -> set[str]:
    """Furniture and objects that can hold things inside: what the graph already has something `in`,
    what says so in its states (`is_receptacle`), and the catalog types with an interior (a
    cabinet, a fridge, a bowl, a box). The house builder gives exactly these a cavity."""
    out = {link.parent for link in graph.links if link.kind == "in" and graph.category(link.parent) != "room"}
    for kind, entities in (("furniture", graph.furnitures), ("object", graph.objects)):
        for entity in entities:
            if entity.states.get("is_receptacle") is True or lookup(entity.type or entity.name, kind).spec.interior:
                out.add(entity.name)
    return out


def object_types(graph: SceneGraph) -> dict[str, str]:
    """Every entity of the graph with its PDDL type."""
    return {name: pddl_type(graph, name) for name in graph.names()}


def state_from_scene(graph: SceneGraph, domain: Domain | None = None) -> SymbolicState:
    """The symbolic state of a (normalised, valid) scene graph."""
    domain = domain or load_domain()
    types = object_types(graph)
    atoms: set[Atom] = set()
    for entity in (*graph.rooms, *graph.furnitures, *graph.objects):
        for key, value in entity.states.items():
            if value is True and domain.predicates.get(key) is not None and len(domain.predicates[key]) == 1:
                atoms.add((key, entity.name))
    atoms.update(("is_receptacle", name) for name in receptacles(graph))
    for link in graph.links:
        child_type = types.get(link.child)
        parent_type = types.get(link.parent)
        if parent_type == "room" and child_type == "device":
            atoms.add(("device_in_room", link.child, link.parent))
        elif parent_type == "room" and child_type == "furniture":
            atoms.add(("furniture_in_room", link.child, link.parent))
        elif link.kind == "on":
            atoms.add(("item_on_surface", link.child, link.parent))
        elif link.kind == "in":
            atoms.add(("item_in_receptacle", link.child, link.parent))
    for agent in graph.agents:
        atoms.add(("agent_at", agent.name, agent.location))
        atoms.update(("holding", agent.name, h) for h in agent.held)
        if not agent.held:
            atoms.add(("handempty", agent.name))
    for person in graph.persons:
        atoms.add(("person_at", person.name, person.location))
        atoms.update(("p_holding", person.name, h) for h in person.held)
    return SymbolicState(objects=types, atoms=frozenset(atoms))


def unmapped_states(graph: SceneGraph, domain: Domain | None = None) -> list[UnmappedState]:
    """State keys that the planner cannot use, so that reports can name them instead of dropping them silently."""
    domain = domain or load_domain()
    out = []
    for entity in (*graph.rooms, *graph.furnitures, *graph.objects):
        for key in entity.states:
            signature = domain.predicates.get(key)
            if signature is None or len(signature) != 1:
                out.append(UnmappedState(entity.name, key))
    return out
