"""Benchmark: decoding speed on CPU, today's `model.generate` (engine `hf`) against the fast loop (engine `fast`:
KV cache, spans the layout fixes in one forward pass, shared scene prefixes), in the same run.

For the shipped tiny checkpoint and for SmolLM2-135M (untrained for this task: its text is no plan, only its speed
counts), on prompts from real demo scenes (`TGPO_DEMO_DIR`, instruction "Make me a coffee.") and the example
scene, all under the output layout and the scene's names (`follow_format`, `scene_names`), greedy:

- old vs new: seconds per completion, generated tokens per second, forward passes, and whether the texts agree;
- the first instruction in a house (a fresh `PrefixCache`) against a later one with its scene prefix cached (the
  same instruction again, so that both write the same completion): seconds per completion and for the prompt
  alone (`max_new_tokens=1`);

and for the example scene's prompt and the last demo scene's, a group of 10 sampled completions (the RL issue's
group): old, new with the scene and prompt run once for the group (shared), new with every sample running its own
prompt (not shared), the shared group with a copy of the prompt's cache per row (how samples attended before
`shared_prefix_attention`; the texts must agree), and the shared group one row at a time instead of batched.
Medians over `--repeats`; ratios of the same run.

    python benchmarks/decoding.py [--threads 2] [--repeats 3] [--smollm2-repeats 1] [--demo-scenes 2]
                                  [--max-new-tokens 200] [--samples 10] [--no-smollm2]
                                  [--json benchmarks/results/decoding.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path
from typing import Any

import torch

from scenes.reader import load_scene
from tgpo_embodied.demo_tasks import DEFAULT_DEMO_DIR
from tgpo_embodied.policy.generation import PrefixCache, generate
from tgpo_embodied.policy.models import ModelUnavailable, load_model
from tgpo_embodied.policy.name_constraint import SceneNames
from tgpo_embodied.policy.prompt import build_prompt, encode_prompt, split_prompt
from tgpo_embodied.task import write_json_atomic

REPO = Path(__file__).resolve().parents[1]
INSTRUCTION = "Make me a coffee."


class _Forwards:
    """Counts the model's forward passes (one per `model(...)` call, in either engine)."""

    def __init__(self, model: Any) -> None:
        self.count = 0
        self._handle = model.register_forward_pre_hook(self._hook)

    def _hook(self, *_: Any) -> None:
        self.count += 1


def _scenes(demo_dir: Path, count: int) -> list[tuple[str, Any]]:
    scenes = [("example coffee_scene", load_scene(REPO / "examples" / "coffee_scene.json"))]
    found = sorted((demo_dir / "scenes").glob("*.json")) if (demo_dir / "scenes").is_dir() else []
    paths = sorted(found, key=lambda p: (p.stat().st_size, p.name))[:count]  # the smallest houses: a short run
    if count and not paths:
        print(f"no demo scenes in {demo_dir} (set TGPO_DEMO_DIR): the example scene only")
    return scenes + [(f"demo {p.stem}", load_scene(p)) for p in paths]


def _timed(forwards: _Forwards, call: Any) -> tuple[float, int, list[Any]]:
    before = forwards.count
    start = time.perf_counter()
    out = call()
    return time.perf_counter() - start, forwards.count - before, out


def _median(values: list[float]) -> float:
    return statistics.median(values)


def _greedy(model: Any, tokenizer: Any, label: str, scene: Any, args: argparse.Namespace, repeats: int,
            forwards: _Forwards) -> dict[str, Any]:
    """Old vs new on one prompt, and the new loop's first instruction in the house vs one with the scene cached."""
    prompt = build_prompt(INSTRUCTION, scene, tokenizer)
    kwargs = {"max_new_tokens": args.max_new_tokens, "scene_names": [SceneNames.of_scene(scene)],
              "follow_format": True}
    times: dict[str, list[float]] = {k: [] for k in ("old", "new", "cached", "prompt_first", "prompt_cached")}
    counts: dict[str, int] = {}
    tokens: dict[str, int] = {}
    texts: dict[str, str] = {}
    for _ in range(repeats):
        for key, engine in (("old", "hf"), ("new", "fast")):
            cache = PrefixCache() if key == "new" else None
            extra = {"prefix_cache": cache} if cache is not None else {}
            seconds, n, (completion,) = _timed(forwards, lambda e=engine, x=extra: generate(
                model, tokenizer, prompt, engine=e, **kwargs, **x))
            times[key].append(seconds)
            counts[key], tokens[key], texts[key] = n, len(completion.generated_ids), completion.text
            if key == "new":  # a later instruction in the same house: the scene prefix is in the cache
                seconds, n, (completion,) = _timed(forwards, lambda c=cache: generate(
                    model, tokenizer, prompt, prefix_cache=c, **kwargs))
                times["cached"].append(seconds)
                counts["cached"], tokens["cached"] = n, len(completion.generated_ids)
        cache = PrefixCache()
        for key in ("prompt_first", "prompt_cached"):
            seconds, _, _ = _timed(forwards, lambda c=cache: generate(model, tokenizer, prompt, prefix_cache=c,
                                                                     **{**kwargs, "max_new_tokens": 1}))
            times[key].append(seconds)
    med = {k: _median(v) for k, v in times.items()}
    scene_tokens = len(tokenizer(split_prompt(prompt)[0], add_special_tokens=False)["input_ids"])
    return {"prompt": label, "prompt_tokens": len(encode_prompt(tokenizer, prompt)), "scene_tokens": scene_tokens,
            "repeats": repeats,
            "old_s": med["old"], "old_tokens": tokens["old"], "old_forwards": counts["old"],
            "old_tokens_per_s": tokens["old"] / med["old"],
            "new_s": med["new"], "new_tokens": tokens["new"], "new_forwards": counts["new"],
            "new_tokens_per_s": tokens["new"] / med["new"],
            "ratio_new_to_old": med["new"] / med["old"], "same_text": texts["old"] == texts["new"],
            "cached_s": med["cached"], "cached_forwards": counts["cached"],
            "ratio_cached_to_first": med["cached"] / med["new"],
            "prompt_first_s": med["prompt_first"], "prompt_cached_s": med["prompt_cached"]}


