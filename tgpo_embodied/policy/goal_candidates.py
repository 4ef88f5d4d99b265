"""What a house lets an instruction ask for: its entities as short phrases, and the goal literals over them.

The goal reader (`goal_reader.py`) does not write goals token by token; it scores what a house offers. This
module says what that is, from the scene graph alone (never from a task's goal):

- every furniture piece and object as a phrase a sentence encoder can compare with an instruction: its type
  words, what it stands on or in and its room ("mug on the counter in the kitchen"), so that two mugs of a
  house read apart where the instruction tells them apart;
- the goal literals the domain can reach for a set of entities: switching on and off what is powerable,
  opening and closing what opens, lighting a candle or a lamp, filling a container, heating, cleaning what is
  dirty, handing an object to the person, putting an object on a piece of furniture or in a receptacle. Each
  literal has a plain reading ("put the mug in the dishwasher") in the words `candidate_choice.GOAL_PHRASES`
  uses elsewhere.

Placements pair every object with every piece of furniture, thousands per house, so they are built only for
the entities the reader found relevant first (`literals_for`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from planner.atoms import Literal
from planner.state import object_types, receptacles
from scenes.graph import SceneGraph
from tgpo_embodied.data.scene_info import room_of_entity
from tgpo_embodied.data.vocab import LAMPS
from tgpo_embodied.data.wording import humanise, type_of
from tgpo_embodied.policy.candidate_choice import goal_phrase

#: Entity categories that can be a goal's argument (rooms, the agent and the person are not scored).
SCORED_CATEGORIES = ("furniture", "object")
#: Type heads that give light when on (`is_light_on` is a goal for them; for other powerables it is not asked).
LIGHTS = frozenset(LAMPS | {"candle", "fireplace", "flashlight", "torch", "lantern"})


@dataclass(frozen=True)
class SceneEntity:
    """One furniture piece or object, as the reader sees it."""

    name: str
    category: str          # "furniture" | "object"
    pddl_type: str         # item | container | furniture | device
    words: str             # its type words: "coffee table"
    phrase: str            # words and place: "mug on the counter in the kitchen"
    states: tuple[tuple[str, bool], ...]
    receptacle: bool


@dataclass(frozen=True)
class GoalCandidate:
    """One goal literal a policy could ask for, with its plain reading and the entities it names."""

    literal: Literal
    phrase: str
    entities: tuple[str, ...]

    @property
    def text(self) -> str:
        return str(self.literal)


@dataclass(frozen=True)
class SceneEntities:
    """The scored entities of one house, in scene order, and who the person is."""

    entities: tuple[SceneEntity, ...]
    person: str | None
    #: Object → the furniture it stands on (an `on` link to a non-room parent).
    supports: dict[str, str]

    def by_name(self) -> dict[str, SceneEntity]:
        return {e.name: e for e in self.entities}


def scene_entities(graph: SceneGraph) -> SceneEntities:
    """Every furniture piece and object of `graph` with a phrase; non-ASCII names are left out (the planner
    refuses them in a goal)."""
    types = object_types(graph)
    parent = {link.child: (link.parent, link.kind) for link in graph.links}
    words = {entity.name: humanise(type_of(entity.name, getattr(entity, "type", None))).lower()
             for _, entity in graph.iter_entities()}
    recs = receptacles(graph)

    out = []
    for category, entity in graph.iter_entities():
        name = entity.name
        if category not in SCORED_CATEGORIES or not name.isascii():
            continue
        phrase = words[name]
        support = parent.get(name)
        if support is not None and types.get(support[0]) != "room":
            phrase += f" {'in' if support[1] == 'in' else 'on'} the {words.get(support[0], support[0])}"
        room = room_of_entity(name, parent, types)
        if room and room != name:
            phrase += f" in the {words.get(room, room)}"
        states = tuple(sorted((k, v) for k, v in getattr(entity, "states", {}).items() if isinstance(v, bool)))
        out.append(SceneEntity(name=name, category=category, pddl_type=types[name], words=words[name],
                               phrase=phrase, states=states, receptacle=name in recs))
    person = graph.persons[0].name if graph.persons else None
    supports = {child: p for child, (p, kind) in parent.items() if kind == "on" and types.get(p) not in (None, "room")}
    return SceneEntities(entities=tuple(out), person=person, supports=supports)


def _literal(pred: str, *args: str, positive: bool = True) -> Literal:
    return Literal((pred, *args), positive)


def unary_literals(entity: SceneEntity, person: str | None) -> list[Literal]:
    """The goals about one entity alone that the domain's actions can reach."""
    states = dict(entity.states)
    out: list[Literal] = []
    if states.get("is_powerable"):
        out += [_literal("is_powered_on", entity.name), _literal("is_powered_on", entity.name, positive=False)]
    if states.get("can_be_opened"):
        out += [_literal("is_open", entity.name), _literal("is_open", entity.name, positive=False)]
    light = states.get("is_powerable") and entity.words.split()[-1] in LIGHTS
    if light or (states.get("is_heating_device") and not states.get("is_powerable")):
        out.append(_literal("is_light_on", entity.name))
    if entity.pddl_type == "container" or "is_filled" in states:
        out.append(_literal("is_filled", entity.name))
    if entity.category == "object" or "is_heated" in states:
        out.append(_literal("is_heated", entity.name))
    if states.get("is_clean") is False:
        out.append(_literal("is_clean", entity.name))
    if entity.category == "object" and person is not None:
        out.append(_literal("p_holding", person, entity.name))
    return out


