"""The scene-graph data model: entities, actors, links and the graph that holds them.

The model mirrors the paper's JSON (Listing 1) one to one so that a graph can be written
back exactly as it was read: `SceneGraph.from_dict(d).to_dict() == d` for every
well-formed `d`, with the same list order and the same key order inside every object (so
`json.dumps` gives the same text). That is why each record keeps the keys it does not
model in `extra` and remembers the order of its keys in `key_order`.

`from_dict` is a *structural* parse only: it checks JSON types and shapes and reports
every such problem at once. It does not repair real-data quirks (that is
`scenes.reader`) and does not judge meaning — duplicate names, dangling links, cycles
(that is `scenes.validate`).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

LINK_KINDS = ("in", "on")

#: Category names, in the order of the sections that hold them.
CATEGORIES = ("room", "furniture", "object", "agent", "person")

#: JSON key of the section that holds each category.
SECTION_KEYS = {"room": "rooms", "furniture": "furnitures", "object": "objects",
                "agent": "agent", "person": "person"}

_ENTITY_KEYS = ("name", "type", "states")
_ACTOR_KEYS = ("name", "location", "object_in_hand")
_GRAPH_KEYS = ("rooms", "furnitures", "objects", "agent", "person", "links")


class SceneGraphError(ValueError):
    """A scene graph that cannot be used, with *every* problem found, not just the first.

    Collecting all problems lets a data author fix a file in one pass; `problems` keeps
    them as a list for programs, `str()` prints one per line for people.
    """

    def __init__(self, problems: list[str]):
        self.problems = list(problems) or ["invalid scene graph"]
        # Passing the list (not the joined text) keeps the exception picklable.
        super().__init__(self.problems)

    def __str__(self) -> str:
        return "\n".join(self.problems)


def json_type(value: Any) -> str:
    """The JSON name of a value's type, for messages addressed to people who edit JSON."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, Mapping):
        return "object"
    if isinstance(value, (list, tuple)):
        return "array"
    return type(value).__name__


def _assemble(fields: dict[str, Any], extra: Mapping[str, Any], key_order: tuple[str, ...] | None,
              canonical: tuple[str, ...], reserved: tuple[str, ...]) -> dict[str, Any]:
    """Build a JSON object from modelled `fields` and verbatim `extra`, in the remembered key order.

    Keys seen on read come first, in their original order (`key_order` None: built in code,
    so the canonical order); anything added since follows.
    `extra` keys that collide with a modelled key are ignored: the model is the truth.
    """
    out: dict[str, Any] = {}
    for key in canonical if key_order is None else key_order:
        if key in fields:
            out[key] = fields[key]
        elif key in extra and key not in reserved:
            out[key] = copy.deepcopy(extra[key])
    for key, value in fields.items():
        out.setdefault(key, value)
    for key, value in extra.items():
        if key not in out and key not in reserved:
            out[key] = copy.deepcopy(value)
    return out


@dataclass
class Entity:
    """A room, furniture or object.

    `key_order` is the order of the JSON keys seen on read (None for entities built in
    code); it only affects how `to_dict` orders and which optional keys it writes, never
    equality.
    """

    name: str
    type: str | None = None
    states: dict[str, bool] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    key_order: tuple[str, ...] | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The entity as JSON data; `type` and `states` are written when set or when they were read."""
        seen = self.key_order or ()
        fields: dict[str, Any] = {"name": self.name}
        if self.type is not None or "type" in seen:
            fields["type"] = self.type
        if self.states or "states" in seen or self.key_order is None:
            fields["states"] = dict(self.states)
        return _assemble(fields, self.extra, self.key_order, _ENTITY_KEYS, _ENTITY_KEYS)


@dataclass
class Actor:
    """The agent or the person: placed by `location`, with the objects in its hands.

    `held` is the JSON key `object_in_hand`: a name in the paper's data, and a list of
    names when a person has been handed several things (the domain's `p_holding` allows
    that; the robot has one hand, which the validator enforces). Real data sometimes has
    `"object_in_hand": null` and sometimes no such key; `key_order` remembers which, so
    the round trip is exact.
    """

    name: str
    location: str
    held: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)
    key_order: tuple[str, ...] | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The actor as JSON data; `object_in_hand` is written when set or when it was read."""
        fields: dict[str, Any] = {"name": self.name, "location": self.location}
        if self.held or "object_in_hand" in (self.key_order or ()):
            fields["object_in_hand"] = (None if not self.held else self.held[0] if len(self.held) == 1
                                        else list(self.held))
        return _assemble(fields, self.extra, self.key_order, _ACTOR_KEYS, _ACTOR_KEYS)


@dataclass(frozen=True)
class Link:
    """`child` is `kind` ("in" or "on") `parent`; JSON `[parent, child, kind]`.

    Frozen so links can be shared between the graph and its index without copies.
    """

    parent: str
    child: str
    kind: str

    def to_list(self) -> list[str]:
        """The link as its JSON triple."""
        return [self.parent, self.child, self.kind]

    def __str__(self) -> str:
        return json.dumps(self.to_list())


