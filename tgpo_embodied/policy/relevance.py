"""Which scene objects an instruction is about, by a pretrained encoder, as a second opinion on each name chosen.

Why: the tiny decoder reads a real house of 200 nodes and an instruction in words it half knows, and it often
writes the wrong type ("Turn on the TV." -> `table_lamp_87`, "Light the fireplace." -> `wall_lamp_37`), while the
frozen all-MiniLM-L6-v2 encoder, asked only which of the house's types is closest to the instruction's words,
ranks a goal object's type first on most hand-written real tasks ("A second opinion on names" in
`docs/learned-policy.md`). Each scene type gets a *relevance*: the highest cosine similarity between its words
(`desk_lamp` -> "desk lamp") and the instruction's content words, word pairs and the whole sentence
(`type_relevance`).

While decoding, wherever the model is about to write a scene type (the tokens that spell a type from here: after
`Turn_on_`, after an atom's `(holding agent_0 `, in the middle of `kitchen_` ...), the model's probabilities over
those tokens are multiplied by exp(weight x relevance) and renormalised *within them*, so the total probability the
model gives to writing a name here is unchanged (`fuse_relevance`): the rule can change which type the model
writes, never whether it writes one, and with a bounded weight it overrides only an uncertain choice (weight 3 moves
at most 3 nats between two types). It is a product of two experts over the name slot, the model's and the
encoder's; instance numbers, predicates and the steps stay the model's alone. Masks (layout, scene names) are
applied first.
"""

from __future__ import annotations

import functools
import itertools
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch

#: Words that say nothing about which object is meant (articles, pronouns, politeness, glue).
_STOP_TEXT = ("a an the me my our your some any of to in on at up down out off it its is are be i i'm im i'd id i've "
              "you can could would will please and then for this that these those here there with from just so "
              "very let's lets us we")
STOP_WORDS = frozenset(_STOP_TEXT.split())
_WORD = re.compile(r"[A-Za-z]+(?:'[A-Za-z]+)?")
#: A scene name's type (`desk_lamp` of `desk_lamp_159`).
_TYPE_OF = re.compile(r"^(.*?)_[0-9]+\Z")
#: The name characters at the end of the text decoded so far (the word being written).
_TRAILING_WORD = re.compile(r"[A-Za-z0-9_]*\Z")
#: A token that ends a word and starts its number (`mug_1`).
_NUMBERED = re.compile(r"([A-Za-z]+(?:_[A-Za-z]+)*)_[0-9]")
_NAME_CHARS = re.compile(r"[A-Za-z0-9_]+")


def instruction_phrases(instruction: str) -> list[str]:
    """The texts an object type is compared with: the instruction's content words, consecutive pairs of them and
    the whole instruction."""
    words = [w.lower() for w in _WORD.findall(instruction)]
    content = [w for w in words if w not in STOP_WORDS]
    phrases = list(dict.fromkeys(content + [f"{a} {b}" for a, b in itertools.pairwise(content)]))
    sentence = instruction.strip()
    return [*phrases, sentence] if sentence else phrases


def scene_types(names: Sequence[str]) -> list[str]:
    """The distinct types of a scene's names (`mug_12` -> `mug`), in first-seen order; names without a number
    have no type here."""
    return list(dict.fromkeys(m.group(1) for n in names if (m := _TYPE_OF.match(n)) and m.group(1)))


def type_relevance(instruction: str, types: Sequence[str], encode: Any) -> dict[str, float]:
    """Per type, the highest cosine similarity between its words and `instruction_phrases` (`encode`: texts ->
    L2-normalised vectors, e.g. `language_prior.shared_encoder().encode`)."""
    phrases = instruction_phrases(instruction)
    if not types or not phrases:
        return {t: 0.0 for t in types}
    type_vectors = encode([t.replace("_", " ").lower() for t in types])
    phrase_vectors = encode(phrases)
    best = (type_vectors @ phrase_vectors.T).max(dim=1).values
    return {t: float(v) for t, v in zip(types, best.tolist(), strict=True)}


