"""`tgpo eval`: a policy over task files or splits, verified; per-task records, a summary table and plots.

Writes OUT/records.jsonl (one verified output per task and seed, its text included), OUT/summary.json (per
category: n, sr_mean, sr_std, feas_mean, comp_mean, time_mean_s; and, for generated tasks, SR per intent:
what the instruction asks for, `data.probes`), OUT/summary.md (the paper's table layout, then the intents) and
OUT/plots/sr_vs_*.png; all files are written atomically.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tgpo_embodied.cli_base import EXIT_OK, UsageError, resolve_policy
from tgpo_embodied.policy.choice import policy_help

SPLITS = ("train", "test-easy", "test-complex", "test-abstract", "test-human")
#: Built-in task suites: BEHAVIOR-1K challenge tasks, the paper's recombined tasks, the hand-written real-scene set.
SUITES = ("behavior", "recombined", "real")


def resolve_tasks(specs: list[str], data_dir: Path) -> list[Any]:
    """Tasks from JSONL/JSON files, folders of them, split names (in `data_dir`) and suites (SUITES)."""
    from tgpo_embodied.task import TaskError, load_tasks

    tasks: list[Any] = []
    for spec in specs:
        if spec in SUITES:
            tasks.extend(_suite(spec))
            continue
        path = Path(spec)
        if not path.exists() and spec in SPLITS:
            path = data_dir / f"{spec.replace('-', '_')}.jsonl"
        if path.is_dir():
            files = sorted(path.glob("*.jsonl"))
            if not files:
                raise UsageError(f"{path} holds no .jsonl task files")
        elif path.exists():
            files = [path]
        else:
            hint = f" (a split name looks in {data_dir}; build one with 'tgpo data build')" if spec in SPLITS else ""
            raise UsageError(f"no task file, folder, split or suite {spec!r}{hint} "
                             f"(suites: {', '.join(SUITES)})")
        for file in files:
            try:
                tasks.extend(load_tasks(file))
            except TaskError as err:
                raise UsageError(str(err)) from None
    if not tasks:
        raise UsageError("no tasks to evaluate")
    return tasks


def _suite(name: str) -> list[Any]:
    if name == "real":
        return _real_suite()
    from tgpo_embodied.behavior import CHALLENGE_ACTIVITIES
    from tgpo_embodied.behavior.recombine import RECOMBINED_TASKS
    from tgpo_embodied.behavior.tasks import named_task

    if name == "recombined":
        return [named_task(f"recombined:{i}") for i in range(1, len(RECOMBINED_TASKS) + 1)]
    # activities whose whole goal lies outside the domain have nothing to measure
    return [t for t in (named_task(f"behavior:{a}") for a in CHALLENGE_ACTIVITIES) if t.goal.conditions]


def _real_suite() -> list[Any]:
    """The hand-written tasks over the 20 real demo scenes (`TGPO_DEMO_DIR` points at another fixtures folder)."""
    import os

    from tgpo_embodied.data.real_scenes import DEFAULT_DEMO_DIR, real_scene_tasks
    from tgpo_embodied.task import TaskError

    try:
        return real_scene_tasks(os.environ.get("TGPO_DEMO_DIR", DEFAULT_DEMO_DIR))
    except TaskError as err:
        raise UsageError(str(err)) from None


def cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from planner.verifier import Verifier
    from tgpo_embodied.data.probes import intent_markdown, sr_by_intent
    from tgpo_embodied.eval_plots import plot_scalability
    from tgpo_embodied.evaluation import evaluate, summarise, summary_markdown
    from tgpo_embodied.task import write_json_atomic, write_text_atomic

    if args.seeds < 1:
        raise UsageError(f"--seeds must be >= 1, got {args.seeds}")
    tasks = resolve_tasks(args.tasks, Path(args.data))
    if args.limit is not None:
        tasks = tasks[: args.limit]
    out = Path(args.out)
    seeds = list(range(args.seeds))
    with Verifier(workers=args.workers, time_limit_s=args.time_limit) as verifier:
        policy: Any = resolve_policy(args.policy, verifier, allow_random=True, max_new_tokens=args.max_new_tokens,
                                     free_names=args.free_names, free_format=args.free_format,
                                     keep_repeats=args.keep_repeats)
        with tqdm(total=len(tasks) * len(seeds), desc=f"eval {policy.name}", unit="task", file=sys.stderr) as bar:
            records = evaluate(tasks, policy, verifier, seeds, progress=bar)
    summary = summarise(records)
    intents = sr_by_intent(records, tasks)
    repeats = sum(bool(r.dropped_subgoals) for r in records)
    write_text_atomic(out / "records.jsonl", (json.dumps(r.to_dict()) + "\n" for r in records))
    write_json_atomic(out / "summary.json", {
        "policy": policy.name, "oracle": policy.is_oracle, "seeds": len(seeds), "tasks": len(tasks),
        "categories": {c: vars(s) for c, s in summary.items()}, "intents": intents,
        "outputs_with_repeats_dropped": repeats})
    table = summary_markdown(policy.name, summary)
    if any(not name.endswith("(not generated)") for name in intents):
        table += "\n" + intent_markdown(intents)
    write_text_atomic(out / "summary.md", [table])
    plots = plot_scalability(records, out / "plots", f"{policy.name}, {len(tasks)} tasks")
    if args.card:
        _record_in_card(policy, args, summary)
    print(table)
    if repeats:
        print(f"repeated subgoals dropped from {repeats} of {len(records)} outputs (--keep-repeats scores them as "
              "decoded)")
    print(f"records {out / 'records.jsonl'}\nsummary {out / 'summary.json'}, {out / 'summary.md'}\n"
          f"plots   {', '.join(str(p) for p in plots)}")
    return EXIT_OK


def decoding_rules(free_names: bool, free_format: bool, keep_repeats: bool) -> str:
    """How a learned policy was decoded, in words, for its model card: the numbers depend on every rule."""
    rules = ["greedy"]
    rules += [] if free_format else ["layout written"]
    rules += [] if free_names else ["object names from the scene"]
    rules += ["repeated subgoals kept"] if keep_repeats else ["repeated subgoals dropped"]
    return ", ".join(rules)


def _record_in_card(policy: Any, args: argparse.Namespace, summary: dict[str, Any]) -> None:
    """Write this evaluation into the evaluated checkpoint's model card (`measured_results`, keyed by the task
    sets), so the numbers travel with the weights."""
    from tgpo_embodied.policy.models import update_card

    path = getattr(policy, "path", None)
    if path is None:
        raise UsageError("--card needs a learned policy loaded from a checkpoint directory")
    folder = getattr(args, "data", "data")
    data = f" --data {folder}" if folder != "data" else ""  # which build's splits the numbers are on
    command = (f"tgpo eval --policy {args.policy or 'default'} --tasks {' '.join(args.tasks)}{data} "
               f"--seeds {args.seeds}")
    flags = [flag for flag, on in (("--free-names", args.free_names), ("--free-format", args.free_format),
                                   ("--keep-repeats", args.keep_repeats)) if on]
    entry = {
        "command": " ".join([command, *flags]) + (f" --limit {args.limit}" if args.limit else ""), "seeds": args.seeds,
        "decoding": decoding_rules(args.free_names, args.free_format, args.keep_repeats),
        "categories": {c: {"n": s.n, "sr": round(s.sr_mean, 4), "feasibility": round(s.feas_mean, 4),
                           "completion": round(s.comp_mean, 4), "time_mean_s": round(s.time_mean_s, 3)}
                       for c, s in summary.items()}}
    # merged into the card as the file holds it now: another evaluation of this checkpoint may have written since
    policy.card = update_card(path, {"measured_results": {" ".join(args.tasks): entry}}, merge=("measured_results",))
    print(f"card    {path / 'README.md'} (measured_results)")


def add_eval_parser(sub: Any) -> None:
    e = sub.add_parser(
        "eval", help="evaluate a policy on task files or splits: SR, feasibility, completion per category",
        description="Run a policy on every task (and seed), verify each output with the planner, and write "
                    "per-task records, a summary per category (SR mean ± std over seeds, feasibility, "
                    "completion, planning time) as JSON and markdown in the layout of the paper's tables, and "
                    "plots of SR against scene size, plan length, abstraction ratio and preconditions per "
                    "action. Exit 0 when it ran, 2 on unusable input.")
    e.add_argument("--policy", default="default", metavar="PATH|default|reference|random",
                   help=policy_help(allow_random=True, default="default"))
    e.add_argument("--max-new-tokens", type=int, default=768, help="decoding budget of a learned policy")
    e.add_argument("--free-names", action="store_true",
                   help="decode a learned policy without limiting the object names it writes to the scene's "
                        "(measures what that constraint adds)")
    e.add_argument("--free-format", action="store_true",
                   help="decode a learned policy without writing the output layout for it (step numbers, headers, "
                        "labels, the restated steps; measures what that adds)")
    e.add_argument("--keep-repeats", action="store_true",
                   help="score a learned policy's output as decoded, without dropping the subgoals that repeat an "
                        "earlier one (measures what that rule adds)")
    e.add_argument("--tasks", nargs="+", required=True, metavar="FILE_OR_SPLIT",
                   help="task files (.jsonl/.json), folders of .jsonl files, split names "
                        f"({', '.join(SPLITS)}, looked up in --data) or suites (behavior, recombined, real)")
    e.add_argument("--data", default="data", help="folder of the splits (default data)")
    e.add_argument("--seeds", type=int, default=1, help="outputs per task, seeds 0..N-1 (default 1)")
    e.add_argument("--limit", type=int, help="evaluate only the first N tasks")
    e.add_argument("--workers", type=int, default=1, help="planner worker processes (default 1)")
    e.add_argument("--time-limit", type=float, default=10.0, help="seconds per planner call (default 10)")
    e.add_argument("--out", default="runs/eval", help="output folder (default runs/eval)")
    e.add_argument("--card", action="store_true",
                   help="also record the results in the evaluated checkpoint's model card (measured_results)")
    e.set_defaults(func=cmd_eval)


__all__ = ["add_eval_parser", "cmd_eval", "resolve_tasks"]
