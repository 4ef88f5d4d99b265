"""Abstract needs ("I'm cold", "guests are coming") and their realisations: any-of groups of goal conditions."""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

from tgpo_embodied.data.personas import Persona
from tgpo_embodied.data.scene_info import SceneInfo
from tgpo_embodied.data.units import drinkware, src_opened
from tgpo_embodied.data.vocab import (
    DECOR,
    FOOD,
    FRIDGE_OK,
    LIVING,
    READ,
    SCREENS,
    SOFT,
    head,
)

# ------------------------------------------------------------------ abstract needs


def _hand(info: SceneInfo, objs: Sequence[str], limit: int = 4) -> list[str]:
    return [f"(p_holding {info.person} {o})" for o in list(objs)[:limit]] if info.person else []


def _by_head(info: SceneInfo, heads: set[str], pool: Sequence[str] | None = None) -> list[str]:
    pool = info.pickable if pool is None else pool
    # nearest first: objects that need no opening come first (the oracle tries realisations in order)
    return sorted((o for o in pool if head(info.kind[o]) in heads), key=lambda o: (len(src_opened(info, o)), o))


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
    cups = drinkware(info, set())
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
    cups.sort(key=lambda c: len(src_opened(info, c)))
    return [{"all-of": [f"(is_filled {c})", f"(p_holding {info.person} {c})"]} for c in cups[:4]]


def _living_rooms(info: SceneInfo) -> list[str]:
    return [r.name for r in info.graph.rooms if any(w in r.name for w in LIVING)]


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
        add(_any(_place_any(info, _by_head(info, DECOR | {"snack", "fruit"}), tables, used)))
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
        # no "switch the maker off afterwards" for energy savers: the drink's all-of needs the maker on in the
        # final state, so that condition contradicted it (R_comp <= 0.5 for every such task)
    elif need in ("presentable", "tidy"):
        if room is None:
            return []
        items = [o for o in info.pickable if info.room_of.get(o) == room and info.support[o][1] == "on"
                 and head(info.kind[o]) not in SOFT and info.types[o] != "container" and o not in info.powerables]
        recs = [r for r in info.put_away if info.room_of.get(r) == room and r not in items]
        rng.shuffle(items)
        puts = []
        for o in items:
            for r in recs:
                if r != o and (head(info.kind[r]) not in ("refrigerator", "fridge")
                               or head(info.kind[o]) in FRIDGE_OK):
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
        screens = [d for d in info.powerables if head(info.kind[d]) in SCREENS and not info.has("is_powered_on", d)]
        living = set(_living_rooms(info))
        screens.sort(key=lambda d: info.room_of.get(d) not in living)
        add(_any([f"(is_powered_on {d})" for d in screens[:4]]))
        seats = [s for s in info.surfaces if head(info.kind[s]) in ("couch", "sofa", "armchair")]
        soft = _by_head(info, SOFT)
        cozy = _place_any(info, soft, seats, used, 3) + _hand(info, [o for o in soft if "blanket" in info.kind[o]], 2)
        add(_any(cozy))
        tables = [s for s in info.surfaces if "coffee_table" in info.kind[s] or head(info.kind[s]) == "table"]
        add(_any(_place_any(info, _by_head(info, {"snack", "bowl", "popcorn", "fruit", "remote", "control"}),
                            tables[:3], used, 3)))
        if "dim" in tags:
            on = [d for d in info.lamps if info.has("is_powered_on", d)]
            conds.extend(f"(not (is_powered_on {d}))" for d in on[:1])
    elif need == "reading":
        add(_any(_hand(info, _by_head(info, READ))))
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
        add(_any(_place_any(info, _by_head(info, FOOD - {"box"} | {"cereal"}), tables, used, 3)))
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
TAG_NEEDS = {"tea": "tea", "coffee": "coffee", "cold": "cold", "reading": "reading", "work": "work", "tv": "movie",
              "tidy": "presentable", "clean": "presentable", "water": "thirsty", "warm_drink": "warm_drink"}


def need_room(need: str, info: SceneInfo, rng: random.Random) -> str | None:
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


__all__ = [
    "HELD_OUT_NEED_PAIRS",
    "NEEDS",
    "NEED_ADJECTIVES",
    "TAG_NEEDS",
    "need_conditions",
    "need_room",
]
