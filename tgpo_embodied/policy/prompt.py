"""The policy prompt: instruction + scene graph as text, the same for every tokenizer and model tier.

The scene is written in one of two formats (`SCENE_FORMATS`, `serialize_scene(scene, scene_format)`): `tree`,
the default and what the shipped checkpoint was trained on, and `compact`, under 40% of its tokens with a
pretrained tokenizer (SmolLM2's: 7.65 instead of about 20 per node), for the pretrained tier. A model card
names the format its checkpoint was trained on (`"prompt": {"scene_format": "compact"}`, read by
`card_scene_format`; no key: `tree`). `benchmarks/prompt_tokens.py` measures both.

The `tree` format
-----------------

The scene is written as a tree in depth-first order, one line per node, each line naming
the node's parent, so that a 150-node house fits a small context (about 8 tokens per node
with the tiny tokenizer, 7.8 measured on test houses; about 20 with SmolLM2's, which splits
every digit and `_`):

```
kitchen_1 is_clean require_floor_cleaner
in kitchen_1: kitchen_counter_4 :counter is_clean
on kitchen_counter_4: mug_12 is_clean requires_water_to_clean
in kitchen_1: refrigerator_5 can_be_opened !is_open is_powerable is_powered_on
...
agent_0 at bedroom_3 holds nothing
person_0 at living_room_2 holds nothing
```

Every node of the graph is present exactly once. A line is
`[<link kind> <parent>: ]<name>[ @<category>][ :<type>] <states>`: the link kind (`in`/`on`)
and the parent say where the node sits (absent at a root). The parent is on the node's own
line, not only implied by the tree's order, because that is what lets a small model ground
"the bowl on the kitchen cabinet" or a step's `_from_<parent>` by looking at one line
instead of searching back for the enclosing node. Children follow their parent, so a room's
furniture and a shelf's objects stay together. The category is written only where it is not
the one its depth implies (root: room, depth 1: furniture, deeper: object), the type only
where it is not the name without its `_N` suffix, true states by name and false ones as
`!name`, in the order the scene lists them. Nodes whose parent is not in the graph (or that
sit in a cycle) become roots tagged `^<kind>:<parent>`. Actors come last, with their
location and what they hold.

The `compact` format
--------------------

SmolLM2's tokenizer spends about 5.4 tokens on a name alone (` kitchen_counter_4`: ` kitchen` `_` `counter` `_`
`4`; `refrigerator_105` is 5 with its three digits), so a format that writes each name once, never repeats a
parent and spends about one token on the rest of a node is the only text that reaches 8 tokens per node.
One line per root (a room), its furniture after the colon, and everything on or in a node in a bracket
after it, named by the link kind:

```
kitchen_1: kitchen_counter_4 :counter on[ mug_12 rinse coffee_maker_13 off dispenser ] refrigerator_5 closed ...
living_room_2 dirty: couch_7 floor_lamp_8 off coffee_table_9 dirty on[ table_lamp_15 off ]
bedroom_3: bed_10 nightstand_11 closed in[ book_16 reading_glasses_18 :glasses ]
agent_0 at bedroom_3
person_0 at living_room_2
```

(`examples/coffee_scene.json`; the kitchen line goes on `... powered in[ milk_carton_14 openable ] sink_6 faucet
on[ dish_sponge_17 cleaner ]`.)

* A root line is `<root item>[ <kind>[ ... ]]...: <item> <item> ...`; the items after the colon are `in` the
  root (a room's furniture); a root's children by another link kind (rare) are bracketed before the colon.
* An item is `<name>[ @<category>][ :<type>][ <word>...][ <kind>[ <item>... ]]...`: the node, its category
  and type exactly as in `tree` (written only where they are not implied), its states as words (below), then
  its children, grouped by link kind (`on[ ... ]`, `in[ ... ]`, in the order the kinds first appear), each
  child an item again. A node's parent is the item whose bracket it is in (a root's: the root).
* Names (and types, locations) are written verbatim, separated by single spaces, each once; one that could be
  read as something else (whitespace, a bracket or quote, a leading `@ : ^ + ! -`, a trailing `:`, or a
  reserved word: the state words, `at`, `holds`) is written as a JSON string instead. None of the demo
  scenes or generated houses has such a name.
* States are written where they differ from the category's default (`COMPACT_DEFAULTS`): every node is
  clean (`is_clean` true: 58% of the furniture and 68% of the objects that have the state are clean in the
  demo scenes, 69% and 71% in generated houses, rooms 51% and 59%) and every room needs a floor cleaner
  (`require_floor_cleaner`: all 638 rooms of both sets). `dirty` is `is_clean` false, `unclean` is no
  `is_clean` state at all (31% of the demo scenes' objects, e.g. a handbag; the planner reads both as not
  clean). The other states are written by `COMPACT_WORDS`, one English word each (one token under SmolLM2;
  `openable`, `dispenser`, `unlit` and `mop` are two), each standing for an exact set of states, so that a
  capability and its drawn state cost one word together (the drawn states' own defaults do not matter:
  `closed` and `open` cost the same):

  | word | states | word | states |
  |---|---|---|---|
  | closed | can_be_opened, is_open false | open | can_be_opened, is_open |
  | openable | can_be_opened (no is_open) | off | is_powerable, is_powered_on false |
  | powered | is_powerable, is_powered_on | electric | is_powerable (no is_powered_on) |
  | cleaner | is_cleaning_tool | mop | is_cleaning_tool, is_floor_cleaner |
  | faucet | has_faucet | dispenser | can_dispense |
  | cooker | is_heating_device | heater | is_heater |
  | rinse | requires_water_to_clean | movable | can_be_moved |
  | container | is_receptacle | single | can_only_place_one_object |
  | lit / unlit | is_light_on true / false | full / empty | is_filled true / false |
  | floor | require_floor_cleaner (not a room) | | |

  Any other state is `+key` (true), `!key` (false), `+key=<json>` (another value), and a default state a
  node lacks (other than `is_clean`) `-key`. Capabilities stay: they do not follow from the type in the
  demo scenes (20 types have `can_be_opened` on some instances only, 22 `requires_water_to_clean`), and a
  planner-writing model needs them (what can be opened, switched, filled, where water runs).
* Actors come last: `<name> at <location>[ holds <name>...]` (`holds nothing` is left out), `@agent` /
  `@person` after the name only where the name does not say it (a person's starts with `person`).
* Orphans and cycles as in `tree`: a node whose parent is not in the graph (or that sits in a cycle) starts
  a line of its own, tagged `^<kind>:<parent>`.

`parse_compact_scene` reads the text back into a `SceneGraph`. What `compact` keeps is exactly what `tree`
keeps: every node's name, category, type (a type equal to the name's stem reads back as none, as in `tree`),
every state with its value (true, false or absent are three different things in both), each node's first
link (parent and kind; a node's further links, and links to actors, are in neither format), the actors with
location and held objects. It drops, beside what `tree` drops (JSON keys the graph does not model, the order
of a node's state keys): the interleaving of a parent's `on` and `in` children (each kind is written
together, in the scene's order) and the order of lines (roots in the scene's order, actors last, as in
`tree`). Measured with `benchmarks/prompt_tokens.py` (SmolLM2 tokenizer, mean over scenes): 7.65 tokens per
node on the 20 demo scenes and 7.65 on 20 generated test houses (tree: 19.8 and 21.1); with the tiny
tokenizer 7.7 and 7.5 (tree: 8.1 and 7.8). Nothing in it needs new tokens.

The rest of the prompt
----------------------

A checkpoint may also be trained with a line between the scene and the instruction that lists the scene nodes the
instruction names by their type's words (`Mentioned: desk_lamp_159, lamp_333`; `mentions.py` says why and
how); its model card says so (`card_mentions`) and the learned policy builds its prompts the same way.

The completion (training target) is exactly the canonical policy output text
(`PolicyOutput.to_text()`); the goal specification is never part of the prompt.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from planner.policy_output import PolicyOutput, parse_policy_output
from scenes.graph import Actor, Entity, Link, SceneGraph
from tgpo_embodied.policy.mentions import MENTIONS_PREFIX, mentions_line

SYSTEM_PROMPT = (
    "You plan household tasks for a robot (agent_0) from a scene graph. Write '### Task Decomposition ###' "
    "with numbered steps, then '### Subgoal Grounding ###' restating each step with its PDDL goal atoms "
    "('Subtask goal: [...]') and extra objects the planner needs ('Implicitly related object: [...]'). "
    "Use only object names from the scene."
)

#: Section markers of the plain format (tokenizers without a chat template).
INSTRUCTION_MARKER = "### Instruction ###"
SCENE_MARKER = "### Scene ###"
ANSWER_MARKER = "### Answer ###"

_DEFAULT_CATEGORY = ("room", "furniture")  # by depth; deeper nodes default to "object"
_SUFFIX_RE = re.compile(r"_[0-9]+$")


def _stem(name: str) -> str:
    return _SUFFIX_RE.sub("", name)


def _states_text(states: dict[str, Any]) -> str:
    parts = []
    for key, value in states.items():
        if value is True:
            parts.append(key)
        elif value is False:
            parts.append("!" + key)
        else:  # not produced by the reader, but never lose information
            parts.append(f"{key}={value}")
    return " ".join(parts)


def _node_line(entity: Entity, category: str, depth: int, link: tuple[str, str] | None, tag: str = "") -> str:
    """One scene line; `link` is (parent, kind) for a node under a parent, None for a root."""
    default = _DEFAULT_CATEGORY[depth] if depth < len(_DEFAULT_CATEGORY) else "object"
    parts = [(f"{link[1]} {link[0]}: " if link else "") + entity.name]
    if tag:
        parts.append(tag)
    if category != default:
        parts.append("@" + category)
    if entity.type is not None and entity.type != _stem(entity.name):
        parts.append(":" + entity.type)
    states = _states_text(entity.states)
    if states:
        parts.append(states)
    return " ".join(parts)


def _actor_line(actor: Actor) -> str:
    held = " ".join(actor.held) if actor.held else "nothing"
    return f"{actor.name} at {actor.location} holds {held}"


class _SceneTree(NamedTuple):
    """A scene's entities as a forest: the first link of a node names its parent (like `SceneGraph.parent`)."""

    entities: list[tuple[Entity, str]]        # (entity, category), in section order
    parent_of: dict[str, tuple[str, str]]     # child -> (parent, link kind)
    children: dict[str, list[tuple[Entity, str]]]
    roots: list[tuple[Entity, str]]           # no parent, or one that is not an entity (or the node itself)


