"""Augmentation of base scene graphs: inject task-relevant objects and states (the paper's
"injecting additional objects and attributes conditioned on task requirements").

Each injection is one recipe: a dirty mug by the sink, a book on a nightstand, a lamp that
is off, a cleaning tool, a closed container with something inside, a floor cleaner, an
unlit candle, a kettle, a dirty dish on a table, a dirty room or piece of furniture, or an
object that belongs on some piece of the scene. A recipe only uses places the vocabulary
says fit (`scenes.vocabulary`: furniture types by room, objects by furniture type), so a
toothbrush goes to a bathroom sink and a mop to a utility room or closet; a recipe that
finds no such place is skipped for another. New objects get fresh `type_N` names above
every number in use. The input graph is not changed; the result is a new graph that
passes `scenes.validate` and the report says, one line per injection, what was done.
"""

from __future__ import annotations

import json
import random
import re
from collections.abc import Callable
from pathlib import Path

from scenes.catalog import lookup
from scenes.graph import Entity, Link, SceneGraph
from scenes.vocabulary import (
    FURNITURE_TYPES,
    OBJECT_CONTENTS,
    OBJECT_TYPES,
    furniture_type_of,
    parse_items,
    pool_for,
    room_type_of,
    states_for,
)


class _Scene:
    """A working copy of the graph with the lookups the recipes need."""

    def __init__(self, graph: SceneGraph, rng: random.Random):
        self.graph = SceneGraph.from_dict(graph.to_dict())
        self.rng = rng
        numbers = [int(m.group(1)) for n in self.graph.names() if (m := re.search(r"(\d+)$", n))]
        self.next_number = max(numbers, default=0) + 1
        self.room_type = {r.name: room_type_of(r.name, r.type) for r in self.graph.rooms}
        self.kind = {f.name: furniture_type_of(f.type or f.name) for f in self.graph.furnitures}

    def room_of(self, name: str) -> str | None:
        seen = set()
        link = self.graph.parent(name)
        while link is not None and link.parent not in seen:
            if self.graph.category(link.parent) == "room":
                return link.parent
            seen.add(link.parent)
            link = self.graph.parent(link.parent)
        return None

    def furniture(self, kinds: tuple[str, ...] | None = None, rooms: tuple[str, ...] | None = None,
                  state: str | None = None) -> list[Entity]:
        """Furniture of the given vocabulary kinds, in rooms of the given types, with a true `state`."""
        out = []
        for f in self.graph.furnitures:
            kind = self.kind.get(f.name)
            if kind is None or (kinds is not None and kind not in kinds):
                continue
            if state is not None and f.states.get(state) is not True:
                continue
            if rooms is not None:
                room = self.room_of(f.name)
                if room is None or self.room_type.get(room) not in rooms:
                    continue
            out.append(f)
        return out

    def is_receptacle(self, entity: Entity, kind: str) -> bool:
        if entity.states.get("is_receptacle") is True:
            return True
        if any(link.kind == "in" for link in self.graph.children(entity.name)):
            return True
        return lookup(entity.type or entity.name, kind).spec.interior  # type: ignore[arg-type]

    def add_object(self, type_name: str, parent: str, relation: str, **states: bool) -> Entity:
        name = f"{type_name}_{self.next_number}"
        self.next_number += 1
        full = states_for(OBJECT_TYPES.get(type_name, ""), {"is_clean": True})
        full.update(states)
        entity = Entity(name, type_name, full)
        self.graph.objects.append(entity)
        self.graph.links.append(Link(parent, name, relation))
        return entity

    def where(self, name: str) -> str:
        room = self.room_of(name)
        return f" in {room}" if room else ""

    def relation_for(self, furniture: Entity) -> str:
        kind = self.kind.get(furniture.name)
        spec = FURNITURE_TYPES.get(kind or "")
        if spec is not None and spec.inside >= 0.9 and self.is_receptacle(furniture, "furniture"):
            return "in"
        return "on"


def _describe_states(states: dict[str, bool], keys: tuple[str, ...]) -> str:
    shown = [f"{k}={str(states[k]).lower()}" for k in keys if k in states]
    return f" ({', '.join(shown)})" if shown else ""


Recipe = Callable[[_Scene], str | None]


def _dirty_dish_by_sink(s: _Scene) -> str | None:
    sinks = s.furniture(("sink", "kitchen_sink"), ("kitchen",), "has_faucet") or s.furniture(
        ("sink", "kitchen_sink"), ("kitchen",))
    if not sinks:
        return None
    sink = s.rng.choice(sinks)
    counters = [f for f in s.furniture(("counter", "kitchen_island")) if s.room_of(f.name) == s.room_of(sink.name)]
    target = s.rng.choice(counters) if counters and s.rng.random() < 0.5 else sink
    dish = s.rng.choice(("mug", "cup", "plate", "bowl", "drinking_glass"))
    obj = s.add_object(dish, target.name, "on", is_clean=False)
    return f"added dirty {dish} {obj.name} on {target.name}{s.where(target.name)} (by the sink {sink.name})"


