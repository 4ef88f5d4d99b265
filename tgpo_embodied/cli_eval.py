"""`tgpo eval`: a policy over task files or splits, verified; per-task records, a summary table and plots.

Writes OUT/run.json first (what identifies the run: the policy, a hash of each task set, seeds, limit, decoding
and time limit), then OUT/records.jsonl one line per verified output (task and seed, its text included),
appended and synced to disk as each is made, so an interrupted run keeps every record it finished. Re-running the
same command on the same OUT resumes: the records there are kept, the rest are evaluated, and records.jsonl ends
in the order of an uninterrupted run. A different run into an OUT that holds records is refused (`--restart`
discards them). At the end: OUT/summary.json (per category: n, sr_mean, sr_std, feas_mean, comp_mean,
time_mean_s, time_median_s; for generated tasks, SR per intent: what the instruction asks for, `data.probes`;
the tasks skipped as unusable), OUT/summary.md (the paper's table layout, then the intents and skipped tasks)
and OUT/plots/sr_vs_*.png. Every file but the appended records is written atomically.

Unusable tasks (a bad line of a JSONL file, a task id already read) are skipped and listed; `--strict` makes the
first one an error, as before.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tgpo_embodied.cli_base import (
    EXIT_OK,
    UsageError,
    add_llm_options,
    add_relevance_option,
    llm_settings,
    one_line,
    positive_float,
    positive_int,
    prepare_out_dir,
    printable,
    resolve_policy,
)
from tgpo_embodied.policy.choice import policy_help

SPLITS = ("train", "test-easy", "test-complex", "test-abstract", "test-human")
#: Built-in task suites: BEHAVIOR-1K challenge tasks, the paper's recombined tasks, the hand-written real-scene set
#: and its development set.
SUITES = ("behavior", "recombined", "real", "real-dev", "demo")
RECORDS = "records.jsonl"
RUN = "run.json"
#: Files of a checkpoint left out of its fingerprint: `--card` writes the results into them, and a re-run of a
#: finished evaluation must still be the same run.
CARD_FILES = frozenset({"README.md", "tgpo_card.json"})
#: How many skipped tasks stderr lists (summary.json has them all).
SHOWN_SKIPPED = 10


# ---------------------------------------------------------------------- task sources


@dataclass(frozen=True)
class TaskSource:
    """One task file or suite as the run read it: its name, how many tasks it gave and their content hash."""

    name: str
    tasks: int
    sha256: str


@dataclass
class TaskSet:
    """The usable tasks of all sources in order (ids unique), the sources, and the tasks skipped as unusable."""

    tasks: list[Any]
    sources: list[TaskSource]
    skipped: list[Any]


def resolve_tasks(specs: list[str], data_dir: Path) -> list[Any]:
    """Tasks from JSONL/JSON files, folders of them, split names (in `data_dir`) and suites (SUITES); the first
    unusable task is a UsageError."""
    tasks = load_task_sources(specs, data_dir, strict=True).tasks
    if not tasks:
        raise UsageError(no_tasks_message(specs, []))
    return tasks


def load_task_sources(specs: Sequence[str], data_dir: Path, *, strict: bool) -> TaskSet:
    """`resolve_tasks` with the sources kept. Not `strict`: an unusable task (a bad line, a task id that an
    earlier task has) is skipped and listed, so one bad line does not stop an evaluation of thousands."""
    from tgpo_embodied.task import BadTask

    tasks: list[Any] = []
    sources: list[TaskSource] = []
    skipped: list[Any] = []
    first: dict[str, str] = {}   # task id -> the source that gave it first
    for spec in specs:
        for name, loaded, bad in _read_spec(spec, data_dir, strict):
            skipped.extend(bad)
            sources.append(TaskSource(name, len(loaded), tasks_sha256(loaded)))
            for task in loaded:
                if task.id not in first:
                    first[task.id] = name
                    tasks.append(task)
                    continue
                duplicate = BadTask(name, f"duplicate task id {task.id!r}, first in {first[task.id]}")
                if strict:
                    raise UsageError(printable(f"{duplicate.where}: {duplicate.problem}"))
                skipped.append(duplicate)
    return TaskSet(tasks, sources, skipped)


def _read_spec(spec: str, data_dir: Path, strict: bool) -> Iterator[tuple[str, list[Any], list[Any]]]:
    """(source name, usable tasks, unusable ones) for each file or suite a `--tasks` value names."""
    from tgpo_embodied.task import TaskError, load_task_file

    if spec in SUITES:
        yield spec, _suite(spec), []
        return
    for file in _task_files(spec, data_dir):
        try:
            read = load_task_file(file, strict=strict)
        except TaskError as err:
            raise UsageError(str(err)) from None
        yield str(file), read.tasks, read.bad


def _task_files(spec: str, data_dir: Path) -> list[Path]:
    path = Path(spec)
    if not path.exists() and spec in SPLITS:
        path = data_dir / f"{spec.replace('-', '_')}.jsonl"
    if path.is_dir():
        files = sorted(path.glob("*.jsonl"))
        if not files:
            raise UsageError(f"{path} holds no .jsonl task files")
        return files
    if path.exists():
        return [path]
    hint = f" (a split name looks in {data_dir}; build one with 'tgpo data build')" if spec in SPLITS else ""
    raise UsageError(f"no task file, folder, split or suite {spec!r}{hint} (suites: {', '.join(SUITES)})")


def tasks_sha256(tasks: Sequence[Any]) -> str:
    """A hash of what the tasks ask, in order (id, category, instruction, scene, goal): an edited task file is
    another run, a reformatted one is not."""
    digest = hashlib.sha256()
    for task in tasks:
        item = [task.id, task.category, task.instruction, task.scene.to_dict(), task.goal.to_json()]
        digest.update(json.dumps(item, sort_keys=True).encode() + b"\n")
    return digest.hexdigest()


def _suite(name: str) -> list[Any]:
    if name in ("real", "real-dev"):
        return _real_suite(name)
    if name == "demo":
        return _demo_suite()
    from tgpo_embodied.behavior import CHALLENGE_ACTIVITIES
    from tgpo_embodied.behavior.recombine import RECOMBINED_TASKS
    from tgpo_embodied.behavior.tasks import named_task

    if name == "recombined":
        return [named_task(f"recombined:{i}") for i in range(1, len(RECOMBINED_TASKS) + 1)]
    # activities whose whole goal lies outside the domain have nothing to measure
    return [t for t in (named_task(f"behavior:{a}") for a in CHALLENGE_ACTIVITIES) if t.goal.conditions]


def _real_suite(name: str = "real") -> list[Any]:
    """The hand-written tasks over the 20 real demo scenes, the evaluation set (`real`) or the development set
    (`real-dev`); `TGPO_DEMO_DIR` points at another fixtures folder."""
    import os

    from tgpo_embodied.data.real_scenes import DEFAULT_DEMO_DIR, real_scene_dev_tasks, real_scene_tasks
    from tgpo_embodied.task import TaskError

    load = real_scene_dev_tasks if name == "real-dev" else real_scene_tasks
    try:
        return load(os.environ.get("TGPO_DEMO_DIR", DEFAULT_DEMO_DIR))
    except TaskError as err:
        raise UsageError(str(err)) from None


def _demo_suite() -> list[Any]:
    """The five instructions published with the paper, over their real scenes (`demo_tasks`; `TGPO_DEMO_DIR`
    points at another fixtures folder)."""
    import os

    from tgpo_embodied.demo_tasks import DEFAULT_DEMO_DIR, demo_tasks
    from tgpo_embodied.task import TaskError

    try:
        return demo_tasks(os.environ.get("TGPO_DEMO_DIR", DEFAULT_DEMO_DIR))
    except TaskError as err:
        raise UsageError(str(err)) from None


def skipped_text(bad: Any) -> str:
    """One unusable task as a line: its problem, which names where it is (a task file's errors start with the
    place), else the place and the problem."""
    return bad.problem if bad.problem.startswith(bad.where) else f"{bad.where}: {bad.problem}"


def no_tasks_message(specs: Sequence[str], skipped: Sequence[Any]) -> str:
    """Why there is nothing to evaluate, naming the sources and, when every task was unusable, the first
    problem: the user's next step is to fix that line."""
    named = ", ".join(specs)
    if not skipped:
        return f"no tasks in {named}"
    more = f" (and {len(skipped) - 1} more unusable)" if len(skipped) > 1 else ""
    return f"no usable tasks in {named}: {one_line(skipped_text(skipped[0]))}{more}"


