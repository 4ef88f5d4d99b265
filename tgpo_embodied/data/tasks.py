"""Synthetic task generators: Easy, Complex and Abstract tasks over a scene graph and a persona.

The paper synthesises instructions with an LLM conditioned on the scene, the domain's
skills and a persona (section `sec:data-generation`); here the same distribution is
built from *units* (one intent over grounded objects, with its goal conditions) and
templates (tgpo_embodied/data/wording.py), so that every task has a deterministic goal
specification and is achievable in principle given what the scene offers:

- Easy: one unit (sometimes two), the action and the objects named; 1-3 conditions.
- Complex: three to five units over several objects, devices and rooms, plus
  constraints (close what was opened, switch off what was used, return the tool);
  4-10 conditions, 10-25 plan actions.
- Abstract: a need in about six words ("I'm cold and tired"); conditions are `any-of`
  groups over several realisations chosen by what the scene offers and by the persona
  (a persona who dislikes coffee is served tea).

Each task's `source` records the split, scene, composition (the unit kinds or needs)
and the template ids that made its wording (`task_meta`), so that the train/test
disjointness of template families and compositions can be checked.
"""

from __future__ import annotations

import random
import re
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from planner.goals import GoalSpec
from planner.state import object_types, receptacles, state_from_scene
from scenes.graph import SceneGraph
from tgpo_embodied.data import wording as W
from tgpo_embodied.data.personas import Persona
from tgpo_embodied.task import Task

CATEGORIES = ("easy", "complex", "abstract")

# ------------------------------------------------------------------ type vocabularies (by head noun)

_NOT_PORTABLE = {"carpet", "rug", "curtain", "mirror", "picture", "painting", "tv", "television", "monitor", "car",
                 "bicycle", "treadmill", "mat", "plant", "tablecloth", "runner", "fridge", "refrigerator", "door"}
_SURFACES = {"table", "counter", "desk", "nightstand", "shelf", "shelves", "bench", "dresser", "stand", "bed",
             "couch", "sofa", "armchair", "cabinet", "island", "sideboard", "console", "vanity", "drawers", "worktop"}
_PUT_AWAY = {"cabinet", "wardrobe", "drawers", "nightstand", "shelves", "dresser", "organizer", "set", "cabinets",
             "basket", "box", "bin", "bag", "trashcan", "rack", "closet", "chest", "bench"}
_NO_PUT_IN = {"toilet", "oven", "microwave", "washer", "dryer", "dishwasher", "sink", "shower", "stove", "pot",
              "pan", "bowl", "tea_bag", "mitt", "door", "counter"}
_LAMPS = {"lamp", "light", "lantern"}
_SCREENS = {"tv", "television", "monitor", "laptop", "console", "device", "computer"}
_DRINKWARE = {"cup", "mug", "glass", "bottle", "tumbler", "teacup", "wineglass", "flask", "thermos"}
_FOOD = {"apple", "banana", "cake", "bread", "sandwich", "cereal", "fruit", "egg", "carton", "cheese", "juice",
         "soup", "pizza", "cookie", "cookies", "snack", "yogurt", "butter", "orange", "lemon", "muffin", "croissant",
         "bagel", "pie", "pastry", "box"}
_FRIDGE_OK = {"apple", "banana", "cake", "carton", "cheese", "juice", "yogurt", "butter", "milk", "egg", "fruit"}
_SOFT = {"blanket", "throw", "pillow", "cushion", "quilt", "duvet"}
_READ = {"book", "magazine", "newspaper", "novel", "cookbook"}
#: Liquids nobody drinks, though they come in bottles.
_NOT_DRINKS = ("shampoo", "soap", "oil", "detergent", "lotion", "perfume", "conditioner", "spray", "sauce", "ketchup",
               "vinegar", "cleaner", "bleach", "softener", "mouthwash", "syrup", "spice", "ink", "paint", "vase")
_TABLEWARE = {"plate", "bowl", "napkin", "spoon", "fork", "knife", "coaster", "tray", "placemat"}
_DECOR = {"candle", "centerpiece", "vase", "flower", "flowers", "bowl", "basket", "coaster", "set", "tray"}
_TOOLS = {"sponge", "towel", "cloth", "dishcloth", "brush", "rag", "duster", "wipe", "wipes", "mop", "broom",
          "spray", "napkin"}
_LIVING = ("living", "lounge", "family", "tv", "television", "dining", "rec")
_SWITCHABLE = {"tv", "television", "monitor", "laptop", "computer", "maker", "kettle", "radio", "speaker", "console",
               "fan", "heater", "washer", "dryer", "dishwasher", "microwave", "oven", "stove", "blender", "toaster",
               "fireplace", "charger", "machine", "soundbar", "bar", "player", "device", "iron", "printer", "purifier"}
_BAD_BOXES = {"cereal_box", "snack_box", "juice_box", "crayon_box", "package_box", "snack_bag", "tea_bag", "pizza_box",
              "candy_bag", "jewelry_box", "tissue_box", "facial_tissue_box", "medication_box"}
#: The reference annotator lists every tool / faucet / dispenser of the scene as related objects of a cleaning or
#: filling subgoal, and the pruned problem grows with them (60 objects: ~7 s per Fast Downward call, 24: ~0.5 s).
#: Scenes with more helpers than this get no cleaning / filling goals, to keep annotation within its time budget.
MAX_HELPERS = 12
_DRINK_DISPENSERS = {"coffee_maker", "espresso_machine", "kettle", "electric_kettle", "water_dispenser",
                     "water_filter", "teapot"}


def head(type_name: str) -> str:
    return type_name.lower().rsplit("_", 1)[-1]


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
    if len(_INFO_CACHE) > 256:
        _INFO_CACHE.clear()
    _INFO_CACHE[id(graph)] = (graph, info)
    return info


