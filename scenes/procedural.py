"""Procedural households: a seeded floor plan of typed rooms, furniture by room type, objects
by furniture type, boolean states, an agent and a person, as a `SceneGraph`.

How a house is drawn (all choices from one `random.Random` seeded by the arguments, so the
same arguments give the same JSON):

1. **Rooms.** The size parameter `nodes` counts rooms + furniture + objects (the paper's
   142-node scenes). About one node in ten is a room (`rooms` overrides): the core rooms
   (kitchen, living room, bedroom, bathroom) first, then the second tier (dining room,
   corridor, more bedrooms, closet, ...), then weighted draws over all room types with a
   cap per type. A big house therefore gets more rooms, not more things per table.
2. **Furniture.** About a third of what is left. Each room first gets the furniture its
   type always has (a kitchen its refrigerator, sink and counter), then the budget is
   shared by room weight (`RoomType.share`) and drawn from the room type's list, each type
   capped per room. If the pieces cannot carry the objects, more furniture is added.
3. **Objects.** The rest, each on or in a piece with room left (`FurnitureType.capacity`),
   drawn from that piece's pool for its room (a sink in a bathroom gets a toothbrush
   holder, in a kitchen a sponge); a bowl, basket, tray or box may get a few things inside.
   A house of 40 nodes or more gets at least one floor cleaner and one cleaning tool.
4. **States** come from each type's traits (`scenes.vocabulary.STATE_TRAITS`); the drawn
   ones (clean, open, powered on, filled, lit) are drawn per instance. Refrigerators and
   freezers are on. Rooms are clean or not and need a floor cleaner.
5. **Actors.** `agent_0` stands in a room; `person_0` in a room or on a seat or bed.

Names are `type_N` with one running number over rooms, furniture, then objects.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from scenes.graph import Actor, Entity, Link, SceneGraph
from scenes.vocabulary import (
    CORE_ROOMS,
    FURNITURE_TYPES,
    OBJECT_CONTENTS,
    OBJECT_TYPES,
    ROOM_TYPES,
    SECOND_TIER,
    STATE_PROBABILITY,
    STATE_TRAITS,
    Item,
    parse_items,
    pool_for,
)

MIN_NODES = 10
MAX_NODES = 1000

#: Furniture that is always on.
ALWAYS_ON = frozenset({"refrigerator", "fridge", "freezer", "water_heater"})
#: Where a person may sit or lie.
SEATS = frozenset({"couch", "sofa", "armchair", "recliner", "bed", "chair", "dining_chair", "office_chair",
                   "bench", "patio_chair", "porch_chair"})
#: Rooms where the agent does not start (it starts indoors).
OUTDOOR_ROOMS = frozenset({"balcony", "terrace", "porch", "patio", "outdoor", "garden", "driveway", "toolshed"})
#: Where floor cleaners are kept, best first.
CLEANER_ROOMS = ("utility_room", "laundry_room", "closet", "storage_room", "garage", "pantry", "kitchen", "hallway")
FLOOR_CLEANERS = ("mop", "vacuum_cleaner", "broom")


@dataclass
class _Furniture:
    type: str
    room: int
    capacity: int
    used: int = 0


@dataclass
class _Object:
    type: str
    parent: tuple[str, int]  # ("f", furniture index) or ("o", object index)
    relation: str
    children: list[int] = field(default_factory=list)


def room_count(nodes: int) -> int:
    """The number of rooms `generate_household` gives a house of `nodes` nodes (before jitter)."""
    return max(4 if nodes >= 24 else 3, min(40, round(nodes / 10)))


def _weighted(rng: random.Random, items: list[Item] | tuple[Item, ...], weights: list[float] | None = None) -> Item:
    weights = weights if weights is not None else [it.weight for it in items]
    return rng.choices(list(items), weights=weights, k=1)[0]


def _pick_rooms(n: int, rng: random.Random) -> list[str]:
    chosen: list[str] = []
    # The second tier comes in a lightly shuffled order: a dining room usually before a garage.
    tier = [name for _, name in sorted((i + rng.uniform(0, 6), name) for i, name in enumerate(SECOND_TIER))]
    for name in (*CORE_ROOMS, *tier):
        if len(chosen) >= n:
            return chosen
        chosen.append(name)
    names = list(ROOM_TYPES)
    while len(chosen) < n:
        weights = [ROOM_TYPES[r].weight if chosen.count(r) < ROOM_TYPES[r].max_count else 0.0 for r in names]
        if sum(weights) == 0:
            weights = [ROOM_TYPES[r].weight for r in names]
        chosen.append(rng.choices(names, weights=weights, k=1)[0])
    return chosen


def _draw_states(traits: str, rng: random.Random, type_name: str) -> dict[str, bool]:
    states: dict[str, bool] = {"is_clean": rng.random() < STATE_PROBABILITY["is_clean"]}
    for letter in traits:
        fixed, drawn = STATE_TRAITS[letter]
        for key in fixed:
            states[key] = True
        for key in drawn:
            states[key] = rng.random() < STATE_PROBABILITY.get(key, 0.5)
    if type_name in ALWAYS_ON and states.get("is_powerable"):
        states["is_powered_on"] = True
    return states


class _House:
    """The house being drawn: room types, furniture, objects (indices, named at the end)."""

    def __init__(self, rng: random.Random, room_types: list[str]):
        self.rng = rng
        self.rooms = room_types
        self.furniture: list[_Furniture] = []
        self.objects: list[_Object] = []
        self.counts: list[dict[str, int]] = [{} for _ in room_types]

    # ---------------------------------------------------------------- furniture
    def options(self, room: int) -> list[Item]:
        spec = ROOM_TYPES[self.rooms[room]]
        return [it for it in spec.furniture if self.counts[room].get(it.type, 0) < it.max]

    def add_furniture(self, room: int, type_name: str) -> None:
        spec = FURNITURE_TYPES[type_name]
        capacity = spec.capacity
        if capacity > 1:
            capacity = self.rng.randint(max(1, capacity - 2), capacity)
        self.furniture.append(_Furniture(type_name, room, capacity))
        self.counts[room][type_name] = self.counts[room].get(type_name, 0) + 1

    def add_optional(self, room: int, *, carrying: bool = False) -> bool:
        options = self.options(room)
        if carrying:
            options = [it for it in options if FURNITURE_TYPES[it.type].capacity > 0]
        if not options:
            return False
        self.add_furniture(room, _weighted(self.rng, options).type)
        return True

    def furnish(self, budget: int) -> None:
        for room, name in enumerate(self.rooms):
            for it in ROOM_TYPES[name].furniture:
                if it.required:
                    self.add_furniture(room, it.type)
        remaining = budget - len(self.furniture)
        if remaining <= 0:
            return
        shares = [ROOM_TYPES[r].share for r in self.rooms]
        total = sum(shares)
        quotas = [remaining * s / total for s in shares]
        for room, quota in enumerate(quotas):
            whole = int(quota) + (1 if self.rng.random() < quota - int(quota) else 0)
            for _ in range(whole):
                if len(self.furniture) >= budget or not self.add_optional(room):
                    break
        while len(self.furniture) < budget:
            open_rooms = [r for r in range(len(self.rooms)) if self.options(r)]
            if not open_rooms:
                return
            room = self.rng.choices(open_rooms, weights=[shares[r] for r in open_rooms], k=1)[0]
            self.add_optional(room)

    def grow_capacity(self, needed: int) -> int:
        """Add carrying furniture until the pieces can take `needed` objects (each added piece
        takes one node from the objects); returns the new number of objects."""
        shares = [ROOM_TYPES[r].share for r in self.rooms]
        while sum(f.capacity for f in self.furniture) < needed and needed > 0:
            open_rooms = [r for r in range(len(self.rooms))
                          if any(FURNITURE_TYPES[it.type].capacity > 0 for it in self.options(r))]
            if not open_rooms:
                carriers = [f for f in self.furniture if f.capacity > 0]
                for f in carriers:  # every room is full: let the pieces carry a little more
                    f.capacity += 1
                if not carriers:
                    break
                continue
            room = self.rng.choices(open_rooms, weights=[shares[r] for r in open_rooms], k=1)[0]
            self.add_optional(room, carrying=True)
            needed -= 1
        return needed

    # ---------------------------------------------------------------- objects
    def place_objects(self, count: int) -> None:
        left = count
        on_piece: list[dict[str, int]] = [{} for _ in self.furniture]
        while left > 0:
            free = [i for i, f in enumerate(self.furniture) if f.used < f.capacity]
            if not free:
                break
            i = self.rng.choices(free, weights=[self.furniture[j].capacity - self.furniture[j].used
                                                for j in free], k=1)[0]
            piece = self.furniture[i]
            pool = pool_for(self.rooms[piece.room], piece.type)
            if not pool:
                piece.capacity = piece.used
                continue
            seen = on_piece[i]
            item = _weighted(self.rng, pool, [it.weight / (1 + 2 * seen.get(it.type, 0)) for it in pool])
            seen[item.type] = seen.get(item.type, 0) + 1
            inside = FURNITURE_TYPES[piece.type].inside
            relation = "in" if self.rng.random() < inside else "on"
            self.objects.append(_Object(item.type, ("f", i), relation))
            piece.used += 1
            left -= 1
            contents = OBJECT_CONTENTS.get(item.type)
            if contents and left > 0 and self.rng.random() < 0.45:
                parent = len(self.objects) - 1
                for _ in range(self.rng.randint(1, min(3, left))):
                    child = _weighted(self.rng, parse_items(contents)).type
                    self.objects.append(_Object(child, ("o", parent), "in"))
                    self.objects[parent].children.append(len(self.objects) - 1)
                    left -= 1
        # Only happens when the furniture cannot carry the objects at all (tiny houses).
        while left > 0 and self.furniture:
            i = self.rng.randrange(len(self.furniture))
            pool = pool_for(self.rooms[self.furniture[i].room], self.furniture[i].type)
            if pool:
                self.objects.append(_Object(_weighted(self.rng, pool).type, ("f", i), "on"))
                left -= 1

    def ensure_cleaning(self) -> None:
        """At least one floor cleaner (kept where cleaners are kept) and one cleaning tool."""
        kinds = [OBJECT_TYPES.get(o.type, "") for o in self.objects]
        if not any("f" in k for k in kinds):
            self._swap_in(self.rng.choice(FLOOR_CLEANERS), CLEANER_ROOMS)
        if not any("t" in k for k in [OBJECT_TYPES.get(o.type, "") for o in self.objects]):
            self._swap_in("dish_sponge" if "kitchen" in self.rooms else "sponge", ("kitchen", "bathroom"))

    def _swap_in(self, type_name: str, rooms: tuple[str, ...]) -> None:
        for room_type in rooms:
            candidates = [j for j, o in enumerate(self.objects)
                          if o.parent[0] == "f" and not o.children
                          and self.rooms[self.furniture[o.parent[1]].room] == room_type
                          and FURNITURE_TYPES[self.furniture[o.parent[1]].type].capacity >= 2]
            if candidates:
                self.objects[self.rng.choice(candidates)].type = type_name
                return

    # ---------------------------------------------------------------- graph
    def to_graph(self) -> SceneGraph:
        rng = self.rng
        number = 0

        def name(type_name: str) -> str:
            nonlocal number
            number += 1
            return f"{type_name}_{number}"

        room_names = [name(r) for r in self.rooms]
        rooms = [Entity(n, t, {"is_clean": rng.random() < 0.6, "require_floor_cleaner": True})
                 for n, t in zip(room_names, self.rooms, strict=True)]
        furn_names = [name(f.type) for f in self.furniture]
        furnitures = [Entity(n, f.type, _draw_states(FURNITURE_TYPES[f.type].traits, rng, f.type))
                      for n, f in zip(furn_names, self.furniture, strict=True)]
        obj_names = [name(o.type) for o in self.objects]
        objects = [Entity(n, o.type, _draw_states(OBJECT_TYPES.get(o.type, ""), rng, o.type))
                   for n, o in zip(obj_names, self.objects, strict=True)]
        links = [Link(room_names[f.room], n, "in") for n, f in zip(furn_names, self.furniture, strict=True)]
        for n, o in zip(obj_names, self.objects, strict=True):
            parent = furn_names[o.parent[1]] if o.parent[0] == "f" else obj_names[o.parent[1]]
            links.append(Link(parent, n, o.relation))
        indoor = [i for i, r in enumerate(self.rooms) if r not in OUTDOOR_ROOMS] or list(range(len(self.rooms)))
        agent = Actor("agent_0", room_names[rng.choice(indoor)])
        seats = [i for i, f in enumerate(self.furniture) if f.type in SEATS]
        on_seat = bool(seats) and rng.random() < 0.25
        person = Actor("person_0", furn_names[rng.choice(seats)] if on_seat else room_names[rng.choice(indoor)])
        return SceneGraph(rooms=rooms, furnitures=furnitures, objects=objects, agents=[agent], persons=[person],
                          links=links)


def generate_household(seed: int, nodes: int = 140, *, rooms: int | None = None) -> SceneGraph:
    """A procedural household of about `nodes` rooms + furniture + objects (meant for 30 to 350;
    the count is exact unless the furniture cannot carry that many objects), deterministic by
    `seed`. `rooms` fixes the number of rooms (default about `nodes / 10`)."""
    if not MIN_NODES <= nodes <= MAX_NODES:
        raise ValueError(f"nodes must be between {MIN_NODES} and {MAX_NODES}, got {nodes}")
    rng = random.Random(f"tgpo-household:{seed}:{nodes}:{rooms}")
    if rooms is None:
        n_rooms = max(4 if nodes >= 24 else 3, min(40, round(nodes / 10 * rng.uniform(0.9, 1.1))))
    else:
        if rooms < 1 or rooms >= nodes:
            raise ValueError(f"rooms must be between 1 and nodes - 1, got {rooms}")
        n_rooms = rooms
    house = _House(rng, _pick_rooms(n_rooms, rng))
    rest = nodes - n_rooms
    house.furnish(max(1, round(rest * rng.uniform(0.3, 0.36))))
    n_objects = max(0, rest - len(house.furniture))
    n_objects = house.grow_capacity(n_objects)
    house.place_objects(n_objects)
    if nodes >= 40:
        house.ensure_cleaning()
    return house.to_graph()


def node_count(graph: SceneGraph) -> int:
    """Rooms + furniture + objects: the size measure of `generate_household`."""
    return len(graph.rooms) + len(graph.furnitures) + len(graph.objects)


__all__ = ["generate_household", "node_count", "room_count"]