def _scene_tree(scene: SceneGraph) -> _SceneTree:
    entities: list[tuple[Entity, str]] = [
        *((e, "room") for e in scene.rooms),
        *((e, "furniture") for e in scene.furnitures),
        *((e, "object") for e in scene.objects),
    ]
    known = {e.name for e, _ in entities}
    parent_of: dict[str, tuple[str, str]] = {}
    for link in scene.links:  # first link wins, like SceneGraph.parent
        if link.child in known and link.child not in parent_of:
            parent_of[link.child] = (link.parent, link.kind)
    children: dict[str, list[tuple[Entity, str]]] = {}
    roots: list[tuple[Entity, str]] = []
    for entity, category in entities:
        parent = parent_of.get(entity.name)
        if parent is not None and parent[0] in known and parent[0] != entity.name:
            children.setdefault(parent[0], []).append((entity, category))
        else:
            roots.append((entity, category))
    return _SceneTree(entities, parent_of, children, roots)


def _unreached(tree: _SceneTree, done: set[str]) -> list[tuple[Entity, str]]:
    """Nodes in a cycle: never reached from a root."""
    return [(e, c) for e, c in tree.entities if e.name not in done]


def _serialize_tree(scene: SceneGraph) -> str:
    """The `tree` format (module docstring): deterministic, lossless for names, categories, types, states, in/on
    links and actors."""
    tree = _scene_tree(scene)
    lines: list[str] = []
    done: set[str] = set()

    def walk(entity: Entity, category: str, depth: int, tag: str = "") -> None:
        stack: list[tuple[Entity, str, int, tuple[str, str] | None, str]] = [(entity, category, depth, None, tag)]
        while stack:  # iterative: a deep (or adversarial) tree cannot hit the recursion limit
            ent, cat, d, k, t = stack.pop()
            if ent.name in done:
                continue
            done.add(ent.name)
            lines.append(_node_line(ent, cat, d, k, t))
            kids = tree.children.get(ent.name, [])
            stack.extend((c, ccat, d + 1, tree.parent_of[c.name], "") for c, ccat in reversed(kids))

    for entity, category in tree.roots:
        parent = tree.parent_of.get(entity.name)
        tag = f"^{parent[1]}:{parent[0]}" if parent is not None else ""
        walk(entity, category, 0, tag)
    for entity, category in _unreached(tree, done):
        if entity.name not in done:
            parent = tree.parent_of[entity.name]
            walk(entity, category, 0, f"^{parent[1]}:{parent[0]}")
    lines.extend(_actor_line(a) for a in (*scene.agents, *scene.persons))
    return "\n".join(lines)