def _book_by_bed(s: _Scene) -> str | None:
    places = s.furniture(("nightstand",)) or s.furniture(("bed", "desk", "coffee_table", "bookshelf"))
    if not places:
        return None
    place = s.rng.choice(places)
    book = s.rng.choice(("book", "book", "magazine", "notebook", "journal"))
    obj = s.add_object(book, place.name, "on")
    return f"added {book} {obj.name} on {place.name}{s.where(place.name)}"


def _lamp_off(s: _Scene) -> str | None:
    lit = [e for e in (*s.graph.furnitures, *s.graph.objects)
           if "lamp" in (e.type or e.name) and e.states.get("is_powerable") is True
           and e.states.get("is_powered_on") is True]
    if lit and s.rng.random() < 0.5:
        lamp = s.rng.choice(lit)
        lamp.states["is_powered_on"] = False
        return f"turned off {lamp.name}{s.where(lamp.name)} (is_powered_on=false)"
    places = s.furniture(("nightstand", "desk", "side_table", "end_table", "console_table", "dresser"))
    if not places:
        return None
    place = s.rng.choice(places)
    lamp_type = "desk_lamp" if s.kind[place.name] == "desk" else s.rng.choice(("table_lamp", "reading_lamp"))
    obj = s.add_object(lamp_type, place.name, "on", is_powered_on=False)
    return f"added {lamp_type} {obj.name} on {place.name}{s.where(place.name)} (is_powered_on=false)"


def _cleaning_tool(s: _Scene) -> str | None:
    sinks = s.furniture(("sink", "kitchen_sink", "vanity"))
    if not sinks:
        return None
    sink = s.rng.choice(sinks)
    room = s.room_type.get(s.room_of(sink.name) or "")
    tool = s.rng.choice(("dish_sponge", "sponge", "dishcloth", "scrub_brush") if room == "kitchen"
                        else ("sponge", "cleaning_cloth", "scrub_brush"))
    obj = s.add_object(tool, sink.name, "on")
    return f"added cleaning tool {tool} {obj.name} on {sink.name}{s.where(sink.name)} (is_cleaning_tool=true)"


def _floor_cleaner(s: _Scene) -> str | None:
    places = (s.furniture(("utility_cabinet", "shelving_unit", "shelf", "shelves", "cabinet", "closet_organizer",
                           "wardrobe"), ("utility_room", "laundry_room", "closet", "storage_room", "garage"))
              or s.furniture(("cabinet", "kitchen_cabinet", "shelf"), ("kitchen", "hallway", "corridor")))
    if not places:
        return None
    place = s.rng.choice(places)
    tool = s.rng.choice(("mop", "broom", "vacuum_cleaner"))
    relation = "in" if s.is_receptacle(place, "furniture") and s.rng.random() < 0.5 else "on"
    obj = s.add_object(tool, place.name, relation)
    return (f"added floor cleaner {tool} {obj.name} {relation} {place.name}{s.where(place.name)} "
            "(is_floor_cleaner=true)")


_CLOSED_CONTAINERS = {"lunch_box": "kitchen", "storage_box": None, "toolbox": None, "cookie_jar": "kitchen",
                      "jewelry_box": "bedroom", "first_aid_kit": "bathroom", "shoe_box": None}
_CONTAINER_PLACES = {"kitchen": ("counter", "kitchen_island", "dining_table", "table"),
                     "bedroom": ("dresser", "chest_of_drawers", "nightstand"),
                     "bathroom": ("cabinet", "medicine_cabinet", "vanity", "shelf")}


def _closed_container(s: _Scene) -> str | None:
    options = list(_CLOSED_CONTAINERS)
    s.rng.shuffle(options)
    for container in options:
        room = _CLOSED_CONTAINERS[container]
        if room is None:
            places = s.furniture(("shelf", "shelves", "shelving_unit", "closet_organizer", "wardrobe", "bookshelf"))
        else:
            places = s.furniture(_CONTAINER_PLACES[room], (room,))
        if not places:
            continue
        place = s.rng.choice(places)
        box = s.add_object(container, place.name, "on", can_be_opened=True, is_open=False, is_receptacle=True)
        inside = s.rng.choice(parse_items(OBJECT_CONTENTS[container])).type
        obj = s.add_object(inside, box.name, "in")
        return (f"added closed {container} {box.name} on {place.name}{s.where(place.name)} "
                f"with {obj.name} inside (is_open=false)")
    return None


def _unlit_candle(s: _Scene) -> str | None:
    places = s.furniture(("dining_table", "coffee_table", "patio_table", "fireplace", "side_table", "bathtub"))
    if not places:
        return None
    place = s.rng.choice(places)
    obj = s.add_object("candle", place.name, "on", is_light_on=False)
    return f"added unlit candle {obj.name} on {place.name}{s.where(place.name)} (is_heating_device=true)"


