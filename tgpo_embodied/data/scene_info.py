"""What a scene offers the task generators (SceneInfo, computed once per scene) and how to mention its entities."""

from __future__ import annotations

import random
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

from planner.state import object_types, receptacles, state_from_scene
from scenes.graph import SceneGraph
from tgpo_embodied.data import wording as W
from tgpo_embodied.data.vocab import (
    BAD_BOXES,
    DRINK_DISPENSERS,
    LAMPS,
    MAX_HELPERS,
    NO_PUT_IN,
    NOT_PORTABLE,
    PUT_AWAY,
    SURFACES,
    TOOLS,
    head,
)

# ------------------------------------------------------------------ what a scene offers

@dataclass
class SceneInfo:
    """The affordances of one scene, computed once (generation is called thousands of times per scene)."""

    graph: SceneGraph
    types: dict[str, str]
    atoms: frozenset
    kind: dict[str, str]                # entity → its type word (`mug`, `coffee_table`)
    room_of: dict[str, str]
    support: dict[str, tuple[str, str]]  # object → (parent, "on"|"in")
    agent: str | None
    person: str | None
    person_room: str | None
    pickable: list[str]
    surfaces: list[str]
    put_away: list[str]
    lamps: list[str]
    powerables: list[str]
    openables: list[str]
    faucets: list[str]
    drink_dispensers: list[str]
    tools: list[str]
    heat_devices: list[str]
    heaters: list[str]
    dirty_items: list[str]
    dirty_furniture: list[str]
    dirty_rooms: list[str]
    fill_ok: bool = True
    type_count: Counter = field(default_factory=Counter)
    nouns_in_scene: set[str] = field(default_factory=set)

    def has(self, pred: str, *args: str) -> bool:
        return (pred, *args) in self.atoms

    def room_word(self, name: str) -> str:
        return W.humanise(self.kind.get(name, name))

    def in_rooms(self, names: Sequence[str], words: Sequence[str]) -> list[str]:
        return [n for n in names if any(w in self.kind.get(self.room_of.get(n, ""), "") for w in words)]


_INFO_CACHE: dict[int, tuple[SceneGraph, SceneInfo]] = {}


def scene_info(graph: SceneGraph) -> SceneInfo:
    hit = _INFO_CACHE.get(id(graph))
    if hit is not None and hit[0] is graph:
        return hit[1]
    info = _analyse(graph)
    if len(_INFO_CACHE) > 4096:   # a training build draws from up to a few thousand scenes
        _INFO_CACHE.clear()
    _INFO_CACHE[id(graph)] = (graph, info)
    return info


def room_of_entity(name: str, parent_of: dict[str, tuple[str, str]], types: dict[str, str]) -> str:
    """The room an entity is in, following its parent links up (at most 20); "" when none is a room."""
    seen = 0
    while name in parent_of and seen < 20:
        name = parent_of[name][0]
        seen += 1
        if types.get(name) == "room":
            return name
    return name if types.get(name) == "room" else ""


def _analyse(g: SceneGraph) -> SceneInfo:
    types = object_types(g)
    atoms = state_from_scene(g).atoms
    kind = {}
    for _, entity in g.iter_entities():
        kind[entity.name] = W.type_of(entity.name, getattr(entity, "type", None))
    parent_of: dict[str, tuple[str, str]] = {lk.child: (lk.parent, lk.kind) for lk in g.links}

    room_of = {n: room_of_entity(n, parent_of, types) for n in types}
    agent = g.agents[0].name if g.agents else None
    person = g.persons[0].name if g.persons else None
    person_room = None
    if person:
        loc = g.persons[0].location
        person_room = loc if types.get(loc) == "room" else room_of.get(loc) or None
    recs = sorted(receptacles(g))  # a set: sorted, or the order (and the tasks) would depend on PYTHONHASHSEED
    states = {e.name: e.states for _, e in g.iter_entities() if hasattr(e, "states")}

    def flag(n: str, k: str) -> bool:
        return states.get(n, {}).get(k) is True

    # Fast Downward rejects non-ASCII names (scene_graph_20 has `t‑shirt_57` with U+2011): never put them in a goal
    objects = [e.name for e in g.objects if e.name.isascii()]
    furn = [e.name for e in g.furnitures if e.name.isascii()]
    support = {o: parent_of[o] for o in objects if o in parent_of and types.get(parent_of[o][0]) != "room"}
    pickable = [o for o in objects if o in support and head(kind[o]) not in NOT_PORTABLE
                and not flag(o, "can_be_moved") and room_of.get(o)]
    surfaces = [f for f in furn if head(kind[f]) in SURFACES and types[f] == "furniture"
                and not flag(f, "can_only_place_one_object") and room_of.get(f)]
    put_away = [r for r in recs if r in types and types[r] != "room" and head(kind[r]) in PUT_AWAY
                and head(kind[r]) not in NO_PUT_IN and kind[r] not in BAD_BOXES and room_of.get(r)
                and (types[r] in ("furniture", "device") or r in pickable)]
    powerables = [n for n in (*furn, *objects) if flag(n, "is_powerable") and room_of.get(n)]
    lamps = [n for n in powerables if head(kind[n]) in LAMPS]
    openables = [f for f in furn if flag(f, "can_be_opened") and not flag(f, "is_open")]
    faucets = [f for f in (*furn, *objects) if flag(f, "has_faucet")]
    n_clean_helpers = sum(1 for a in atoms if a[0] in ("is_cleaning_tool", "has_faucet"))
    n_fill_helpers = sum(1 for a in atoms if a[0] in ("has_faucet", "can_dispense"))
    fill_ok = n_fill_helpers <= MAX_HELPERS
    drink_dispensers = [n for n in (*furn, *objects) if flag(n, "can_dispense") and kind[n] in DRINK_DISPENSERS]
    tools = [o for o in pickable if flag(o, "is_cleaning_tool") and head(kind[o]) in TOOLS]
    if n_clean_helpers > MAX_HELPERS:
        tools = []
    heat_devices = [n for n in (*furn, *objects) if flag(n, "is_heating_device") and flag(n, "is_powerable")
                    and head(kind[n]) in ("stove", "microwave", "oven", "grill")]
    heaters = [n for n in powerables if flag(n, "is_heater") and head(kind[n]) in ("kettle", "fireplace", "heater")]
    dirty_items = [o for o in pickable if states[o].get("is_clean") is False and n_clean_helpers <= MAX_HELPERS and
                   ((faucets and True) or (tools and not flag(o, "requires_water_to_clean")))]
    dirty_furniture = [f for f in furn if states[f].get("is_clean") is False and tools and room_of.get(f)
                       and head(kind[f]) in SURFACES | {"chair", "toilet", "sink", "mirror", "bathtub", "shower"}]
    dirty_rooms = [r.name for r in g.rooms if r.states.get("is_clean") is False and tools
                   and not r.states.get("require_floor_cleaner")]
    type_count = Counter(kind[o] for o in (*objects, *furn))
    nouns = set()
    for t in type_count:
        nouns.add(W.humanise(t))
        nouns.update(W.SYNONYMS.get(t, ()))
    return SceneInfo(graph=g, types=types, atoms=atoms, kind=kind, room_of=room_of, support=support, agent=agent,
                     person=person, person_room=person_room, pickable=pickable, surfaces=surfaces, put_away=put_away,
                     lamps=lamps, powerables=powerables, openables=openables, faucets=faucets,
                     drink_dispensers=drink_dispensers, fill_ok=fill_ok, tools=tools, heat_devices=heat_devices,
                     heaters=heaters,
                     dirty_items=dirty_items, dirty_furniture=dirty_furniture, dirty_rooms=dirty_rooms,
                     type_count=type_count, nouns_in_scene=nouns)


