"""Decoding for the subgoal policy: greedy (evaluation), seeded sampling, and forced prefixes (TGPO).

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

Two engines decode the same way (`generate(engine=...)`):

- `fast` (the default), a decode loop of our own over the model's forward with its KV cache, built for CPU:
  - **spans the layout fixes are fed in one forward pass.** The token masks depend on the text only, so
    wherever the mask leaves exactly one token that token is written without asking the model (greedy would
    pick it too), and where the output layout fixes the next text (`format_constraint.Fixed`: headers,
    labels, each grounding entry's restated step) the text's tokens are written at once, as tokenising the
    whole completion text writes them (`prompt.encode_completion`, how SFT saw its targets): the span ends
    early where a token could merge across its ends (with the text before, or with whatever follows: the
    text is tokenised with several continuations and only the tokens they all agree on are forced), and
    the masked step writes the rest. The model's forward then runs once per token it chooses, plus once per
    span;
  - **one scene prefix per call**: a prompt's scene part (`prompt.split_prompt`, the same for every task in
    one house) is run once and its cache shared by the prompts that start with it, the whole prompt (and
    its forced prefix) once for all `num_samples` samples of it; with a `PrefixCache` held by the caller the
    scene is run once across calls (a robot in one house, instruction after instruction). The prompt is
    always run as the scene part then the rest, shared or not, so sharing changes no result;
  - rows decoded `batch_size` at a time in one batched forward (ragged: each row feeds its own pending tokens,
    padded and masked); greedy samples of one prompt are decoded once.
- `hf`: `model.generate` with the masks as a logits processor, token by token (kept for comparison).

With `forced_spans=False` the fast loop writes exactly the ids `hf` writes (greedy, up to float noise). With
fixed spans (the default) greedy decoding writes the same text as `hf` until `hf` writes a fixed text in tokens
other than its whole-text tokenisation (asked token by token, a model may pick a shorter token: `frying` `_p` `a`
`n` for `frying_pan`); from there the model sees other ids and its later choices may differ. On the shipped
checkpoint that happens in a minority of tasks (tests/tgpo_embodied/test_fast_decoding.py checks that every
difference starts so); an untrained model (SmolLM2-135M) does it at once (`1. ` as `1` `.` ` ` and then more
numbers), so its texts differ.
Sampling is reproducible in each (the same arguments give the same completions: each sample draws from its
own generator, seeded by `seed`, the prompt's and the sample's index), but the engines draw differently.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import inspect
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from transformers import DynamicCache, GenerationConfig, LogitsProcessorList

from tgpo_embodied.policy.format_constraint import FormatStep, OutputConstraint, _vocabulary, allowed_mask
from tgpo_embodied.policy.name_constraint import SceneNames
from tgpo_embodied.policy.prompt import encode_prompt, split_prompt
from tgpo_embodied.policy.relevance import RelevanceTable, fuse_relevance
from tgpo_embodied.policy.shared_prefix_attention import SharedPrefix, supports_shared_prefix, use_shared_prefix

ENGINES = ("fast", "hf")
#: Generated tokens decoded to find the word being written, for the relevance fusion (a glued trace step).
_RELEVANCE_TAIL = 24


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


class PrefixCache:
    """The model's KV caches of prompt prefixes (a house's scene part), kept across `generate` calls, the least
    recently used dropped beyond `max_entries`. Held by the caller and passed to `generate(prefix_cache=...)`.

    An entry is keyed by the prefix's token ids, the embedding delta on them (`prompt_embeds`; none and an
    all-zero one are the same) and the model: its identity, dtype, device and its parameters' version counters,
    so weights changed in place (an optimiser step) make the old entries misses. Entries hold tensors only
    (about 46 MB per 1,000 prefix tokens for SmolLM2-135M in fp32)."""

    def __init__(self, max_entries: int = 4) -> None:
        if max_entries < 1:
            raise ValueError("max_entries must be >= 1")
        self.max_entries = max_entries
        self.hits = 0
        self.misses = 0
        self._entries: OrderedDict[tuple[Any, ...], Any] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        self._entries.clear()

    def get(self, key: tuple[Any, ...]) -> Any | None:
        entry = self._entries.get(key)
        if entry is None:
            self.misses += 1
            return None
        self.hits += 1
        self._entries.move_to_end(key)
        return entry

    def put(self, key: tuple[Any, ...], value: Any) -> None:
        self._entries[key] = value
        self._entries.move_to_end(key)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)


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
    engine: str = "fast",
    prefix_cache: PrefixCache | None = None,
    share_prefix: bool = True,
    shared_attention: bool = True,
    forced_spans: bool = True,
    prompt_embeds: Sequence[torch.Tensor | None] | None = None,
    relevance: Sequence[RelevanceTable | None] | None = None,
) -> list[Completion]:
    """Complete each prompt; returns `num_samples` completions per prompt, grouped by prompt, in order.

    `forced_prefixes`: one text for all prompts or one per prompt (None or "" for none).
    `greedy=True` ignores temperature/top_p and `num_samples` copies are identical.
    Sampling is reproducible: the same arguments give the same completions (the global RNG is left untouched).
    Rows are decoded `batch_size` sequences at a time.
    `scene_names`: one per prompt (None for none); where given, the object names written are limited to the
    names of that scene (`name_constraint.SceneNameConstraint`).
    `follow_format`: write the paper's output layout (`format_constraint`): the model writes the steps, atoms and
    objects, the layout around them (numbers, headers, labels, each entry's restated step) is fixed.
    `engine`: `fast` (our KV-cache loop, forced spans in one pass, shared prefixes) or `hf` (`model.generate`);
    see the module docstring. The rest applies to `fast` only:
    `prefix_cache`: scene-prefix caches kept across calls (`PrefixCache`).
    `share_prefix=False` runs each row's whole prompt on its own, `prefix_cache` unused (the cost without sharing;
    the same results).
    `shared_attention=False` gives every sampled row its own copy of the prompt's cache instead of one copy they all
    attend to (`shared_prefix_attention`; the cost without it, the same results).
    `forced_spans=False` writes unasked only the tokens the masks leave alone (no fixed spans): the token-by-token
    greedy decoding of `hf`, exactly.
    `prompt_embeds`: per prompt, None or a float tensor [prompt tokens, hidden size] added to the model's input
    embeddings of that prompt's tokens (`get_input_embeddings()(ids) + delta`, fed as `inputs_embeds`); the
    forced prefix and the generated tokens get plain embeddings. A prefix cache entry is keyed by the delta on
    the prefix's tokens too.
    `relevance`: per prompt, None or the encoder's relevance of the scene's types to its instruction
    (`relevance.RelevanceTable`), fused into each choice of a type (`relevance.fuse_relevance`).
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
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; known: {', '.join(ENGINES)}")

    names_list = [None] * len(prompt_list) if scene_names is None else list(scene_names)
    if len(names_list) != len(prompt_list):
        raise ValueError(f"{len(names_list)} scene name sets for {len(prompt_list)} prompts")
    deltas = [None] * len(prompt_list) if prompt_embeds is None else list(prompt_embeds)
    if len(deltas) != len(prompt_list):
        raise ValueError(f"{len(deltas)} prompt embedding deltas for {len(prompt_list)} prompts")
    tables = [None] * len(prompt_list) if relevance is None else list(relevance)
    if len(tables) != len(prompt_list):
        raise ValueError(f"{len(tables)} relevance tables for {len(prompt_list)} prompts")
    if engine == "hf" and (prefix_cache is not None or any(d is not None for d in deltas)
                           or any(t is not None for t in tables)):
        raise ValueError("prefix_cache, prompt_embeds and relevance need engine='fast'")

    stops = stop_token_ids(tokenizer)
    pad = _pad_id(tokenizer, stops)
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    try:
        rng_devices = [device] if device.type == "cuda" else []
        with torch.random.fork_rng(devices=rng_devices), torch.no_grad():
            torch.manual_seed(seed)
            if engine == "fast":
                return _FastDecoder(model, tokenizer, stops=stops, pad=pad, device=device, greedy=greedy,
                                    temperature=temperature, top_p=top_p, max_new_tokens=max_new_tokens,
                                    follow_format=follow_format, prefix_cache=prefix_cache,
                                    share_prefix=share_prefix, shared_attention=shared_attention,
                                    forced_spans=forced_spans, seed=seed).run(
                    prompt_list, prefix_list, names_list, deltas, num_samples=num_samples, batch_size=batch_size,
                    relevance=tables)
            return _generate_hf(model, tokenizer, prompt_list, prefix_list, names_list, stops=stops, pad=pad,
                                device=device, greedy=greedy, temperature=temperature, top_p=top_p,
                                max_new_tokens=max_new_tokens, num_samples=num_samples, batch_size=batch_size,
                                follow_format=follow_format)
    finally:
        model.train(was_training)