def _analyse(g: SceneGraph) -> SceneInfo:
    types = object_types(g)
    atoms = state_from_scene(g).atoms
    kind = {}
    for _, entity in g.iter_entities():
        kind[entity.name] = W.type_of(entity.name, getattr(entity, "type", None))
    parent_of: dict[str, tuple[str, str]] = {lk.child: (lk.parent, lk.kind) for lk in g.links}

    def room(name: str) -> str:
        seen = 0
        while name in parent_of and seen < 20:
            name = parent_of[name][0]
            seen += 1
            if types.get(name) == "room":
                return name
        return name if types.get(name) == "room" else ""

    room_of = {n: room(n) for n in types}
    agent = g.agents[0].name if g.agents else None
    person = g.persons[0].name if g.persons else None
    person_room = None
    if person:
        loc = g.persons[0].location
        person_room = loc if types.get(loc) == "room" else room_of.get(loc) or None
    recs = receptacles(g)
    states = {e.name: e.states for _, e in g.iter_entities() if hasattr(e, "states")}

    def flag(n: str, k: str) -> bool:
        return states.get(n, {}).get(k) is True

    # Fast Downward rejects non-ASCII names (scene_graph_20 has `t‑shirt_57` with U+2011): never put them in a goal
    objects = [e.name for e in g.objects if e.name.isascii()]
    furn = [e.name for e in g.furnitures if e.name.isascii()]
    support = {o: parent_of[o] for o in objects if o in parent_of and types.get(parent_of[o][0]) != "room"}
    pickable = [o for o in objects if o in support and head(kind[o]) not in _NOT_PORTABLE
                and not flag(o, "can_be_moved") and room_of.get(o)]
    surfaces = [f for f in furn if head(kind[f]) in _SURFACES and types[f] == "furniture"
                and not flag(f, "can_only_place_one_object") and room_of.get(f)]
    put_away = [r for r in recs if r in types and types[r] != "room" and head(kind[r]) in _PUT_AWAY
                and head(kind[r]) not in _NO_PUT_IN and kind[r] not in _BAD_BOXES and room_of.get(r)
                and (types[r] in ("furniture", "device") or r in pickable)]
    powerables = [n for n in (*furn, *objects) if flag(n, "is_powerable") and room_of.get(n)]
    lamps = [n for n in powerables if head(kind[n]) in _LAMPS]
    openables = [f for f in furn if flag(f, "can_be_opened") and not flag(f, "is_open")]
    faucets = [f for f in (*furn, *objects) if flag(f, "has_faucet")]
    n_clean_helpers = sum(1 for a in atoms if a[0] in ("is_cleaning_tool", "has_faucet"))
    n_fill_helpers = sum(1 for a in atoms if a[0] in ("has_faucet", "can_dispense"))
    fill_ok = n_fill_helpers <= MAX_HELPERS
    drink_dispensers = [n for n in (*furn, *objects) if flag(n, "can_dispense") and kind[n] in _DRINK_DISPENSERS]
    tools = [o for o in pickable if flag(o, "is_cleaning_tool") and head(kind[o]) in _TOOLS]
    if n_clean_helpers > MAX_HELPERS:
        tools = []
    heat_devices = [n for n in (*furn, *objects) if flag(n, "is_heating_device") and flag(n, "is_powerable")
                    and head(kind[n]) in ("stove", "microwave", "oven", "grill")]
    heaters = [n for n in powerables if flag(n, "is_heater") and head(kind[n]) in ("kettle", "fireplace", "heater")]
    dirty_items = [o for o in pickable if states[o].get("is_clean") is False and n_clean_helpers <= MAX_HELPERS and
                   ((faucets and True) or (tools and not flag(o, "requires_water_to_clean")))]
    dirty_furniture = [f for f in furn if states[f].get("is_clean") is False and tools and room_of.get(f)
                       and head(kind[f]) in _SURFACES | {"chair", "toilet", "sink", "mirror", "bathtub", "shower"}]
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


# ------------------------------------------------------------------ units


@dataclass
class Unit:
    """One intent over grounded objects: its goal conditions, wording slots and an estimate of its plan length."""

    kind: str
    conditions: list[Any]
    slots: dict[str, str]
    objects: set[str]
    est: int
    opened: set[str] = field(default_factory=set)   # closed things the plan must open
    powered: set[str] = field(default_factory=set)  # things it may switch on that may be switched off after


def _src_opened(info: SceneInfo, obj: str) -> set[str]:
    """Closed openables between `obj` and its room that the plan must open to take it out."""
    out = set()
    cur = obj
    for _ in range(6):
        par = info.support.get(cur) or ((info.graph.parent(cur).parent, info.graph.parent(cur).kind)
                                         if info.graph.parent(cur) else None)
        if par is None or info.types.get(par[0]) == "room":
            break
        if par[1] == "in" and info.has("can_be_opened", par[0]) and not info.has("is_open", par[0]):
            out.add(par[0])
        cur = par[0]
    return out


def _obj_slots(info: SceneInfo, obj: str, rng: random.Random, voice: Voice) -> dict[str, str] | None:
    m = mention(info, obj, rng, voice)
    if m is None:
        return None
    par = info.support.get(obj)
    return {"obj": m, "src": W.humanise(info.kind[par[0]]) if par else "shelf"}


def _pick(rng: random.Random, items: Sequence[str], used: set[str]) -> str | None:
    free = [x for x in items if x not in used]
    return rng.choice(free) if free else None


def unit_bring(info, rng, voice, used) -> Unit | None:
    if not info.person:
        return None
    obj = _pick(rng, info.pickable, used)
    if obj is None or info.has("p_holding", info.person, obj):
        return None
    slots = _obj_slots(info, obj, rng, voice)
    if slots is None:
        return None
    opened = _src_opened(info, obj)
    slots["me"] = voice.me(rng, info)
    return Unit("bring", [f"(p_holding {info.person} {obj})"], slots, {obj}, 4 + len(opened), opened)


def unit_bring_any(info, rng, voice, used) -> Unit | None:
    if not info.person:
        return None
    by_noun: dict[str, list[str]] = {}
    for o in info.pickable:
        if o not in used:
            by_noun.setdefault(W.humanise(head(info.kind[o])), []).append(o)
    groups = [(n, os) for n, os in by_noun.items() if len(os) >= 2]
    if not groups:
        return None
    noun, objs = rng.choice(sorted(groups))
    objs = sorted(objs, key=lambda o: len(_src_opened(info, o)))[:5]
    slots = {"anyobj": W.article(noun), "me": voice.me(rng, info)}
    conds = [{"any-of": [f"(p_holding {info.person} {o})" for o in objs]}]
    return Unit("bring_any", conds, slots, set(objs), 4)


