"""SFT examples from tasks: prompt = `build_prompt(instruction, scene, tokenizer)`, completion = the task's
reference output in canonical form + the end token, tokenised like `prompt.encode_example` (exactly the
boundary `generation` decodes across), with a completion mask (0 on prompt tokens, 1 on completion tokens).

The dataset handed to TRL is already tokenised (`input_ids`, `completion_mask`, `segment_ids`), so TRL's own
tokenisation (which tokenises prompt + completion as one string) never runs; `PackedCollator` turns the
mask into labels (-100 on the prompt) and builds the attention mask of packed rows.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from tgpo_embodied.policy.prompt import build_prompt, completion_text, encode_completion, split_prompt
from tgpo_embodied.task import Task


@dataclass
class EncodedSet:
    """Encoded rows and what was left out or cut.

    A row holds one house's shared prompt prefix followed by one or more tasks of that house
    (`segment_ids`: 0 on the prefix, 1, 2, ... on each task's instruction + completion).
    """

    rows: list[dict[str, Any]] = field(default_factory=list)
    tasks: int = 0
    #: Tasks encoded (examples), whatever row they went into.
    examples: int = 0
    #: Tasks without a (parseable) reference output.
    no_reference: int = 0
    #: Examples longer than the cutoff: dropped (overlong=drop) or truncated (overlong=truncate).
    overlong_dropped: int = 0
    overlong_truncated: int = 0
    max_tokens: int = 0
    #: Tokens of the examples as each is seen at decoding time (its prefix counted once per example).
    tokens: int = 0
    #: Tokens actually in the rows (a packed prefix counted once per row): the compute.
    row_tokens: int = 0
    completion_tokens: int = 0

    def stats(self) -> dict[str, Any]:
        n = self.examples
        return {"tasks": self.tasks, "examples": n, "rows": len(self.rows), "no_reference": self.no_reference,
                "overlong_dropped": self.overlong_dropped, "overlong_truncated": self.overlong_truncated,
                "tokens": self.tokens, "row_tokens": self.row_tokens, "completion_tokens": self.completion_tokens,
                "mean_tokens": round(self.tokens / n, 1) if n else 0.0,
                "mean_row_tokens": round(self.row_tokens / len(self.rows), 1) if self.rows else 0.0,
                "max_tokens": self.max_tokens}


def example_texts(task: Task, tokenizer: Any, *, mentions: bool = False,
                  scene_format: str = "tree") -> tuple[str, str] | None:
    """(prompt, completion) of a task, or None when it has no parseable reference output; `mentions`: the
    prompt carries the line of scene nodes the instruction names, `scene_format`: the scene's format
    (`prompt.build_prompt`)."""
    if not task.reference_output:
        return None
    try:
        completion = completion_text(task.reference_output)
    except ValueError:
        return None
    return (build_prompt(task.instruction, task.scene, tokenizer, mentions=mentions, scene_format=scene_format),
            completion)


#: One piece of a row: token ids, completion mask, and (with the language prior) each token's phrase and sentence
#: ("" for none; `policy.language_prior.text_phrases`).
Piece = tuple[list[int], list[int], list[str], list[str]]


def _piece(tokenizer: Any, text: str, prior: bool) -> tuple[list[int], list[str], list[str]]:
    """Ids of a prompt piece and, with `prior`, the language prior's phrase and sentence per token."""
    if not prior:
        return list(tokenizer(text, add_special_tokens=False)["input_ids"]), [], []
    from tgpo_embodied.policy.language_prior import text_phrases

    ids, phrase, sentence = text_phrases(tokenizer, text, scene=True)
    return ids, [p or "" for p in phrase], [s or "" for s in sentence]


def drop_instruction_words(ids: list[int], phrase: list[str], sentence: list[str], rate: float, unknown: int,
                           rng: random.Random) -> list[int]:
    """`ids` with the tokens of a share `rate` of the instruction's words (runs of tokens with the same phrase
    inside the instruction's sentence span) replaced by `unknown`, their prior vectors kept: a word the decoder
    cannot read must be understood from its vector, as a word it never saw is at test time."""
    out = list(ids)
    i = 0
    while i < len(ids):
        if phrase[i] and sentence[i]:
            j = i
            while j < len(ids) and phrase[j] == phrase[i] and sentence[j]:
                j += 1
            if rng.random() < rate:
                out[i:j] = [unknown] * (j - i)
            i = j
        else:
            i += 1
    return out


def _segments(tasks: Sequence[Task], tokenizer: Any, out: EncodedSet, max_length: int, overlong: str,
              mentions: bool, prior: bool = False, word_dropout: float = 0.0, seed: int = 0,
              scene_format: str = "tree") -> dict[str, tuple[Piece, list[Piece]]]:
    """Per distinct prompt prefix (one house): its piece and each task's piece (ids, completion mask, prior
    phrases) after it."""
    groups: dict[str, tuple[Piece, list[Piece]]] = {}
    rng = random.Random(seed)
    unknown = tokenizer.pad_token_id if tokenizer.pad_token_id is not None else tokenizer.eos_token_id
    for task in tasks:
        texts = example_texts(task, tokenizer, mentions=mentions, scene_format=scene_format)
        if texts is None:
            out.no_reference += 1
            continue
        prompt, completion = texts
        prefix, task_part = split_prompt(prompt)
        if prefix not in groups:
            prefix_ids, prefix_phrase, prefix_sentence = _piece(tokenizer, prefix, prior)
            groups[prefix] = ((prefix_ids, [0] * len(prefix_ids), prefix_phrase, prefix_sentence), [])
        (prefix_ids, _, _, _), members = groups[prefix]
        part_ids, part_phrase, part_sentence = _piece(tokenizer, task_part, prior)
        if prior and word_dropout > 0:
            part_ids = drop_instruction_words(part_ids, part_phrase, part_sentence, word_dropout, int(unknown), rng)
        completion_ids = encode_completion(tokenizer, completion)
        ids = part_ids + completion_ids
        mask = [0] * len(part_ids) + [1] * len(completion_ids)
        none = [""] * len(completion_ids) if prior else []
        phrase, sentence = part_phrase + none, part_sentence + none
        total = len(prefix_ids) + len(ids)
        if total > max_length:
            if overlong == "drop" or len(prefix_ids) + len(part_ids) >= max_length:
                out.overlong_dropped += 1
                continue
            keep = max_length - len(prefix_ids)
            ids, mask, phrase, sentence = ids[:keep], mask[:keep], phrase[:keep], sentence[:keep]
            out.overlong_truncated += 1
        members.append((ids, mask, phrase, sentence))
        out.examples += 1
        out.tokens += len(prefix_ids) + len(ids)
        out.completion_tokens += sum(mask)
        out.max_tokens = max(out.max_tokens, len(prefix_ids) + len(ids))
    return groups


def encode_tasks(tasks: Sequence[Task], tokenizer: Any, *, max_length: int, overlong: str = "drop",
                 pack_tokens: int = 0, mentions: bool = False, prior: bool = False, word_dropout: float = 0.0,
                 seed: int = 0, scene_format: str = "tree") -> EncodedSet:
    """Rows `{"input_ids", "completion_mask", "segment_ids"}` from the tasks with a reference output.

    Without packing (`pack_tokens=0`) each task is its own row: prompt + completion, exactly the ids decoding
    sees. With `pack_tokens=N`, tasks of the same house share one copy of the house's prompt prefix (the
    system turn and the scene, `prompt.split_prompt`), followed by as many of their instruction + completion
    parts as fit in N tokens; `PackedCollator` masks attention so that each part sees only the prefix and
    itself, with positions continuing from the prefix, so every task is trained on exactly what it would see
    alone, and the scene (85% of a task's tokens) is read once for several tasks.

    An example longer than `max_length` is dropped (`overlong="drop"`) or cut to its first `max_length` tokens
    (`"truncate"`); a row is never fully masked. With `prior` (a model with the language prior,
    `policy.language_prior`) each row also has `prior_phrase` and `prior_sentence`: per token, the text whose
    encoder vector it gets ("" for none), which `PackedCollator` turns into the model's prior inputs, and
    `word_dropout` replaces that share of the instructions' words by an unknown token (`drop_instruction_words`,
    drawn with `seed`). `scene_format` is the prompts' scene format (`prompt.SCENE_FORMATS`).
    """
    out = EncodedSet(tasks=len(tasks))
    limit = max(pack_tokens, 0)
    for prefix, members in _segments(tasks, tokenizer, out, max_length, overlong, mentions, prior,
                                     word_dropout, seed, scene_format).values():
        prefix_ids = prefix[0]
        row: dict[str, Any] | None = None
        for ids, mask, phrase, sentence in members:
            fits = row is not None and len(row["input_ids"]) + len(ids) <= min(limit, max_length)
            if not fits:
                if row is not None:
                    out.rows.append(row)
                row = {"input_ids": list(prefix_ids), "completion_mask": [0] * len(prefix_ids),
                       "segment_ids": [0] * len(prefix_ids)}
                if prior:
                    row["prior_phrase"], row["prior_sentence"] = list(prefix[2]), list(prefix[3])
            assert row is not None
            segment = row["segment_ids"][-1] + 1
            row["input_ids"] += ids
            row["completion_mask"] += mask
            row["segment_ids"] += [segment] * len(ids)
            if prior:
                row["prior_phrase"] += phrase
                row["prior_sentence"] += sentence
        if row is not None:
            out.rows.append(row)
    out.row_tokens = sum(len(r["input_ids"]) for r in out.rows)
    return out


def to_dataset(encoded: EncodedSet) -> Any:
    """The rows as a `datasets.Dataset` (columns input_ids, completion_mask, segment_ids)."""
    from datasets import Dataset

    keys = ["input_ids", "completion_mask", "segment_ids"]
    if encoded.rows and "prior_phrase" in encoded.rows[0]:
        keys += ["prior_phrase", "prior_sentence"]
    return Dataset.from_dict({key: [r[key] for r in encoded.rows] for key in keys})


@dataclass
class PackedCollator:
    """Batches rows for the model: right padding, labels (-100 off the completions), and, for packed rows, a
    4-D attention mask (a token sees earlier tokens of its own part and of the shared prefix) with position
    ids that restart after the prefix for every part. Rows of one task each get the plain causal mask."""

    pad_id: int

    def __call__(self, rows: list[dict[str, Any]]) -> dict[str, Any]:
        import torch

        width = max(len(r["input_ids"]) for r in rows)
        batch = len(rows)
        input_ids = torch.full((batch, width), self.pad_id, dtype=torch.long)
        labels = torch.full((batch, width), -100, dtype=torch.long)
        packed = any(max(r["segment_ids"]) > 1 for r in rows)
        plain_mask = torch.zeros((batch, width), dtype=torch.long)
        positions = torch.zeros((batch, width), dtype=torch.long)
        allowed = torch.zeros((batch, 1, width, width), dtype=torch.bool) if packed else None
        for b, row in enumerate(rows):
            n = len(row["input_ids"])
            ids = torch.tensor(row["input_ids"], dtype=torch.long)
            input_ids[b, :n] = ids
            if "labels" in row:  # TRL has already turned the completion mask into labels
                labels[b, :n] = torch.tensor(row["labels"], dtype=torch.long)
            else:
                labels[b, :n] = torch.where(torch.tensor(row["completion_mask"], dtype=torch.bool), ids, -100)
            plain_mask[b, :n] = 1
            segment = torch.tensor(row["segment_ids"], dtype=torch.long)
            prefix = int((segment == 0).sum())
            pos = torch.arange(n)
            for s in segment.unique().tolist():
                if s:
                    where = segment == s
                    pos[where] = prefix + torch.arange(int(where.sum()))
            positions[b, :n] = pos
            if allowed is not None:
                same = (segment[:, None] == segment[None, :]) | (segment[None, :] == 0)
                allowed[b, 0, :n, :n] = same & torch.ones(n, n, dtype=torch.bool).tril()
                pad = torch.arange(n, width)
                allowed[b, 0, pad, pad] = True  # a padding row must see something (no NaN); its label is -100
        mask = allowed if allowed is not None else plain_mask
        batch_out = {"input_ids": input_ids, "attention_mask": mask, "position_ids": positions, "labels": labels}
        if "prior_phrase" in rows[0]:
            from tgpo_embodied.policy.language_prior import prior_batch

            prior = prior_batch([[t or None for t in r["prior_phrase"]] for r in rows],
                                [[t or None for t in r["prior_sentence"]] for r in rows], width)
            batch_out.update(prior_vectors=prior.vectors, prior_phrase_index=prior.phrase_index,
                             prior_sentence_index=prior.sentence_index)
        return batch_out


def tokenizer_corpus(tasks: Sequence[Task], limit: int) -> list[str]:
    """Texts to train the tiny tier's tokenizer on: the first `limit` tasks (instruction, scene, reference)."""
    from tgpo_embodied.policy.prompt import corpus_texts

    return corpus_texts([(t.instruction, t.scene, t.reference_output) for t in tasks[:limit]])


__all__ = ["EncodedSet", "PackedCollator", "drop_instruction_words", "encode_tasks", "example_texts", "to_dataset",
           "tokenizer_corpus"]
