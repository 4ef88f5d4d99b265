"""Benchmark: SFT training throughput with tasks packed per house against one task per row, in the same run.

Builds a tokenizer and a fresh tiny model from the first tasks of a training split, then runs the same
forward + backward + optimiser step over rows encoded without packing (`pack_tokens=0`, batch 1, no padding:
the baseline) and with packing at several row sizes, on the same houses. Prints tasks/s and row tokens/s and
the ratio to the baseline (the packed loss equals the per-task losses, so only speed differs).

    python benchmarks/sft_throughput.py --data data [--houses 15] [--rows 8] [--threads 2]
"""

from __future__ import annotations

import argparse
import collections
import statistics
import time
from itertools import islice
from pathlib import Path

import torch

from tgpo_embodied.policy import models
from tgpo_embodied.task import iter_tasks, write_json_atomic
from tgpo_embodied.training.data import PackedCollator, encode_tasks, tokenizer_corpus

REPO = Path(__file__).resolve().parents[1]


def tasks_per_second(model, collate, rows, optimiser) -> tuple[float, float]:
    """(tasks/s, row tokens/s) over `rows`, one optimiser step per row; the median of per-row rates."""
    task_rates, token_rates = [], []
    for row in rows:
        t0 = time.perf_counter()
        loss = model(**collate([row])).loss
        loss.backward()
        optimiser.step()
        optimiser.zero_grad()
        dt = time.perf_counter() - t0
        task_rates.append(max(row["segment_ids"]) / dt)
        token_rates.append(len(row["input_ids"]) / dt)
    return statistics.median(task_rates), statistics.median(token_rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default="data", help="built data folder (train.jsonl)")
    parser.add_argument("--houses", type=int, default=15, help="houses whose tasks are used")
    parser.add_argument("--rows", type=int, default=12, help="rows timed per setting")
    parser.add_argument("--packs", type=int, nargs="+", default=[1536, 2048, 3072, 4096])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "sft-throughput.json"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    by_house: dict[str, list] = collections.defaultdict(list)
    # a 20k build spreads each house's ~20 tasks over the whole file: read ~700 tasks per house wanted
    for task in islice(iter_tasks(Path(args.data) / "train.jsonl"), args.houses * 700):
        by_house[task.scene_ref or task.id].append(task)
    tasks = [t for group in list(by_house.values())[: args.houses] for t in group]
    tokenizer = models.train_tokenizer(tokenizer_corpus(tasks, len(tasks)))
    torch.manual_seed(0)
    model = models.build_tiny_model(tokenizer, seed=0)
    optimiser = torch.optim.AdamW(model.parameters(), lr=1e-4)
    collate = PackedCollator(pad_id=tokenizer.pad_token_id)
    results = []
    for pack in [0, *args.packs]:
        encoded = encode_tasks(tasks, tokenizer, max_length=max([*args.packs, 4096]), pack_tokens=pack)
        rows = encoded.rows[: args.rows * (4 if pack == 0 else 1)]
        rate, tokens = tasks_per_second(model, collate, rows, optimiser)
        results.append({"pack_tokens": pack, "rows": len(encoded.rows), "mean_row_tokens":
                        encoded.stats()["mean_row_tokens"], "tasks_per_s": rate, "row_tokens_per_s": tokens})
    base = results[0]["tasks_per_s"]
    print(f"\n{len(tasks)} tasks of {args.houses} houses, {args.threads} torch threads, medians per row\n")
    print("| pack_tokens | rows | mean row tokens | tasks/s | row tokens/s | tasks/s vs one task per row |")
    print("|---|---|---|---|---|---|")
    for r in results:
        name = "0 (one task per row)" if r["pack_tokens"] == 0 else str(r["pack_tokens"])
        print(f"| {name} | {r['rows']} | {r['mean_row_tokens']:.0f} | {r['tasks_per_s']:.2f} | "
              f"{r['row_tokens_per_s']:.0f} | {r['tasks_per_s'] / base:.2f}x |")
    write_json_atomic(Path(args.json), {"tasks": len(tasks), "threads": args.threads, "results": results})
    print(f"written {args.json}")


if __name__ == "__main__":
    main()
