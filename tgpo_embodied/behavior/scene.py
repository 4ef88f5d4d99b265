"""A BEHAVIOR activity's `:objects` and `:init` -> our scene graph.

Mapping decisions (each one also written into the import notes when it applies):

* `agent.n.01_1` becomes the agent `agent_0` (the name the paper's plans use). It stands
  `ontop` a floor in bddl; its `location` is that floor's room.
* an instance with an `inroom` atom is furniture (BEHAVIOR uses `inroom` only for scene
  objects); so is a furniture-like synset (`synsets.is_furniture_like`) that
  sits on nothing but a floor. Everything else that is a thing is an object.
  Substances (water, dust, popcorn kernels) and `future` objects are not entities.
* rooms are created from the `inroom` room names (`kitchen`, `living_room`, ...), one
  room per name, called `<name>_1`; furniture is `in` its room.
* floors: every `floor.n.01` instance is a furniture of type `floor` in its room, and
  `(ontop x floor.n.01_k)` is the link `[floor_k, x, "on"]` (item_on_surface x floor_k).
  That keeps "objects are on furniture" true for the validator and gives the simulator a
  surface per room. An object with no usable support (`under`/`nextto` only, or on a
  substance) is put on the floor of its partner's room, or the first room, with a note;
  a floor furniture is created when that room has none.
* init states: open -> is_open, toggled_on -> is_powered_on, cooked -> is_heated,
  on_fire -> is_light_on, filled/contains with a liquid -> is_filled, covered with dirt
  -> is_clean false (every other thing starts is_clean true, since the domain is closed-
  world and BEHAVIOR's things are clean unless covered), insource -> has_faucet, and
  `(not p)` -> the state false. Capabilities come from bddl's synset table.
  Everything else (frozen, attached, under, non-liquid contents, ...) is listed as
  unsupported with its original text.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from scenes.graph import Actor, Entity, Link, SceneGraph
from tgpo_embodied.behavior.bddl import BddlProblem, BehaviorImportError, SExpr, render
from tgpo_embodied.behavior.goals import UnsupportedAtom
from tgpo_embodied.behavior.synsets import (
    capability_states,
    is_dirt,
    is_furniture_like,
    is_liquid,
    is_substance,
    lemma,
    split_instance,
)

AGENT_SYNSET = "agent.n.01"
FLOOR_SYNSET = "floor.n.01"
AGENT_NAME = "agent_0"

_UNARY_STATES = {"open": "is_open", "toggled_on": "is_powered_on", "cooked": "is_heated", "on_fire": "is_light_on"}


@dataclass
class BuiltScene:
    graph: SceneGraph
    names: dict[str, str]  # bddl instance -> our entity name
    unsupported: list[UnsupportedAtom] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    support: dict[str, str] = field(default_factory=dict)  # our object -> our parent
    contents: dict[str, frozenset[str]] = field(default_factory=dict)  # bddl instance -> substances it holds
    future: frozenset[str] = frozenset()


class NameAllocator:
    """Unique `type_N` names: the wanted number when free, else one above every number of that type."""

    def __init__(self, used: set[str] | None = None):
        self.used: set[str] = set(used or ())

    def take(self, base: str, number: str = "1") -> str:
        wanted = f"{base}_{number}" if number else base
        if wanted not in self.used:
            self.used.add(wanted)
            return wanted
        highest = 0
        for name in self.used:
            stem, _, num = name.rpartition("_")
            if stem == base and num.isdigit():
                highest = max(highest, int(num))
        name = f"{base}_{highest + 1}"
        while name in self.used:  # pragma: no cover - only with non-numeric clutter
            highest += 1
            name = f"{base}_{highest + 1}"
        self.used.add(name)
        return name


def _atom(expr: SExpr) -> tuple[bool, list[str]]:
    if isinstance(expr, list) and expr and expr[0] == "not":
        return False, list(expr[1])  # type: ignore[arg-type]
    return True, list(expr)  # type: ignore[arg-type]


def build_scene(problem: BddlProblem) -> BuiltScene:
    """The scene graph of an activity's initial state; raises `BehaviorImportError` on bad atoms."""
    objects = problem.objects
    where = f"activity {problem.activity}" if problem.activity else "BDDL problem"
    notes: list[str] = []
    unsupported: list[UnsupportedAtom] = []

    def unsupported_init(expr: SExpr, reason: str) -> None:
        unsupported.append(UnsupportedAtom("init", render(expr), reason))

    init = [_atom(a) for a in problem.init]
    for expr, (_, parts) in zip(problem.init, init, strict=True):
        for arg in parts[1:]:
            if arg not in objects and not (parts[0] == "inroom" and arg == parts[-1]) and arg not in problem.wildcards:
                raise BehaviorImportError(f"{where}: init atom {render(expr)} names {arg}, which :objects "
                                          "does not declare")
    future = frozenset(p[1] for pos, p in init if pos and p[0] == "future" and len(p) == 2)
    rooms_of = {p[1]: p[2] for pos, p in init if pos and p[0] == "inroom" and len(p) == 3}
    supported_by = {p[1]: p[2] for pos, p in init if pos and p[0] in ("ontop", "inside") and len(p) == 3}
    for wildcard, synset in problem.wildcards.items():
        notes.append(f"wildcard {wildcard} (any number of further {lemma(synset)}s in BEHAVIOR) is not instantiated")

    # -------------------------------------------------------------- categories and names
    kinds: dict[str, str] = {}
    for inst, synset in objects.items():
        if synset == AGENT_SYNSET:
            kinds[inst] = "agent"
        elif inst in future:
            kinds[inst] = "future"
        elif is_substance(synset):
            kinds[inst] = "substance"
        elif inst in rooms_of or synset == FLOOR_SYNSET or _stands_on_floor(inst, synset, objects, supported_by):
            kinds[inst] = "furniture"
        else:
            kinds[inst] = "object"
    if future:
        notes.append("objects that a BEHAVIOR transition creates are not in the initial scene: "
                     + ", ".join(sorted(future)))
    agents = [i for i, k in kinds.items() if k == "agent"]
    if len(agents) > 1:
        raise BehaviorImportError(f"{where}: {len(agents)} agents declared ({', '.join(agents)}); one is supported")

    alloc = NameAllocator({AGENT_NAME})
    names: dict[str, str] = {}
    for inst, kind in kinds.items():
        if kind in ("furniture", "object"):
            synset, number = split_instance(inst)
            names[inst] = alloc.take(lemma(synset), number if number.isdigit() else "1")
    if agents:
        names[agents[0]] = AGENT_NAME
    room_names: dict[str, str] = {}
    for room in rooms_of.values():
        if room not in room_names:
            room_names[room] = alloc.take(lemma(room), "1")
    graph = SceneGraph()
    graph.rooms = [Entity(name=n, type=lemma(r)) for r, n in room_names.items()]
    entities: dict[str, Entity] = {}
    for inst, kind in kinds.items():
        if kind not in ("furniture", "object"):
            continue
        synset = objects[inst]
        entity = Entity(name=names[inst], type=lemma(synset), states=capability_states(synset))
        entities[inst] = entity
        (graph.furnitures if kind == "furniture" else graph.objects).append(entity)

    # -------------------------------------------------------------- links
    links: list[Link] = []
    parent_of: dict[str, str] = {}
    agent_floor: str | None = None
    for (pos, parts), expr in zip(init, problem.init, strict=True):
        head = parts[0]
        if head == "inroom" and pos and len(parts) == 3:
            inst = parts[1]
            if inst in problem.wildcards:
                continue
            if kinds.get(inst) != "furniture":
                unsupported_init(expr, f"{inst} is not a thing of the scene")
                continue
            links.append(Link(room_names[parts[2]], names[inst], "in"))
            parent_of[names[inst]] = room_names[parts[2]]
        elif head in ("ontop", "inside") and pos and len(parts) == 3:
            child, parent = parts[1], parts[2]
            if kinds.get(child) == "agent":
                if objects.get(parent) == FLOOR_SYNSET:
                    agent_floor = parent
                else:
                    unsupported_init(expr, "the agent can only stand on a floor")
                continue
            if kinds.get(child) == "furniture":
                if objects.get(parent) == FLOOR_SYNSET and head == "ontop":
                    notes.append(f"furniture {names[child]} on a floor is in that floor's room")
                    if names[child] not in parent_of and parent in rooms_of:
                        links.append(Link(room_names[rooms_of[parent]], names[child], "in"))
                        parent_of[names[child]] = room_names[rooms_of[parent]]
                else:
                    unsupported_init(expr, "furniture stands in a room, not on or in another thing")
                continue
            if kinds.get(child) != "object" or kinds.get(parent) not in ("furniture", "object"):
                unsupported_init(expr, f"{child if kinds.get(child) != 'object' else parent} is not a thing "
                                       "of the scene (a substance or a future object)")
                continue
            if names[child] in parent_of:
                unsupported_init(expr, f"{names[child]} already is on or in {parent_of[names[child]]}; "
                                       "a thing has one support")
                continue
            links.append(Link(names[parent], names[child], "on" if head == "ontop" else "in"))
            parent_of[names[child]] = names[parent]

    # -------------------------------------------------------------- states
    contents: dict[str, set[str]] = {}
    for (pos, parts), expr in zip(init, problem.init, strict=True):
        head, args = parts[0], parts[1:]
        if head in ("inroom", "future") or (head in ("ontop", "inside") and pos):
            continue
        target = entities.get(args[0]) if args else None
        if head in _UNARY_STATES and len(args) == 1 and target is not None:
            target.states[_UNARY_STATES[head]] = pos
        elif head in ("filled", "contains") and len(args) == 2 and target is not None:
            if pos:
                contents.setdefault(args[0], set()).add(args[1])
            if is_liquid(objects.get(args[1], "")):
                target.states["is_filled"] = pos
            else:
                unsupported_init(expr, f"{lemma(objects.get(args[1], args[1]))} is not a liquid; "
                                       "only liquids map to is_filled")
        elif head == "covered" and len(args) == 2 and target is not None and is_dirt(objects.get(args[1], "")):
            target.states["is_clean"] = not pos
        elif head == "insource" and len(args) == 2 and target is not None and pos:
            target.states["has_faucet"] = True
        else:
            unsupported_init(expr, f"predicate {head}/{len(args)} has no counterpart in the household domain"
                             if target is not None or not args else f"{args[0]} is not a thing of the scene")
    for entity in entities.values():
        entity.states.setdefault("is_clean", True)

    # -------------------------------------------------------------- floors for homeless objects
    floors = {parent_of.get(e.name): e.name for e in graph.furnitures if e.type == "floor"}
    for inst, entity in entities.items():
        if kinds[inst] != "object" or entity.name in parent_of:
            continue
        room = _room_hint(inst, init, rooms_of, supported_by) or (graph.rooms[0].name if graph.rooms else None)
        if room is None:
            room = alloc.take("room", "1")
            graph.rooms.append(Entity(name=room, type="room"))
        room_name = room_names.get(room, room)
        floor = floors.get(room_name)
        if floor is None:
            floor = alloc.take("floor", "1")
            graph.furnitures.append(Entity(name=floor, type="floor", states={"is_clean": True}))
            links.append(Link(room_name, floor, "in"))
            parent_of[floor] = room_name
            floors[room_name] = floor
            notes.append(f"created {floor} in {room_name} as a support for things without one")
        links.append(Link(floor, entity.name, "on"))
        parent_of[entity.name] = floor
        notes.append(f"{entity.name} has no ontop/inside support in bddl; it is put on {floor}")

    # -------------------------------------------------------------- the agent
    if not graph.rooms:
        graph.rooms.append(Entity(name=alloc.take("room", "1"), type="room"))
    if agent_floor is not None and agent_floor in rooms_of:
        location = room_names[rooms_of[agent_floor]]
    else:
        location = graph.rooms[0].name
        notes.append(f"the agent has no floor in a room in bddl; it starts in {location}")
    graph.agents = [Actor(name=AGENT_NAME, location=location)]
    if not agents:
        notes.append(f"the activity declares no agent; {AGENT_NAME} was added in {location}")
    graph.links = links
    support = {link.child: link.parent for link in links
               if graph.category(link.child) == "object"}
    return BuiltScene(graph, names, unsupported, list(dict.fromkeys(notes)), support,
                      {k: frozenset(v) for k, v in contents.items()}, future)


def _stands_on_floor(inst: str, synset: str, objects: dict[str, str], supported_by: dict[str, str]) -> bool:
    """A furniture-like synset that sits on nothing or on a floor is furniture even without `inroom`."""
    return is_furniture_like(synset) and objects.get(supported_by.get(inst, ""), FLOOR_SYNSET) == FLOOR_SYNSET


def _room_hint(inst: str, init: list[tuple[bool, list[str]]], rooms_of: dict[str, str],
               supported_by: dict[str, str]) -> str | None:
    """The bddl room of the thing that an unsupported object is under or next to, if any."""
    for pos, parts in init:
        if pos and len(parts) == 3 and parts[1] == inst and parts[0] in ("under", "nextto", "ontop", "inside"):
            partner = parts[2]
            for _ in range(8):
                if partner in rooms_of:
                    return rooms_of[partner]
                if partner not in supported_by:
                    break
                partner = supported_by[partner]
    return None
