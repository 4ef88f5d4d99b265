"""Command-line arguments shared by the benchmarks that read one task file of a built data folder."""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from tgpo_embodied.task import Task, TaskError, load_tasks


def add_task_arguments(parser: argparse.ArgumentParser, *, limit: int | None, json_default: Path | None) -> None:
    """--data, --split, --limit, --threads and --json, with the same meaning in every benchmark."""
    parser.add_argument("--data", default="data", help="built data folder")
    parser.add_argument("--split", default="test_easy.jsonl", help="task file in --data")
    parser.add_argument("--limit", type=int, default=limit, help="first N tasks" + (f" (default {limit})" if limit
                                                                                     else " (default all)"))
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--json", type=Path, default=json_default, help="write the results here (atomically)")


def load_split(args: argparse.Namespace, prog: str) -> list[Task]:
    """The first --limit tasks of --split in --data, with torch set to --threads; a clear exit on a bad file."""
    torch.set_num_threads(args.threads)
    try:
        return load_tasks(Path(args.data) / args.split)[: args.limit]
    except TaskError as err:
        raise SystemExit(f"{prog}: {err}") from None