def placement_literals(item: SceneEntity, place: SceneEntity) -> list[Literal]:
    """Putting an object on a piece of furniture or in a receptacle (nothing for any other pair)."""
    if item.category != "object" or item.name == place.name:
        return []
    out = []
    if place.category == "furniture":
        out.append(_literal("item_on_surface", item.name, place.name))
    if place.receptacle:
        out.append(_literal("item_in_receptacle", item.name, place.name))
    return out


def next_to_literals(item: SceneEntity, reference: SceneEntity, supports: Iterable[str]) -> list[Literal]:
    """Putting an object next to another one on a piece of furniture (where that one stands, or one it may be
    put on first)."""
    if item.category != "object" or reference.category != "object" or item.name == reference.name:
        return []
    return [_literal("next_to", item.name, reference.name, s) for s in dict.fromkeys(supports)]


def literal_phrase(literal: Literal, entities: dict[str, SceneEntity]) -> str:
    """The plain reading of a literal, its objects told apart by their places:
    `(item_in_receptacle mug_3 dishwasher_9)` → "put the mug in the dishwasher (mug on the counter in the
    kitchen; dishwasher in the kitchen)"."""
    reading = goal_phrase(str(literal))
    named = [entities[a].phrase for a in literal.atom[1:] if a in entities]
    return f"{reading} ({'; '.join(named)})" if named else reading


def literals_for(names: Iterable[str], scene: SceneEntities) -> list[GoalCandidate]:
    """Every reachable goal literal over the entities `names`: their own goals, and each object of them put on
    or in each of the others."""
    index = scene.by_name()
    chosen = [index[n] for n in dict.fromkeys(names) if n in index]
    literals: list[Literal] = []
    for entity in chosen:
        literals += unary_literals(entity, scene.person)
    furniture = [e.name for e in chosen if e.category == "furniture"]
    for item in chosen:
        for place in chosen:
            literals += placement_literals(item, place)
            own = [scene.supports[place.name]] if place.name in scene.supports else []
            literals += next_to_literals(item, place, own + furniture)
    out = []
    for lit in dict.fromkeys(literals):
        named = tuple(a for a in lit.atom[1:] if a in index)
        out.append(GoalCandidate(literal=lit, phrase=literal_phrase(lit, index), entities=named))
    return out


def literal_entities(literals: Sequence[Literal], scene: SceneEntities) -> set[str]:
    """The scored entities that some literal names."""
    index = scene.by_name()
    return {a for lit in literals for a in lit.atom[1:] if a in index}


__all__ = ["GoalCandidate", "SceneEntities", "SceneEntity", "literal_entities", "literal_phrase",
           "literals_for", "placement_literals", "scene_entities", "unary_literals"]
