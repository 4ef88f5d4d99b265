"""Scene-grounded names in decoding: object names in a policy output can only be names the scene has.

A policy output names objects as `<type>_<number>` (`bowl_66`). A small model writes the type it
read in the instruction far more reliably than the number, and a name the scene does not have is an
unknown object that the verifier rejects. This logits processor forbids, at each decoding step, the
tokens that would write such a name:

- in a goal atom's arguments (`['(holding agent_0 bowl_66)']`) and in the implicitly related
  objects (`['sink_6']`), where the format says a name stands, the argument being written must stay
  a prefix of a scene name, and may end (a space, `)` or `'`) only once it is one; a goal atom's argument
  must moreover have its parameter's PDDL type (`(holding agent_0 mug_12)`, never `(holding mug_12 ...)`),
  as the verifier requires, and outside a `(not ...)` a type some action can make the atom true for
  (`planner.domain.Domain.achievable`: `(holding agent_0 refrigerator_41)` is well typed, but only
  items are ever picked up, so no plan reaches it);
- elsewhere (trace steps glue names to free-form verbs: `Pick_up_bowl_66_from_kitchen_cabinet_29`),
  after a word run that is a type of the scene only tokens that lead to a scene name may follow
  (its number, or the rest of a longer name: `kitchen` -> `kitchen_cabinet_29`), and inside such a
  number a digit must continue it towards a scene name, and nothing else may follow until the name
  is complete. In the reference outputs a type in a step is always followed by its number (none of
  7,798 steps of 1,500 training tasks has one without).

The choice between objects (which bowl, a bowl or a mug) stays the model's; this only keeps it from
writing one that does not exist. Argument positions are recognised when the tokenizer gives the space
before an argument a token of its own (the tiny tier's does; with others the first token of an argument
is free and the rest is constrained). It is a decoding rule (forbidden tokens' scores become -inf), so
greedy and sampled decoding both obey it, reproducibly from the same model and scene.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from transformers import LogitsProcessor

from scenes.graph import SceneGraph

_NAME_RE = re.compile(r"^(.*?)(_[0-9]+)\Z")
_TAIL_LETTERS = re.compile(r"[A-Za-z]+(?:_[A-Za-z]+)*\Z")
_TAIL_NUMBER = re.compile(r"([A-Za-z]+(?:_[A-Za-z]+)*)(_[0-9]*)\Z")
_DIGIT_TOKEN = re.compile(r"^[0-9]")
_NAME_CHARS = re.compile(r"^[A-Za-z0-9_]+\Z")
#: An atom's argument being written: the last `(` opens `pred arg ... partial` (not the `(not ` wrapper).
_ATOM_ARGUMENT = re.compile(r"\(([a-z_]+) ((?:[A-Za-z0-9_]+ )*)([A-Za-z0-9_]*)\Z")
#: An implicitly related object being written.
_IMPLICIT_ENTRY = re.compile(r"Implicitly related object: \[(?:'[A-Za-z0-9_]*', )*'([A-Za-z0-9_]*)\Z")
#: How many trailing tokens are decoded to find the name being written (an atom with three arguments).
_TAIL_TOKENS = 48


@dataclass(frozen=True)
class SceneNames:
    """The names of one scene, indexed for the constraint: every name, and the prefixes of each name.

    With each name's PDDL type and the domain's predicate signatures (`of_scene`), an atom's argument must also
    be of its parameter's type (`for_parameter`): `(holding agent_0 mug_3)`, never `(holding mug_3 ...)`, which
    the verifier would reject as ill-typed."""

    names: frozenset[str]
    prefixes: frozenset[str]
    types: frozenset[str]
    name_types: Mapping[str, str] = field(default_factory=dict, compare=False, hash=False)
    signatures: Mapping[str, tuple[str, ...]] = field(default_factory=dict, compare=False, hash=False)
    is_subtype: Callable[[str, str], bool] | None = field(default=None, compare=False, hash=False)
    #: Per predicate, per argument, the types an action can make it true for (`achievable_argument_types`).
    achievable: Mapping[str, tuple[frozenset[str], ...]] = field(default_factory=dict, compare=False, hash=False)
    _by_type: dict[tuple[str, ...], SceneNames] = field(default_factory=dict, compare=False, hash=False,
                                                        repr=False)

    @classmethod
    def of(cls, names: Iterable[str], **typing: Any) -> SceneNames:
        """Index a list of names; a name without a `_<number>` suffix has no number to constrain. `typing`:
        `name_types`, `signatures`, `is_subtype` and `achievable` (see `of_scene`)."""
        full = frozenset(names)
        types = frozenset(m.group(1) for n in full if (m := _NAME_RE.match(n)) and m.group(1))
        prefixes = frozenset(n[:i] for n in full for i in range(1, len(n) + 1))
        return cls(full, prefixes, types, **typing)

    @classmethod
    def of_scene(cls, scene: SceneGraph) -> SceneNames:
        """Every node's name (rooms, furniture, objects, agents and persons), typed as the planner types them."""
        from planner.domain import load_domain
        from planner.state import object_types

        domain = load_domain()
        return cls.of(scene.names(), name_types=object_types(scene), signatures=domain.predicates,
                      is_subtype=domain.is_subtype, achievable=domain.achievable)

    def for_parameter(self, predicate: str | None, index: int, *, reachable: bool = False) -> SceneNames:
        """The names that can stand as argument `index` of `predicate`: those of its parameter's type (all
        names where the predicate, the position or the types are unknown); with `reachable`, only those of a
        type an action can make the atom true for (a goal atom outside `(not ...)`)."""
        params = self.signatures.get(predicate or "")
        if self.is_subtype is None or not params or not 0 <= index < len(params):
            return self
        wanted: tuple[str, ...] = (params[index],)
        slots = self.achievable.get(predicate or "") if reachable else None
        if slots is not None and index < len(slots):
            wanted = tuple(sorted(slots[index]))
        if wanted not in self._by_type:
            is_subtype = self.is_subtype
            self._by_type[wanted] = SceneNames.of(
                n for n in self.names
                if (t := self.name_types.get(n)) is None or any(is_subtype(t, w) for w in wanted))
        return self._by_type[wanted]