def report_skipped(skipped: Sequence[Any]) -> None:
    """The unusable tasks on stderr (the first few; summary.json lists them all), escaped: they quote the file."""
    if not skipped:
        return
    print(f"skipping {len(skipped)} unusable task(s) (--strict stops at the first):", file=sys.stderr)
    for bad in skipped[:SHOWN_SKIPPED]:
        print(printable(f"  {one_line(skipped_text(bad))}"), file=sys.stderr)
    if len(skipped) > SHOWN_SKIPPED:
        print(f"  ... and {len(skipped) - SHOWN_SKIPPED} more (summary.json lists them all)", file=sys.stderr)


# ---------------------------------------------------------------------- which run: fingerprint and resume


def run_fingerprint(args: argparse.Namespace, sources: Sequence[TaskSource]) -> dict[str, Any]:
    """Everything that changes the records of a run (not --workers, --out or --card): a folder's records resume
    only a run with the same fingerprint."""
    fingerprint: dict[str, Any] = {
        "policy": policy_fingerprint(args.policy), "tasks": [asdict(s) for s in sources], "limit": args.limit,
        "seeds": args.seeds, "time_limit_s": args.time_limit}
    if (args.policy or "").startswith("openai:"):   # another endpoint or prompt is another run
        fingerprint["llm"] = {"url": args.llm_url, "prompt": args.llm_prompt, "max_tokens": args.max_new_tokens}
    elif args.policy not in ("reference", "random"):   # decoding options only change a learned policy's outputs
        fingerprint["decoding"] = {"max_new_tokens": args.max_new_tokens, "free_names": args.free_names,
                                   "free_format": args.free_format, "keep_repeats": args.keep_repeats}
        if getattr(args, "relevance_weight", 0.0):   # absent when off, so earlier runs' folders still resume
            fingerprint["decoding"]["relevance_weight"] = args.relevance_weight
        if getattr(args, "samples", 0):   # likewise
            fingerprint["decoding"]["samples"] = args.samples
            fingerprint["decoding"]["sample_temperature"] = args.sample_temperature
    return fingerprint


