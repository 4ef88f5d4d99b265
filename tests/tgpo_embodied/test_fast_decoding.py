"""The `fast` decoding engine (`generation`): the same greedy text as `model.generate` token by token, fixed spans in
the whole-text tokenisation, forced prefixes, seeded sampling, shared scene prefixes, the cross-call prefix cache and
the prompt-embedding hook. The example scene, its reference output and a tokenizer trained on them come from
conftest.py; the shipped checkpoint tests skip in a checkout without it."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import torch

from tgpo_embodied.demo_tasks import demo_tasks
from tgpo_embodied.policy.format_constraint import format_step
from tgpo_embodied.policy.generation import PrefixCache, forced_span, generate
from tgpo_embodied.policy.models import build_tiny_model, cache_dir, load_model, load_tokenizer
from tgpo_embodied.policy.name_constraint import SceneNames
from tgpo_embodied.policy.prompt import build_prompt, encode_completion, split_prompt
from tgpo_embodied.task import load_tasks

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "checkpoints" / "tgpo-tiny-sft"
SMALL = {"hidden_size": 32, "num_hidden_layers": 2, "num_attention_heads": 2, "num_key_value_heads": 1,
         "intermediate_size": 64, "max_position_embeddings": 2048}
TRACE = "### Task Decomposition ###\n1. Pick_up_mug_12_from_kitchen_counter_4\n2. Hand_over_mug_12_to_person_0\n"
needs_shipped = pytest.mark.skipif(not (SHIPPED / "config.json").is_file(), reason="no shipped checkpoint")


@pytest.fixture(scope="module")
def model(tokenizer):
    return build_tiny_model(tokenizer, **SMALL)


@pytest.fixture(scope="module")
def prompts(scene, tokenizer):
    return [build_prompt(i, scene, tokenizer) for i in ("bring me the mug", "Turn on the floor lamp.")]


def _ids(completions):
    return [c.generated_ids for c in completions]


# --------------------------------------------------------------------------- fixed spans

def _tokenizers(tokenizer):
    yield "test tokenizer", tokenizer
    if (SHIPPED / "tokenizer.json").is_file():
        yield "shipped", load_tokenizer(SHIPPED)
    smollm2 = cache_dir() / "smollm2-135m"
    if (smollm2 / "tokenizer.json").is_file():
        yield "smollm2-135m", load_tokenizer(smollm2)


def test_a_fixed_span_is_written_in_the_tokens_of_the_whole_text(tokenizer, reference):
    """Along a reference output, wherever the layout fixes the next text, the span forced there is exactly the
    next ids of the whole output's tokenisation (how SFT tokenised its targets), and spans cover much of it."""
    for name, tok in _tokenizers(tokenizer):
        ids = encode_completion(tok, reference)
        forced = 0
        k = 0
        while k < len(ids):
            text = tok.decode(ids[:k], skip_special_tokens=True)
            step = format_step(text)
            assert step is not None, (name, text[-60:])
            span = []
            if len(step.fixed) == 1:
                span = forced_span(tok, text, step.fixed[0].text, step.fixed[0].after)
                assert span == ids[k:k + len(span)], (name, text[-60:], [tok.decode([i]) for i in span])
            forced += len(span)
            k += max(len(span), 1)
        assert forced > len(ids) / 4, (name, forced, len(ids))


# --------------------------------------------------------------------------- the same text as model.generate

def _shipped_tasks(demo_dir):
    tasks = load_tasks(ROOT / "examples" / "coffee_task.json")
    return tasks + demo_tasks(demo_dir)[:2]