def _samples(model: Any, tokenizer: Any, label: str, scene: Any, args: argparse.Namespace, repeats: int,
             forwards: _Forwards) -> dict[str, Any]:
    """`args.samples` sampled completions of one prompt: old, new shared, new not shared, new shared row by row."""
    prompt = build_prompt(INSTRUCTION, scene, tokenizer)
    kwargs = {"max_new_tokens": args.sample_tokens, "scene_names": [SceneNames.of_scene(scene)],
              "follow_format": True, "greedy": False, "temperature": 1.0, "num_samples": args.samples, "seed": 0}
    variants = {"old": {"engine": "hf", "batch_size": args.samples},
                "new_shared": {"batch_size": args.samples},
                "new_not_shared": {"batch_size": args.samples, "share_prefix": False},
                "new_copied_kv": {"batch_size": args.samples, "shared_attention": False},
                "new_shared_batch1": {"batch_size": 1}}
    times: dict[str, list[float]] = {k: [] for k in variants}
    out: dict[str, Any] = {"prompt": label, "samples": args.samples, "max_new_tokens": args.sample_tokens,
                           "repeats": repeats}
    texts: dict[str, list[str]] = {}
    for _ in range(repeats):
        for key, extra in variants.items():
            seconds, n, completions = _timed(forwards, lambda x=extra: generate(model, tokenizer, prompt,
                                                                                **kwargs, **x))
            times[key].append(seconds)
            texts[key] = [c.text for c in completions]
            out[f"{key}_forwards"] = n
            out[f"{key}_tokens"] = sum(len(c.generated_ids) for c in completions)
    same = texts["new_shared"] == texts["new_copied_kv"]
    for key in variants:
        out[f"{key}_s"] = _median(times[key])
        out[f"{key}_tokens_per_s"] = out[f"{key}_tokens"] / out[f"{key}_s"]
    for key in ("new_shared", "new_not_shared", "new_copied_kv", "new_shared_batch1"):
        out[f"ratio_{key}_to_old"] = out[f"{key}_s"] / out["old_s"]
    out["ratio_shared_to_not_shared"] = out["new_shared_s"] / out["new_not_shared_s"]
    out["ratio_shared_to_copied_kv"] = out["new_shared_s"] / out["new_copied_kv_s"]
    out["same_as_copied_kv"] = same
    return out


def measure(name: str, model: Any, tokenizer: Any, scenes: list[tuple[str, Any]], args: argparse.Namespace,
            repeats: int) -> dict[str, Any]:
    model.eval()
    forwards = _Forwards(model)
    warm = build_prompt(INSTRUCTION, scenes[0][1], tokenizer)  # token tables, masks, allocator: not timed
    for engine in ("hf", "fast"):
        generate(model, tokenizer, warm, engine=engine, max_new_tokens=4, follow_format=True,
                 scene_names=[SceneNames.of_scene(scenes[0][1])])
    greedy = []
    for label, scene in scenes:
        row = _greedy(model, tokenizer, label, scene, args, repeats, forwards)
        greedy.append(row)
        print(f"  {name} {label}: old {row['old_s']:.2f} s, new {row['new_s']:.2f} s, "
              f"cached {row['cached_s']:.2f} s", flush=True)
    samples = []
    for label, scene in scenes[:1] + scenes[1:][-1:]:   # the example house and the last demo house
        row = _samples(model, tokenizer, label, scene, args, repeats, forwards)
        samples.append(row)
        print(f"  {name} {args.samples} samples, {label}: old {row['old_s']:.2f} s, new shared "
              f"{row['new_shared_s']:.2f} s", flush=True)
    forwards._handle.remove()
    return {"model": name, "greedy": greedy, "samples": samples}


