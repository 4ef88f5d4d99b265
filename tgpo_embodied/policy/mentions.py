"""The scene nodes an instruction names by their type's words: a line of candidates for the prompt.

Why: the tiny model's commonest Easy failure after the wording is the first mention of an object, where the
instruction is grounded in the scene (README, "The learned policy"). In the tiny tokenizer a scene name is one
token for its type (`desk_lamp`) and one for its number (`_159`), while the instruction writes the type as
words ("get the desk lamp lit"); the model has to learn that mapping for every type, and for rare types it
has not (it answers "desk lamp" with `ceiling_lamp_68`). Listing the nodes whose type the instruction spells
out, in the scene's own tokens, turns that step into a copy from a short line. It is string matching, not a
decision: every node of the type is listed ("the wall lamp in the bathroom" lists all three wall lamps), a
word that happens to be a type is listed too ("watch a movie" lists the watches), and which node the task
means, or whether it means any, is still the model's choice. The whole scene stays in the prompt.

Matching: words are lowercase letter runs with apostrophes removed, and a word of four or more letters ending
in a single `s` loses it, on both sides ("slippers" → slipper, "child's" → child; "glass" stays). A node
matches where the words of its name without the number (`desk_lamp_159` → desk, lamp) occur consecutively in
the instruction. Where a longer match covers a shorter one ("desk lamp" covers "lamp" and "desk"), only the
longer counts, so "the desk lamp" does not also list every desk and lamp.
"""

from __future__ import annotations

import re

from scenes.graph import SceneGraph

#: How the line starts (never a scene line: those start with a name, `in` or `on`).
MENTIONS_PREFIX = "Mentioned: "
_NUMBER = re.compile(r"_[0-9]+$")
_WORD = re.compile(r"[a-z]+")


def _singular(word: str) -> str:
    return word[:-1] if len(word) >= 4 and word.endswith("s") and not word.endswith("ss") else word


def instruction_words(text: str) -> list[str]:
    """The instruction as matching words (lowercase, apostrophes removed, plurals singular)."""
    return [_singular(w) for w in _WORD.findall(text.lower().replace("'", "").replace("\u2019", ""))]


def type_words(name: str) -> list[str]:
    """A node name's type as matching words: `desk_lamp_159` → [desk, lamp]."""
    return [_singular(w) for w in _NUMBER.sub("", name.lower()).split("_") if w]


def mentioned_names(instruction: str, scene: SceneGraph) -> list[str]:
    """Names of the rooms, furniture and objects whose type words occur in the instruction (rooms first, then
    furniture, then objects, each in the graph's order), each once; a match inside a longer match is not
    counted (module docstring)."""
    words = instruction_words(instruction)
    spans: dict[str, list[tuple[int, int]]] = {}
    order: list[str] = []
    for entity in (*scene.rooms, *scene.furnitures, *scene.objects):
        target = type_words(entity.name)
        size = len(target)
        if not size:
            continue
        found = [(i, i + size) for i in range(len(words) - size + 1) if words[i:i + size] == target]
        if found and entity.name not in spans:
            spans[entity.name] = found
            order.append(entity.name)
    matched = {span for found in spans.values() for span in found}

    def covered(span: tuple[int, int]) -> bool:
        return any(a <= span[0] and span[1] <= b and b - a > span[1] - span[0] for a, b in matched)

    return [name for name in order if not all(covered(span) for span in spans[name])]


def mentions_line(instruction: str, scene: SceneGraph) -> str:
    """The prompt line: `Mentioned: desk_lamp_159, lamp_333`, or `Mentioned: none`."""
    names = mentioned_names(instruction, scene)
    return MENTIONS_PREFIX + (", ".join(names) if names else "none")


__all__ = ["MENTIONS_PREFIX", "instruction_words", "mentioned_names", "mentions_line", "type_words"]