def _type_suffixes(word: str, types: frozenset[str]) -> list[str]:
    """The underscore-separated suffixes of `word` that are scene types (`Pick_up_bowl` -> [`bowl`])."""
    parts = word.split("_")
    return [s for i in range(len(parts)) if (s := "_".join(parts[i:])) in types]


class SceneNameConstraint(LogitsProcessor):
    """Masks tokens that would write a name the row's scene does not have (see the module docstring).

    `rows[i]` is the scene of batch row i (None: unconstrained). The tokenizer's token classes (numbers,
    digits, name characters, argument terminators) are found once per tokenizer, by their decoded text.
    """

    def __init__(self, tokenizer: Any, rows: Sequence[SceneNames | None]) -> None:
        self.tokenizer = tokenizer
        self.rows = list(rows)
        self._tables = token_tables(tokenizer)

    def allowed_next(self, tail: str, names: SceneNames) -> Decision | None:
        """What the next token may be after the text decoded so far, or None when nothing is constrained
        here. Pure in (tail, names): the unit of the processor, tested on its own."""
        line = tail.rsplit("\n", 1)[-1]
        atom = _ATOM_ARGUMENT.search(line)
        if atom is not None and atom.group(1) != "not":
            predicate, done = atom.group(1), len(atom.group(2).split())
            reachable = not line[:atom.start()].endswith("(not ")
            return self._argument(atom.group(3), names.for_parameter(predicate, done, reachable=reachable),
                                  (" ", ")"), allow_close=bool(done),
                                  following=names.for_parameter(predicate, done + 1, reachable=reachable))
        entry = _IMPLICIT_ENTRY.search(line)
        if entry is not None:
            return self._argument(entry.group(1), names, ("'",), allow_close=False, following=names)
        return self._in_step(tail, names)

    def _argument(self, partial: str, names: SceneNames, ends: tuple[str, ...], *, allow_close: bool,
                  following: SceneNames) -> Decision | None:
        """Where the format says a name stands: continue `partial` towards one of `names`, or end it when it is
        one (an empty argument after an earlier one may close the atom). An ender that runs on into the next
        argument must start one of `following`."""
        if partial and partial not in names.prefixes:
            return None  # already no scene name: the verifier will say so; nothing to steer
        keep = [i for i, t in self._tables.name_chars if partial + t in names.prefixes]
        if partial in names.names:
            keep += [i for i, t in self._tables.enders
                     if t[0] in ends and (t[0] != " " or len(t) == 1 or t[1:] in following.prefixes)]
        elif not partial and allow_close:
            keep += [i for i, t in self._tables.enders if t[0] == ")"]
        return Decision(only=keep) if keep else None

    def _in_step(self, tail: str, names: SceneNames) -> Decision | None:
        """Outside argument positions (names glued into trace steps): after a scene type, a name of the scene
        must follow through to its number."""
        number = _TAIL_NUMBER.search(tail)
        if number is not None:
            candidates = [s + number.group(2) for s in _type_suffixes(number.group(1), names.types)]
            candidates = [c for c in candidates if c in names.prefixes]
            if not candidates:
                return None  # not a scene name being written (or already a wrong one): not ours to judge
            keep = [i for i, t in self._tables.digits if any(c + t in names.prefixes for c in candidates)]
            if any(c in names.names for c in candidates):  # complete: digits only towards a longer name
                keep_set = set(keep)
                return Decision(forbid=[i for i, _ in self._tables.digits if i not in keep_set])
            return Decision(only=keep) if keep else None  # unfinished: only digits that lead to a name
        letters = _TAIL_LETTERS.search(tail)
        if letters is None:
            return None
        types = _type_suffixes(letters.group(0), names.types)
        if not types:
            return None
        # A scene type in a step is always followed by its number (or continues to a longer name:
        # `kitchen` -> `kitchen_cabinet_29`): only tokens that lead to a scene name may follow.
        keep = [i for i, t in self._tables.name_chars if any(s + t in names.prefixes for s in types)]
        return Decision(only=keep) if keep else None

    def decide(self, ids: torch.LongTensor, names: SceneNames) -> Decision | None:
        """`allowed_next` after the ids decoded so far (one row)."""
        tail = self.tokenizer.decode(ids[-_TAIL_TOKENS:].tolist(), skip_special_tokens=True)
        return self.allowed_next(tail, names)

    def __call__(self, input_ids: torch.LongTensor, scores: torch.FloatTensor) -> torch.FloatTensor:
        for row, names in enumerate(self.rows):
            if names is None:
                continue
            decision = self.decide(input_ids[row], names)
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


@dataclass(frozen=True)
class TokenTables:
    """(id, text) of a tokenizer's tokens by what they can write: a start with a digit, only name characters
    (`kitchen_cabinet`, `_4`), or a start with a space, `)` or `'` (what ends an argument)."""

    digits: list[tuple[int, str]]
    name_chars: list[tuple[int, str]]
    enders: list[tuple[int, str]]


@functools.lru_cache(maxsize=8)
def token_tables(tokenizer: Any) -> TokenTables:
    """The tables of `tokenizer`, found once by decoding the whole vocabulary (49k tokens: about a second)."""
    texts = [tokenizer.decode([i]) for i in range(len(tokenizer))]
    pick = lambda test: [(i, t) for i, t in enumerate(texts) if t and test(t)]  # noqa: E731
    return TokenTables(digits=pick(_DIGIT_TOKEN.match),
                       name_chars=pick(_NAME_CHARS.match), enders=pick(lambda t: t[0] in " )'"))


__all__ = ["Decision", "SceneNameConstraint", "SceneNames", "TokenTables", "token_tables"]
