"""Paraphrased instructions for SFT: WordNet synonym replacement in the wording around the object mentions.

Why: the test split is worded with templates that training never uses, and a model trained from scratch
cannot know words it never saw (README, "wording"). Replacing a share of the training instructions' frame
words by WordNet synonyms (EDA's synonym replacement, Wei and Zou 2019, with its published setting: every
sense, a share `rate` of the words) teaches two things: other words for the same request, and not to
trust one verb alone. The table (`data.lexicon`) holds only phrases of the training templates' fixed text,
and words that name something in the task's scene are never replaced, so object mentions stay as they
are and the reference output is still the right answer. Only the instruction changes.

The choice is made per task from a seeded RNG (`SFTRunConfig.paraphrase_share`, `paraphrase_rate`);
evaluation instructions are never paraphrased.
"""

from __future__ import annotations

import dataclasses
import random
import re
from collections.abc import Sequence

from tgpo_embodied.data.lexicon import SynonymTable
from tgpo_embodied.task import Task

_TOKEN = re.compile(r"[A-Za-z]+(?:'[A-Za-z]+)?")


def scene_words(task: Task) -> set[str]:
    """Lowercase words of the scene's node names (`coffee_table_3` → coffee, table): never replaced, so a
    mention such as "the light" or "the desk lamp" survives."""
    names = [e.name for e in (*task.scene.rooms, *task.scene.furnitures, *task.scene.objects)]
    return {w for name in names for w in re.findall(r"[a-z]+", name.lower())}


def _spans(text: str, table: SynonymTable, protected: set[str]) -> list[tuple[int, int, str]]:
    """Non-overlapping (start, end, phrase) of table phrases in `text`, longest first, left to right; a span
    is skipped when any of its words is protected."""
    tokens = [(m.start(), m.end(), m.group(0).lower()) for m in _TOKEN.finditer(text)]
    spans, i = [], 0
    while i < len(tokens):
        for n in range(min(table.longest, len(tokens) - i), 0, -1):
            words = [t[2] for t in tokens[i:i + n]]
            # the words of a phrase must be adjacent, separated by single spaces
            gapless = all(text[tokens[i + k][1]:tokens[i + k + 1][0]] == " " for k in range(n - 1))
            phrase = " ".join(words)
            if gapless and phrase in table.synonyms and not protected.intersection(words):
                spans.append((tokens[i][0], tokens[i + n - 1][1], phrase))
                i += n
                break
        else:
            i += 1
    return spans


def paraphrase(text: str, table: SynonymTable, rate: float, rng: random.Random,
               protected: set[str] | frozenset[str] = frozenset()) -> str:
    """`text` with max(1, round(rate * words)) of its table phrases (chosen at random) each replaced by a random
    synonym; the first letter keeps its case. Unchanged when no phrase is replaceable."""
    spans = _spans(text, table, set(protected))
    if not spans:
        return text
    words = len(_TOKEN.findall(text))
    chosen = sorted(rng.sample(spans, min(len(spans), max(1, round(rate * words)))))
    out, last = [], 0
    for start, end, phrase in chosen:
        new = rng.choice(table.synonyms[phrase])
        if text[start].isupper():
            new = new[:1].upper() + new[1:]
        out.append(text[last:start])
        out.append(new)
        last = end
    out.append(text[last:])
    return "".join(out)


def paraphrase_tasks(tasks: Sequence[Task], share: float, rate: float, seed: int,
                     table: SynonymTable | None = None) -> list[Task]:
    """Each task, with probability `share`, with its instruction paraphrased (`paraphrase`); the rest
    unchanged. Deterministic in `seed`; the scene, goal and reference output are never touched."""
    if share <= 0:
        return list(tasks)
    if table is None:
        from tgpo_embodied.data.lexicon import load_table

        table = load_table()
    rng = random.Random(f"paraphrase:{seed}")   # a stream of its own: the scene cuts stay as without it
    out = []
    for task in tasks:
        if rng.random() < share:
            text = paraphrase(task.instruction, table, rate, rng, scene_words(task))
            out.append(dataclasses.replace(task, instruction=text))
        else:
            out.append(task)
    return out


__all__ = ["paraphrase", "paraphrase_tasks", "scene_words"]