def _surface_for(info, rng, obj, used, near: str | None = None) -> str | None:
    cur = info.support.get(obj, ("", ""))[0]
    options = [s for s in info.surfaces if s != cur and s not in used and place_mention(info, s)]
    if near:
        local = [s for s in options if info.room_of.get(s) == near]
        options = local or options
    return rng.choice(options) if options else None


def unit_put_on(info, rng, voice, used, near: str | None = None) -> Unit | None:
    obj = _pick(rng, info.pickable, used)
    if obj is None:
        return None
    surface = _surface_for(info, rng, obj, used, near)
    slots = _obj_slots(info, obj, rng, voice)
    if surface is None or slots is None:
        return None
    slots.update(surface=place_mention(info, surface) or "", sroom=info.room_word(info.room_of[surface]))
    opened = _src_opened(info, obj)
    return Unit("put_on", [f"(item_on_surface {obj} {surface})"], slots, {obj}, 4 + len(opened), opened)


def unit_put_in(info, rng, voice, used) -> Unit | None:
    obj = _pick(rng, info.pickable, used)
    if obj is None:
        return None
    cur = info.support.get(obj, ("", ""))[0]
    food = head(info.kind[obj]) in _FRIDGE_OK
    options = [r for r in info.put_away if r != cur and r != obj and r not in used and place_mention(info, r)
               and (head(info.kind[r]) not in ("refrigerator", "fridge") or food)]
    slots = _obj_slots(info, obj, rng, voice)
    if not options or slots is None:
        return None
    rec = rng.choice(options)
    slots["rec"] = place_mention(info, rec) or ""
    opened = _src_opened(info, obj)
    if info.has("can_be_opened", rec) and not info.has("is_open", rec):
        opened.add(rec)
    return Unit("put_in", [f"(item_in_receptacle {obj} {rec})"], slots, {obj}, 4 + len(opened), opened)


def unit_next_to(info, rng, voice, used) -> Unit | None:
    pairs = [(o, s) for o, (s, k) in info.support.items() if k == "on" and s in info.surfaces and o not in used]
    if not pairs:
        return None
    ref, surface = rng.choice(pairs)
    obj = _pick(rng, [o for o in info.pickable if info.support.get(o, ("",))[0] != surface and o != ref], used)
    if obj is None:
        return None
    slots = _obj_slots(info, obj, rng, voice)
    ref_m = mention(info, ref, rng)
    if slots is None or ref_m is None or place_mention(info, surface) is None:
        return None
    slots.update(ref=ref_m, surface=place_mention(info, surface) or "")
    opened = _src_opened(info, obj)
    return Unit("next_to", [f"(next_to {obj} {ref} {surface})"], slots, {obj, ref}, 4 + len(opened), opened)


def _device_slots(info, dev) -> dict[str, str] | None:
    pm = place_mention(info, dev)
    if pm is None:
        t = info.kind[dev]
        same_room = [o for o, k in info.kind.items() if k == t and info.room_of.get(o) == info.room_of.get(dev)]
        if len(same_room) != 1:
            return None
        pm = W.humanise(t)
    return {"dev": pm, "droom": info.room_word(info.room_of.get(dev, ""))}


def unit_turn_on(info, rng, voice, used) -> Unit | None:
    options = [d for d in info.powerables if d not in used and not info.has("is_powered_on", d)
               and d not in info.lamps and head(info.kind[d]) in _SWITCHABLE]
    if not options:
        return None
    dev = rng.choice(options)
    slots = _device_slots(info, dev)
    if slots is None:
        return None
    return Unit("turn_on", [f"(is_powered_on {dev})"], slots, {dev}, 2, powered={dev})


def unit_light(info, rng, voice, used, room: str | None = None) -> Unit | None:
    options = [d for d in info.lamps if d not in used and not info.has("is_powered_on", d)]
    if room:
        options = [d for d in options if info.room_of.get(d) == room] or options
    if not options:
        return None
    dev = rng.choice(options)
    slots = _device_slots(info, dev)
    if slots is None:
        return None
    slots["me"] = voice.me(rng, info)
    return Unit("light", [f"(is_powered_on {dev})"], slots, {dev}, 2, powered={dev})


def unit_open(info, rng, voice, used) -> Unit | None:
    dev = _pick(rng, info.openables, used)
    if dev is None:
        return None
    slots = _device_slots(info, dev)
    if slots is None:
        return None
    return Unit("open", [f"(is_open {dev})"], slots, {dev}, 2)


def _drinkware(info: SceneInfo, used: set[str]) -> list[str]:
    return [o for o in info.pickable if info.types[o] == "container" and head(info.kind[o]) in _DRINKWARE
            and not any(w in info.kind[o] for w in _NOT_DRINKS) and not info.has("is_filled", o) and o not in used]


def unit_fill_bring(info, rng, voice, used) -> Unit | None:
    if not info.person or not info.faucets or not info.fill_ok:
        return None
    obj = _pick(rng, _drinkware(info, used), set())
    if obj is None:
        return None
    slots = _obj_slots(info, obj, rng, voice)
    if slots is None:
        return None
    faucet = rng.choice(info.faucets)
    slots.update(me=voice.me(rng, info), faucet=W.humanise(info.kind[faucet]))
    opened = _src_opened(info, obj)
    conds = [f"(is_filled {obj})", f"(p_holding {info.person} {obj})"]
    return Unit("fill_bring", conds, slots, {obj}, 6 + len(opened), opened)


def unit_clean_item(info, rng, voice, used) -> Unit | None:
    obj = _pick(rng, info.dirty_items, used)
    if obj is None:
        return None
    slots = _obj_slots(info, obj, rng, voice)
    if slots is None:
        return None
    slots["faucet"] = W.humanise(info.kind[info.faucets[0]]) if info.faucets else "sink"
    opened = _src_opened(info, obj)
    return Unit("clean_item", [f"(is_clean {obj})"], slots, {obj}, 4 + len(opened), opened)