def _kettle(s: _Scene) -> str | None:
    places = s.furniture(("stove", "counter", "kitchen_island"), ("kitchen",))
    if not places:
        return None
    place = s.rng.choice(places)
    kettle = s.rng.choice(("kettle", "electric_kettle"))
    obj = s.add_object(kettle, place.name, "on", is_powered_on=False, is_filled=False)
    return f"added empty {kettle} {obj.name} on {place.name}{s.where(place.name)} (is_heater=true, off)"


def _dirty_table_dish(s: _Scene) -> str | None:
    places = s.furniture(("dining_table", "coffee_table", "table", "desk"))
    if not places:
        return None
    place = s.rng.choice(places)
    dish = s.rng.choice(("plate", "bowl", "mug", "wine_glass", "coffee_mug"))
    obj = s.add_object(dish, place.name, "on", is_clean=False)
    return f"added dirty {dish} {obj.name} on {place.name}{s.where(place.name)}"


def _dirty_state(s: _Scene) -> str | None:
    if s.rng.random() < 0.5:
        clean = [r for r in s.graph.rooms if r.states.get("is_clean") is True]
        if clean:
            room = s.rng.choice(clean)
            room.states["is_clean"] = False
            return f"made room {room.name} dirty (is_clean=false)"
    clean = [f for f in s.graph.furnitures if f.states.get("is_clean") is True and s.kind.get(f.name)]
    if not clean:
        return None
    piece = s.rng.choice(clean)
    piece.states["is_clean"] = False
    return f"made {piece.name}{s.where(piece.name)} dirty (is_clean=false)"


def _belonging_object(s: _Scene) -> str | None:
    places = [f for f in s.graph.furnitures if s.kind.get(f.name)
              and pool_for(s.room_type.get(s.room_of(f.name) or ""), s.kind[f.name])]
    if not places:
        return None
    place = s.rng.choice(places)
    pool = pool_for(s.room_type.get(s.room_of(place.name) or ""), s.kind[place.name])
    item = s.rng.choices(list(pool), weights=[it.weight for it in pool], k=1)[0]
    relation = s.relation_for(place)
    obj = s.add_object(item.type, place.name, relation)
    shown = _describe_states(obj.states, ("is_powered_on", "is_open", "is_filled"))
    return f"added {item.type} {obj.name} {relation} {place.name}{s.where(place.name)}{shown}"


#: The recipes with their weights.
RECIPES: tuple[tuple[str, Recipe, float], ...] = (
    ("dirty_dish_by_sink", _dirty_dish_by_sink, 2.0), ("book", _book_by_bed, 1.0), ("lamp_off", _lamp_off, 1.5),
    ("cleaning_tool", _cleaning_tool, 1.5), ("floor_cleaner", _floor_cleaner, 1.0),
    ("closed_container", _closed_container, 1.5), ("unlit_candle", _unlit_candle, 0.8), ("kettle", _kettle, 0.8),
    ("dirty_table_dish", _dirty_table_dish, 1.0), ("dirty_state", _dirty_state, 1.0),
    ("belonging_object", _belonging_object, 2.0),
)


def augment_scene(graph: SceneGraph, seed: int, *, inject: int = 5) -> tuple[SceneGraph, list[str]]:
    """A copy of `graph` with `inject` task-relevant injections, and the report of each.

    `graph` should be valid (as `scenes.reader.read_scene` returns it); it is not changed.
    Deterministic by `seed`. Fewer injections are made only when no recipe finds a place
    (a scene with no known furniture)."""
    if inject < 0:
        raise ValueError(f"inject must be >= 0, got {inject}")
    scene = _Scene(graph, random.Random(f"tgpo-augment:{seed}:{inject}"))
    report: list[str] = []
    recipes = [list(r) for r in RECIPES]
    while len(report) < inject and recipes:
        index = scene.rng.choices(range(len(recipes)), weights=[r[2] for r in recipes], k=1)[0]
        recipe = recipes[index][1]
        line = recipe(scene)  # type: ignore[operator]
        if line is None:
            recipes.pop(index)  # no place for it in this scene
            continue
        recipes[index][2] /= 3  # variety: a recipe used once is less likely again
        scene.graph.invalidate()
        report.append(line)
    scene.graph.invalidate()
    return scene.graph, report


def augment_directory(source: str | Path, target: str | Path, *, seed: int = 0, inject: int = 5,
                      copies: int = 1) -> dict[str, list[str]]:
    """Augment every `*.json` scene graph in `source` into `target` (`NAME_augK.json`, K < copies);
    returns the report per written file. Files are read with `scenes.reader.read_scene`."""
    from scenes.reader import read_scene  # the reader imports nothing from here; keep the import local

    source, target = Path(source), Path(target)
    target.mkdir(parents=True, exist_ok=True)
    reports: dict[str, list[str]] = {}
    for index, path in enumerate(sorted(source.glob("*.json"))):
        base = read_scene(path).graph
        for k in range(copies):
            graph, report = augment_scene(base, seed * 100003 + index * 101 + k, inject=inject)
            out = target / f"{path.stem}_aug{k}.json"
            out.write_text(json.dumps(graph.to_dict(), indent=1) + "\n")
            reports[out.name] = report
    return reports


__all__ = ["RECIPES", "augment_directory", "augment_scene"]
