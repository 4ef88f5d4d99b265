"""SFT examples from tasks: prompt = `build_prompt(instruction, scene, tokenizer)`, completion = the task's
reference output in canonical form + the end token, tokenised by `prompt.encode_example` (exactly the
boundary `generation` decodes across), with a completion mask (0 on prompt tokens, 1 on completion tokens).

The dataset handed to TRL is already tokenised (`input_ids`, `completion_mask`), so TRL's own
tokenisation (which tokenises prompt + completion as one string) never runs; with
`completion_only_loss=True` TRL turns the mask into labels (-100 on the prompt).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from tgpo_embodied.prompt import build_prompt, completion_text, encode_example
from tgpo_embodied.task import Task


@dataclass
class EncodedSet:
    """Encoded examples and what was left out or cut."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    tasks: int = 0
    #: Tasks without a (parseable) reference output.
    no_reference: int = 0
    #: Examples longer than the cutoff: dropped (overlong=drop) or truncated (overlong=truncate).
    overlong_dropped: int = 0
    overlong_truncated: int = 0
    max_tokens: int = 0
    tokens: int = 0
    completion_tokens: int = 0

    def stats(self) -> dict[str, Any]:
        n = len(self.rows)
        return {"tasks": self.tasks, "examples": n, "no_reference": self.no_reference,
                "overlong_dropped": self.overlong_dropped, "overlong_truncated": self.overlong_truncated,
                "tokens": self.tokens, "completion_tokens": self.completion_tokens,
                "mean_tokens": round(self.tokens / n, 1) if n else 0.0, "max_tokens": self.max_tokens}


def example_texts(task: Task, tokenizer: Any) -> tuple[str, str] | None:
    """(prompt, completion) of a task, or None when it has no parseable reference output."""
    if not task.reference_output:
        return None
    try:
        completion = completion_text(task.reference_output)
    except ValueError:
        return None
    return build_prompt(task.instruction, task.scene, tokenizer), completion


def encode_tasks(tasks: Sequence[Task], tokenizer: Any, *, max_length: int, overlong: str = "drop") -> EncodedSet:
    """Rows `{"input_ids", "completion_mask", "task_id"}`, one per task with a reference output.

    An example longer than `max_length` is dropped (`overlong="drop"`) or cut to its first `max_length` tokens
    (`"truncate"`; TRL's `keep_start` would cut the same, this only counts it); a row is never fully masked.
    """
    out = EncodedSet(tasks=len(tasks))
    for task in tasks:
        texts = example_texts(task, tokenizer)
        if texts is None:
            out.no_reference += 1
            continue
        prompt_ids, completion_ids = encode_example(tokenizer, *texts)
        ids = prompt_ids + completion_ids
        mask = [0] * len(prompt_ids) + [1] * len(completion_ids)
        if len(ids) > max_length:
            if overlong == "drop" or len(prompt_ids) >= max_length:
                out.overlong_dropped += 1
                continue
            ids, mask = ids[:max_length], mask[:max_length]
            out.overlong_truncated += 1
        out.rows.append({"input_ids": ids, "completion_mask": mask, "task_id": task.id})
        out.tokens += len(ids)
        out.completion_tokens += sum(mask)
        out.max_tokens = max(out.max_tokens, len(ids))
    return out


def to_dataset(encoded: EncodedSet) -> Any:
    """The rows as a `datasets.Dataset` (columns input_ids, completion_mask)."""
    from datasets import Dataset

    return Dataset.from_dict({"input_ids": [r["input_ids"] for r in encoded.rows],
                              "completion_mask": [r["completion_mask"] for r in encoded.rows]})


def tokenizer_corpus(tasks: Sequence[Task], limit: int) -> list[str]:
    """Texts to train the tiny tier's tokenizer on: the first `limit` tasks (instruction, scene, reference)."""
    from tgpo_embodied.prompt import corpus_texts

    return corpus_texts([(t.instruction, t.scene, t.reference_output) for t in tasks[:limit]])


__all__ = ["EncodedSet", "encode_tasks", "example_texts", "to_dataset", "tokenizer_corpus"]