def unit_clean_furniture(info, rng, voice, used, with_return: bool = False) -> Unit | None:
    furn = _pick(rng, info.dirty_furniture, used)
    tool = _pick(rng, info.tools, used)
    if furn is None or tool is None or place_mention(info, furn) is None:
        return None
    tool_m = mention(info, tool, rng)
    if tool_m is None:
        return None
    slots = {"furn": place_mention(info, furn) or "", "tool": tool_m}
    conds: list[Any] = [f"(is_clean {furn})"]
    opened = _src_opened(info, tool)
    est = 4 + len(opened)
    kind = "clean_furniture"
    if with_return:
        cur = info.support[tool][0]
        room = info.room_of.get(cur) or info.room_of.get(furn)
        homes = [x for x in info.surfaces if x != cur and x != furn and x not in used and place_mention(info, x)
                 and info.room_of.get(x) in (room, info.room_of.get(furn))]
        if homes:
            home = rng.choice(homes)
            conds.append(f"(item_on_surface {tool} {home})")
            slots["home"] = place_mention(info, home) or ""
            slots["home_how"] = "on"
            est += 2
            kind = "clean_with_tool"
    return Unit(kind, conds, slots, {furn, tool}, est, opened)


def unit_heat(info, rng, voice, used) -> Unit | None:
    if not info.heat_devices:
        return None
    food = [o for o in info.pickable if head(info.kind[o]) in _FOOD and info.kind[o] not in ("shoe_box", "storage_box")
            and not info.has("is_heated", o)]
    obj = _pick(rng, food, used)
    if obj is None:
        return None
    slots = _obj_slots(info, obj, rng, voice)
    if slots is None:
        return None
    dev = rng.choice(info.heat_devices)
    slots["heater"] = W.humanise(info.kind[dev])
    opened = _src_opened(info, obj)
    return Unit("heat", [f"(is_heated {obj})"], slots, {obj, dev}, 6 + len(opened), opened, powered={dev})


UNIT_BUILDERS: dict[str, Callable[..., Unit | None]] = {
    "bring": unit_bring, "bring_any": unit_bring_any, "put_on": unit_put_on, "put_in": unit_put_in,
    "next_to": unit_next_to, "turn_on": unit_turn_on, "light": unit_light, "open": unit_open,
    "fill_bring": unit_fill_bring, "clean_item": unit_clean_item, "clean_furniture": unit_clean_furniture,
    "heat": unit_heat,
}
EASY_WEIGHTS = {"bring": 24, "bring_any": 6, "put_on": 16, "put_in": 10, "next_to": 4, "turn_on": 6, "light": 10,
                "open": 2, "fill_bring": 10, "clean_item": 5, "clean_furniture": 4, "heat": 3}
COMPLEX_WEIGHTS = {"bring": 16, "put_on": 18, "put_in": 12, "next_to": 5, "turn_on": 6, "light": 8,
                   "fill_bring": 10, "clean_item": 4, "clean_furniture": 8, "heat": 4}
#: Pairs of unit kinds that only test tasks combine (compositions unseen in training).
HELD_OUT_PAIRS = frozenset({frozenset(p) for p in (("fill_bring", "light"), ("heat", "put_in"),
                                                     ("clean_furniture", "bring"), ("next_to", "turn_on"),
                                                     ("clean_item", "light"))})


def composition_held_out(kinds: Sequence[str]) -> bool:
    ks = [k.replace("clean_with_tool", "clean_furniture") for k in kinds]
    return any(frozenset((a, b)) in HELD_OUT_PAIRS for i, a in enumerate(ks) for b in ks[i + 1:] if a != b)


# ------------------------------------------------------------------ wording of units


def _clause(unit: Unit, rng: random.Random, split: str, voice: Voice, ids: list[str], *,
            sentence_ok: bool) -> str:
    key = {"clean_with_tool": "clean_furniture"}.get(unit.kind, unit.kind)
    templates = [t for t in W.UNIT_TEMPLATES[key][split] if t.slots() <= set(unit.slots) | {"proom"}
                 and (voice.first_person or not t.first_person) and (sentence_ok or not t.sentence)
                 and ("proom" not in t.slots() or voice.person_room)]
    if not templates:
        templates = [t for t in W.UNIT_TEMPLATES[key][split] if not t.sentence and not t.first_person
                     and t.slots() <= set(unit.slots)]
    t = rng.choice(templates)
    ids.append(t.id)
    slots = dict(unit.slots)
    if voice.person_room:
        slots["proom"] = W.humanise(re.sub(r"_\d+$", "", voice.person_room))
    text = W.render_clause(t, rng, slots)
    if unit.kind == "clean_with_tool" and "home" in unit.slots:
        key2 = "put_back_tool" if unit.slots.get("home_how") == "on" else "return_tool_in"
        t2 = rng.choice(W.UNIT_TEMPLATES[key2][split])
        ids.append(t2.id)
        text = f"{text.rstrip('.')}, then {W.render_clause(t2, rng, slots)}" if not t.sentence else \
            f"{text} {W._cap(W.render_clause(t2, rng, slots))}."
    return ("!" if t.sentence else "") + text


def _sentence(clause: str, rng: random.Random, split: str, ids: list[str]) -> str:
    if clause.startswith("!"):
        return clause[1:]
    text, tid = W.wrap(clause, rng, split)
    ids.append(tid)
    return text


def _context(text: str, persona: Persona, voice: Voice, rng: random.Random, split: str, ids: list[str],
             p: float) -> str:
    if not persona.situation or rng.random() >= p:
        return text
    ctx = W.situation_clause(persona.situation, first_person=voice.first_person, name=persona.name)
    out, tid = W.with_context(text, ctx, rng, split)
    ids.append(tid)
    return out


# ------------------------------------------------------------------ generators


@dataclass
class Draft:
    """What a generator produced before it becomes a Task."""

    instruction: str
    conditions: list[Any]
    composition: list[str]
    template_ids: list[str]


def _voice(persona: Persona, info: SceneInfo, rng: random.Random) -> Voice:
    return Voice(first_person=rng.random() < 0.7, name=persona.name, person_room=info.person_room)