def policy_fingerprint(spec: str | None) -> dict[str, Any]:
    """The `--policy` value and, for a checkpoint directory, a hash of its files (retrained weights in the same
    folder are another run)."""
    from tgpo_embodied.policy.choice import DECODER_CHECKPOINT, default_checkpoint

    name = spec or "default"
    path = {"default": default_checkpoint(), "decoder": default_checkpoint(DECODER_CHECKPOINT)}.get(name, Path(name))
    if name in ("reference", "random") or path is None or not path.is_dir():
        return {"spec": name}
    return {"spec": name, "checkpoint_sha256": checkpoint_sha256(path)}


def checkpoint_sha256(path: Path, sample: int = 1 << 20) -> str:
    """A hash over a checkpoint's files (its model card left out, see CARD_FILES): each file's name, size and
    first and last `sample` bytes. Cheap on gigabytes of weights, and retrained weights differ in them."""
    digest = hashlib.sha256()
    for file in sorted(p for p in path.rglob("*") if p.is_file()):
        name = file.relative_to(path).as_posix()
        if name in CARD_FILES:
            continue
        size = file.stat().st_size
        digest.update(f"{name}\t{size}\n".encode())
        with file.open("rb") as f:
            digest.update(f.read(sample))
            if size > sample:
                f.seek(max(sample, size - sample))
                digest.update(f.read(sample))
    return digest.hexdigest()


def fingerprint_difference(earlier: dict[str, Any] | None, now: dict[str, Any]) -> str:
    """What differs between an earlier run's fingerprint and this one's, in words; '' when they are the same."""
    if earlier is None:
        return f"no readable {RUN} says which run they are"
    keys = [k for k in (*now, *(k for k in earlier if k not in now)) if earlier.get(k) != now.get(k)]
    return "; ".join(_difference(k, earlier.get(k), now.get(k)) for k in keys)