@dataclass
class _Index:
    """Name lookups built once.

    `lists` holds the section lists themselves (not their ids, which could be reused once
    a replaced list is freed) and `lengths` their sizes, to notice replacement and growth.
    """

    lists: tuple[list[Any], ...]
    lengths: tuple[int, ...]
    category: dict[str, str]
    entity: dict[str, Entity | Actor]
    parent: dict[str, Link]
    children: dict[str, list[Link]]

    def is_current(self, lists: tuple[list[Any], ...]) -> bool:
        return (all(a is b for a, b in zip(self.lists, lists, strict=True))
                and self.lengths == tuple(len(lst) for lst in lists))


@dataclass
class SceneGraph:
    """A household scene: rooms, furniture, objects, the agent and person, and in/on links.

    Lookups (`category`, `entity`, `parent`, `children`) are O(1) through an index that
    is built on first use. Treat a graph as immutable once you start looking things up:
    the index notices sections being replaced or growing/shrinking, but not an entity
    being renamed or a list item replaced in place. After such edits call `invalidate()`.
    With duplicate names (an invalid graph) lookups see the first occurrence.
    """

    rooms: list[Entity] = field(default_factory=list)
    furnitures: list[Entity] = field(default_factory=list)
    objects: list[Entity] = field(default_factory=list)
    agents: list[Actor] = field(default_factory=list)
    persons: list[Actor] = field(default_factory=list)
    links: list[Link] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    key_order: tuple[str, ...] | None = field(default=None, repr=False, compare=False)
    _index: _Index | None = field(default=None, init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """The graph as JSON data (the paper's Listing 1 layout).

        A section is written when it is non-empty, when it was present on read, or
        always for graphs built in code, so a fresh graph has all six keys.
        """
        sections: dict[str, list[Any]] = {
            "rooms": [e.to_dict() for e in self.rooms],
            "furnitures": [e.to_dict() for e in self.furnitures],
            "objects": [e.to_dict() for e in self.objects],
            "agent": [a.to_dict() for a in self.agents],
            "person": [a.to_dict() for a in self.persons],
            "links": [link.to_list() for link in self.links],
        }
        seen = self.key_order or ()
        fields = {key: value for key, value in sections.items()
                  if value or key in seen or self.key_order is None}
        return _assemble(fields, self.extra, self.key_order, _GRAPH_KEYS, _GRAPH_KEYS)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SceneGraph:
        """Parse well-formed scene-graph data, keeping everything needed to write it back exactly.

        Raises `SceneGraphError` listing every structural problem (wrong JSON types,
        missing names or locations, links that are not three strings). Meaning is not
        checked here; see `scenes.validate.validate`.
        """
        problems: list[str] = []
        if not isinstance(data, Mapping):
            raise SceneGraphError([f"a scene graph must be a JSON object, got {json_type(data)}"])
        graph = cls(
            rooms=_parse_section(data, "rooms", _parse_entity, problems),
            furnitures=_parse_section(data, "furnitures", _parse_entity, problems),
            objects=_parse_section(data, "objects", _parse_entity, problems),
            agents=_parse_section(data, "agent", _parse_actor, problems),
            persons=_parse_section(data, "person", _parse_actor, problems),
            links=_parse_section(data, "links", _parse_link, problems),
            extra={k: copy.deepcopy(v) for k, v in data.items() if k not in _GRAPH_KEYS},
            key_order=tuple(data.keys()),
        )
        if problems:
            raise SceneGraphError(problems)
        return graph

    # ------------------------------------------------------------------ index
    def invalidate(self) -> None:
        """Forget the lookup index; call after editing entities or links in place."""
        self._index = None

    def _lists(self) -> tuple[list[Any], ...]:
        return (self.rooms, self.furnitures, self.objects, self.agents, self.persons, self.links)

    def _idx(self) -> _Index:
        lists = self._lists()
        index = self._index
        if index is None or not index.is_current(lists):
            index = self._build_index(lists)
            self._index = index
        return index

    def _build_index(self, lists: tuple[list[Any], ...]) -> _Index:
        category: dict[str, str] = {}
        entity: dict[str, Entity | Actor] = {}
        for cat, item in self.iter_entities():
            if item.name not in category:
                category[item.name] = cat
                entity[item.name] = item
        parent: dict[str, Link] = {}
        children: dict[str, list[Link]] = {}
        for link in self.links:
            parent.setdefault(link.child, link)
            children.setdefault(link.parent, []).append(link)
        return _Index(lists, tuple(len(lst) for lst in lists), category, entity, parent, children)

    # ------------------------------------------------------------------ lookups
    def iter_entities(self) -> Iterator[tuple[str, Entity | Actor]]:
        """Every entity and actor with its category, in section order (duplicates included)."""
        sections: tuple[tuple[str, list[Entity] | list[Actor]], ...] = (
            ("room", self.rooms), ("furniture", self.furnitures), ("object", self.objects),
            ("agent", self.agents), ("person", self.persons))
        for cat, items in sections:
            for item in items:
                yield cat, item

    def category(self, name: str) -> str | None:
        """"room", "furniture", "object", "agent" or "person"; None when no entity has that name."""
        return self._idx().category.get(name)

    def entity(self, name: str) -> Entity | Actor:
        """The entity or actor called `name`; KeyError when there is none."""
        try:
            return self._idx().entity[name]
        except KeyError:
            raise KeyError(name) from None

    def parent(self, name: str) -> Link | None:
        """The link whose child is `name` (the first one, if an invalid graph has several)."""
        return self._idx().parent.get(name)

    def children(self, name: str) -> list[Link]:
        """The links whose parent is `name`, in link order (a fresh list, safe to modify)."""
        return list(self._idx().children.get(name, ()))

    def names(self) -> list[str]:
        """All entity and actor names in section order: rooms, furnitures, objects, agents, persons."""
        return [item.name for _, item in self.iter_entities()]


# ---------------------------------------------------------------------- structural parse
# Each parser appends to `problems` instead of raising, so one pass reports everything.

def _parse_section(data: Mapping[str, Any], key: str, parse: Callable[[Any, str, list[str]], Any],
                   problems: list[str]) -> list[Any]:
    """Parse one top-level section; a missing section is empty (the validator judges that)."""
    raw = data.get(key, [])
    if not isinstance(raw, list):
        problems.append(f"'{key}' must be an array, got {json_type(raw)}")
        return []
    items = [parse(item, f"{key}[{i}]", problems) for i, item in enumerate(raw)]
    return [item for item in items if item is not None]


def _parse_name(raw: Mapping[str, Any], where: str, problems: list[str]) -> str | None:
    if "name" not in raw:
        problems.append(f"{where} has no 'name'")
        return None
    name = raw["name"]
    if not isinstance(name, str):
        problems.append(f"{where}: 'name' must be a string, got {json_type(name)}")
        return None
    if not name.strip():
        problems.append(f"{where}: 'name' must not be empty")
        return None
    return name


def _parse_optional_str(raw: Mapping[str, Any], key: str, where: str, problems: list[str]) -> bool:
    """True when `key` is absent, null or a string; otherwise record the problem."""
    value = raw.get(key)
    if value is None or isinstance(value, str):
        return True
    problems.append(f"{where}: '{key}' must be a string or null, got {json_type(value)}")
    return False


def _parse_entity(raw: Any, where: str, problems: list[str]) -> Entity | None:
    if not isinstance(raw, Mapping):
        problems.append(f"{where} must be an object, got {json_type(raw)}")
        return None
    name = _parse_name(raw, where, problems)
    if name is not None:
        where = f"{where} ({name})"
    ok = _parse_optional_str(raw, "type", where, problems)
    states = raw.get("states", {})
    if not isinstance(states, Mapping):
        problems.append(f"{where}: 'states' must be an object, got {json_type(states)}")
        ok = False
    elif any(not isinstance(key, str) for key in states):
        problems.append(f"{where}: state names must be strings")
        ok = False
    if name is None or not ok:
        return None
    return Entity(name=name, type=raw.get("type"), states=dict(states),
                  extra={k: copy.deepcopy(v) for k, v in raw.items() if k not in _ENTITY_KEYS},
                  key_order=tuple(raw.keys()))


def _parse_actor(raw: Any, where: str, problems: list[str]) -> Actor | None:
    if not isinstance(raw, Mapping):
        problems.append(f"{where} must be an object, got {json_type(raw)}")
        return None
    name = _parse_name(raw, where, problems)
    if name is not None:
        where = f"{where} ({name})"
    location = raw.get("location")
    ok = isinstance(location, str)
    if "location" not in raw:
        problems.append(f"{where} has no 'location'")
    elif not ok:
        problems.append(f"{where}: 'location' must be a string, got {json_type(location)}")
    in_hand = raw.get("object_in_hand")
    if isinstance(in_hand, list) and in_hand and all(isinstance(h, str) for h in in_hand):
        held = tuple(in_hand)
    elif in_hand is None or isinstance(in_hand, str):
        held = () if in_hand is None else (in_hand,)
    else:
        problems.append(f"{where}: 'object_in_hand' must be a name, a non-empty list of names or null, "
                        f"got {json_type(in_hand)}")
        ok = False
    if name is None or not ok:
        return None
    return Actor(name=name, location=location, held=held,
                 extra={k: copy.deepcopy(v) for k, v in raw.items() if k not in _ACTOR_KEYS},
                 key_order=tuple(raw.keys()))


def _parse_link(raw: Any, where: str, problems: list[str]) -> Link | None:
    if not (isinstance(raw, (list, tuple)) and len(raw) == 3 and all(isinstance(x, str) for x in raw)):
        shown = json.dumps(raw, default=repr) if not isinstance(raw, str) else repr(raw)
        problems.append(f"{where} must be an array of 3 strings [parent, child, kind], got {shown}")
        return None
    return Link(parent=raw[0], child=raw[1], kind=raw[2])