def _weighted(rng: random.Random, weights: dict[str, int], exclude: set[str] = frozenset()) -> str:
    keys = [k for k in weights if k not in exclude]
    return rng.choices(keys, weights=[weights[k] for k in keys])[0]


def generate_easy(info: SceneInfo, persona: Persona, rng: random.Random, split: str = "train") -> Draft | None:
    voice = _voice(persona, info, rng)
    units: list[Unit] = []
    used: set[str] = set()
    n_units = 2 if rng.random() < 0.2 else 1
    force_held_out = split == "test" and n_units == 2 and rng.random() < 0.6
    for _ in range(12):
        if len(units) == n_units:
            break
        kind = _weighted(rng, EASY_WEIGHTS)
        if units:
            kinds = [units[0].kind, kind]
            held = composition_held_out(kinds)
            if kind == units[0].kind or (held and split == "train") or (force_held_out and not held):
                continue
        unit = UNIT_BUILDERS[kind](info, rng, voice, used)
        if unit is None:
            continue
        units.append(unit)
        used |= unit.objects
    if not units:
        return None
    ids: list[str] = []
    if len(units) == 1:
        text = _sentence(_clause(units[0], rng, split, voice, ids, sentence_ok=True), rng, split, ids)
    else:
        clauses = [_clause(u, rng, split, voice, ids, sentence_ok=False) for u in units]
        text, tid = W.wrap(f"{clauses[0]} and {clauses[1]}", rng, split)
        ids.append(tid)
    text = _context(text, persona, voice, rng, split, ids, 0.3)
    conds = [c for u in units for c in u.conditions]
    return Draft(text, conds, [u.kind for u in units], ids)


def generate_complex(info: SceneInfo, persona: Persona, rng: random.Random, split: str = "train") -> Draft | None:
    voice = _voice(persona, info, rng)
    target_units = rng.randint(3, 5)
    units: list[Unit] = []
    used: set[str] = set()
    force_held_out = split == "test" and rng.random() < 0.5
    kinds_seen: list[str] = []
    for _ in range(30):
        est = sum(u.est for u in units)
        if (len(units) >= target_units and est >= 10) or est >= 16:
            break
        kind = _weighted(rng, COMPLEX_WEIGHTS)
        trial = [*kinds_seen, kind]
        if split == "train" and composition_held_out(trial):
            continue
        if kinds_seen.count(kind) >= 2:
            continue
        builder = UNIT_BUILDERS[kind]
        unit = (unit_clean_furniture(info, rng, voice, used, with_return=rng.random() < 0.7)
                if kind == "clean_furniture" else builder(info, rng, voice, used))
        if unit is None:
            continue
        units.append(unit)
        kinds_seen.append(kind)
        used |= unit.objects
    if len(units) < 3:
        return None
    if force_held_out and not composition_held_out(kinds_seen):
        # make the composition one that training never sees: add the partner of a held-out pair
        for pair in sorted(HELD_OUT_PAIRS, key=sorted):
            a, b = sorted(pair)
            missing = b if a in kinds_seen else a if b in kinds_seen else None
            if missing is None:
                continue
            unit = UNIT_BUILDERS[missing](info, rng, voice, used)
            if unit is not None:
                units.append(unit)
                kinds_seen.append(missing)
                used |= unit.objects
                break
    ids: list[str] = []
    conds = [c for u in units for c in u.conditions]
    constraints: list[str] = []
    opened = sorted({o for u in units for o in u.opened})
    for dev in opened:
        if len(conds) >= 10 or rng.random() < 0.3:
            continue
        slots = _device_slots(info, dev)
        if slots is None:
            continue
        t = rng.choice(W.CONSTRAINT_TEMPLATES["close_after"][split])
        ids.append(t.id)
        constraints.append(W.render_clause(t, rng, slots))
        conds.append(f"(not (is_open {dev}))")
    goal_on = {c for u in units for c in u.conditions if isinstance(c, str) and c.startswith("(is_powered_on")}
    powered = sorted({d for u in units if u.kind in ("heat",) for d in u.powered
                      if f"(is_powered_on {d})" not in goal_on})
    for dev in powered:
        slots = _device_slots(info, dev)
        if slots is None or len(conds) >= 10:
            continue
        t = rng.choice(W.CONSTRAINT_TEMPLATES["off_after"][split])
        ids.append(t.id)
        constraints.append(W.render_clause(t, rng, slots))
        conds.append(f"(not (is_powered_on {dev}))")
    lit = {d for u in units for d in u.powered}
    rooms_visited = {info.room_of.get(o) for u in units for o in u.objects} - {None, ""}
    other_lamps = [lamp for lamp in info.lamps if info.room_of.get(lamp) in rooms_visited and lamp not in lit
                   and _device_slots(info, lamp)]
    if other_lamps and len(conds) < 10 and rng.random() < 0.35:
        lamp = rng.choice(sorted(other_lamps))
        slots = _device_slots(info, lamp) or {}
        slots["room"] = slots.get("droom", "")
        t = rng.choice(W.CONSTRAINT_TEMPLATES["lights_off"][split])
        ids.append(t.id)
        constraints.append(W.render_clause(t, rng, slots))
        conds.append(f"(not (is_powered_on {lamp}))")
    if len(conds) < 4:
        return None
    clauses = [_clause(u, rng, split, voice, ids, sentence_ok=False).lstrip("!") for u in units]
    text, tid = W.join_clauses(clauses, rng, split)
    ids.append(tid)
    if constraints:
        text = f"{text} {' '.join(constraints)}"
    text = _context(text, persona, voice, rng, split, ids, 0.35)
    return Draft(text, conds[:10], kinds_seen, ids)


# ------------------------------------------------------------------ abstract needs


def _hand(info: SceneInfo, objs: Sequence[str], limit: int = 4) -> list[str]:
    return [f"(p_holding {info.person} {o})" for o in list(objs)[:limit]] if info.person else []


def _by_head(info: SceneInfo, heads: set[str], pool: Sequence[str] | None = None) -> list[str]:
    pool = info.pickable if pool is None else pool
    # nearest first: objects that need no opening come first (the oracle tries realisations in order)
    return sorted((o for o in pool if head(info.kind[o]) in heads), key=lambda o: (len(_src_opened(info, o)), o))