# ---------------------------------------------------------------------- the compact format
#: States every node of a category has unless its words say otherwise (module docstring: why these).
COMPACT_DEFAULTS: dict[str, dict[str, Any]] = {
    "room": {"is_clean": True, "require_floor_cleaner": True},
    "furniture": {"is_clean": True},
    "object": {"is_clean": True},
}
#: A default state that a node lacks or has false: (word when false, word when absent).
_COMPACT_DEVIATIONS = {"is_clean": ("dirty", "unclean")}
#: Word -> the exact states it stands for; a node's other states are matched greedily in this order.
COMPACT_WORDS: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
    ("closed", (("can_be_opened", True), ("is_open", False))),
    ("open", (("can_be_opened", True), ("is_open", True))),
    ("openable", (("can_be_opened", True),)),
    ("off", (("is_powerable", True), ("is_powered_on", False))),
    ("powered", (("is_powerable", True), ("is_powered_on", True))),
    ("electric", (("is_powerable", True),)),
    ("mop", (("is_cleaning_tool", True), ("is_floor_cleaner", True))),
    ("cleaner", (("is_cleaning_tool", True),)),
    ("faucet", (("has_faucet", True),)),
    ("dispenser", (("can_dispense", True),)),
    ("cooker", (("is_heating_device", True),)),
    ("heater", (("is_heater", True),)),
    ("rinse", (("requires_water_to_clean", True),)),
    ("movable", (("can_be_moved", True),)),
    ("container", (("is_receptacle", True),)),
    ("single", (("can_only_place_one_object", True),)),
    ("lit", (("is_light_on", True),)),
    ("unlit", (("is_light_on", False),)),
    ("full", (("is_filled", True),)),
    ("empty", (("is_filled", False),)),
    ("floor", (("require_floor_cleaner", True),)),
)
_WORD_STATES = {word: dict(states) for word, states in COMPACT_WORDS}
_DEVIATION_WORDS = {word: (key, i) for key, words in _COMPACT_DEVIATIONS.items() for i, word in enumerate(words)}
#: Bare words that are not names: a node named like one is written quoted.
_RESERVED = frozenset({*_WORD_STATES, *_DEVIATION_WORDS, "at", "holds"})
_SIGILS = "@:^+!-"
_BARE_RE = re.compile(r'[^\s\[\]"]+')
_TOKEN_RE = re.compile(r'(?:[^\s"]|"(?:[^"\\]|\\.)*")+')
_KIND_RE = re.compile(r"\w+")