# --------------------------------------------------------------------------- engine "hf": model.generate

def _generate_hf(model: Any, tokenizer: Any, prompt_list: list[str], prefix_list: list[str | None],
                 names_list: list[SceneNames | None], *, stops: list[int], pad: int, device: torch.device,
                 greedy: bool, temperature: float, top_p: float, max_new_tokens: int, num_samples: int,
                 batch_size: int, follow_format: bool) -> list[Completion]:
    """Left-padded rows through `model.generate`, the masks as a logits processor (the decoding before `fast`)."""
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
    out: list[Completion] = []
    for start in range(0, len(rows), batch_size):
        out.extend(_decode_batch(model, tokenizer, rows[start:start + batch_size], config, stops, pad,
                                 device, max_new_tokens, row_names[start:start + batch_size], follow_format))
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
        completions.append(_completion(tokenizer, prompt_ids, forced_ids, prefix, generated, finished))
    return completions


def _completion(tokenizer: Any, prompt_ids: Sequence[int], forced_ids: Sequence[int], prefix: str,
                generated: Sequence[int], finished: bool) -> Completion:
    generated_text = tokenizer.decode(list(generated), skip_special_tokens=True)
    return Completion(text=prefix + generated_text, generated_text=generated_text, prompt_ids=tuple(prompt_ids),
                      forced_ids=tuple(forced_ids), generated_ids=tuple(generated), finished=finished)