def _any(members: list[Any]) -> Any | None:
    if not members:
        return None
    return members[0] if len(members) == 1 else {"any-of": members}


def _lights(info: SceneInfo, rooms: Sequence[str] | None, limit: int = 4) -> list[str]:
    lamps = [lamp for lamp in info.lamps if not info.has("is_powered_on", lamp)]
    if rooms is not None:
        lamps = [lamp for lamp in lamps if info.room_of.get(lamp) in rooms]
    return [f"(is_powered_on {lamp})" for lamp in lamps[:limit]]


def _drinks(info: SceneInfo, persona: Persona, kind: str, rng: random.Random) -> list[Any]:
    """Realisations of a drink for the person: all-of groups (fill, maybe power the maker, hand over)."""
    if not info.person:
        return []
    cups = _drinkware(info, set())
    if not info.fill_ok or (not info.faucets and not info.drink_dispensers):
        return []
    tags = persona.tags
    makers = {"coffee": [d for d in info.drink_dispensers if "coffee" in info.kind[d] or "espresso" in info.kind[d]],
              "tea": [d for d in (*info.drink_dispensers, *info.heaters) if "kettle" in info.kind[d]
                      or "teapot" in info.kind[d]]}
    out: list[Any] = []
    if kind in ("coffee", "tea"):
        mugs = [c for c in cups if head(info.kind[c]) in ("mug", "cup", "teacup")][:3]
        for maker in makers[kind][:2]:
            for c in mugs:
                out.append({"all-of": [f"(is_powered_on {maker})", f"(is_filled {c})",
                                       f"(p_holding {info.person} {c})"]})
        return out[:4]
    if "no_alcohol" in tags:
        cups = [c for c in cups if "wine" not in info.kind[c]]
    rng.shuffle(cups)
    cups.sort(key=lambda c: len(_src_opened(info, c)))
    return [{"all-of": [f"(is_filled {c})", f"(p_holding {info.person} {c})"]} for c in cups[:4]]


def _living_rooms(info: SceneInfo) -> list[str]:
    return [r.name for r in info.graph.rooms if any(w in r.name for w in _LIVING)]


def _place_any(info: SceneInfo, items: Sequence[str], surfaces: Sequence[str], used: set[str],
               limit: int = 4) -> list[str]:
    out = []
    for o in items:
        if o in used:
            continue
        for s in surfaces:
            if info.support.get(o, ("",))[0] != s:
                out.append(f"(item_on_surface {o} {s})")
                break
        if len(out) >= limit:
            break
    return out


