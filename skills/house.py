"""Open the simulated house for a scene graph: layout, PyBullet world, robot at the agent's spot.

One place for the set-up that `tgpo sim run`, the tests and (later) the episode runner
share, so that they all execute plans in the same house.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from planner.atoms import Literal
from planner.goals import AllOf, Condition, GoalSpec
from scenes.catalog import lookup
from scenes.graph import SceneGraph
from scenes.layout import Reserve, plan_layout, spawn_point
from scenes.world import build_world
from skills.base import ExecutionContext
from skills.household import ensure_person_body
from skills.robot import Robot

Placements = dict[str, list[tuple[str, str]]]


def _add(out: Placements, support: str, obj: str, rel: str) -> None:
    if (obj, rel) not in out.setdefault(support, []):
        out[support].append((obj, rel))


def _placements(condition: Condition, where: dict[tuple[str, str], str], graph: SceneGraph | None) -> Placements:
    """support -> [(object, rel)] that `condition` needs; an any-of takes, per support, its heaviest member's."""
    out: Placements = {}
    if isinstance(condition, Literal):
        pred, *args = condition.atom
        if not condition.positive:
            return out
        if pred == "item_on_surface" and len(args) == 2:
            _add(out, args[1], args[0], "on")
        elif pred == "item_in_receptacle" and len(args) == 2:
            _add(out, args[1], args[0], "in")
        elif pred == "next_to" and len(args) == 3:
            obj, ref, support = args
            rel = where.get((ref, support))
            if rel is None and graph is not None:
                link = graph.parent(ref)
                if link is not None and link.parent == support:
                    rel = link.kind
            _add(out, support, obj, rel or "on")
        return out
    members = [_placements(m, where, graph) for m in condition.members]
    if isinstance(condition, AllOf):
        for m in members:
            for support, items in m.items():
                for obj, rel in items:
                    _add(out, support, obj, rel)
        return out
    # any-of: one member is realised, so a support needs room for the heaviest member's load there (the others
    # put theirs elsewhere); "heaviest" by catalog footprint area (by count without a graph)
    for support in sorted({s for m in members for s in m}, key=lambda s: [s in m for m in members].index(True)):
        out[support] = list(max((m.get(support, []) for m in members), key=lambda items: _area(items, graph)))
    return out


def _area(items: list[tuple[str, str]], graph: SceneGraph | None) -> float:
    if graph is None:
        return float(len(items))
    total = 0.0
    for obj, _ in items:
        try:
            w, d, _ = lookup(graph.entity(obj).type, "object").spec.size
        except KeyError:
            w = d = 0.1
        total += w * d
    return total


def reserve_from_goal(goal: GoalSpec, graph: SceneGraph | None = None) -> Placements:
    """What the goal puts where, for `plan_layout(reserve=...)`: support/receptacle -> [(object, "on"|"in")].

    Every positive literal counts, in every member of any-of/all-of groups:
    `item_on_surface o s` gives s (o, "on"), `item_in_receptacle o r` gives r (o, "in"),
    and `next_to o ref s` gives s (o, "on") or (o, "in") as ref sits there (in the goal,
    else in `graph`, else "on"). The top-level conditions and all-of members add up; an
    any-of gives each support the load of its member that puts the most there (by catalog
    footprint with `graph`, else by count), as only one member need be realised.
    """
    where: dict[tuple[str, str], str] = {}
    todo: list[Condition] = list(goal.conditions)
    while todo:
        c = todo.pop()
        if isinstance(c, Literal):
            pred, *args = c.atom
            if c.positive and pred in ("item_on_surface", "item_in_receptacle") and len(args) == 2:
                where.setdefault((args[0], args[1]), "on" if pred == "item_on_surface" else "in")
        else:
            todo.extend(c.members)
    return {s: items for s, items in _placements(AllOf(goal.conditions), where, graph).items() if items}


@contextmanager
def open_house(graph: SceneGraph, *, settle_s: float = 1.0, seed: int = 0,
               reserve: Reserve | None = None) -> Iterator[ExecutionContext]:
    """Build and settle the house, spawn the robot at the agent's spawn point; closes the world on exit.

    `reserve` goes to `plan_layout`: room kept on/in supports for what a task will put
    there (see `reserve_from_goal`).
    """
    layout = plan_layout(graph, seed=seed, reserve=reserve)
    world = build_world(graph, layout, settle_s=settle_s)
    try:
        agent = world.agents[0].name if world.agents else None
        if agent is None:
            raise ValueError("the scene has no agent")
        x, y = spawn_point(layout, graph, agent)
        robot = Robot.spawn(world, x, y)
        ctx = ExecutionContext(world, robot, agent)
        for person in world.persons:  # a body from the start, so navigation plans around it
            ensure_person_body(ctx, person.name)
        yield ctx
    finally:
        world.close()
