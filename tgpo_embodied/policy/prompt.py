"""The policy prompt: instruction + scene graph as text, the same for every tokenizer and model tier.

The scene is written as a tree in depth-first order, one line per node, each line naming
the node's parent, so that a 150-node house fits a small context (about 8 tokens per node
with the tiny tokenizer, 7.8 measured on test houses):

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

A checkpoint may also be trained with a line between the scene and the instruction that lists the scene nodes the
instruction names by their type's words (`Mentioned: desk_lamp_159, lamp_333`; `mentions.py` says why and
how); its model card says so (`card_mentions`) and the learned policy builds its prompts the same way.

The completion (training target) is exactly the canonical policy output text
(`PolicyOutput.to_text()`); the goal specification is never part of the prompt.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from planner.policy_output import PolicyOutput, parse_policy_output
from scenes.graph import Actor, Entity, SceneGraph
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


def serialize_scene(scene: SceneGraph) -> str:
    """The scene graph as the compact parent-naming tree described in the module docstring (deterministic, lossless for
    names, categories, types, states, in/on links and actors)."""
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
            kids = children.get(ent.name, [])
            stack.extend((c, ccat, d + 1, parent_of[c.name], "") for c, ccat in reversed(kids))

    for entity, category in roots:
        parent = parent_of.get(entity.name)
        tag = f"^{parent[1]}:{parent[0]}" if parent is not None else ""
        walk(entity, category, 0, tag)
    for entity, category in entities:  # cycles: nodes never reached from a root
        if entity.name not in done:
            parent = parent_of[entity.name]
            walk(entity, category, 0, f"^{parent[1]}:{parent[0]}")
    lines.extend(_actor_line(a) for a in (*scene.agents, *scene.persons))
    return "\n".join(lines)


def _mentions_text(instruction: str, scene: SceneGraph, mentions: bool) -> str:
    """With `mentions`, the line of scene nodes the instruction names and a line break; else nothing. It goes
    before the instruction, so that the instruction stays the last thing before the answer, where a model
    trained without the line learned to read it."""
    return mentions_line(instruction.strip(), scene) + "\n" if mentions else ""


def user_message(instruction: str, scene: SceneGraph, *, mentions: bool = False) -> str:
    """The user turn: the scene, (with `mentions`, the nodes the instruction names,) then the instruction.

    The scene comes first so that every task in one house shares the same prompt prefix (up to and including
    the line break after the scene): SFT packs several tasks of a house behind one copy of it
    (`training.data`), and decoding could reuse its cache.
    """
    return (f"Scene:\n{serialize_scene(scene)}\n{_mentions_text(instruction, scene, mentions)}"
            f"Instruction: {instruction.strip()}")


def build_messages(instruction: str, scene: SceneGraph, *, system: str = SYSTEM_PROMPT,
                   mentions: bool = False) -> list[dict[str, str]]:
    """Chat messages (system + user) for models with a chat template."""
    return [{"role": "system", "content": system},
            {"role": "user", "content": user_message(instruction, scene, mentions=mentions)}]


def card_mentions(card: Mapping[str, Any]) -> bool:
    """Whether a checkpoint was trained with the mentions line, by its model card (`"prompt": {"mentions":
    true}`); checkpoints from before the line existed have no such key and were trained without it."""
    prompt = card.get("prompt")
    return bool(prompt.get("mentions", False)) if isinstance(prompt, Mapping) else False


def has_chat_template(tokenizer: Any) -> bool:
    return bool(getattr(tokenizer, "chat_template", None))


def plain_prompt(instruction: str, scene: SceneGraph, *, system: str = SYSTEM_PROMPT, mentions: bool = False) -> str:
    """The prompt for tokenizers without a chat template: clear section markers, answer last."""
    return (f"{system}\n\n{SCENE_MARKER}\n{serialize_scene(scene)}\n{_mentions_text(instruction, scene, mentions)}"
            f"{INSTRUCTION_MARKER}\n{instruction.strip()}\n\n{ANSWER_MARKER}\n")


def build_prompt(instruction: str, scene: SceneGraph, tokenizer: Any = None, *, system: str = SYSTEM_PROMPT,
                 mentions: bool = False) -> str:
    """The text given to the model: the chat template with a generation prompt when the tokenizer has one,
    else the plain format. The model's completion follows this text directly. `mentions` adds the line of
    scene nodes the instruction names (`mentions.py`), for checkpoints trained with it (`card_mentions`)."""
    if tokenizer is not None and has_chat_template(tokenizer):
        messages = build_messages(instruction, scene, system=system, mentions=mentions)
        text = tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
        assert isinstance(text, str)
        return text
    return plain_prompt(instruction, scene, system=system, mentions=mentions)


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


def tokens_per_node(scene: SceneGraph, tokenizer: Any) -> float:
    """Tokens of the serialised scene per node (the measure of compactness)."""
    n = len(tokenizer(serialize_scene(scene), add_special_tokens=False)["input_ids"])
    return n / max(count_nodes(scene), 1)


def corpus_texts(items: Sequence[tuple[str, SceneGraph, str | None]]) -> list[str]:
    """Texts to train a tokenizer on: (instruction, scene, reference output or None) -> system + user turn and
    the canonical reference output (when it parses)."""
    texts = [SYSTEM_PROMPT]
    for instruction, scene, reference in items:
        texts.append(user_message(instruction, scene))
        if reference:
            try:
                texts.append(completion_text(reference))
            except ValueError:
                texts.append(reference)
    return texts


__all__ = ["ANSWER_MARKER", "INSTRUCTION_MARKER", "SCENE_MARKER", "SYSTEM_PROMPT", "build_messages", "build_prompt",
           "completion_text", "corpus_texts", "count_nodes", "encode_completion", "encode_example", "encode_prompt",
           "end_of_completion", "has_chat_template", "plain_prompt", "serialize_scene", "split_prompt",
           "tokens_per_node", "user_message"]