def _print(results: list[dict[str, Any]], args: argparse.Namespace) -> None:
    print(f"\ngreedy, max_new_tokens {args.max_new_tokens}, {args.threads} torch threads; "
          "old = model.generate, new = fast loop; first = a fresh PrefixCache, cached = the scene prefix cached\n")
    print("| model | prompt | prompt tok | old s | new s | new/old | old tok/s | new tok/s | forwards old/new | "
          "same text | cached s | cached/first | prompt-only s first/cached |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        for g in r["greedy"]:
            print(f"| {r['model']} | {g['prompt']} | {g['prompt_tokens']} | {g['old_s']:.2f} | {g['new_s']:.2f} | "
                  f"{g['ratio_new_to_old']:.2f} | {g['old_tokens_per_s']:.1f} | {g['new_tokens_per_s']:.1f} | "
                  f"{g['old_forwards']}/{g['new_forwards']} | {'yes' if g['same_text'] else 'no'} | "
                  f"{g['cached_s']:.2f} | {g['ratio_cached_to_first']:.2f} | "
                  f"{g['prompt_first_s']:.2f}/{g['prompt_cached_s']:.2f} |")
    print(f"\n{args.samples} sampled completions of one prompt (temperature 1), seconds per group "
          "(tokens/s of all rows)\n")
    print("| model | prompt | max new | old | new shared | new not shared | new, a cache copy per row | "
          "new shared, batch 1 | shared/old | shared/not shared | shared/copy per row | same texts |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r, s in ((result, row) for result in results for row in result["samples"]):
        cells = " | ".join(f"{s[k + '_s']:.2f} ({s[k + '_tokens_per_s']:.0f})"
                           for k in ("old", "new_shared", "new_not_shared", "new_copied_kv", "new_shared_batch1"))
        print(f"| {r['model']} | {s['prompt']} | {s['max_new_tokens']} | {cells} | "
              f"{s['ratio_new_shared_to_old']:.2f} | {s['ratio_shared_to_not_shared']:.2f} | "
              f"{s['ratio_shared_to_copied_kv']:.2f} | {'yes' if s['same_as_copied_kv'] else 'no'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of each measurement, tiny model (median)")
    parser.add_argument("--smollm2-repeats", type=int, default=1, help="repeats for SmolLM2-135M (default 1)")
    parser.add_argument("--demo-scenes", type=int, default=2,
                        help="demo scenes besides the example one, the smallest first (tiny model)")
    parser.add_argument("--smollm2-demo-scenes", type=int, default=1, help="demo scenes for SmolLM2-135M")
    parser.add_argument("--max-new-tokens", type=int, default=200)
    parser.add_argument("--samples", type=int, default=10, help="sampled completions of one prompt (a group)")
    parser.add_argument("--sample-tokens", type=int, default=None,
                        help="max_new_tokens of the sampled group (default: --max-new-tokens, 64 for SmolLM2)")
    parser.add_argument("--tiny", default=str(REPO / "checkpoints" / "tgpo-tiny-sft"), help="tiny checkpoint")
    parser.add_argument("--no-smollm2", action="store_true", help="the tiny checkpoint only")
    parser.add_argument("--demo-dir", default=None, help="TGPO demo folder (default: $TGPO_DEMO_DIR or beside the "
                                                         "checkout)")
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "decoding.json"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    demo_dir = Path(args.demo_dir or os.environ.get("TGPO_DEMO_DIR") or DEFAULT_DEMO_DIR)
    sample_tokens = args.sample_tokens
    results = []
    tiny = load_model(args.tiny)
    args.sample_tokens = sample_tokens or args.max_new_tokens
    results.append(measure("tgpo-tiny-sft", tiny.model, tiny.tokenizer, _scenes(demo_dir, args.demo_scenes), args,
                           args.repeats))
    if not args.no_smollm2:
        try:
            smollm2 = load_model("smollm2-135m")
        except ModelUnavailable as err:
            print(f"SmolLM2-135M skipped: {err}")
        else:
            args.sample_tokens = sample_tokens or 64
            results.append(measure("smollm2-135m", smollm2.model, smollm2.tokenizer,
                                   _scenes(demo_dir, args.smollm2_demo_scenes), args, args.smollm2_repeats))
    args.sample_tokens = sample_tokens
    _print(results, args)
    write_json_atomic(Path(args.json), {"threads": args.threads, "max_new_tokens": args.max_new_tokens,
                                        "instruction": INSTRUCTION, "results": results})
    print(f"written {args.json}")


if __name__ == "__main__":
    main()
