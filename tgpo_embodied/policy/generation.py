"""Decoding for the subgoal policy: greedy (evaluation), seeded batched sampling, and forced prefixes (TGPO).

A *forced prefix* is text the completion must start with, e.g. a corrected decomposition
trace in TGPO's constrained rollouts: its tokens are appended to the prompt's tokens, so
they are emitted verbatim, and the model continues after them. Each `Completion` keeps
the ids split into the forced and the generated part, because TGPO computes gradients
through all completion tokens, the forced ones included (paper, section `sec:tgpo`).

Token ids are what the model saw: the prompt is tokenised by `prompt.encode_prompt`, the
forced prefix on its own (`tokenizer(prefix, add_special_tokens=False)`), exactly as
`prompt.encode_example` tokenises SFT examples. Decoding stops at a stop token (eos,
`<|im_end|>`, `<|endoftext|>`, whichever the tokenizer has) or after `max_new_tokens`
generated tokens (the forced ones do not count). The stop token is kept at the end of
`generated_ids` (it is part of what the policy chose) but not in `text`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from transformers import GenerationConfig, LogitsProcessorList

from tgpo_embodied.policy.format_constraint import OutputConstraint
from tgpo_embodied.policy.name_constraint import SceneNames
from tgpo_embodied.policy.prompt import encode_prompt


@dataclass(frozen=True)
class Completion:
    """One decoded completion of one prompt."""

    #: The completion text: the forced prefix (verbatim) followed by `generated_text`.
    text: str
    #: The decoded generated ids, special tokens (the stop token) dropped.
    generated_text: str
    prompt_ids: tuple[int, ...]
    forced_ids: tuple[int, ...]
    #: Generated ids, ending with the stop token when `finished`.
    generated_ids: tuple[int, ...]
    #: True when decoding stopped at a stop token, False when it hit `max_new_tokens`.
    finished: bool

    @property
    def completion_ids(self) -> tuple[int, ...]:
        """All completion ids (forced, then generated): the tokens a policy-gradient loss runs over."""
        return self.forced_ids + self.generated_ids

    @property
    def forced_text(self) -> str:
        return self.text[: len(self.text) - len(self.generated_text)]


def stop_token_ids(tokenizer: Any) -> list[int]:
    """Ids that end a completion: eos, `<|im_end|>` and `<|endoftext|>` where the tokenizer has them."""
    ids: list[int] = []
    vocab = tokenizer.get_vocab()
    for token in (tokenizer.eos_token, "<|im_end|>", "<|endoftext|>"):
        if token is not None and token in vocab and vocab[token] not in ids:
            ids.append(vocab[token])
    return ids


def _encode(tokenizer: Any, text: str) -> list[int]:
    return list(tokenizer(text, add_special_tokens=False)["input_ids"]) if text else []


def _pad_id(tokenizer: Any, stops: list[int]) -> int:
    if tokenizer.pad_token_id is not None:
        return int(tokenizer.pad_token_id)
    if stops:
        return stops[0]
    return 0


def generate(
    model: Any,
    tokenizer: Any,
    prompts: str | Sequence[str],
    *,
    forced_prefixes: str | Sequence[str | None] | None = None,
    greedy: bool = True,
    temperature: float = 1.0,
    top_p: float = 1.0,
    max_new_tokens: int = 512,
    num_samples: int = 1,
    seed: int = 0,
    batch_size: int = 16,
    scene_names: Sequence[SceneNames | None] | None = None,
    follow_format: bool = False,
) -> list[Completion]:
    """Complete each prompt; returns `num_samples` completions per prompt, grouped by prompt, in order.

    `forced_prefixes`: one text for all prompts or one per prompt (None or "" for none).
    `greedy=True` ignores temperature/top_p and `num_samples` copies are identical.
    Sampling is reproducible: the same arguments give the same completions (the global RNG is left untouched).
    Rows are left-padded and decoded `batch_size` sequences at a time.
    `scene_names`: one per prompt (None for none); where given, the object names written are limited to the
    names of that scene (`name_constraint.SceneNameConstraint`).
    `follow_format`: write the paper's output layout (`format_constraint`): the model writes the steps, atoms and
    objects, the layout around them (numbers, headers, labels, each entry's restated step) is fixed.
    """
    prompt_list = [prompts] if isinstance(prompts, str) else list(prompts)
    if forced_prefixes is None or isinstance(forced_prefixes, str):
        prefix_list: list[str | None] = [forced_prefixes] * len(prompt_list)
    else:
        prefix_list = list(forced_prefixes)
        if len(prefix_list) != len(prompt_list):
            raise ValueError(f"{len(prefix_list)} forced prefixes for {len(prompt_list)} prompts")
    if num_samples < 1 or max_new_tokens < 0 or batch_size < 1:
        raise ValueError("num_samples and batch_size must be >= 1 and max_new_tokens >= 0")
    if not greedy and (temperature <= 0 or not 0 < top_p <= 1):
        raise ValueError("sampling needs temperature > 0 and 0 < top_p <= 1")

    names_list = [None] * len(prompt_list) if scene_names is None else list(scene_names)
    if len(names_list) != len(prompt_list):
        raise ValueError(f"{len(names_list)} scene name sets for {len(prompt_list)} prompts")

    stops = stop_token_ids(tokenizer)
    pad = _pad_id(tokenizer, stops)
    rows: list[tuple[list[int], list[int], str]] = []
    row_names: list[SceneNames | None] = []
    for prompt, prefix, names in zip(prompt_list, prefix_list, names_list, strict=True):
        encoded = (encode_prompt(tokenizer, prompt) if prompt else [], _encode(tokenizer, prefix or ""), prefix or "")
        rows.extend([encoded] * num_samples)
        row_names.extend([names] * num_samples)

    config = GenerationConfig(
        max_new_tokens=max_new_tokens,
        do_sample=not greedy,
        num_beams=1,
        eos_token_id=stops or None,
        pad_token_id=pad,
        bos_token_id=getattr(tokenizer, "bos_token_id", None),
        **({} if greedy else {"temperature": float(temperature), "top_p": float(top_p), "top_k": 0}),
    )
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    out: list[Completion] = []
    try:
        rng_devices = [device] if device.type == "cuda" else []
        with torch.random.fork_rng(devices=rng_devices), torch.no_grad():
            torch.manual_seed(seed)
            for start in range(0, len(rows), batch_size):
                out.extend(_decode_batch(model, tokenizer, rows[start:start + batch_size], config, stops, pad,
                                         device, max_new_tokens, row_names[start:start + batch_size],
                                         follow_format))
    finally:
        model.train(was_training)
    return out


def _decode_batch(model: Any, tokenizer: Any, rows: list[tuple[list[int], list[int], str]], config: GenerationConfig,
                  stops: list[int], pad: int, device: torch.device, max_new_tokens: int,
                  row_names: list[SceneNames | None], follow_format: bool) -> list[Completion]:
    inputs = [p + f for p, f, _ in rows]
    width = max(len(x) for x in inputs)
    if width == 0:
        raise ValueError("empty prompt: nothing to condition on")
    ids = torch.full((len(inputs), width), pad, dtype=torch.long)
    mask = torch.zeros((len(inputs), width), dtype=torch.long)
    for i, x in enumerate(inputs):
        if x:
            ids[i, width - len(x):] = torch.tensor(x, dtype=torch.long)
            mask[i, width - len(x):] = 1
    if max_new_tokens == 0:
        new = torch.zeros((len(inputs), 0), dtype=torch.long)
    else:
        processors = LogitsProcessorList()
        if follow_format or any(names is not None for names in row_names):
            starts = [width - len(forced) for _, forced, _ in rows]  # the completion starts with the forced prefix
            processors.append(OutputConstraint(tokenizer, starts, row_names, stops=stops,
                                               follow_format=follow_format))
        sequences = model.generate(input_ids=ids.to(device), attention_mask=mask.to(device),
                                   generation_config=config, logits_processor=processors)
        new = sequences[:, width:].cpu()
    stop_set = set(stops)
    completions = []
    for (prompt_ids, forced_ids, prefix), row in zip(rows, new.tolist(), strict=True):
        generated: list[int] = []
        finished = False
        for token in row:
            generated.append(token)
            if token in stop_set:
                finished = True
                break
        generated_text = tokenizer.decode(generated, skip_special_tokens=True)
        completions.append(Completion(text=prefix + generated_text, generated_text=generated_text,
                                      prompt_ids=tuple(prompt_ids), forced_ids=tuple(forced_ids),
                                      generated_ids=tuple(generated), finished=finished))
    return completions


def generate_one(model: Any, tokenizer: Any, prompt: str, **kwargs: Any) -> Completion:
    """`generate` for a single prompt and a single completion."""
    kwargs.pop("num_samples", None)
    prefix = kwargs.pop("forced_prefix", None)
    return generate(model, tokenizer, [prompt], forced_prefixes=[prefix], **kwargs)[0]


__all__ = ["Completion", "generate", "generate_one", "stop_token_ids"]