def _bare(text: str) -> str:
    """A name (or type, location) as one token of the compact text: as it is, or JSON-quoted when it could be
    read as something else (whitespace, brackets, quotes, a leading sigil, a trailing colon, a reserved word)."""
    if (_BARE_RE.fullmatch(text) and text[0] not in _SIGILS and not text.endswith(":")
            and text not in _RESERVED):
        return text
    return json.dumps(text, ensure_ascii=False)


def _kind(kind: str) -> str:
    return kind if _KIND_RE.fullmatch(kind) else json.dumps(kind, ensure_ascii=False)


def _generic_state(key: str, value: Any) -> str:
    key_text = _bare(key) if "=" not in key else json.dumps(key, ensure_ascii=False)
    if value is True:
        return "+" + key_text
    if value is False:
        return "!" + key_text
    return f"+{key_text}={json.dumps(value, ensure_ascii=False)}"


def _compact_states(states: Mapping[str, Any], category: str) -> list[str]:
    """The words of a node's states: where they differ from its category's defaults, then the rest by
    `COMPACT_WORDS`, then any state no word covers as `+key` / `!key` / `+key=<json>`."""
    words: list[str] = []
    defaults = COMPACT_DEFAULTS.get(category, {})
    for key, default in defaults.items():
        deviation = _COMPACT_DEVIATIONS.get(key)
        if key not in states:
            words.append(deviation[1] if deviation else "-" + _bare(key))
        elif states[key] is False and default is True and deviation:
            words.append(deviation[0])
        elif not (states[key] is default or (type(states[key]) is type(default) and states[key] == default)):
            words.append(_generic_state(key, states[key]))
    rest = {k: v for k, v in states.items() if k not in defaults}
    for word, combo in COMPACT_WORDS:
        if all(k in rest and type(rest[k]) is type(v) and rest[k] == v for k, v in combo):
            words.append(word)
            for k, _ in combo:
                del rest[k]
    words.extend(_generic_state(k, v) for k, v in rest.items())
    return words