def _difference(key: str, then: Any, now: Any) -> str:
    shown = (json.dumps(then), json.dumps(now))
    if sum(map(len, shown)) <= 120:
        return f"{key}: {shown[0]} then, {shown[1]} now"
    return f"{key} changed"   # hashes and long lists: naming what changed is what helps


def earlier_records(out: Path, fingerprint: dict[str, Any], tasks: Sequence[Any], seeds: Sequence[int],
                    *, restart: bool) -> list[Any]:
    """The records of this run already in `out` (canonical order), for a resumed run to skip. Records of another
    run are a UsageError, never replaced silently; `restart` discards them explicitly."""
    from tgpo_embodied.evaluation import canonical_records, read_records

    path = out / RECORDS
    if not path.exists() or path.stat().st_size == 0:
        return []
    if restart:
        print(f"restarting: the earlier records in {path} are discarded", file=sys.stderr)
        return []
    difference = fingerprint_difference(_earlier_fingerprint(out / RUN), fingerprint)
    if difference:
        raise UsageError(f"{out} holds the records of a different run ({difference}); a new run never replaces "
                         "an earlier one silently: pass another --out, or --restart to discard them and start over")
    log = read_records(path)
    for note in log.notes:
        print(printable(f"note: {note}; it is evaluated again"), file=sys.stderr)
    kept = canonical_records(log.records, tasks, seeds)
    if len(kept) < len(log.records):
        print(f"note: {len(log.records) - len(kept)} record(s) in {path} repeat a task and seed or are not of this "
              "run's; dropped", file=sys.stderr)
    return kept