def _divergence_is_a_tokenisation(tokenizer, fast, hf) -> bool:
    """Where two greedy decodings first differ, both wrote the start of the one text the layout fixed there, the
    fast one in the whole-text tokens: the same decision, written in other tokens."""
    k = next(i for i, (a, b) in enumerate(zip(fast.generated_ids, hf.generated_ids, strict=False)) if a != b)
    text = fast.forced_text + tokenizer.decode(list(fast.generated_ids[:k]), skip_special_tokens=True)
    step = format_step(text)
    if step is None or len(step.fixed) != 1:
        return False
    fixed = step.fixed[0]
    span = forced_span(tokenizer, text, fixed.text, fixed.after)
    ours, theirs = (tokenizer.decode([c.generated_ids[k]]) for c in (fast, hf))
    return bool(span) and span[0] == fast.generated_ids[k] and fixed.text.startswith(ours) and (
        fixed.text.startswith(theirs) or theirs.startswith(fixed.text))


@needs_shipped
def test_greedy_fast_decoding_writes_what_model_generate_writes(tgpo_demo_dir):
    """The shipped checkpoint on the example task and two real scenes: without fixed spans the fast loop writes
    the very ids of `model.generate` under the same masks; with them (the default) the same text, except where
    `model.generate` wrote a fixed text in tokens other than its whole-text tokenisation (the model is asked token
    by token there and may pick a shorter token), after which the two may differ."""
    checkpoint = load_model(SHIPPED)
    m, tok = checkpoint.model, checkpoint.tokenizer
    same_text = 0
    for task in _shipped_tasks(tgpo_demo_dir):
        prompt = build_prompt(task.instruction, task.scene, tok)
        kwargs = {"max_new_tokens": 480, "scene_names": [SceneNames.of_scene(task.scene)], "follow_format": True}
        (hf,) = generate(m, tok, prompt, engine="hf", **kwargs)
        (exact,) = generate(m, tok, prompt, forced_spans=False, **kwargs)
        (fast,) = generate(m, tok, prompt, **kwargs)
        assert exact.generated_ids == hf.generated_ids and exact.text == hf.text, task.id
        assert hf.finished and fast.finished, task.id
        if fast.text == hf.text:
            same_text += 1
        else:
            assert _divergence_is_a_tokenisation(tok, fast, hf), (task.id, fast.text, hf.text)
    assert same_text >= 1


def test_the_fast_loop_decodes_like_model_generate_on_a_small_model(model, tokenizer, scene, prompts):
    names = SceneNames.of_scene(scene)
    for kwargs in ({}, {"forced_prefixes": TRACE, "scene_names": [names] * 2, "follow_format": True}):
        hf = generate(model, tokenizer, prompts, engine="hf", max_new_tokens=40, **kwargs)
        fast = generate(model, tokenizer, prompts, forced_spans=False, max_new_tokens=40, **kwargs)
        assert _ids(fast) == _ids(hf) and [c.text for c in fast] == [c.text for c in hf]


# --------------------------------------------------------------------------- forced prefix

def test_a_forced_prefix_is_emitted_exactly_and_the_rest_generated(model, tokenizer, scene, prompts):
    prefix_ids = tuple(tokenizer(TRACE, add_special_tokens=False)["input_ids"])
    for greedy in (True, False):
        outs = generate(model, tokenizer, prompts[0], forced_prefixes=TRACE, greedy=greedy, num_samples=2,
                        max_new_tokens=30, seed=1, scene_names=[SceneNames.of_scene(scene)], follow_format=True)
        for c in outs:
            assert c.forced_ids == prefix_ids and c.forced_text == TRACE and c.text.startswith(TRACE)
            assert c.completion_ids[: len(prefix_ids)] == prefix_ids
            assert c.generated_ids and c.text == TRACE + c.generated_text
            assert len(c.generated_ids) == 30 or c.finished
    (none,) = generate(model, tokenizer, prompts[0], forced_prefixes=TRACE, max_new_tokens=0)
    assert none.generated_ids == () and none.text == TRACE and not none.finished


# --------------------------------------------------------------------------- sampling and shared prefixes

