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

The generators are split by job: vocab.py (type vocabularies), scene_info.py (what a scene
offers, mentions), units.py (Easy/Complex intent units and their wording), needs.py (abstract
needs and their any-of realisations) and this module (generators, tasks, metadata).

Each task's `source` records the split, scene, composition (the unit kinds or needs)
and the template ids that made its wording (`task_meta`), so that the train/test
disjointness of template families and compositions can be checked.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from planner.goals import GoalSpec
from scenes.graph import SceneGraph
from tgpo_embodied.data import wording as W
from tgpo_embodied.data.needs import HELD_OUT_NEED_PAIRS, NEED_ADJECTIVES, NEEDS, TAG_NEEDS, need_conditions, need_room
from tgpo_embodied.data.personas import Persona
from tgpo_embodied.data.scene_info import SceneInfo, Voice, mention, scene_info
from tgpo_embodied.data.units import (
    COMPLEX_WEIGHTS,
    EASY_WEIGHTS,
    HELD_OUT_PAIRS,
    UNIT_BUILDERS,
    Unit,
    as_sentence,
    composition_held_out,
    device_slots,
    unit_clause,
    unit_clean_furniture,
    with_context,
)
from tgpo_embodied.task import Task

CATEGORIES = ("easy", "complex", "abstract")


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
        text = as_sentence(unit_clause(units[0], rng, split, voice, ids, sentence_ok=True), rng, split, ids)
    else:
        clauses = [unit_clause(u, rng, split, voice, ids, sentence_ok=False) for u in units]
        text, tid = W.wrap(f"{clauses[0]} and {clauses[1]}", rng, split)
        ids.append(tid)
    text = with_context(text, persona, voice, rng, split, ids, 0.3)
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
        slots = device_slots(info, dev)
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
        slots = device_slots(info, dev)
        if slots is None or len(conds) >= 10:
            continue
        t = rng.choice(W.CONSTRAINT_TEMPLATES["off_after"][split])
        ids.append(t.id)
        constraints.append(W.render_clause(t, rng, slots))
        conds.append(f"(not (is_powered_on {dev}))")
    lit = {d for u in units for d in u.powered}
    rooms_visited = {info.room_of.get(o) for u in units for o in u.objects} - {None, ""}
    other_lamps = [lamp for lamp in info.lamps if info.room_of.get(lamp) in rooms_visited and lamp not in lit
                   and device_slots(info, lamp)]
    if other_lamps and len(conds) < 10 and rng.random() < 0.35:
        lamp = rng.choice(sorted(other_lamps))
        slots = device_slots(info, lamp) or {}
        slots["room"] = slots.get("droom", "")
        t = rng.choice(W.CONSTRAINT_TEMPLATES["lights_off"][split])
        ids.append(t.id)
        constraints.append(W.render_clause(t, rng, slots))
        conds.append(f"(not (is_powered_on {lamp}))")
    if len(conds) < 4:
        return None
    clauses = [unit_clause(u, rng, split, voice, ids, sentence_ok=False).lstrip("!") for u in units]
    text, tid = W.join_clauses(clauses, rng, split)
    ids.append(tid)
    if constraints:
        text = f"{text} {' '.join(constraints)}"
    text = with_context(text, persona, voice, rng, split, ids, 0.35)
    return Draft(text, conds[:10], kinds_seen, ids)


def generate_abstract(info: SceneInfo, persona: Persona, rng: random.Random, split: str = "train") -> Draft | None:
    tags = persona.tags
    weights = dict(NEEDS)
    for tag, need in TAG_NEEDS.items():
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
        room = need_room(need, info, rng)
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
