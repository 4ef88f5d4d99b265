"""Construct: the small PDDL problem for one subgoal (paper, appendix app:construct_rules).

Pruning the house to the objects that matter is what makes solving fast: the full
209-object demo scene takes Fast Downward minutes to ground, a pruned problem of ten
objects a tenth of a second. The rules:

1. seed objects = arguments of the goal atoms ∪ the implicitly related objects ∪ every
   agent, its location and what it holds;
2. add parents along `in`/`on` (and the rooms of furniture and devices, the location of
   the person, the holder of a held item) up to the room, to a fixpoint;
3. a kept surface that takes only one object keeps its occupants, so the planner sees
   that it is full;
4. init = the current atoms whose arguments are all kept; goal = the subgoal literals,
   or nothing when they all hold already. Literals that already hold stay in the goal
   while others do not: incremental solving poses A, then A∧B, so that reaching B may
   not undo A (e.g. put down the cup that the first literal asked to hold).

Everything is computed from the symbolic state (not the original scene graph), because
objects move between subgoals.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from planner.atoms import Atom, Literal, SymbolicState
from planner.problem import PlanningProblem

# Binary atoms (predicate, child position, parent position) that place an object in the
# hierarchy: the second argument holds, supports or contains the first, or the first is
# located at the second.
_PARENT_RELATIONS = {
    "item_on_surface": (1, 2),
    "item_in_receptacle": (1, 2),
    "furniture_in_room": (1, 2),
    "device_in_room": (1, 2),
    "agent_at": (1, 2),
    "person_at": (1, 2),
    "holding": (2, 1),
    "p_holding": (2, 1),
}


def parents_index(atoms: Iterable[Atom]) -> dict[str, list[str]]:
    """Map each object to the objects directly above it in the current state."""
    index: dict[str, list[str]] = {}
    for atom in atoms:
        rel = _PARENT_RELATIONS.get(atom[0])
        if rel is not None and len(atom) == 3:
            child, parent = atom[rel[0]], atom[rel[1]]
            index.setdefault(child, []).append(parent)
    return index


def relevant_objects(state: SymbolicState, goal: Iterable[Literal], related: Iterable[str],
                     parents: Mapping[str, list[str]] | None = None) -> set[str]:
    """Rules 1–3: the objects that the subproblem keeps."""
    parents = parents if parents is not None else parents_index(state.atoms)
    seeds: set[str] = {arg for lit in goal for arg in lit.atom[1:]}
    seeds.update(related)
    for name, typ in state.objects.items():
        if typ == "agent":
            seeds.add(name)
    for atom in state.atoms:
        if atom[0] in ("agent_at", "holding"):
            seeds.update(atom[1:])
    kept: set[str] = set()
    frontier = list(seeds)
    while frontier:
        name = frontier.pop()
        if name in kept:
            continue
        kept.add(name)
        frontier.extend(p for p in parents.get(name, ()) if p not in kept)
        if ("can_only_place_one_object", name) in state.atoms:
            frontier.extend(a[1] for a in state.atoms
                            if a[0] == "item_on_surface" and a[2] == name and a[1] not in kept)
    unknown = kept - state.objects.keys()
    if unknown:
        raise KeyError(f"objects not in the scene: {', '.join(sorted(unknown))}")
    return kept


def construct(state: SymbolicState, goal: Iterable[Literal], related: Iterable[str] = (),
              parents: Mapping[str, list[str]] | None = None) -> PlanningProblem:
    """The pruned problem for `goal` in `state`; its goal is empty when `goal` already holds."""
    goal = list(goal)
    kept = relevant_objects(state, goal, related, parents)
    init = {a for a in state.atoms if all(arg in kept for arg in a[1:])}
    open_goal = [] if all(lit.holds(state.atoms) for lit in goal) else goal
    return PlanningProblem.build({n: state.objects[n] for n in kept}, init, open_goal)