def test_seeded_sampling_is_reproducible_and_sharing_the_prefix_changes_nothing(model, tokenizer, scene, prompts):
    """Each sample draws from its own seeded generator and the prompt is always run as scene part then the rest,
    so sharing the scene (across prompts and samples) gives the very same completions as running every row's
    prompt on its own."""
    kwargs = {"greedy": False, "temperature": 1.5, "top_p": 0.95, "num_samples": 3, "max_new_tokens": 16,
              "scene_names": [SceneNames.of_scene(scene)] * 2, "follow_format": True}
    state = torch.get_rng_state()
    a = generate(model, tokenizer, prompts, seed=3, **kwargs)
    b = generate(model, tokenizer, prompts, seed=3, **kwargs)
    c = generate(model, tokenizer, prompts, seed=4, **kwargs)
    unshared = generate(model, tokenizer, prompts, seed=3, share_prefix=False, **kwargs)
    assert torch.equal(state, torch.get_rng_state())  # the global RNG is untouched
    assert len(a) == 6 and _ids(a) == _ids(b) == _ids(unshared)
    assert len(set(_ids(a))) > 1 and _ids(a) != _ids(c)
    assert split_prompt(prompts[0])[0] == split_prompt(prompts[1])[0]  # one house: one scene prefix


def test_greedy_batched_rows_match_single_rows(model, tokenizer, scene, prompts):
    names = [SceneNames.of_scene(scene)] * 2
    batched = generate(model, tokenizer, prompts, max_new_tokens=30, scene_names=names, follow_format=True)
    single = [generate(model, tokenizer, p, max_new_tokens=30, scene_names=[n], follow_format=True)[0]
              for p, n in zip(prompts, names, strict=True)]
    assert _ids(batched) == _ids(single)
    copies = generate(model, tokenizer, prompts[1], num_samples=3, max_new_tokens=30)
    assert len(copies) == 3 and len(set(_ids(copies))) == 1


def test_a_prefix_cache_hit_gives_the_same_greedy_text(model, tokenizer, scene, prompts):
    local = copy.deepcopy(model)
    cache = PrefixCache(max_entries=2)
    plain = generate(local, tokenizer, prompts, max_new_tokens=20)
    first = generate(local, tokenizer, prompts[0], max_new_tokens=20, prefix_cache=cache)
    assert (cache.hits, cache.misses, len(cache)) == (0, 1, 1)
    later = generate(local, tokenizer, prompts[1], max_new_tokens=20, prefix_cache=cache)
    assert (cache.hits, cache.misses) == (1, 1)
    assert _ids(first + later) == _ids(plain)
    with torch.no_grad():
        next(local.parameters()).mul_(1.0)  # weights changed in place (as by an optimiser step): a miss
    generate(local, tokenizer, prompts[1], max_new_tokens=1, prefix_cache=cache)
    assert (cache.hits, cache.misses, len(cache)) == (1, 2, 2)


# --------------------------------------------------------------------------- prompt embeddings

def test_a_zero_prompt_embedding_delta_is_no_delta_and_a_delta_keys_the_prefix_cache(model, tokenizer, prompts):
    hidden = model.get_input_embeddings().weight.shape[1]
    n = len(tokenizer(split_prompt(prompts[0])[0], add_special_tokens=False)["input_ids"])
    length = n + len(tokenizer(split_prompt(prompts[0])[1], add_special_tokens=False)["input_ids"])
    cache = PrefixCache()
    plain = generate(model, tokenizer, prompts[0], max_new_tokens=12)
    zero = generate(model, tokenizer, prompts[0], max_new_tokens=12, prompt_embeds=[torch.zeros(length, hidden)],
                    prefix_cache=cache)
    assert _ids(zero) == _ids(plain)
    generator = torch.Generator().manual_seed(0)
    on_task = torch.zeros(length, hidden)
    on_task[n:] = torch.randn(length - n, hidden, generator=generator)
    generate(model, tokenizer, prompts[0], max_new_tokens=1, prompt_embeds=[on_task], prefix_cache=cache)
    assert (cache.hits, cache.misses) == (1, 1)  # a delta on the task part only: the scene is a hit
    on_scene = torch.randn(length, hidden, generator=generator) * 4
    shifted = generate(model, tokenizer, prompts[0], max_new_tokens=12, prompt_embeds=[on_scene], prefix_cache=cache)
    assert (cache.hits, cache.misses, len(cache)) == (1, 2, 2)
    assert _ids(shifted) != _ids(plain)
    with pytest.raises(ValueError, match="prompt_embeds"):
        generate(model, tokenizer, prompts[0], max_new_tokens=1, prompt_embeds=[torch.zeros(3, hidden)])
    with pytest.raises(ValueError, match="engine='fast'"):
        generate(model, tokenizer, prompts[0], max_new_tokens=1, engine="hf", prompt_embeds=[on_scene])