@dataclass
class RelevanceTable:
    """One request's relevance, indexed for decoding: every prefix of a type (`prefixes`), and the tokenizer's
    name-character tokens by text (`token_ids`)."""

    relevance: Mapping[str, float]
    weight: float
    token_ids: Mapping[str, int]
    #: Tokens that write a whole word and go on into a number (`mug_1`), by that word: a type written that way
    #: is a choice of that type too.
    numbered: Mapping[str, Sequence[int]] = field(default_factory=dict)
    #: Tokens of a space and name characters (` table`), by the text after the space: a tokenizer that merges
    #: the space before an atom's next argument into it (SmolLM2's) chooses the type there.
    spaced: Mapping[str, int] = field(default_factory=dict)
    prefixes: set[str] = field(default_factory=set)
    _cache: dict[str, tuple[list[int], list[float]]] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.prefixes = {t[:i] for t in self.relevance for i in range(len(t) + 1)}

    def candidates(self, tail: str) -> tuple[list[int], list[float]]:
        """The tokens that write (more of) a scene type after `tail`, and each one's relevance: the best of the
        types it leads to. The word being written may glue a verb to a name (`Turn_on_` + `tv`), so every
        underscore-separated ending of it that begins a type is a place a type may continue from (the empty
        one only at a word start or after `_`). Inside a goal atom, a token that starts with a space may start the
        next argument."""
        word = _TRAILING_WORD.search(tail).group(0)
        starts = [word[i + 1:] for i, ch in enumerate(word) if ch == "_"]
        if not word:
            starts.append("")
        starts.append(word)
        next_argument = bool(word) and bool(self.spaced) and "(" in tail.rsplit("\n", 1)[-1]
        key = "\x00".join(starts) + ("\x01" if next_argument else "")
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        best: dict[int, float] = {}
        for start in dict.fromkeys(starts):
            if start not in self.prefixes:
                continue
            for t, r in self.relevance.items():
                if not t.startswith(start) or len(t) == len(start):
                    continue
                rest = t[len(start):]
                tokens = [self.token_ids.get(rest[:j]) for j in range(1, len(rest) + 1)]
                for token in [*tokens, *self.numbered.get(rest, ())]:
                    if token is not None and r > best.get(token, float("-inf")):
                        best[token] = r
        if next_argument:
            for t, r in self.relevance.items():
                for j in range(1, len(t) + 1):
                    token = self.spaced.get(t[:j])
                    if token is not None and r > best.get(token, float("-inf")):
                        best[token] = r
        result = (list(best), list(best.values()))
        if len(self._cache) < 4096:
            self._cache[key] = result
        return result


def fuse_relevance(scores: torch.Tensor, tail: str, table: RelevanceTable) -> torch.Tensor:
    """`scores` (one row's logits over the vocabulary, masked tokens at -inf) with the encoder's opinion fused in
    over the tokens that write a scene type here (see the module docstring): the log-probabilities of those
    tokens get weight x relevance added and are renormalised to the mass the model gave them together; every
    other token keeps its log-probability. Returns log-probabilities (same argmax rules as logits)."""
    if table.weight == 0.0:
        return scores
    ids, values = table.candidates(tail)
    if not ids:
        return scores
    logp = torch.log_softmax(scores.float(), dim=-1)
    index = torch.tensor(ids, dtype=torch.long, device=logp.device)
    chosen = logp[index]
    live = torch.isfinite(chosen)
    if int(live.sum()) < 2:
        return scores
    index, chosen = index[live], chosen[live]
    bias = table.weight * torch.tensor(values, dtype=logp.dtype, device=logp.device)[live]
    mass = torch.logsumexp(chosen, dim=0)
    fused = chosen + bias
    fused = fused - torch.logsumexp(fused, dim=0) + mass
    out = logp.clone()
    out[index] = fused
    return out


@dataclass(frozen=True)
class NameTokens:
    """The tokens the fusion can weigh, by text, from the name constraint's tables of the tokenizer
    (`name_constraint.token_tables`: the vocabulary is decoded once for both)."""

    #: Tokens of name characters only, by decoded text (one id per text, the lowest).
    names: dict[str, int]
    #: Tokens that write a word and then the start of a number (`mug_1`, `lamp_9`), by the word.
    numbered: dict[str, list[int]]
    #: Tokens of one space and name characters (` table`), by the text after the space.
    spaced: dict[str, int]


@functools.lru_cache(maxsize=8)
def name_tokens(tokenizer: Any) -> NameTokens:
    """The `NameTokens` of `tokenizer` (cached)."""
    from tgpo_embodied.policy.name_constraint import token_tables

    tables = token_tables(tokenizer)
    names: dict[str, int] = {}
    for i, text in tables.name_chars:
        names.setdefault(text, i)
    spaced: dict[str, int] = {}
    for i, text in tables.enders:
        if len(text) > 1 and text[0] == " " and _NAME_CHARS.fullmatch(text[1:]):
            spaced.setdefault(text[1:], i)
    numbered: dict[str, list[int]] = {}
    for text, i in names.items():
        if m := _NUMBERED.match(text):
            numbered.setdefault(m.group(1), []).append(i)
    return NameTokens(names, numbered, spaced)


def relevance_table(instruction: str, names: Sequence[str], tokenizer: Any, weight: float,
                    encode: Any = None) -> RelevanceTable:
    """The table of one request (its instruction over its scene's names), with the shared MiniLM encoder unless
    `encode` is given."""
    if encode is None:
        from tgpo_embodied.policy.language_prior import shared_encoder

        encode = shared_encoder().encode
    relevance = type_relevance(instruction, scene_types(names), encode)
    tokens = name_tokens(tokenizer)
    return RelevanceTable(relevance, weight, tokens.names, numbered=tokens.numbered, spaced=tokens.spaced)


__all__ = ["STOP_WORDS", "NameTokens", "RelevanceTable", "fuse_relevance", "instruction_phrases", "name_tokens",
           "relevance_table", "scene_types", "type_relevance"]