def _compact_item(entity: Entity, category: str, depth: int, tag: str = "") -> str:
    default = _DEFAULT_CATEGORY[depth] if depth < len(_DEFAULT_CATEGORY) else "object"
    parts = [_bare(entity.name)]
    if tag:
        parts.append(tag)
    if category != default:
        parts.append("@" + category)
    if entity.type is not None and entity.type != _stem(entity.name):
        parts.append(":" + _bare(entity.type))
    parts.extend(_compact_states(entity.states, category))
    return " ".join(parts)


def _compact_actor(actor: Actor, category: str) -> str:
    parts = [_bare(actor.name)]
    if actor.name.startswith("person") != (category == "person"):
        parts.append("@" + category)
    parts += ["at", _bare(actor.location)]
    if actor.held:
        parts += ["holds", *(_bare(h) for h in actor.held)]
    return " ".join(parts)


def _serialize_compact(scene: SceneGraph) -> str:
    """The `compact` format (module docstring): one line per root, its subtree nested in brackets."""
    tree = _scene_tree(scene)
    lines: list[str] = []
    done: set[str] = set()

    def groups(name: str) -> list[tuple[str, list[tuple[Entity, str]]]]:
        by_kind: dict[str, list[tuple[Entity, str]]] = {}
        for child, category in tree.children.get(name, []):
            if child.name not in done:  # a cycle's node that starts its own line
                by_kind.setdefault(tree.parent_of[child.name][1], []).append((child, category))
        return list(by_kind.items())

    def bracketed(kind: str, kids: list[tuple[Entity, str]], depth: int) -> list[Any]:
        return [f" {_kind(kind)}[", *((c, cat, depth) for c, cat in kids), " ]"]

    def line(entity: Entity, category: str, tag: str) -> None:
        done.add(entity.name)
        # work items: text to write, or (entity, category, depth) to write with its subtree; iterative, so a
        # deep (or adversarial) tree cannot hit the recursion limit
        work: list[Any] = [_compact_item(entity, category, 0, tag)]
        bare: list[tuple[Entity, str]] = []
        for kind, kids in groups(entity.name):
            if kind == "in":
                bare = kids
            else:
                work += bracketed(kind, kids, 1)
        work += [":", *((c, cat, 1) for c, cat in bare)]
        out: list[str] = []
        stack = list(reversed(work))
        while stack:
            item = stack.pop()
            if isinstance(item, str):
                out.append(item)
                continue
            ent, cat, depth = item
            if ent.name in done:
                continue
            done.add(ent.name)
            out.append(" " + _compact_item(ent, cat, depth))
            for kind, kids in reversed(groups(ent.name)):
                stack.extend(reversed(bracketed(kind, kids, depth + 1)))
        lines.append("".join(out))

    for entity, category in tree.roots:
        parent = tree.parent_of.get(entity.name)
        line(entity, category, f"^{_kind(parent[1])}:{_bare(parent[0])}" if parent is not None else "")
    for entity, category in _unreached(tree, done):
        if entity.name not in done:
            parent = tree.parent_of[entity.name]
            line(entity, category, f"^{_kind(parent[1])}:{_bare(parent[0])}")
    lines.extend(_compact_actor(a, "agent") for a in scene.agents)
    lines.extend(_compact_actor(p, "person") for p in scene.persons)
    return "\n".join(lines)


def _head(body: str, sep: str) -> tuple[str, str]:
    """(the name or key at the start of `body`, quoted or not, and the rest from `sep` on): the part of a `^kind:parent`
    or `+key=value` token before its separator."""
    if body.startswith('"'):
        return _unquote(body)
    head, found, rest = body.partition(sep)
    return head, found + rest


def _unquote(text: str) -> tuple[str, str]:
    """(a leading JSON string decoded, or the whole text; what follows it)."""
    if text.startswith('"'):
        value, end = json.JSONDecoder().raw_decode(text)
        return str(value), text[end:]
    return text, ""


def _read_name(token: str) -> str:
    name, rest = _unquote(token)
    if rest:
        raise ValueError(f"compact scene: unexpected {rest!r} after {token[: len(token) - len(rest)]}")
    return name