# --------------------------------------------------------------------------- engine "fast": our own loop

#: Texts a forced span is tokenised with after it, besides the texts its `Fixed.after` says may follow: a token
#: at the span's end that any of them would merge with is left to the masked step.
_PROBES = ("", "a", "Z", "0", "_", " ", "  ", " a", "\n", "\n\n", "'", "(", ")", "[", "]", ",", ".", ":", "!", "-",
           "é")
#: How many tokens of the prompt's end the name constraint sees (it decodes the last 48 tokens of the sequence).
_NAME_TAIL = 48


def _fork(cache: Any) -> Any:
    """A cache that continues `cache` without changing it: the layers' tensors are shared, never written in place
    (a dynamic layer's update concatenates into new tensors); other layer kinds are copied."""
    new = copy.copy(cache)
    new.layers = [copy.copy(layer) if type(layer).__name__ == "DynamicLayer" else copy.deepcopy(layer)
                  for layer in cache.layers]
    return new


def _delta_key(delta: torch.Tensor | None) -> tuple[Any, ...] | None:
    """A cache key part for an embedding delta: None for none or an all-zero one, else its shape, dtype and a digest."""
    if delta is None or delta.numel() == 0 or not bool(delta.ne(0).any()):
        return None
    data = delta.detach().to("cpu").contiguous()
    digest = hashlib.blake2b(data.view(torch.uint8).numpy().tobytes(), digest_size=16).hexdigest()
    return (tuple(data.shape), str(data.dtype), digest)


def _model_key(model: Any) -> tuple[Any, ...]:
    params = list(model.parameters())
    return (id(model), str(params[0].dtype), str(params[0].device), tuple(p._version for p in params))