# --------------------------------------------------------------------------- one copy of a shared prompt

def test_shared_prefix_attention_equals_attention_over_each_rows_copy():
    """Scores against one prefix copy and the rows' own (padded, masked) suffixes, one softmax over both: the
    attention SDPA computes over every row's whole key sequence."""
    from types import SimpleNamespace

    from tgpo_embodied.policy.shared_prefix_attention import SharedPrefix, shared_prefix_attention

    torch.manual_seed(0)
    rows, heads, groups, dim, prefix_len, suffix_len, q_len = 3, 4, 2, 8, 11, 5, 2
    prefix_k, prefix_v = torch.randn(1, groups, prefix_len, dim), torch.randn(1, groups, prefix_len, dim)
    query = torch.randn(rows, heads, q_len, dim)
    key, value = torch.randn(rows, groups, suffix_len, dim), torch.randn(rows, groups, suffix_len, dim)
    pads = [0, 2, 1]                                   # left padding of each row's suffix
    allowed = torch.ones(rows, 1, q_len, suffix_len, dtype=torch.bool)
    for r, pad in enumerate(pads):
        allowed[r, :, :, :pad] = False
    allowed[:, :, 0, -1] = False                       # causal: the first new token does not see the second
    module = SimpleNamespace(layer_idx=0)
    got, _ = shared_prefix_attention(module, query, key, value, allowed, scaling=dim ** -0.5,
                                     shared_prefix=SharedPrefix((prefix_k,), (prefix_v,)))
    for r in range(rows):
        keys = torch.cat([prefix_k[0], key[r]], dim=1).repeat_interleave(heads // groups, dim=0)
        values = torch.cat([prefix_v[0], value[r]], dim=1).repeat_interleave(heads // groups, dim=0)
        mask = torch.cat([torch.ones(1, q_len, prefix_len, dtype=torch.bool), allowed[r]], dim=2)
        want = torch.nn.functional.scaled_dot_product_attention(query[r:r + 1], keys[None], values[None],
                                                                attn_mask=mask[None])
        assert torch.allclose(got[r], want[0].transpose(0, 1), atol=1e-5)


def test_samples_of_one_prompt_attend_to_one_copy_of_it_and_decode_the_same(model, tokenizer, scene, prompts,
                                                                            monkeypatch):
    from tgpo_embodied.policy import shared_prefix_attention as spa

    used = []
    of_cache = spa.SharedPrefix.of_cache
    monkeypatch.setattr(spa.SharedPrefix, "of_cache", staticmethod(lambda c: used.append(1) or of_cache(c)))
    kwargs = {"greedy": False, "temperature": 1.5, "num_samples": 5, "max_new_tokens": 24,
              "scene_names": [SceneNames.of_scene(scene)], "follow_format": True}
    shared = generate(model, tokenizer, [prompts[1]], seed=7, **kwargs)
    assert used, "the samples of one prompt were decoded over one copy of it"
    copied = generate(model, tokenizer, [prompts[1]], seed=7, share_prefix=False, **kwargs)
    assert _ids(shared) == _ids(copied) and len(set(_ids(shared))) > 1
    assert model.config._attn_implementation == "sdpa"    # switched back after the batch