# ------------------------------------------------------------------ mentions


@dataclass
class Voice:
    """How this instruction speaks: as the persona (first person) or about them (third person)."""

    first_person: bool
    name: str
    person_room: str | None

    def me(self, rng: random.Random, info: SceneInfo) -> str:
        if self.first_person:
            return "me"
        if self.person_room and rng.random() < 0.4:
            return f"the person in the {info.room_word(self.person_room)}"
        return self.name


def _noun(info: SceneInfo, entity: str, rng: random.Random) -> str:
    t = info.kind[entity]
    options = [W.humanise(t)]
    others = {W.humanise(o) for o in info.type_count if o != t} | {
        s for o in info.type_count if o != t for s in W.SYNONYMS.get(o, ())}
    options += [s for s in W.SYNONYMS.get(t, ()) if s not in others]
    return options[0] if rng.random() < 0.6 else rng.choice(options)


def mention(info: SceneInfo, entity: str, rng: random.Random, voice: Voice | None = None) -> str | None:
    """A definite description that picks out `entity` in the scene, or None when none does."""
    t = info.kind[entity]
    noun = _noun(info, entity, rng)
    if info.type_count[t] == 1:
        if voice and voice.first_person and t in W.PERSONAL and rng.random() < 0.5:
            return f"my {noun}"
        return f"the {noun}"
    same = [o for o, k in info.kind.items() if k == t and o != entity]
    par = info.support.get(entity)
    room = info.room_of.get(entity, "")
    if par is not None:
        ptype = info.kind[par[0]]
        prep = "on" if par[1] == "on" else "in"
        if not any(info.support.get(o, ("",))[0] and info.kind.get(info.support[o][0]) == ptype for o in same):
            return f"the {noun} {prep} the {W.humanise(ptype)}"
        rtype = info.kind.get(room, "")
        if rtype and not any(info.support.get(o, ("",))[0] and info.kind.get(info.support[o][0]) == ptype
                             and info.kind.get(info.room_of.get(o, "")) == rtype for o in same):
            return f"the {noun} {prep} the {W.humanise(ptype)} in the {W.humanise(rtype)}"
    rtype = info.kind.get(room, "")
    if rtype and not any(info.kind.get(info.room_of.get(o, "")) == rtype for o in same):
        return f"the {noun} in the {W.humanise(rtype)}"
    return None


def place_mention(info: SceneInfo, entity: str) -> str | None:
    """"coffee table" or "coffee table in the living room" (without the article), None if ambiguous."""
    t = info.kind[entity]
    word = W.humanise(t)
    if info.type_count[t] == 1:
        return word
    rtype = info.kind.get(info.room_of.get(entity, ""), "")
    same = [o for o, k in info.kind.items() if k == t and o != entity]
    if rtype and not any(info.kind.get(info.room_of.get(o, "")) == rtype for o in same):
        return f"{word} in the {W.humanise(rtype)}"
    return None


__all__ = [
    "SceneInfo",
    "Voice",
    "mention",
    "place_mention",
    "scene_info",
]