def need_conditions(need: str, info: SceneInfo, persona: Persona, rng: random.Random,
                    room: str | None = None) -> list[Any]:
    """The goal conditions (mostly any-of groups) that realise a need in this scene for this persona."""
    tags = persona.tags
    conds: list[Any] = []
    used: set[str] = set()

    def add(group: Any) -> None:
        if group is not None:
            conds.append(group)

    if need == "guests":
        living = _living_rooms(info)
        if not living:
            return []
        add(_any(_lights(info, living)))
        seats = [s for s in info.surfaces if head(info.kind[s]) in ("couch", "sofa", "armchair")
                 and info.room_of.get(s) in living]
        tables = [s for s in info.surfaces if head(info.kind[s]) == "table" and info.room_of.get(s) in living]
        add(_any(_place_any(info, _by_head(info, {"pillow", "cushion"}), seats, used)))
        add(_any(_place_any(info, _by_head(info, _DECOR | {"snack", "fruit"}), tables, used)))
        dirty = [f for f in info.dirty_furniture if info.room_of.get(f) in living]
        if dirty and info.tools:
            add(_any([f"(is_clean {f})" for f in dirty[:3]]))
    elif need == "cold":
        warm = _hand(info, _by_head(info, {"blanket", "throw", "quilt", "slippers", "sweater", "scarf"}))
        warm += [f"(is_powered_on {h})" for h in info.heaters
                 if "fireplace" in info.kind[h] or "heater" in info.kind[h]]
        add(_any(warm))
        if "warm_drink" in tags or "tea" in tags or rng.random() < 0.3:
            add(_any(_drinks(info, persona, "tea", rng)))
    elif need == "thirsty":
        add(_any(_drinks(info, persona, "water", rng)))
    elif need in ("coffee", "tea", "warm_drink"):
        kind = need
        if need == "warm_drink":
            kind = "tea" if "no_coffee" in tags or "tea" in tags else "coffee"
        drinks = _drinks(info, persona, kind, rng)
        if not drinks and need == "warm_drink" and not (kind == "tea" and "no_coffee" in tags):
            drinks = _drinks(info, persona, "tea" if kind == "coffee" else "coffee", rng)
        add(_any(drinks))
        if drinks and "energy" in tags:
            makers = sorted({m["all-of"][0].split()[1].rstrip(")") for m in drinks if "all-of" in m})
            if len(makers) == 1:
                conds.append(f"(not (is_powered_on {makers[0]}))")
    elif need in ("presentable", "tidy"):
        if room is None:
            return []
        items = [o for o in info.pickable if info.room_of.get(o) == room and info.support[o][1] == "on"
                 and head(info.kind[o]) not in _SOFT and info.types[o] != "container" and o not in info.powerables]
        recs = [r for r in info.put_away if info.room_of.get(r) == room and r not in items]
        rng.shuffle(items)
        puts = []
        for o in items:
            for r in recs:
                if r != o and (head(info.kind[r]) not in ("refrigerator", "fridge")
                               or head(info.kind[o]) in _FRIDGE_OK):
                    puts.append(f"(item_in_receptacle {o} {r})")
                    break
        add(_any(puts[:3]))
        add(_any(puts[3:6]))
        dirty = [f"(is_clean {x})" for x in (*info.dirty_furniture, *info.dirty_items) if info.room_of.get(x) == room]
        add(_any(dirty[:4]))
        opened = [f for f in info.graph.furnitures if f.states.get("is_open") and info.room_of.get(f.name) == room]
        for f in opened[:2]:
            conds.append(f"(not (is_open {f.name}))")
    elif need == "movie":
        screens = [d for d in info.powerables if head(info.kind[d]) in _SCREENS and not info.has("is_powered_on", d)]
        living = set(_living_rooms(info))
        screens.sort(key=lambda d: info.room_of.get(d) not in living)
        add(_any([f"(is_powered_on {d})" for d in screens[:4]]))
        seats = [s for s in info.surfaces if head(info.kind[s]) in ("couch", "sofa", "armchair")]
        soft = _by_head(info, _SOFT)
        cozy = _place_any(info, soft, seats, used, 3) + _hand(info, [o for o in soft if "blanket" in info.kind[o]], 2)
        add(_any(cozy))
        tables = [s for s in info.surfaces if "coffee_table" in info.kind[s] or head(info.kind[s]) == "table"]
        add(_any(_place_any(info, _by_head(info, {"snack", "bowl", "popcorn", "fruit", "remote", "control"}),
                            tables[:3], used, 3)))
        if "dim" in tags:
            on = [d for d in info.lamps if info.has("is_powered_on", d)]
            conds.extend(f"(not (is_powered_on {d}))" for d in on[:1])
    elif need == "reading":
        add(_any(_hand(info, _by_head(info, _READ))))
        add(_any(_lights(info, [info.person_room] if info.person_room else None) or _lights(info, None)))
        add(_any(_hand(info, _by_head(info, {"glasses", "eyeglasses"}), 2)))
    elif need == "work":
        desks = [s for s in info.surfaces if head(info.kind[s]) in ("desk", "table")]
        desks.sort(key=lambda s: head(info.kind[s]) != "desk")
        laptops = [d for d in info.powerables if head(info.kind[d]) in ("laptop", "computer") and d in info.pickable]
        setups = [{"all-of": [f"(item_on_surface {lp} {d})", f"(is_powered_on {lp})"]}
                  for lp in laptops[:2] for d in desks[:2] if info.support.get(lp, ("",))[0] != d]
        setups += [f"(is_powered_on {d})" for d in info.powerables if head(info.kind[d]) in ("monitor", "computer")
                   and d not in info.pickable][:2]
        add(_any(setups))
        desk_rooms = [info.room_of[d] for d in desks[:2]]
        add(_any(_lights(info, desk_rooms) or _lights(info, None, 2)))
        add(_any(_place_any(info, _by_head(info, {"notebook", "notepad", "pen", "headphones"}), desks[:1], used, 3)))
    elif need == "breakfast":
        kind = "tea" if "no_coffee" in tags or "tea" in tags else "coffee"
        drink = _drinks(info, persona, kind, rng) or _drinks(info, persona, "water", rng)
        add(_any(drink))
        tables = [s for s in info.surfaces if "dining" in info.kind[s] or "kitchen" in info.kind[s]
                  or head(info.kind[s]) == "table"][:2]
        add(_any(_place_any(info, _by_head(info, {"plate", "bowl"}), tables, used, 3)))
        add(_any(_place_any(info, _by_head(info, _FOOD - {"box"} | {"cereal"}), tables, used, 3)))
        fridges = [f for f in info.openables if head(info.kind[f]) in ("refrigerator", "fridge")]
        if fridges and len(conds) >= 2 and ("close_fridge" in tags or rng.random() < 0.5):
            conds.append(f"(not (is_open {fridges[0]}))")
    elif need == "bedtime":
        bedrooms = [r.name for r in info.graph.rooms if "bedroom" in r.name]
        if not bedrooms:
            return []
        add(_any(_lights(info, bedrooms)))
        stands = [s for s in info.surfaces if head(info.kind[s]) == "nightstand" and info.room_of.get(s) in bedrooms]
        beds = [s for s in info.surfaces if head(info.kind[s]) == "bed" and info.room_of.get(s) in bedrooms]
        add(_any(_place_any(info, _by_head(info, {"clock", "glasses", "book", "phone"}), stands, used, 3)))
        add(_any(_place_any(info, _by_head(info, {"pillow", "blanket", "throw"}), beds, used, 3)))
        if "energy" in tags:
            on = [d for d in info.lamps if info.has("is_powered_on", d) and info.room_of.get(d) not in bedrooms]
            conds.extend(f"(not (is_powered_on {d}))" for d in on[:1])
    elif need == "dark":
        if room is None:
            return []
        add(_any(_lights(info, [room])))
    return conds


#: Needs and how often; the adjective a need has in compositions ("I'm cold and thirsty").
NEEDS = {"guests": 10, "cold": 8, "thirsty": 7, "coffee": 6, "tea": 5, "warm_drink": 4, "presentable": 10,
         "movie": 9, "reading": 8, "work": 8, "breakfast": 9, "bedtime": 8, "dark": 4}
NEED_ADJECTIVES = {"cold": "cold", "thirsty": "thirsty", "bedtime": "sleepy", "movie": "bored", "breakfast": "hungry",
                   "reading": "restless"}
HELD_OUT_NEED_PAIRS = frozenset({frozenset(p) for p in (("cold", "thirsty"), ("breakfast", "bedtime"),
                                                         ("movie", "bedtime"), ("breakfast", "cold"))})
_TAG_NEEDS = {"tea": "tea", "coffee": "coffee", "cold": "cold", "reading": "reading", "work": "work", "tv": "movie",
              "tidy": "presentable", "clean": "presentable", "water": "thirsty", "warm_drink": "warm_drink"}


def _need_room(need: str, info: SceneInfo, rng: random.Random) -> str | None:
    if need in ("presentable", "tidy"):
        rooms = [r for r in {info.room_of.get(o) for o in info.pickable if info.support[o][1] == "on"}
                 if r and any(info.room_of.get(x) == r for x in info.put_away)]
        rooms = [r for r in rooms if any(w in r for w in ("kitchen", "living", "bedroom", "bathroom", "dining",
                                                          "office", "closet", "lounge"))] or rooms
        return rng.choice(sorted(rooms)) if rooms else None
    if need == "dark":
        rooms = sorted({info.room_of[lamp] for lamp in info.lamps if not info.has("is_powered_on", lamp)})
        return rng.choice(rooms) if rooms else None
    return None