def _apply_word(token: str, states: dict[str, Any], item: dict[str, Any]) -> bool:
    """Apply one attribute token to the node being read; False when the token is not an attribute (a name)."""
    if token in _WORD_STATES:
        states.update(_WORD_STATES[token])
    elif token in _DEVIATION_WORDS:
        key, absent = _DEVIATION_WORDS[token]
        item["unset" if absent else "false"].append(key)
    elif token[0] == "@":
        item["category"] = token[1:]
    elif token[0] == ":":
        item["type"] = _read_name(token[1:])
    elif token[0] == "^":
        kind, rest = _head(token[1:], ":")
        if not rest.startswith(":"):
            raise ValueError(f"compact scene: {token!r} is not ^<kind>:<parent>")
        item["orphan"] = (_read_name(rest[1:]), kind)
    elif token[0] in "+!-" and len(token) > 1:
        key, rest = _head(token[1:], "=")
        if token[0] == "-":
            item["unset"].append(key)
        elif rest.startswith("="):
            states[key] = json.loads(rest[1:])
        else:
            states[key] = token[0] == "+"
    else:
        return False
    return True


def parse_compact_scene(text: str) -> SceneGraph:
    """The scene graph a `compact` text stands for (the inverse of `serialize_scene(..., "compact")` for what the
    format keeps, module docstring): entities by category with their states and types (a type equal to the name's
    stem reads as None), the first link of every node, orphans' links, and the actors. ValueError on a text
    this format does not write."""
    graph = SceneGraph()
    sections = {"room": graph.rooms, "furniture": graph.furnitures, "object": graph.objects}
    for raw in text.splitlines():
        tokens = _TOKEN_RE.findall(raw)
        if not tokens:
            continue
        if len(tokens) >= 3 and (tokens[1] == "at" or (tokens[1][:1] == "@" and tokens[2] == "at")):
            name = _read_name(tokens[0])
            at = tokens.index("at", 1)
            category = tokens[1][1:] if at == 2 else ("person" if name.startswith("person") else "agent")
            held = tuple(_read_name(t) for t in tokens[at + 3:]) if tokens[at + 2: at + 3] == ["holds"] else ()
            actor = Actor(name=name, location=_read_name(tokens[at + 1]), held=held)
            (graph.persons if category == "person" else graph.agents).append(actor)
            continue
        stack: list[tuple[dict[str, Any], str]] = []     # open groups: (the node they belong to, link kind)
        after_colon = False
        current: dict[str, Any] | None = None
        nodes: list[dict[str, Any]] = []
        for token in tokens:
            ends_head = not after_colon and token.endswith(":")  # nothing else the format writes ends with ':'
            if ends_head:
                token = token[:-1]
            if token == "]":
                if not stack:
                    raise ValueError(f"compact scene: unbalanced ']' in {raw!r}")
                current = stack.pop()[0]
            elif token.endswith("["):
                if current is None:
                    raise ValueError(f"compact scene: a group before any node in {raw!r}")
                stack.append((current, _read_name(token[:-1])))
            elif current is not None and _apply_word(token, current["states"], current):
                pass
            elif token:
                depth = len(stack) + (1 if after_colon else 0)
                if depth == 0 and nodes:
                    raise ValueError(f"compact scene: a second root in {raw!r}")
                parent = ((stack[-1][0]["name"], stack[-1][1]) if stack
                          else (nodes[0]["name"], "in") if after_colon else None)
                current = {"name": _read_name(token), "depth": depth, "parent": parent, "states": {},
                           "unset": [], "false": [], "category": None, "type": None, "orphan": None}
                nodes.append(current)
            if ends_head:
                if stack:
                    raise ValueError(f"compact scene: ':' inside a group in {raw!r}")
                after_colon = True
        if stack or not after_colon:
            raise ValueError(f"compact scene: unterminated line {raw!r}")
        for node in nodes:
            depth = node["depth"]
            category = node["category"] or (_DEFAULT_CATEGORY[depth] if depth < len(_DEFAULT_CATEGORY) else "object")
            states = {**COMPACT_DEFAULTS.get(category, {}), **node["states"]}
            for key in node["false"]:
                states[key] = False
            for key in node["unset"]:
                states.pop(key, None)
            if category not in sections:
                raise ValueError(f"compact scene: {node['name']} has the category {category!r}")
            sections[category].append(Entity(name=node["name"], type=node["type"], states=states))
            link = node["parent"] or node["orphan"]
            if link is not None:
                graph.links.append(Link(parent=link[0], child=node["name"], kind=link[1]))
    return graph


SCENE_FORMATS = ("tree", "compact")


