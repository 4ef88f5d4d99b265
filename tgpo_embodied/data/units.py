"""Units: one intent over grounded objects (bring, put on, switch on, ...) with its goal conditions, and its wording."""

from __future__ import annotations

import random
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from tgpo_embodied.data import wording as W
from tgpo_embodied.data.personas import Persona
from tgpo_embodied.data.scene_info import SceneInfo, Voice, mention, place_mention
from tgpo_embodied.data.vocab import (
    DRINKWARE,
    FOOD,
    FRIDGE_OK,
    NOT_DRINKS,
    SWITCHABLE,
    head,
)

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


def src_opened(info: SceneInfo, obj: str) -> set[str]:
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
    opened = src_opened(info, obj)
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
    objs = sorted(objs, key=lambda o: len(src_opened(info, o)))[:5]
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
    opened = src_opened(info, obj)
    return Unit("put_on", [f"(item_on_surface {obj} {surface})"], slots, {obj}, 4 + len(opened), opened)


def unit_put_in(info, rng, voice, used) -> Unit | None:
    obj = _pick(rng, info.pickable, used)
    if obj is None:
        return None
    cur = info.support.get(obj, ("", ""))[0]
    food = head(info.kind[obj]) in FRIDGE_OK
    options = [r for r in info.put_away if r != cur and r != obj and r not in used and place_mention(info, r)
               and (head(info.kind[r]) not in ("refrigerator", "fridge") or food)]
    slots = _obj_slots(info, obj, rng, voice)
    if not options or slots is None:
        return None
    rec = rng.choice(options)
    slots["rec"] = place_mention(info, rec) or ""
    opened = src_opened(info, obj)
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
    opened = src_opened(info, obj)
    return Unit("next_to", [f"(next_to {obj} {ref} {surface})"], slots, {obj, ref}, 4 + len(opened), opened)


def device_slots(info, dev) -> dict[str, str] | None:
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
               and d not in info.lamps and head(info.kind[d]) in SWITCHABLE]
    if not options:
        return None
    dev = rng.choice(options)
    slots = device_slots(info, dev)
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
    slots = device_slots(info, dev)
    if slots is None:
        return None
    slots["me"] = voice.me(rng, info)
    return Unit("light", [f"(is_powered_on {dev})"], slots, {dev}, 2, powered={dev})


def unit_open(info, rng, voice, used) -> Unit | None:
    dev = _pick(rng, info.openables, used)
    if dev is None:
        return None
    slots = device_slots(info, dev)
    if slots is None:
        return None
    return Unit("open", [f"(is_open {dev})"], slots, {dev}, 2)


def drinkware(info: SceneInfo, used: set[str]) -> list[str]:
    return [o for o in info.pickable if info.types[o] == "container" and head(info.kind[o]) in DRINKWARE
            and not any(w in info.kind[o] for w in NOT_DRINKS) and not info.has("is_filled", o) and o not in used]


def unit_fill_bring(info, rng, voice, used) -> Unit | None:
    if not info.person or not info.faucets or not info.fill_ok:
        return None
    obj = _pick(rng, drinkware(info, used), set())
    if obj is None:
        return None
    slots = _obj_slots(info, obj, rng, voice)
    if slots is None:
        return None
    faucet = rng.choice(info.faucets)
    slots.update(me=voice.me(rng, info), faucet=W.humanise(info.kind[faucet]))
    opened = src_opened(info, obj)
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
    opened = src_opened(info, obj)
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
    opened = src_opened(info, tool)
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
    food = [o for o in info.pickable if head(info.kind[o]) in FOOD and info.kind[o] not in ("shoe_box", "storage_box")
            and not info.has("is_heated", o)]
    obj = _pick(rng, food, used)
    if obj is None:
        return None
    slots = _obj_slots(info, obj, rng, voice)
    if slots is None:
        return None
    dev = rng.choice(info.heat_devices)
    slots["heater"] = W.humanise(info.kind[dev])
    opened = src_opened(info, obj)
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


def unit_clause(unit: Unit, rng: random.Random, split: str, voice: Voice, ids: list[str], *,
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


def as_sentence(clause: str, rng: random.Random, split: str, ids: list[str]) -> str:
    if clause.startswith("!"):
        return clause[1:]
    text, tid = W.wrap(clause, rng, split)
    ids.append(tid)
    return text


def with_context(text: str, persona: Persona, voice: Voice, rng: random.Random, split: str, ids: list[str],
             p: float) -> str:
    if not persona.situation or rng.random() >= p:
        return text
    ctx = W.situation_clause(persona.situation, first_person=voice.first_person, name=persona.name)
    out, tid = W.with_context(text, ctx, rng, split)
    ids.append(tid)
    return out


__all__ = [
    "COMPLEX_WEIGHTS",
    "EASY_WEIGHTS",
    "HELD_OUT_PAIRS",
    "UNIT_BUILDERS",
    "Unit",
    "as_sentence",
    "composition_held_out",
    "device_slots",
    "drinkware",
    "src_opened",
    "unit_clause",
    "with_context",
]
