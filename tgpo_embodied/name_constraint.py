"""Scene-grounded instance numbers in decoding: after an object's type, only numbers the scene has.

A policy output names objects as `<type>_<number>` (`bowl_66`). A small model writes the
type it read in the instruction far more reliably than the number, and a wrong number is an
unknown object that the verifier rejects. This logits processor forbids, at each decoding
step, the tokens that would turn the trailing name into one that is in no name of the scene:

- after a word run that is a type of the scene (`bowl`, or `kitchen_cabinet` at the end of
  `Pick_up_bowl_66_from_kitchen_cabinet`), a number token (`_66`, `_6`) must begin the number
  of a scene object of that type;
- inside such a number (`bowl_6`), a digit token must continue it towards a scene name, and
  any other token is allowed only once the name is complete (`bowl_66`).

It never touches other positions: the type itself, verbs, predicates, formatting and the
choice between two objects of the same type stay the model's. Which object is meant is the
policy's decision; this only keeps it from writing one that does not exist. It is a decoding
rule (the scores of forbidden tokens become -inf), so greedy and sampled decoding both obey it,
and a completion decoded under it is always reproducible from the same model and scene.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from transformers import LogitsProcessor

from scenes.graph import SceneGraph

_NAME_RE = re.compile(r"^(.*?)(_[0-9]+)$")
_TAIL_LETTERS = re.compile(r"[A-Za-z]+(?:_[A-Za-z]+)*$")
_TAIL_NUMBER = re.compile(r"([A-Za-z]+(?:_[A-Za-z]+)*)(_[0-9]*)$")
_NUMBER_TOKEN = re.compile(r"^_[0-9]+$")
_DIGIT_TOKEN = re.compile(r"^[0-9]")
#: How many trailing tokens are decoded to find the name being written (a name is a few tokens).
_TAIL_TOKENS = 12


@dataclass(frozen=True)
class SceneNames:
    """The names of one scene, indexed for the constraint: every name, and the prefixes of each name."""

    names: frozenset[str]
    prefixes: frozenset[str]
    types: frozenset[str]

    @classmethod
    def of(cls, names: Iterable[str]) -> SceneNames:
        """Index a list of names; a name without a `_<number>` suffix has no number to constrain."""
        full = frozenset(names)
        types = frozenset(m.group(1) for n in full if (m := _NAME_RE.match(n)) and m.group(1))
        prefixes = frozenset(n[:i] for n in full for i in range(1, len(n) + 1))
        return cls(full, prefixes, types)

    @classmethod
    def of_scene(cls, scene: SceneGraph) -> SceneNames:
        """Every node's name: rooms, furniture, objects, agents and persons."""
        return cls.of(e.name for e in (*scene.rooms, *scene.furnitures, *scene.objects, *scene.agents,
                                        *scene.persons))


def _type_suffixes(word: str, types: frozenset[str]) -> list[str]:
    """The underscore-separated suffixes of `word` that are scene types (`Pick_up_bowl` -> [`bowl`])."""
    parts = word.split("_")
    return [s for i in range(len(parts)) if (s := "_".join(parts[i:])) in types]


class InstanceNumberConstraint(LogitsProcessor):
    """Masks number tokens that would name no object of the row's scene (see the module docstring).

    `rows[i]` is the scene of batch row i (None: unconstrained). The tokenizer's number and digit
    tokens are found once per tokenizer, by their decoded text.
    """

    def __init__(self, tokenizer: Any, rows: Sequence[SceneNames | None]) -> None:
        self.tokenizer = tokenizer
        self.rows = list(rows)
        self._number_tokens, self._digit_tokens = _number_and_digit_tokens(tokenizer)

    def allowed_next(self, tail: str, names: SceneNames) -> Decision | None:
        """What the next token may be after the text decoded so far, or None when nothing is constrained
        here. Pure in (tail, names): the unit of the processor, tested on its own."""
        number = _TAIL_NUMBER.search(tail)
        if number is not None:
            candidates = [s + number.group(2) for s in _type_suffixes(number.group(1), names.types)]
            candidates = [c for c in candidates if c in names.prefixes]
            if not candidates:
                return None  # not a scene name being written (or already a wrong one): not ours to judge
            keep = [i for i, t in self._digit_tokens if any(c + t in names.prefixes for c in candidates)]
            if any(c in names.names for c in candidates):  # complete: digits only towards a longer name
                keep_set = set(keep)
                return Decision(forbid=[i for i, _ in self._digit_tokens if i not in keep_set])
            return Decision(only=keep) if keep else None  # unfinished: only digits that lead to a name
        letters = _TAIL_LETTERS.search(tail)
        if letters is None:
            return None
        types = _type_suffixes(letters.group(0), names.types)
        if not types:
            return None
        keep = [i for i, t in self._number_tokens if any(s + t in names.prefixes for s in types)]
        if not keep:
            return None  # no token spells a valid number here; leave the model its own choice
        keep_set = set(keep)
        return Decision(forbid=[i for i, _ in self._number_tokens if i not in keep_set])

    def __call__(self, input_ids: torch.LongTensor, scores: torch.FloatTensor) -> torch.FloatTensor:
        for row, names in enumerate(self.rows):
            if names is None:
                continue
            tail = self.tokenizer.decode(input_ids[row, -_TAIL_TOKENS:].tolist(), skip_special_tokens=True)
            decision = self.allowed_next(tail, names)
            if decision is None:
                continue
            if decision.only is not None:
                kept = scores[row, decision.only].clone()
                scores[row, :] = float("-inf")
                scores[row, decision.only] = kept
            elif decision.forbid:
                scores[row, decision.forbid] = float("-inf")
        return scores


@dataclass(frozen=True)
class Decision:
    """The constraint at one step: either `only` these ids, or everything but `forbid`."""

    only: list[int] | None = None
    forbid: list[int] = field(default_factory=list)


@functools.lru_cache(maxsize=8)
def _number_and_digit_tokens(tokenizer: Any) -> tuple[list[tuple[int, str]], list[tuple[int, str]]]:
    """(id, text) of the tokens that are an instance number (`_66`) and of those that start with a digit,
    found once per tokenizer by decoding the whole vocabulary (a 49k vocabulary takes about a second)."""
    texts = [tokenizer.decode([i]) for i in range(len(tokenizer))]
    return ([(i, t) for i, t in enumerate(texts) if _NUMBER_TOKEN.match(t)],
            [(i, t) for i, t in enumerate(texts) if _DIGIT_TOKEN.match(t)])


__all__ = ["Decision", "InstanceNumberConstraint", "SceneNames"]
