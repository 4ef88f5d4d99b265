"""The paper's 10 recombined tasks (appendix app:combined_tasks, table tab:combine_tasks).

Each merges the scenes of two BEHAVIOR activities and asks for both goals. Merging
(`merge_tasks`), deterministic:

* rooms of the same type are shared (the first task's room is kept); a new room type
  is added under a fresh name;
* furniture of a shared room is shared too, type by type in order (the second task's
  first fridge in the kitchen is the first task's first fridge there; a third cabinet
  where the first task has two is added): one kitchen has one floor and one fridge.
  A state on which the two disagree keeps the first task's value, with a note;
* the second task's agent is dropped: the first task's agent, in its place, remains;
* every other entity of the second task keeps its name when free, else it gets the next
  free number of its type (`countertop_1` -> `countertop_2`); links, goal literals and
  `bddl_names` follow the renaming;
* the goal is the conjunction: the first task's conditions, then the second's;
  unsupported atoms and notes are kept with the activity they came from.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

from planner.atoms import Literal
from planner.goals import AllOf, AnyOf, Condition, GoalSpec
from scenes.graph import Link
from tgpo_embodied.behavior import BehaviorTask, import_activity
from tgpo_embodied.behavior.goals import UnsupportedAtom
from tgpo_embodied.behavior.scene import NameAllocator


@dataclass(frozen=True)
class RecombinedSpec:
    name: str
    title: str
    instruction: str
    sources: tuple[str, str]


#: Table tab:combine_tasks, in the paper's order.
RECOMBINED_TASKS: tuple[RecombinedSpec, ...] = (
    RecombinedSpec("preparing_popcorn_for_a_radio_evening", "Preparing popcorn for a radio evening",
                   "Heat a popcorn bag in the microwave, then turn on the radio in the living room.",
                   ("make_microwave_popcorn", "turning_on_radio")),
    RecombinedSpec("clean_up_kitchen_after_party", "Clean up kitchen after party",
                   "Collect soda cans into the trash, move pizzas to the fridge, and put bowls into the sink.",
                   ("cleaning_up_plates_and_food", "picking_up_trash")),
    RecombinedSpec("unload_groceries_and_store_food", "Unload groceries and store food",
                   "Bring the grocery sack from the car to the kitchen, then store items in the fridge and cabinets.",
                   ("carrying_in_groceries", "storing_food")),
    RecombinedSpec("tidy_up_childrens_room_toys", "Tidy up children's room toys",
                   "Put board games, puzzles, and a ball into the toy box, then place dice, teddy bears, "
                   "and games into the bookcase.",
                   ("collecting_childrens_toys", "picking_up_toys")),
    RecombinedSpec("prep_vegetables_and_cook", "Prep vegetables and cook",
                   "Dice vegetables on the chopping board, then cook cabbage and chili in the frying pan.",
                   ("cook_cabbage", "slicing_vegetables")),
    RecombinedSpec("evening_relaxation_setup", "Evening relaxation setup",
                   "Bring bottles from the fridge to the coffee table, then light a fire in the fireplace.",
                   ("bringing_water", "setting_the_fire")),
    RecombinedSpec("prepare_bedroom_for_sleep", "Prepare bedroom for sleep",
                   "Move the book to the nightstand and place sandals by the bed, then organize the desk.",
                   ("getting_organized_for_work", "tidying_bedroom")),
    RecombinedSpec("quick_lunch_from_fridge", "Quick lunch from fridge",
                   "Cook hot dogs in the microwave, then cook bacon in the frying pan.",
                   ("cook_bacon", "cook_hot_dogs")),
    RecombinedSpec("seasonal_decoration_swap", "Seasonal decoration swap",
                   "Store Halloween decorations in a cabinet, then set up Christmas decorations in the living room.",
                   ("putting_away_Halloween_decorations", "putting_up_Christmas_decorations_inside")),
    RecombinedSpec("sort_vegetables_and_clear_table", "Sort vegetables and clear table",
                   "Sort vegetables into mixing bowls, then pack leftovers into containers and refrigerate.",
                   ("clearing_food_from_table_into_fridge", "sorting_vegetables")),
)


def _rename_condition(cond: Condition, rename: dict[str, str]) -> Condition:
    if isinstance(cond, Literal):
        return Literal(tuple([cond.atom[0], *(rename.get(a, a) for a in cond.atom[1:])]), cond.positive)
    members = tuple(_rename_condition(m, rename) for m in cond.members)
    return AnyOf(members) if isinstance(cond, AnyOf) else AllOf(members)


def merge_tasks(first: BehaviorTask, second: BehaviorTask, name: str, instruction: str) -> BehaviorTask:
    """One task with both scenes and both goals (see the module docstring for the rules)."""
    scene = copy.deepcopy(first.scene)
    other = second.scene
    scene.invalidate()
    alloc = NameAllocator(set(scene.names()))
    rename: dict[str, str] = {a.name: scene.agents[0].name for a in other.agents} if scene.agents else {}
    notes = [f"{n}" for n in first.notes] + [f"{second.name}: {n}" for n in second.notes]
    rooms_by_type = {r.type: r.name for r in scene.rooms}
    for room in other.rooms:
        if room.type in rooms_by_type:
            rename[room.name] = rooms_by_type[room.type]
        else:
            new = alloc.take(room.type or "room", room.name.rpartition("_")[2] or "1")
            rename[room.name] = new
            rooms_by_type[room.type] = new
            scene.rooms.append(copy.deepcopy(room))
            scene.rooms[-1].name = new
    # furniture of the first scene per (room, type), in order, to share with the second's
    shareable: dict[tuple[str, str | None], list] = {}
    for f in scene.furnitures:
        link = scene.parent(f.name)
        if link is not None:
            shareable.setdefault((link.parent, f.type), []).append(f)
    for furniture in other.furnitures:
        link = other.parent(furniture.name)
        room = rename.get(link.parent) if link is not None else None
        candidates = shareable.get((room, furniture.type), []) if room is not None else []
        if candidates:
            shared = candidates.pop(0)
            rename[furniture.name] = shared.name
            for key, value in furniture.states.items():
                if shared.states.setdefault(key, value) != value:
                    notes.append(f"{second.name}: shared {shared.name} keeps {key}={shared.states[key]} "
                                 f"of {first.name} (was {value})")
            continue
        stem, _, number = furniture.name.rpartition("_")
        new = alloc.take(stem or furniture.name, number if number.isdigit() else "1")
        rename[furniture.name] = new
        scene.furnitures.append(copy.deepcopy(furniture))
        scene.furnitures[-1].name = new
    for obj in other.objects:
        stem, _, number = obj.name.rpartition("_")
        new = alloc.take(stem or obj.name, number if number.isdigit() else "1")
        rename[obj.name] = new
        scene.objects.append(copy.deepcopy(obj))
        scene.objects[-1].name = new
    have = set(scene.links)
    for link in other.links:
        merged = Link(rename.get(link.parent, link.parent), rename.get(link.child, link.child), link.kind)
        if merged not in have:
            scene.links.append(merged)
            have.add(merged)
    scene.invalidate()
    moved = sorted(f"{a}->{b}" for a, b in rename.items() if a != b and other.category(a) in ("object", "furniture"))
    if moved:
        notes.append(f"{second.name}: renamed or shared " + ", ".join(moved))
    if other.agents:
        notes.append(f"{second.name}: its agent is dropped; {scene.agents[0].name} stays in {scene.agents[0].location}")
    goal = GoalSpec(first.goal.conditions + tuple(_rename_condition(c, rename) for c in second.goal.conditions))
    unsupported = ([_with_source(u, first.name) for u in first.unsupported]
                   + [_with_source(u, second.name) for u in second.unsupported])
    bddl_names = {ours: f"{first.name}:{inst}" for ours, inst in first.bddl_names.items()}
    for ours, inst in second.bddl_names.items():
        bddl_names.setdefault(rename.get(ours, ours), f"{second.name}:{inst}")
    return BehaviorTask(name=name, instruction=instruction, scene=scene, goal=goal, unsupported=unsupported,
                        notes=list(dict.fromkeys(notes)), sources=(*first.sources, *second.sources),
                        category="recombined", bddl_names=bddl_names)


def _with_source(u: UnsupportedAtom, source: str) -> UnsupportedAtom:
    return u if u.source else UnsupportedAtom(u.section, u.text, u.reason, source)


def recombined_task(spec: RecombinedSpec) -> BehaviorTask:
    first, second = (import_activity(s) for s in spec.sources)
    return merge_tasks(first, second, spec.name, spec.instruction)


def recombined_tasks() -> list[BehaviorTask]:
    """The 10 recombined tasks of the paper, in table order."""
    return [recombined_task(spec) for spec in RECOMBINED_TASKS]


__all__ = ["RECOMBINED_TASKS", "RecombinedSpec", "merge_tasks", "recombined_task",
           "recombined_tasks"]
