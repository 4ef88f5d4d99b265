"""Benchmark: where learned policies' predictions fail, by token class, with teacher forcing on test tasks.

For each checkpoint (the first is the baseline of the ratios) and the same tasks: argmax accuracy and mean
NLL of the reference completion's tokens, split into format tokens and the type and number of objects' first
and repeated mentions (`tgpo_embodied.policy.teacher_forcing`), and the share of first mentions right in every
token. One forward pass per task: a cheap signal of grounding while SR is still near 0.

    python benchmarks/grounding_accuracy.py --policy runs/sft-tiny/final [--policy OTHER ...] --data data
                                            [--split test_easy.jsonl] [--limit 50] [--json FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from task_args import add_task_arguments, load_split
from tqdm import tqdm

from tgpo_embodied.policy.models import load_model
from tgpo_embodied.policy.prompt import card_mentions
from tgpo_embodied.policy.teacher_forcing import TOKEN_CLASSES, teacher_forced_report
from tgpo_embodied.task import write_json_atomic


def table(results: dict[str, dict]) -> str:
    """Markdown: accuracy (NLL) per class and checkpoint, then first mentions exact; ratios to the first."""
    names = list(results)
    head = "| class | " + " | ".join(names) + (" | ratio to " + names[0] if len(names) > 1 else "") + " |"
    lines = [head, "|" + "---|" * (len(names) + 1 + (len(names) > 1))]
    for cls in TOKEN_CLASSES:
        cells = []
        for name in names:
            c = results[name]["classes"][cls]
            cells.append(f"{100 * c['accuracy']:.1f}% ({c['nll']:.2f}, n={c['tokens']})")
        ratio = ""
        if len(names) > 1:
            base = results[names[0]]["classes"][cls]["accuracy"]
            ratio = " | " + ", ".join(f"{results[n]['classes'][cls]['accuracy'] / base:.2f}x" if base else "-"
                                      for n in names[1:])
        lines.append(f"| {cls} | " + " | ".join(cells) + ratio + " |")
    exact = [results[n]["first_mentions_exact"] for n in names]
    ratio = ""
    if len(names) > 1:
        ratio = " | " + ", ".join(f"{e / exact[0]:.2f}x" if exact[0] else "-" for e in exact[1:])
    lines.append("| first mentions exact | " + " | ".join(f"{100 * e:.1f}%" for e in exact) + ratio + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", action="append", required=True, help="checkpoint directory (repeatable)")
    add_task_arguments(parser, limit=50, json_default=None)
    args = parser.parse_args()
    tasks = load_split(args, "grounding_accuracy")
    results = {}
    for path in args.policy:
        checkpoint = load_model(path)
        with tqdm(total=len(tasks), desc=Path(path).name, unit="task") as bar:
            results[path] = teacher_forced_report(checkpoint.model, checkpoint.tokenizer, tasks, progress=bar,
                                                  mentions=card_mentions(checkpoint.card))
    print(f"\nteacher forcing on {len(tasks)} tasks of {args.split}: argmax accuracy (mean NLL, tokens)\n")
    print(table(results))
    if args.json:
        write_json_atomic(args.json, {"split": args.split, "tasks": len(tasks), "results": results})
        print(f"\nresults {args.json}")


if __name__ == "__main__":
    main()
