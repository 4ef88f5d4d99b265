"""Where a policy's next-token predictions fail, measured with teacher forcing on reference outputs.

SR says whether a whole output was right; while it is 0 it cannot tell a run that has learned
nothing from one that writes the format perfectly and grounds half of its objects. This splits the
completion's tokens into classes by what they write:

- `format`: everything that is not an object name (markers, step verbs, predicates, brackets);
- `first type` / `first number`: the type part (`bowl`) and the instance number (`_66`) of an
  object's first mention in the completion, the decisions that ground the instruction in the scene;
- `repeat type` / `repeat number`: later mentions, copies of what the completion already wrote;

and reports, per class, how often the model's most likely next token is the reference token and its
mean negative log-likelihood, plus how many first mentions are right in every token. One forward pass
per task, so it is cheap enough to track a training run.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from tgpo_embodied.policy.prompt import build_prompt, completion_text, encode_prompt, end_of_completion
from tgpo_embodied.task import Task

TOKEN_CLASSES = ("format", "first type", "first number", "repeat type", "repeat number")
_SUFFIX = re.compile(r"_[0-9]+$")


@dataclass(frozen=True)
class NameSpan:
    """One mention of a scene name in a completion: character offsets, where its number starts, and whether it
    is the name's first mention."""

    start: int
    number_start: int
    end: int
    first: bool


def name_spans(text: str, names: Iterable[str]) -> list[NameSpan]:
    """Mentions of the numbered `names` in `text`, the longest name first at each place. A name may follow an
    underscore (it is glued to a step verb: `Pick_up_bowl_66`) but not a letter or digit, and is not followed
    by a digit (`mug_1` is not in `mug_12`)."""
    numbered = sorted({n for n in names if _SUFFIX.search(n)}, key=len, reverse=True)
    if not numbered:
        return []
    pattern = re.compile(r"(?<![A-Za-z0-9])(?:" + "|".join(map(re.escape, numbered)) + r")(?![0-9])")
    seen: set[str] = set()
    spans = []
    for match in pattern.finditer(text):
        name = match.group(0)
        suffix = _SUFFIX.search(name)
        assert suffix is not None
        spans.append(NameSpan(match.start(), match.start() + suffix.start(), match.end(), name not in seen))
        seen.add(name)
    return spans


def token_classes(offsets: Sequence[tuple[int, int]], spans: Sequence[NameSpan]) -> list[str]:
    """The class of each token (by the character offsets of its text) : the span part its last character is
    in, else `format`. Zero-width tokens (the end token) are `format`."""
    classes = []
    for start, end in offsets:
        cls = "format"
        if end > start:
            last = end - 1
            for span in spans:
                if span.start <= last < span.end:
                    where = "type" if last < span.number_start else "number"
                    cls = ("first " if span.first else "repeat ") + where
                    break
        classes.append(cls)
    return classes


@dataclass
class ClassStats:
    """Teacher-forced next-token statistics of one token class."""

    tokens: int = 0
    correct: int = 0
    nll: float = 0.0

    def as_dict(self) -> dict[str, float | int]:
        n = max(self.tokens, 1)
        return {"tokens": self.tokens, "accuracy": self.correct / n, "nll": self.nll / n}


def teacher_forced_report(model: Any, tokenizer: Any, tasks: Sequence[Task], *, progress: Any = None,
                          mentions: bool = False) -> dict[str, Any]:
    """Per token class (`TOKEN_CLASSES`): tokens, argmax accuracy and mean NLL of the reference completion
    given the prompt; and `first_mentions_exact`, the share of first mentions whose every token is the
    argmax. Tasks without a parseable reference output are skipped (counted in `skipped`)."""
    stats = {c: ClassStats() for c in TOKEN_CLASSES}
    mentions = exact = skipped = 0
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    try:
        for task in tasks:
            if progress is not None:
                progress.update(1)
            try:
                completion = completion_text(task.reference_output or "")
            except ValueError:
                skipped += 1
                continue
            prompt_ids = encode_prompt(tokenizer, build_prompt(task.instruction, task.scene, tokenizer,
                                                                   mentions=mentions))
            encoded = tokenizer(completion + end_of_completion(tokenizer), add_special_tokens=False,
                                return_offsets_mapping=True)
            target = list(encoded["input_ids"])
            names = task.scene.names()
            spans = name_spans(completion, names)
            classes = token_classes(encoded["offset_mapping"], spans)
            ids = torch.tensor([prompt_ids + target], device=device)
            with torch.no_grad():
                logits = model(input_ids=ids).logits[0, len(prompt_ids) - 1:-1].float()
            log_probs = torch.log_softmax(logits, dim=-1)
            gold = torch.tensor(target, device=device)
            nll = (-log_probs.gather(1, gold[:, None])[:, 0]).tolist()
            right = (logits.argmax(dim=-1) == gold).tolist()
            for cls, loss, ok in zip(classes, nll, right, strict=True):
                stats[cls].tokens += 1
                stats[cls].correct += int(ok)
                stats[cls].nll += loss
            for span in spans:
                if span.first:
                    inside = [ok for (a, b), ok in zip(encoded["offset_mapping"], right, strict=True)
                              if b > a and span.start <= b - 1 < span.end]
                    mentions += 1
                    exact += int(bool(inside) and all(inside))
    finally:
        model.train(was_training)
    return {"classes": {c: s.as_dict() for c, s in stats.items()}, "first_mentions": mentions,
            "first_mentions_exact": exact / max(mentions, 1), "tasks": len(tasks) - skipped, "skipped": skipped}


__all__ = ["TOKEN_CLASSES", "ClassStats", "NameSpan", "name_spans", "teacher_forced_report", "token_classes"]