def _row_seed(seed: int, prompt: int, sample: int) -> int:
    digest = hashlib.blake2b(f"{seed}:{prompt}:{sample}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & ((1 << 63) - 1)


@dataclass(frozen=True)
class _Prompt:
    """One prompt's ids: its scene part (`split_prompt`), the rest, the forced prefix; its delta and cache keys."""

    scene_ids: list[int]
    task_ids: list[int]
    forced_ids: list[int]
    prefix: str
    delta: torch.Tensor | None
    scene_key: tuple[Any, ...]
    key: tuple[Any, ...]


def _pad_rows(delta: torch.Tensor, rows: int) -> torch.Tensor:
    """`delta` with zero rows after it up to `rows` (the forced prefix's tokens get plain embeddings)."""
    return torch.cat([delta, delta.new_zeros((rows - delta.shape[0], delta.shape[1]))])


@dataclass
class _Row:
    """One sample being decoded: `gen` holds every generated id, its last `unfed` not yet run through the model."""

    prompt: int
    prompt_ids: list[int]
    forced_ids: list[int]
    prefix: str
    names: SceneNames | None
    generator: torch.Generator | None
    cache: Any = None
    logits: torch.Tensor | None = None
    gen: list[int] = field(default_factory=list)
    unfed: int = 0
    finished: bool = False
    copies: int = 1
    relevance: RelevanceTable | None = None


class _FastDecoder:
    """The `fast` engine of `generate` (see the module docstring)."""

    def __init__(self, model: Any, tokenizer: Any, *, stops: list[int], pad: int, device: torch.device, greedy: bool,
                 temperature: float, top_p: float, max_new_tokens: int, follow_format: bool,
                 prefix_cache: PrefixCache | None, share_prefix: bool, forced_spans: bool, seed: int,
                 shared_attention: bool = True) -> None:
        self.model, self.tokenizer, self.stops, self.pad, self.device = model, tokenizer, stops, pad, device
        self.stop_set = set(stops)
        self.greedy, self.temperature, self.top_p, self.max_new_tokens = greedy, temperature, top_p, max_new_tokens
        self.follow_format, self.prefix_cache, self.share_prefix, self.seed = (follow_format, prefix_cache,
                                                                               share_prefix, seed)
        self.forced_spans = forced_spans
        #: Rows that share one prompt attend to one copy of its cache (`shared_prefix_attention`).
        self.shared_kv = share_prefix and shared_attention
        self._spans: dict[tuple[str, str, tuple[str, ...]], list[int]] = {}  # rows of a group meet the same texts
        params = inspect.signature(model.forward).parameters
        self.cache_kw = "cache" if "cache" in params else "past_key_values"
        self.model_key = _model_key(model) if prefix_cache is not None else None
        self.vocab_size = int(model.get_output_embeddings().weight.shape[0])
        self._vocab: Any = None

    # ---------------------------------------------------------------- forward passes

    def _forward(self, ids: torch.Tensor, cache: Any, delta: torch.Tensor | None = None,
                 attention_mask: torch.Tensor | None = None, position_ids: torch.Tensor | None = None,
                 shared_prefix: SharedPrefix | None = None) -> tuple[torch.Tensor, Any]:
        """Run `ids` [rows, n] after `cache` (and `shared_prefix`, where the rows share one); the logits of the last
        position [rows, vocab] and the cache."""
        kwargs: dict[str, Any] = {self.cache_kw: cache, "use_cache": True, "logits_to_keep": 1}
        if shared_prefix is not None:
            kwargs["shared_prefix"] = shared_prefix
        if attention_mask is not None:
            kwargs["attention_mask"] = attention_mask.to(self.device)
            kwargs["position_ids"] = position_ids.to(self.device)
        ids = ids.to(self.device)
        if delta is not None:
            embeds = self.model.get_input_embeddings()(ids)
            kwargs["inputs_embeds"] = embeds + delta.to(device=embeds.device, dtype=embeds.dtype).unsqueeze(0)
        else:
            kwargs["input_ids"] = ids
        out = self.model(**kwargs)
        new_cache = getattr(out, "cache", None)
        if new_cache is None:
            new_cache = out.past_key_values
        return out.logits[:, -1, :].float(), new_cache

    def _new_cache(self) -> Any:
        return DynamicCache(config=self.model.config)

    def _prefill(self, ids: list[int], delta: torch.Tensor | None, start: Any) -> tuple[torch.Tensor, Any]:
        cache = _fork(start) if start is not None else self._new_cache()
        return self._forward(torch.tensor([ids], dtype=torch.long), cache, delta)

    def _scene_cache(self, scene_ids: list[int], delta: torch.Tensor | None, key: tuple[Any, ...],
                     local: PrefixCache) -> Any:
        """The cache after a prompt's scene part: from this call's or the caller's `PrefixCache`, else computed."""
        if not self.share_prefix:
            return self._prefill(scene_ids, delta, None)[1]
        cache = local.get(key)
        if cache is None and self.prefix_cache is not None:
            cache = self.prefix_cache.get(self.model_key + key)
            if cache is None:
                cache = self._prefill(scene_ids, delta, None)[1]
                self.prefix_cache.put(self.model_key + key, cache)
        if cache is None:
            cache = self._prefill(scene_ids, delta, None)[1]
        local.put(key, cache)
        return cache

    def _run_prompt(self, prompt: _Prompt, scenes: PrefixCache, done: dict[Any, Any]) -> tuple[torch.Tensor, Any]:
        """The logits and cache after a prompt and its forced prefix: its scene part (shared), then the rest."""
        if self.share_prefix and prompt.key in done:
            return done[prompt.key]
        n, delta = len(prompt.scene_ids), prompt.delta
        rest = prompt.task_ids + prompt.forced_ids
        if not prompt.scene_ids:
            result = self._prefill(rest, None if delta is None else _pad_rows(delta, len(rest)), None)
        else:
            scene = self._scene_cache(prompt.scene_ids, None if delta is None else delta[:n], prompt.scene_key, scenes)
            result = self._prefill(rest, None if delta is None else _pad_rows(delta[n:], len(rest)), scene)
        if self.share_prefix:
            done[prompt.key] = result
        return result

    # ---------------------------------------------------------------- the decode

    def run(self, prompts: list[str], forced: list[str | None], names: list[SceneNames | None],
            deltas: list[torch.Tensor | None], *, num_samples: int, batch_size: int,
            relevance: list[RelevanceTable | None] | None = None) -> list[Completion]:
        encoded: list[_Prompt] = []
        for index, (prompt, prefix, delta) in enumerate(zip(prompts, forced, deltas, strict=True)):
            scene_ids, task_ids = self._split(prompt)
            forced_ids = _encode(self.tokenizer, prefix or "")
            if not scene_ids and not task_ids and not forced_ids:
                raise ValueError("empty prompt: nothing to condition on")
            n = len(scene_ids) + len(task_ids)
            if delta is not None and (delta.dim() != 2 or delta.shape[0] != n):
                raise ValueError(f"prompt_embeds[{index}] has shape {tuple(delta.shape)}, the prompt {n} tokens")
            scene_key = (tuple(scene_ids), _delta_key(None if delta is None else delta[:len(scene_ids)]))
            key = (*scene_key, tuple(task_ids), tuple(forced_ids), _delta_key(delta))
            encoded.append(_Prompt(scene_ids, task_ids, forced_ids, prefix or "", delta, scene_key, key))

        rows: list[_Row] = []
        for index, prompt in enumerate(encoded):
            copies = [num_samples] if self.greedy else [1] * num_samples  # greedy samples: decoded once
            for sample, count in enumerate(copies):
                generator = None
                if not self.greedy:
                    generator = torch.Generator().manual_seed(_row_seed(self.seed, index, sample))
                rows.append(_Row(index, prompt.scene_ids + prompt.task_ids, prompt.forced_ids, prompt.prefix,
                                 names[index], generator, copies=count,
                                 relevance=None if relevance is None else relevance[index]))
        if self.max_new_tokens > 0:
            constraint = None
            if self.follow_format or any(r.names is not None for r in rows):
                starts = [min(len(r.prompt_ids), _NAME_TAIL) for r in rows]
                constraint = OutputConstraint(self.tokenizer, starts, [r.names for r in rows], stops=self.stops,
                                              follow_format=self.follow_format)
                if self.follow_format:
                    self._vocab = _vocabulary(self.tokenizer)
            scenes = PrefixCache(max_entries=4)  # this call's scene caches
            for start, stop in self._batches(rows, batch_size):
                batch = rows[start:stop]
                done: dict[Any, Any] = {}  # the batch's prompts, each run once
                for row in batch:
                    row.logits, row.cache = self._run_prompt(encoded[row.prompt], scenes, done)
                del done
                self._decode(batch, list(range(start, stop)), constraint)
        out = []
        for row in rows:
            completion = _completion(self.tokenizer, row.prompt_ids, row.forced_ids, row.prefix, row.gen,
                                     row.finished)
            out.extend([completion] * row.copies)
        return out

    def _batches(self, rows: list[_Row], batch_size: int) -> list[tuple[int, int]]:
        """Row ranges decoded together, `batch_size` rows at most. Several samples of a prompt are kept in batches
        of their own, so that they attend to one copy of it (`shared_prefix_attention`); otherwise rows in order."""
        if not self.shared_kv or self.greedy or len({r.prompt for r in rows}) == len(rows):
            return [(start, min(start + batch_size, len(rows))) for start in range(0, len(rows), batch_size)]
        out, start = [], 0
        while start < len(rows):
            stop = start
            while stop < len(rows) and stop - start < batch_size and rows[stop].prompt == rows[start].prompt:
                stop += 1
            out.append((start, stop))
            start = stop
        return out

    def _split(self, prompt: str) -> tuple[list[int], list[int]]:
        """The prompt's ids as `encode_prompt` makes them, split into its scene part and the rest."""
        if not prompt:
            return [], []
        try:
            scene, task = split_prompt(prompt)
        except ValueError:
            return [], _encode(self.tokenizer, prompt)
        return _encode(self.tokenizer, scene), _encode(self.tokenizer, task)

    def _done(self, row: _Row) -> bool:
        return row.finished or len(row.gen) >= self.max_new_tokens

    def _decode(self, rows: list[_Row], indices: list[int], constraint: OutputConstraint | None) -> None:
        """Decode `rows` (their prompts already run) to the end, in one batched forward per step."""
        active = []
        for row, index in zip(rows, indices, strict=True):
            self._advance(row, index, constraint)
            if not self._done(row):
                active.append((row, index))
        if len(active) == 1:
            row, index = active[0]
            cache = _fork(row.cache)
            while not self._done(row):
                row.logits, cache = self._forward(torch.tensor([row.gen[-row.unfed:]]), cache)
                row.unfed = 0
                self._advance(row, index, constraint)
        elif active:
            self._decode_batched(active, constraint)
        for row in rows:
            row.cache = row.logits = None

    def _decode_batched(self, active: list[tuple[_Row, int]], constraint: OutputConstraint | None) -> None:
        """Several rows in one cache: their prompt caches left-padded to one length, then each step every row feeds
        its pending tokens (right-aligned, padded on the left); padding is masked out and takes no position.
        A cache with other layers than plain growing ones (sliding windows) is decoded row by row."""
        if any(type(layer).__name__ != "DynamicLayer" for layer in active[0][0].cache.layers):
            for row, index in active:
                self._decode([row], [index], constraint)
            return
        lengths = [r.cache.get_seq_length() for r, _ in active]
        caches = [r.cache for r, _ in active]
        prefix = None
        if self.shared_kv and all(c is caches[0] for c in caches) and supports_shared_prefix(self.model):
            # samples of one prompt: its cache stays one copy, the batch's cache holds what the rows write
            prefix = SharedPrefix.of_cache(caches[0])
            cache = self._new_cache()
            real = torch.zeros((len(active), 0), dtype=torch.bool)
        else:
            width = max(lengths)
            cache = _fork(caches[0])
            for layer_index, layer in enumerate(cache.layers):
                keys = [c.layers[layer_index].keys for c in caches]
                values = [c.layers[layer_index].values for c in caches]
                layer.keys = _left_pad(keys, width)
                layer.values = _left_pad(values, width)
            real = torch.zeros((len(active), width), dtype=torch.bool)
            for i, n in enumerate(lengths):
                real[i, width - n:] = True
        positions = torch.tensor(lengths, dtype=torch.long)
        with use_shared_prefix(self.model) if prefix is not None else contextlib.nullcontext():
            self._decode_steps(active, constraint, cache, real, positions, prefix)

    def _decode_steps(self, active: list[tuple[_Row, int]], constraint: OutputConstraint | None, cache: Any,
                      real: torch.Tensor, positions: torch.Tensor, prefix: SharedPrefix | None) -> None:
        """The steps of `_decode_batched`: every row feeds its pending tokens, the finished rows leave."""
        while active:
            steps = max(r.unfed for r, _ in active)
            ids = torch.full((len(active), steps), self.pad, dtype=torch.long)
            new_real = torch.zeros((len(active), steps), dtype=torch.bool)
            pos = torch.zeros((len(active), steps), dtype=torch.long)
            for i, (row, _) in enumerate(active):
                ids[i, steps - row.unfed:] = torch.tensor(row.gen[-row.unfed:], dtype=torch.long)
                new_real[i, steps - row.unfed:] = True
                pos[i, steps - row.unfed:] = positions[i] + torch.arange(row.unfed)
                pos[i, :steps - row.unfed] = positions[i]
                positions[i] += row.unfed
            real = torch.cat([real, new_real], dim=1)
            logits, cache = self._forward(ids, cache, attention_mask=real.long(), position_ids=pos,
                                          shared_prefix=prefix)
            keep = []
            for i, (row, index) in enumerate(active):
                row.logits, row.unfed = logits[i:i + 1], 0
                self._advance(row, index, constraint)
                if not self._done(row):
                    keep.append(i)
            if len(keep) < len(active):
                active = [active[i] for i in keep]
                if keep:
                    select = torch.tensor(keep, dtype=torch.long)
                    cache.batch_select_indices(select.to(self.device))
                    real, positions = real[select], positions[select]
                    start = int(real.any(dim=0).nonzero()[0])  # columns no row attends to any more
                    if start:
                        real = real[:, start:]
                        for layer in cache.layers:
                            layer.keys, layer.values = layer.keys[:, :, start:], layer.values[:, :, start:]

    def _advance(self, row: _Row, index: int, constraint: OutputConstraint | None) -> None:
        """Write what row `row` can write before its next forward: the tokens the masks fix (a single allowed
        token, a fixed span), and the model's choice while its logits are fresh (nothing pending)."""
        while not self._done(row):
            allowed = None
            step = None
            if constraint is not None:
                tail = row.prompt_ids[-_NAME_TAIL:]
                ids = torch.tensor(tail + row.forced_ids + row.gen, dtype=torch.long)
                step, decisions = constraint.decisions(index, ids)
                allowed = allowed_mask(decisions, self.vocab_size)
            forced = self._forced(row, step, allowed)
            if forced:
                for token in forced[: self.max_new_tokens - len(row.gen)]:
                    row.gen.append(token)
                    row.unfed += 1
                    if token in self.stop_set:
                        row.finished = True
                        break
                continue
            if row.unfed:
                return
            token = self._choose(row, allowed)
            row.gen.append(token)
            row.unfed = 1
            row.finished = token in self.stop_set

    def _forced(self, row: _Row, step: FormatStep | None, allowed: torch.Tensor | None) -> list[int]:
        """The tokens that come next whatever the model's scores: the only allowed token, or a fixed span."""
        if allowed is None:
            return []
        if int(allowed.sum()) == 1:
            return [int(allowed.nonzero()[0])]
        if not self.forced_spans or step is None or step.free is not None or step.stop or len(step.fixed) != 1:
            return []
        text = row.prefix + self.tokenizer.decode(row.gen, skip_special_tokens=True)
        fixed = step.fixed[0]
        key = (text[max(_context_start(text), 0):], fixed.text, fixed.after)
        span = self._spans.get(key)
        if span is None:
            span = self._spans[key] = forced_span(self.tokenizer, text, fixed.text, fixed.after, vocab=self._vocab)
        if span and not bool(allowed[span[0]]):
            return []
        return span

    def _tail(self, row: _Row) -> str:
        """The completion's text so far, its last tokens only (enough for the word being written)."""
        text = self.tokenizer.decode(row.gen[-_RELEVANCE_TAIL:], skip_special_tokens=True)
        return row.prefix + text if len(row.gen) < _RELEVANCE_TAIL else text

    def _choose(self, row: _Row, allowed: torch.Tensor | None) -> int:
        scores = row.logits[0].clone()
        if allowed is not None:
            scores[~allowed.to(scores.device)] = float("-inf")
        if row.relevance is not None:
            scores = fuse_relevance(scores, self._tail(row), row.relevance)
        if self.greedy:
            return int(torch.argmax(scores))
        scores = scores / self.temperature
        if self.top_p < 1.0:  # as transformers' TopPLogitsWarper: drop the least likely tokens outside top_p mass
            ordered, order = torch.sort(scores, descending=False)
            cumulative = ordered.softmax(dim=-1).cumsum(dim=-1)
            remove = cumulative <= (1 - self.top_p)
            remove[-1:] = False
            scores[order[remove]] = float("-inf")
        probs = torch.softmax(scores, dim=-1).cpu()
        return int(torch.multinomial(probs, 1, generator=row.generator))


def _left_pad(tensors: list[torch.Tensor], width: int) -> torch.Tensor:
    """[1, heads, n_i, dim] tensors stacked into [rows, heads, width, dim], each right-aligned (zeros before)."""
    first = tensors[0]
    out = first.new_zeros((len(tensors), first.shape[1], width, first.shape[3]))
    for i, t in enumerate(tensors):
        out[i, :, width - t.shape[2]:] = t[0]
    return out


def _context_start(text: str) -> int:
    """Where the text a span is tokenised after starts: its second-to-last line break (-1: the whole text)."""
    return text.rfind("\n", 0, max(text.rfind("\n"), 0))


def forced_span(tokenizer: Any, text: str, fixed: str, after: Sequence[str] = (), *, vocab: Any = None) -> list[int]:
    """The ids that write the start of `fixed` after `text` as tokenising the whole text writes them: the tokens
    of `text + fixed + x` that lie inside `fixed`, for every continuation `x` (`after` and `_PROBES`) alike, and
    only where that tokenisation has a token boundary at the end of `text`. Empty when there is none (a token
    runs across the start); short of `fixed`'s end where its last tokens could merge with what follows. The text
    before is tokenised from the start of its second-to-last line (pre-tokenisers split before a line break)."""
    if not fixed:
        return []
    texts = (vocab if vocab is not None else _vocabulary(tokenizer)).texts
    context = text[max(_context_start(text), 0):]
    probes = list(dict.fromkeys([*(a for a in after if a), *_PROBES]))
    encoded = tokenizer([context + fixed + p for p in probes], add_special_tokens=False)["input_ids"]
    common: list[int] | None = None
    for ids in encoded:
        at, written = 0, 0
        while written < len(context) and at < len(ids):
            written += len(texts[ids[at]])
            at += 1
        if written != len(context) or "".join(texts[i] for i in ids[:at]) != context:
            return []  # no token boundary where `fixed` starts (or tokens that are no whole characters)
        span: list[int] = []
        written = 0
        for token in ids[at:]:
            piece = texts[token]
            if not piece or not fixed.startswith(piece, written):
                break
            span.append(token)
            written += len(piece)
        if common is None:
            common = span
        else:
            n = 0
            while n < min(len(common), len(span)) and common[n] == span[n]:
                n += 1
            common = common[:n]
        if not common:
            return []
    return common or []


def generate_one(model: Any, tokenizer: Any, prompt: str, **kwargs: Any) -> Completion:
    """`generate` for a single prompt and a single completion."""
    kwargs.pop("num_samples", None)
    prefix = kwargs.pop("forced_prefix", None)
    return generate(model, tokenizer, [prompt], forced_prefixes=[prefix], **kwargs)[0]


__all__ = ["ENGINES", "Completion", "PrefixCache", "forced_span", "generate", "generate_one", "stop_token_ids"]