def serialize_scene(scene: SceneGraph, scene_format: str = "tree") -> str:
    """The scene graph as text in one of `SCENE_FORMATS` (module docstring): `tree` (the default, what the shipped
    checkpoint reads) or `compact` (under 40% of its tokens with SmolLM2's tokenizer). Deterministic."""
    if scene_format == "tree":
        return _serialize_tree(scene)
    if scene_format == "compact":
        return _serialize_compact(scene)
    raise ValueError(f"unknown scene format {scene_format!r}; known: {', '.join(SCENE_FORMATS)}")


def _mentions_text(instruction: str, scene: SceneGraph, mentions: bool) -> str:
    """With `mentions`, the line of scene nodes the instruction names and a line break; else nothing. It goes
    before the instruction, so that the instruction stays the last thing before the answer, where a model
    trained without the line learned to read it."""
    return mentions_line(instruction.strip(), scene) + "\n" if mentions else ""


def user_message(instruction: str, scene: SceneGraph, *, mentions: bool = False, scene_format: str = "tree") -> str:
    """The user turn: the scene (in `scene_format`), (with `mentions`, the nodes the instruction names,) then the
    instruction.

    The scene comes first so that every task in one house shares the same prompt prefix (up to and including
    the line break after the scene): SFT packs several tasks of a house behind one copy of it
    (`training.data`), and decoding could reuse its cache.
    """
    return (f"Scene:\n{serialize_scene(scene, scene_format)}\n{_mentions_text(instruction, scene, mentions)}"
            f"Instruction: {instruction.strip()}")


def build_messages(instruction: str, scene: SceneGraph, *, system: str = SYSTEM_PROMPT, mentions: bool = False,
                   scene_format: str = "tree") -> list[dict[str, str]]:
    """Chat messages (system + user) for models with a chat template."""
    return [{"role": "system", "content": system},
            {"role": "user", "content": user_message(instruction, scene, mentions=mentions, scene_format=scene_format)}]


def card_mentions(card: Mapping[str, Any]) -> bool:
    """Whether a checkpoint was trained with the mentions line, by its model card (`"prompt": {"mentions":
    true}`); checkpoints from before the line existed have no such key and were trained without it."""
    prompt = card.get("prompt")
    return bool(prompt.get("mentions", False)) if isinstance(prompt, Mapping) else False


def card_scene_format(card: Mapping[str, Any]) -> str:
    """The scene format a checkpoint was trained on, by its model card (`"prompt": {"scene_format": "compact"}`);
    a card without the key is from before the compact format and read `tree`. ValueError for a format this
    version does not know (a prompt the model never saw would be worse than failing)."""
    prompt = card.get("prompt")
    value = prompt.get("scene_format", "tree") if isinstance(prompt, Mapping) else "tree"
    if value not in SCENE_FORMATS:
        raise ValueError(f"the model card's prompt.scene_format is {value!r}; known: {', '.join(SCENE_FORMATS)}")
    return str(value)


def has_chat_template(tokenizer: Any) -> bool:
    return bool(getattr(tokenizer, "chat_template", None))


def plain_prompt(instruction: str, scene: SceneGraph, *, system: str = SYSTEM_PROMPT, mentions: bool = False,
                 scene_format: str = "tree") -> str:
    """The prompt for tokenizers without a chat template: clear section markers, answer last."""
    return (f"{system}\n\n{SCENE_MARKER}\n{serialize_scene(scene, scene_format)}\n"
            f"{_mentions_text(instruction, scene, mentions)}{INSTRUCTION_MARKER}\n{instruction.strip()}\n\n"
            f"{ANSWER_MARKER}\n")


def build_prompt(instruction: str, scene: SceneGraph, tokenizer: Any = None, *, system: str = SYSTEM_PROMPT,
                 mentions: bool = False, scene_format: str = "tree") -> str:
    """The text given to the model: the chat template with a generation prompt when the tokenizer has one,
    else the plain format. The model's completion follows this text directly. `mentions` adds the line of
    scene nodes the instruction names (`mentions.py`), for checkpoints trained with it (`card_mentions`);
    `scene_format` is the scene's format (`SCENE_FORMATS`), the one the checkpoint was trained on
    (`card_scene_format`)."""
    if tokenizer is not None and has_chat_template(tokenizer):
        messages = build_messages(instruction, scene, system=system, mentions=mentions, scene_format=scene_format)
        text = tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
        assert isinstance(text, str)
        return text
    return plain_prompt(instruction, scene, system=system, mentions=mentions, scene_format=scene_format)