def _earlier_fingerprint(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    fingerprint = data.get("fingerprint") if isinstance(data, dict) else None
    return fingerprint if isinstance(fingerprint, dict) else None


def start_run(out: Path, fingerprint: dict[str, Any], args: argparse.Namespace, kept: Sequence[Any],
              total: int) -> None:
    """run.json, and records.jsonl rewritten with the kept records only (a line cut off by a kill is gone before
    anything is appended after it)."""
    from tgpo_embodied.evaluation import record_line
    from tgpo_embodied.task import write_json_atomic, write_text_atomic

    options = {k: v for k, v in vars(args).items() if k != "func"}
    write_json_atomic(out / RUN, {"fingerprint": fingerprint, "records": total, "options": options})
    write_text_atomic(out / RECORDS, (record_line(r) for r in kept))
    if kept:
        print(f"resuming: {len(kept)} of {total} records already in {out}", file=sys.stderr)


def evaluate_into(path: Path, tasks: Sequence[Any], policy: Any, verifier: Any, seeds: Sequence[int],
                  kept: Sequence[Any]) -> list[Any]:
    """The records not in `kept`, each appended to `path` as it is made. On Ctrl-C the file holds every record
    finished so far, and the message says how to go on."""
    from tqdm import tqdm

    from tgpo_embodied.evaluation import RecordWriter, evaluate

    total = len(tasks) * len(seeds)
    done = {r.key for r in kept}
    with RecordWriter(path) as writer, tqdm(total=total, initial=len(done), desc=f"eval {policy.name}", unit="task",
                                            file=sys.stderr) as bar:
        try:
            return evaluate(tasks, policy, verifier, seeds, progress=bar, done=done, on_record=writer.write)
        except KeyboardInterrupt:
            bar.close()
            print(f"interrupted: {len(done) + writer.written} of {total} records are in {path}; run the same "
                  "command again to resume", file=sys.stderr)
            raise


# ---------------------------------------------------------------------- tgpo eval


def cmd_eval(args: argparse.Namespace) -> int:
    from planner.verifier import Verifier
    from tgpo_embodied.evaluation import canonical_records, record_line
    from tgpo_embodied.task import write_text_atomic

    task_set = load_task_sources(args.tasks, Path(args.data), strict=args.strict)
    tasks = task_set.tasks[: args.limit] if args.limit is not None else task_set.tasks
    if not tasks:
        raise UsageError(no_tasks_message(args.tasks, task_set.skipped))
    report_skipped(task_set.skipped)
    out = prepare_out_dir(args.out)   # before any work: results are never lost to an unwritable folder at the end
    seeds = list(range(args.seeds))
    fingerprint = run_fingerprint(args, task_set.sources)
    kept = earlier_records(out, fingerprint, tasks, seeds, restart=args.restart)
    with Verifier(workers=args.workers, time_limit_s=args.time_limit) as verifier:
        policy: Any = resolve_policy(args.policy, verifier, allow_random=True, max_new_tokens=args.max_new_tokens,
                                     free_names=args.free_names, free_format=args.free_format,
                                     keep_repeats=args.keep_repeats, relevance_weight=args.relevance_weight,
                                     samples=args.samples, sample_temperature=args.sample_temperature,
                                     llm=llm_settings(args))
        if args.card and getattr(policy, "path", None) is None:   # said now, not after the whole evaluation
            raise UsageError("--card needs a learned policy loaded from a checkpoint directory")
        start_run(out, fingerprint, args, kept, len(tasks) * len(seeds))
        new = evaluate_into(out / RECORDS, tasks, policy, verifier, seeds, kept)
    records = canonical_records([*kept, *new], tasks, seeds)
    write_text_atomic(out / RECORDS, (record_line(r) for r in records))
    write_results(out, policy, args, tasks, records, task_set.skipped)
    return EXIT_OK


def choice_counts(records: Sequence[Any]) -> dict[str, int]:
    """How often a learned policy chose among sampled answers and gave another than its greedy one."""
    chosen = [r for r in records if r.candidates]
    return {"chosen_among_samples": len(chosen), "sampled_answer_given": sum(r.chosen != 0 for r in chosen),
            "none_feasible": sum(r.feasible_candidates == 0 for r in chosen)}


def write_results(out: Path, policy: Any, args: argparse.Namespace, tasks: Sequence[Any], records: Sequence[Any],
                  skipped: Sequence[Any]) -> None:
    """summary.json, summary.md, the plots and (with --card) the model card; the table and paths on stdout."""
    from tgpo_embodied.data.probes import intent_markdown, sr_by_intent
    from tgpo_embodied.eval_plots import plot_scalability
    from tgpo_embodied.evaluation import skipped_markdown, summarise, summary_markdown
    from tgpo_embodied.task import write_json_atomic, write_text_atomic

    summary = summarise(records)
    intents = sr_by_intent(records, tasks)
    repeats = sum(bool(r.dropped_subgoals) for r in records)
    choices = choice_counts(records)
    write_json_atomic(out / "summary.json", {
        "policy": policy.name, "oracle": policy.is_oracle, "seeds": args.seeds, "tasks": len(tasks),
        "categories": {c: vars(s) for c, s in summary.items()}, "intents": intents,
        "outputs_with_repeats_dropped": repeats, "answer_choice": choices,
        "skipped_tasks": [asdict(b) for b in skipped]})
    table = summary_markdown(policy.name, summary)
    if any(not name.endswith("(not generated)") for name in intents):
        table += "\n" + intent_markdown(intents)
    if skipped:
        table += "\n" + skipped_markdown(skipped)
    write_text_atomic(out / "summary.md", [table])
    plots = plot_scalability(records, out / "plots", f"{policy.name}, {len(tasks)} tasks")
    if args.card:
        _record_in_card(policy, args, summary)
    print(printable(table))
    if choices["chosen_among_samples"]:
        print(f"answers chosen among sampled ones: {choices['chosen_among_samples']} of {len(records)}; a sampled "
              f"answer replaced the greedy one in {choices['sampled_answer_given']}, none was feasible in "
              f"{choices['none_feasible']} (--samples 0: the greedy answer alone)")
    if repeats:
        print(f"repeated subgoals dropped from {repeats} of {len(records)} outputs (--keep-repeats scores them as "
              "decoded)")
    print(f"records {out / RECORDS}\nsummary {out / 'summary.json'}, {out / 'summary.md'}\n"
          f"plots   {', '.join(str(p) for p in plots)}")


def decoding_rules(free_names: bool, free_format: bool, keep_repeats: bool, relevance_weight: float = 0.0,
                   samples: int = 0, sample_temperature: float = 1.0) -> str:
    """How a learned policy was decoded, in words, for its model card: the numbers depend on every rule."""
    rules = ["greedy"]
    rules += [] if free_format else ["layout written"]
    rules += [] if free_names else ["object names from the scene"]
    rules += ["repeated subgoals kept"] if keep_repeats else ["repeated subgoals dropped"]
    rules += [f"encoder relevance fused into the types (weight {relevance_weight:g})"] if relevance_weight else []
    rules += [f"the best of the greedy answer and {samples} sampled at temperature {sample_temperature:g} (feasible, "
              "most agreed on, closest by the encoder)"] if samples else []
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
    weight = getattr(args, "relevance_weight", 0.0)
    samples, temperature = getattr(args, "samples", 0), getattr(args, "sample_temperature", 1.0)
    flags = [f"--relevance-weight {weight:g}", f"--samples {samples}",
             *([f"--sample-temperature {temperature:g}"] if samples else []), *flags]
    entry = {
        "command": " ".join([command, *flags]) + (f" --limit {args.limit}" if args.limit else ""), "seeds": args.seeds,
        "decoding": decoding_rules(args.free_names, args.free_format, args.keep_repeats, weight, samples,
                                   temperature),
        "categories": {c: {"n": s.n, "sr": round(s.sr_mean, 4), "feasibility": round(s.feas_mean, 4),
                           "completion": round(s.comp_mean, 4), "time_mean_s": round(s.time_mean_s, 3),
                           "time_median_s": round(s.time_median_s, 3)}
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
                    "action. Records are appended as they are made; the same command again resumes an "
                    "interrupted run. Unusable tasks are skipped and listed (--strict: an error). Exit 0 when it "
                    "ran, 2 on unusable input, 130 when interrupted.")
    e.add_argument("--policy", default="default", metavar="PATH|default|decoder|reference|random",
                   help=policy_help(allow_random=True, default="default"))
    e.add_argument("--max-new-tokens", type=positive_int, default=768, help="decoding budget of a learned policy")
    e.add_argument("--free-names", action="store_true",
                   help="decode a learned policy without limiting the object names it writes to the scene's "
                        "(measures what that constraint adds)")
    e.add_argument("--free-format", action="store_true",
                   help="decode a learned policy without writing the output layout for it (step numbers, headers, "
                        "labels, the restated steps; measures what that adds)")
    e.add_argument("--keep-repeats", action="store_true",
                   help="score a learned policy's output as decoded, without dropping the subgoals that repeat an "
                        "earlier one (measures what that rule adds)")
    add_relevance_option(e)
    add_llm_options(e)
    e.add_argument("--tasks", nargs="+", required=True, metavar="FILE_OR_SPLIT",
                   help="task files (.jsonl/.json), folders of .jsonl files, split names "
                        f"({', '.join(SPLITS)}, looked up in --data) or suites (behavior, recombined, real: "
                        "71 hand-written instructions over the 20 demo houses, real-dev: 40 more over them for "
                        "selecting decoding rules and checkpoints, demo: the paper's five published instructions)")
    e.add_argument("--data", default="data", help="folder of the splits (default data)")
    e.add_argument("--seeds", type=positive_int, default=1, help="outputs per task, seeds 0..N-1 (default 1)")
    e.add_argument("--limit", type=positive_int, help="evaluate only the first N (usable) tasks")
    e.add_argument("--workers", type=positive_int, default=1, help="planner worker processes (default 1)")
    e.add_argument("--time-limit", type=positive_float, default=10.0,
                   help="seconds per planner call, > 0 (default 10)")
    e.add_argument("--out", default="runs/eval",
                   help="output folder (default runs/eval); the same command on a folder that holds its records "
                        "resumes, another run there is refused")
    e.add_argument("--restart", action="store_true",
                   help="discard the records already in --out and evaluate everything again")
    e.add_argument("--strict", action="store_true",
                   help="stop at the first unusable task (a bad line, a repeated task id) instead of skipping it "
                        "and listing it in the summary")
    e.add_argument("--card", action="store_true",
                   help="also record the results in the evaluated checkpoint's model card (measured_results)")
    e.set_defaults(func=cmd_eval)


__all__ = ["CARD_FILES", "RECORDS", "RUN", "TaskSet", "TaskSource", "add_eval_parser", "checkpoint_sha256",
           "cmd_eval", "earlier_records", "evaluate_into", "fingerprint_difference", "load_task_sources",
           "policy_fingerprint", "report_skipped", "resolve_tasks", "run_fingerprint", "start_run", "tasks_sha256",
           "write_results"]
