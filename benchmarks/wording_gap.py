"""Benchmark: how much of a policy's test-split failure is the unseen wording, and how much the unseen houses.

The test split's instructions use template families that training never sees (`data/wording.py`). This
draws as many new tasks on the test split's own houses, worded with the training templates
(`data.probes.retemplated_tasks`), and evaluates each policy on both sets with the same verifier. The
reference oracle runs on the new set too, to show that every drawn task can be done (its SR should be
100%). The ratio `test / train wording` is the share of the same-houses SR that survives the wording
change; the intent table shows which instructions break.

    python benchmarks/wording_gap.py --policy default [--policy runs/other/final ...] --data data
                                     [--split test_easy.jsonl] [--limit 146] [--seed 0]
                                     [--json benchmarks/results/wording-gap.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from task_args import add_task_arguments, load_split
from tqdm import tqdm

from planner.verifier import Verifier
from tgpo_embodied.data.probes import retemplated_tasks, sr_by_intent
from tgpo_embodied.evaluation import evaluate
from tgpo_embodied.policy.choice import PolicyChoiceError, make_policy
from tgpo_embodied.task import write_json_atomic

REPO = Path(__file__).resolve().parents[1]


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else 0.0


def gap_table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown: SR (feasible) on the test wording and on the training wording over the same houses, and their
    ratio, one row per policy."""
    lines = ["| policy | test wording SR | training wording, same houses SR | test / training wording |",
             "|---|---|---|---|"]
    for name, r in results.items():
        test, train = r["test"], r["train_wording"]
        ratio = f"{test['sr'] / train['sr']:.2f}x" if train["sr"] else "-"
        lines.append(f"| {name} | {100 * test['sr']:.1f}% ({100 * test['feasibility']:.1f}% feasible) | "
                     f"{100 * train['sr']:.1f}% ({100 * train['feasibility']:.1f}% feasible) | {ratio} |")
    return "\n".join(lines)


def intent_table(test: dict[str, dict[str, float]], train: dict[str, dict[str, float]]) -> str:
    """Markdown: SR per intent on both wordings (one policy)."""
    lines = ["| category: intent | test wording (n, SR) | training wording (n, SR) |", "|---|---|---|"]
    for name in sorted(set(test) | set(train), key=lambda n: -(test.get(n, {}).get("n", 0))):
        cells = [f"{row['n']}, {100 * row['sr']:.0f}%" if row else "-" for row in (test.get(name), train.get(name))]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def _run(policy: Any, tasks: list, verifier: Verifier, label: str) -> tuple[dict[str, float], dict]:
    with tqdm(total=len(tasks), desc=label, unit="task", file=sys.stderr) as bar:
        records = evaluate(tasks, policy, verifier, (0,), progress=bar)
    summary = {"n": len(records), "sr": _mean([r.sr for r in records]),
               "feasibility": _mean([r.s_feas for r in records])}
    return summary, sr_by_intent(records, tasks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", action="append", help="checkpoint directory or 'default' (repeatable)")
    add_task_arguments(parser, limit=None, json_default=REPO / "benchmarks" / "results" / "wording-gap.json")
    parser.add_argument("--seed", type=int, default=0, help="seed of the drawn training-wording tasks")
    args = parser.parse_args()
    tasks = load_split(args, "wording_gap")
    probe = retemplated_tasks(tasks, split="train", seed=args.seed)
    results: dict[str, dict[str, Any]] = {}
    with Verifier() as verifier:
        oracle, _ = _run(make_policy("reference", verifier), probe, verifier, "reference, training wording")
        for spec in args.policy or ["default"]:
            try:
                policy = make_policy(spec, verifier)
            except PolicyChoiceError as err:
                raise SystemExit(f"wording_gap: {err}") from None
            test, test_intents = _run(policy, tasks, verifier, f"{policy.name}, test wording")
            train, train_intents = _run(policy, probe, verifier, f"{policy.name}, training wording")
            results[spec] = {"test": test, "train_wording": train, "intents": {"test": test_intents,
                                                                               "train_wording": train_intents}}
    print(f"\n{len(tasks)} tasks of {args.split} and {len(probe)} drawn on the same houses with the training "
          f"templates (seed {args.seed}); the reference oracle solves {100 * oracle['sr']:.1f}% of the drawn ones\n")
    print(gap_table(results))
    first = next(iter(results))
    print(f"\nby intent, {first}:\n")
    print(intent_table(results[first]["intents"]["test"], results[first]["intents"]["train_wording"]))
    if args.json:
        write_json_atomic(args.json, {"split": args.split, "tasks": len(tasks), "drawn": len(probe),
                                      "seed": args.seed, "reference_on_drawn": oracle, "results": results})
        print(f"\nresults {args.json}")


if __name__ == "__main__":
    main()