def split_prompt(prompt: str) -> tuple[str, str]:
    """(shared prefix, task part) of a prompt built by `build_prompt`: the prefix is everything up to and
    including the line break that ends the scene, identical for every task in the same house; the task part
    (the mentions line if any, the instruction, end of the user turn, start of the answer) follows.
    `prefix + task == prompt`."""
    for marker in ("\n" + MENTIONS_PREFIX, "\nInstruction: ", "\n" + INSTRUCTION_MARKER + "\n"):
        cut = prompt.rfind(marker)
        if cut >= 0:
            return prompt[: cut + 1], prompt[cut + 1:]
    raise ValueError("not a policy prompt: no instruction after the scene")


def completion_text(output: PolicyOutput | str) -> str:
    """The training target: the canonical policy output text. A string is parsed and re-rendered canonically
    (so annotator formatting quirks do not reach the model); one that does not parse raises ValueError."""
    if isinstance(output, PolicyOutput):
        return output.to_text()
    parsed = parse_policy_output(output)
    if parsed.output is None:
        raise ValueError("reference output does not parse: " + "; ".join(e.message for e in parsed.errors[:3]))
    return parsed.output.to_text()


def end_of_completion(tokenizer: Any) -> str:
    """The text that ends a completion in training: `<|im_end|>` under a ChatML template, else the eos token."""
    if has_chat_template(tokenizer) and "<|im_end|>" in tokenizer.get_vocab():
        return "<|im_end|>"
    return tokenizer.eos_token or ""


def encode_prompt(tokenizer: Any, prompt: str) -> list[int]:
    """Token ids of a prompt: the shared prefix and the task part (`split_prompt`) tokenised separately and
    joined, so a task packed behind its house's prefix in SFT sees exactly the ids it sees at decoding time.
    A text that is not a policy prompt is tokenised whole."""
    try:
        parts = split_prompt(prompt)
    except ValueError:
        parts = (prompt,)
    return [i for part in parts for i in tokenizer(part, add_special_tokens=False)["input_ids"]]


def encode_completion(tokenizer: Any, completion: str) -> list[int]:
    """Token ids of a training target: the completion and its end token, tokenised on their own."""
    return list(tokenizer(completion + end_of_completion(tokenizer), add_special_tokens=False)["input_ids"])


def encode_example(tokenizer: Any, prompt: str, completion: str) -> tuple[list[int], list[int]]:
    """Token ids of (prompt, completion + end token), tokenised separately exactly as `generation` does at
    inference (the prompt by `encode_prompt`, then the completion's own tokens), so SFT and decoding see the
    same boundary."""
    return encode_prompt(tokenizer, prompt), encode_completion(tokenizer, completion)


def count_nodes(scene: SceneGraph) -> int:
    """Nodes of the graph: rooms, furniture, objects, agents and persons."""
    return len(scene.rooms) + len(scene.furnitures) + len(scene.objects) + len(scene.agents) + len(scene.persons)


def tokens_per_node(scene: SceneGraph, tokenizer: Any, scene_format: str = "tree") -> float:
    """Tokens of the serialised scene per node (the measure of compactness; `benchmarks/prompt_tokens.py`)."""
    n = len(tokenizer(serialize_scene(scene, scene_format), add_special_tokens=False)["input_ids"])
    return n / max(count_nodes(scene), 1)


def corpus_texts(items: Sequence[tuple[str, SceneGraph, str | None]], *, scene_format: str = "tree") -> list[str]:
    """Texts to train a tokenizer on: (instruction, scene, reference output or None) -> system + user turn and
    the canonical reference output (when it parses)."""
    texts = [SYSTEM_PROMPT]
    for instruction, scene, reference in items:
        texts.append(user_message(instruction, scene, scene_format=scene_format))
        if reference:
            try:
                texts.append(completion_text(reference))
            except ValueError:
                texts.append(reference)
    return texts


__all__ = ["ANSWER_MARKER", "COMPACT_DEFAULTS", "COMPACT_WORDS", "INSTRUCTION_MARKER", "SCENE_FORMATS", "SCENE_MARKER",
           "SYSTEM_PROMPT", "build_messages", "build_prompt", "card_mentions", "card_scene_format", "completion_text",
           "corpus_texts", "count_nodes", "encode_completion", "encode_example", "encode_prompt", "end_of_completion",
           "has_chat_template", "parse_compact_scene", "plain_prompt", "serialize_scene", "split_prompt",
           "tokens_per_node", "user_message"]