def generate_abstract(info: SceneInfo, persona: Persona, rng: random.Random, split: str = "train") -> Draft | None:
    tags = persona.tags
    weights = dict(NEEDS)
    for tag, need in _TAG_NEEDS.items():
        if tag in tags:
            weights[need] += 12
    if "no_coffee" in tags:
        weights.pop("coffee")
    ids: list[str] = []
    combo = rng.random() < (0.3 if split == "test" else 0.15)
    if combo:
        adjs = [n for n in NEED_ADJECTIVES if n in weights]
        # train: never a held-out pair; test: only held-out pairs (compositions training never sees)
        pairs = [(a, b) for i, a in enumerate(adjs) for b in adjs[i + 1:]
                 if (frozenset((a, b)) in HELD_OUT_NEED_PAIRS) == (split == "test")]
        if pairs:
            a, b = rng.choice(pairs)
            ca = need_conditions(a, info, persona, rng)
            cb = need_conditions(b, info, persona, rng)
            if ca and cb:
                conds = ca[:3] + cb[:3]
                t = rng.choice(W.ABSTRACT_TEMPLATES["combo"][split])
                ids.append(t.id)
                text, fid = W.frame(W.expand(t.text, rng, {"a": NEED_ADJECTIVES[a], "b": NEED_ADJECTIVES[b]}),
                                    rng, split)
                ids.append(fid)
                return Draft(text, conds, sorted((a, b)), ids)
    for _ in range(8):
        need = _weighted(rng, weights)
        room = _need_room(need, info, rng)
        if need in ("presentable", "dark") and room is None:
            continue
        conds = need_conditions(need, info, persona, rng, room)
        if not conds or (len(conds) < 2 and need not in ("thirsty", "coffee", "tea", "warm_drink", "dark")):
            continue
        templates = W.ABSTRACT_TEMPLATES[need][split]
        t = rng.choice(templates)
        ids.append(t.id)
        text, fid = W.frame(W.expand(t.text, rng, {"room": info.room_word(room) if room else "home"}), rng, split)
        ids.append(fid)
        return Draft(text, conds, [need], ids)
    return None


GENERATORS: dict[str, Callable[[SceneInfo, Persona, random.Random, str], Draft | None]] = {
    "easy": generate_easy, "complex": generate_complex, "abstract": generate_abstract,
}


# ------------------------------------------------------------------ tasks


def make_task(task_id: str, category: str, scene: SceneGraph, persona: Persona, rng: random.Random, *,
              split: str = "train", scene_id: str = "", scene_ref: str | None = None) -> Task | None:
    """One task of `category` over `scene` for `persona`, or None when the scene offers nothing suitable."""
    if category not in GENERATORS:
        raise ValueError(f"unknown category {category!r} (one of {', '.join(CATEGORIES)})")
    if split not in W.SPLITS:
        raise ValueError(f"unknown split {split!r} (train or test)")
    info = scene_info(scene)
    draft = GENERATORS[category](info, persona, rng, split)
    if draft is None:
        return None
    goal = GoalSpec.from_json(draft.conditions, object_types=info.types)
    source = (f"synthetic/{split}; scene={scene_id}; composition={'+'.join(draft.composition)}; "
              f"templates={','.join(draft.template_ids)}")
    return Task(id=task_id, category=category, instruction=draft.instruction, scene=scene, goal=goal,
                persona=persona.to_dict(), source=source, scene_ref=scene_ref)


def task_meta(task: Task) -> dict[str, Any]:
    """The split, scene id, composition and template ids recorded in a generated task's `source`."""
    out: dict[str, Any] = {"split": "", "scene": "", "composition": [], "templates": []}
    parts = [p.strip() for p in task.source.split(";")]
    if parts and parts[0].startswith("synthetic/"):
        out["split"] = parts[0].split("/", 1)[1]
    for p in parts[1:]:
        key, _, value = p.partition("=")
        if key == "scene":
            out["scene"] = value
        elif key in ("composition", "templates"):
            out[key] = [v for v in value.split("+" if key == "composition" else ",") if v]
    return out


def generate_tasks(scenes: Sequence[SceneGraph], personas: Sequence[Persona], category: str, n: int, seed: int,
                   split: str = "train", *, scene_ids: Sequence[str] | None = None,
                   scene_refs: Sequence[str] | None = None, max_attempts: int = 20) -> list[Task]:
    """`n` tasks of `category`, deterministic by `seed`; ids `f"{split}-{category}-{i:06d}"`.

    Each task draws a scene and a persona; a scene that offers nothing for the drawn intent
    is replaced by another draw (up to `max_attempts`), so fewer than `n` come back only
    when no scene supports the category at all.
    """
    if not scenes or not personas:
        return []
    ids = list(scene_ids) if scene_ids is not None else [f"scene{k}" for k in range(len(scenes))]
    out: list[Task] = []
    seen: set[str] = set()
    for i in range(n):
        task_id = f"{split}-{category}-{i:06d}"
        for attempt in range(max_attempts):
            rng = random.Random(f"{seed}:{split}:{category}:{i}:{attempt}")
            k = rng.randrange(len(scenes))
            persona = personas[rng.randrange(len(personas))]
            task = make_task(task_id, category, scenes[k], persona, rng, split=split, scene_id=ids[k],
                             scene_ref=scene_refs[k] if scene_refs is not None else None)
            if task is None:
                continue
            # the same words over another scene are another task; over the same scene, draw again
            key = f"{ids[k]}\n{task.instruction}"
            if key in seen and attempt < max_attempts - 1:
                continue
            seen.add(key)
            out.append(task)
            break
    return out


__all__ = [
    "CATEGORIES",
    "GENERATORS",
    "HELD_OUT_NEED_PAIRS",
    "HELD_OUT_PAIRS",
    "NEEDS",
    "Draft",
    "SceneInfo",
    "Unit",
    "composition_held_out",
    "generate_abstract",
    "generate_complex",
    "generate_easy",
    "generate_tasks",
    "make_task",
    "mention",
    "need_conditions",
    "scene_info",
    "task_meta",
]
