"""`tgpo episode`: run one task end to end in the simulated house and record it for Rerun.

Without arguments it runs the shipped example task (examples/coffee_task.json) with the
reference policy (`--policy default` or a checkpoint directory runs a learned one), writes
`report.json` and `episode.rrd` to a new folder `runs/episode-<task id>/<UTC timestamp>/`
(`runs/episode-<task id>/latest` names the newest run; `--out DIR` writes to DIR instead),
and prints the subgoals, the executed actions, S_feas / S_comp / SR and where the files went.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from tgpo_embodied.cli_base import (
    EXIT_OK,
    UsageError,
    add_llm_options,
    add_relevance_option,
    llm_settings,
    non_negative_int,
    positive_float,
    positive_int,
    prepare_out_dir,
    printable,
    probability,
    resolve_policy,
    say,
)
from tgpo_embodied.policy.choice import policy_help

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TASK = REPO / "examples" / "coffee_task.json"
#: Where runs go without --out, relative to the working directory.
RUNS = Path("runs")
NAMED_KINDS = ("behavior", "recombined")
TASK_FORMS = ("a task file (.json or .jsonl), behavior:ACTIVITY (a BEHAVIOR-1K activity) or recombined:N "
              "(1-10, or the task's name); without --task, the shipped example")


# ---------------------------------------------------------------------- which task
def resolve_task(spec: str | None, task_id: str | None) -> Any:
    """A task from a JSON/JSONL file (first task, or the one with `task_id`) or a named BEHAVIOR-1K task.

    `behavior:NAME` imports a BEHAVIOR-1K activity from the bddl package; `recombined:N`
    (1-10) is one of the paper's ten recombined tasks. A spec that is none of these says which
    forms there are, with the close matches of a near miss.
    """
    from tgpo_embodied.task import TaskError, load_tasks

    kind = spec.partition(":")[0] if spec is not None else ""
    if spec is not None and kind in NAMED_KINDS:
        return _named_task(spec)
    path = Path(spec) if spec is not None else DEFAULT_TASK
    if spec is None and not path.exists():
        raise UsageError(f"the default task {path} is missing (run from a source checkout, or give --task FILE)")
    if spec is not None and not path.exists():
        raise UsageError(_missing_task_message(spec))
    try:
        tasks = load_tasks(path)
    except TaskError as err:
        raise UsageError(str(err)) from None
    if not tasks:
        raise UsageError(f"{path} holds no tasks")
    if task_id is None:
        return tasks[0]
    for task in tasks:
        if task.id == task_id:
            return task
    close = difflib.get_close_matches(task_id, [t.id for t in tasks], n=3)
    hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
    raise UsageError(f"{path} has no task with id {task_id!r}{hint}; its ids: {', '.join(t.id for t in tasks[:10])}"
                     f"{', ...' if len(tasks) > 10 else ''}")


def _named_task(spec: str) -> Any:
    """`behavior:NAME` or `recombined:N`; an unknown name is a UsageError listing the close matches."""
    from tgpo_embodied.behavior.tasks import named_task

    try:
        return named_task(spec)
    except (KeyError, ValueError) as err:
        kind, _, name = spec.partition(":")
        close = difflib.get_close_matches(name, _known_names(kind), n=5)
        hint = f" (did you mean {' or '.join(f'{kind}:{c}' for c in close)}?)" if close else ""
        raise UsageError(f"{err}{hint}") from None


def _known_names(kind: str) -> list[str]:
    """The names a `kind:` spec may take (empty when they cannot be listed, e.g. bddl missing)."""
    try:
        if kind == "behavior":
            from tgpo_embodied.behavior.bddl import activity_names

            return list(activity_names())
        from tgpo_embodied.behavior.recombine import RECOMBINED_TASKS

        return [r.name for r in RECOMBINED_TASKS]
    except (ImportError, ValueError):
        return []


def _missing_task_message(spec: str) -> str:
    """Why `--task spec` names nothing: the forms `--task` takes, and what the spec may have meant."""
    kind, sep, rest = spec.partition(":")
    if sep and kind and "/" not in kind and "." not in kind:
        close = difflib.get_close_matches(kind, NAMED_KINDS, n=1)
        hint = f" (did you mean {close[0]}:{rest}?)" if close else ""
        return f"--task {spec}: no such file, and {kind!r} is not a kind of named task{hint}. --task takes {TASK_FORMS}"
    path = Path(spec)
    siblings = [p.name for p in path.parent.iterdir()] if path.parent.is_dir() else []
    close = difflib.get_close_matches(path.name, siblings, n=3)
    hint = f" (did you mean {' or '.join(str(path.parent / c) for c in close)}?)" if close else ""
    return f"cannot read task file {spec}: No such file or directory{hint}. --task takes {TASK_FORMS}"


# ---------------------------------------------------------------------- where the results go
def output_folder(out: str | None, task_id: str) -> tuple[Path, bool]:
    """The folder this run writes to, checked before any work, and whether it is a new run folder under RUNS.

    `--out DIR` is used as given unless it already holds an episode; without it every run gets a new folder
    (`episode.new_run_folder`), inside RUNS whatever the task id says.
    """
    from tgpo_embodied.episode import EpisodeOutputError, check_out_folder, new_run_folder

    try:
        if out:
            return check_out_folder(prepare_out_dir(out, "--out folder")), False
        return new_run_folder(prepare_out_dir(RUNS, "runs folder"), task_id), True
    except EpisodeOutputError as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        raise UsageError(f"cannot create the run folder under {RUNS}: {err.strerror or err}") from None


@contextmanager
def recording(rrd: Path | None, spawn: bool) -> Iterator[Any]:
    """An EpisodeRecorder writing to a temporary name next to `rrd`, renamed to `rrd` once closed, so that an
    interrupted run never leaves half a recording under the final name (None when `rrd` is None)."""
    if rrd is None:
        yield None
        return
    from viz.recording import EpisodeRecorder

    partial = rrd.with_name(f".{rrd.name}.partial")
    recorder = EpisodeRecorder(partial, spawn=spawn)
    done = False
    try:
        yield recorder
        done = True
    finally:
        recorder.close()
        if done:
            os.replace(partial, rrd)
        else:
            partial.unlink(missing_ok=True)


class EpisodeBar:
    """The episode's progress on stderr: a line saying what happens now (building the house, decoding, solving
    subgoal k of n, executing action i of m), with a bar over the subgoals once the policy has answered."""

    WAITING = "{desc} [{elapsed}]"
    COUNTING = "{desc} |{bar:12}| {n_fmt}/{total_fmt} subgoals [{elapsed}]"

    def __init__(self, task_id: str, *, disable: bool):
        from tqdm import tqdm

        self.prefix = f"episode {printable(task_id)}"
        self.bar = tqdm(desc=self.prefix, total=None, file=sys.stderr, disable=disable, leave=False,
                        bar_format=self.WAITING)
        self._shown = 0.0

    def __call__(self, message: str, done: int, total: int) -> None:
        import time

        if self.bar.disable:
            return
        changed = done != self.bar.n or (total and self.bar.total != total)
        if total and self.bar.total != total:
            self.bar.total, self.bar.bar_format = total, self.COUNTING
        self.bar.n = done
        self.bar.set_description_str(f"{self.prefix}: {printable(message)}", refresh=False)
        now = time.monotonic()
        if changed or now - self._shown >= self.bar.mininterval:   # a busy stage redraws at most 10 times a second
            self._shown = now
            self.bar.refresh()

    def close(self) -> None:
        self.bar.close()


# ---------------------------------------------------------------------- the command
def cmd_episode(args: argparse.Namespace) -> int:
    """Run the episode, write the report and the recording (both atomically); exit 0 whatever the outcome."""
    task = resolve_task(args.task, args.task_id)
    out, new_folder = output_folder(args.out, task.id)
    try:
        report, notes = _run(args, task, out)
    except BaseException:
        if new_folder:
            _remove_if_empty(out)
        raise
    if new_folder:
        from tgpo_embodied.episode import point_latest

        point_latest(out)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
        print(f"tgpo: wrote {_written(out, report)}", file=sys.stderr)
        return EXIT_OK
    _print_report(report, out, new_folder, notes)
    return EXIT_OK


def _run(args: argparse.Namespace, task: Any, out: Path) -> tuple[Any, list[str]]:
    """The episode with its recording, the report written to OUT/report.json; with the recorder's notes."""
    from planner.verifier import Verifier
    from tgpo_embodied.episode import RECORDING_NAME, REPORT_NAME, run_episode, write_report

    rrd = None if args.no_record else out / RECORDING_NAME
    bar = EpisodeBar(task.id, disable=args.json)
    try:
        with Verifier(time_limit_s=args.time_limit) as verifier, recording(rrd, args.spawn) as recorder:
            if args.policy not in ("reference", "random"):   # torch, transformers and the weights: seconds
                bar(f"loading the policy ({args.policy})", 0, 0)
            policy: Any = resolve_policy(args.policy, verifier, max_new_tokens=args.max_new_tokens,
                                         relevance_weight=args.relevance_weight, samples=args.samples,
                                         sample_temperature=args.sample_temperature, llm=llm_settings(args))
            report = run_episode(task, policy, verifier=verifier, failure_prob=args.failure_prob, seed=args.seed,
                                 max_replans=args.max_replans, recorder=recorder, progress=bar)
            notes = list(getattr(recorder, "notes", []) or [])
    finally:
        bar.close()
    report.recording = str(rrd) if rrd is not None else None
    write_report(report, out / REPORT_NAME)
    return report, notes


def _remove_if_empty(folder: Path) -> None:
    """Take back the run folder of a run that wrote nothing (interrupted or refused before the first file)."""
    with suppress(OSError):
        folder.rmdir()


def _written(out: Path, report: Any) -> str:
    from tgpo_embodied.episode import REPORT_NAME

    return f"{out / REPORT_NAME}" + (f" and {report.recording}" if report.recording else "")


def _print_report(report: Any, out: Path, new_folder: bool, notes: list[str]) -> None:
    """The human-readable report; every line through `say`, as it echoes ids and policy text from user files."""
    from tgpo_embodied.episode import LATEST_NAME, REPORT_NAME

    say(f"task      {report.task_id} ({report.category}): {report.instruction}")
    say(f"policy    {report.policy}" + ("  [oracle: reads the goal specification]" if report.oracle else ""))
    if report.errors:
        say("errors    " + "\n          ".join(report.errors))
    if report.dropped_subgoals:
        say(f"(the policy dropped its decoded subgoals {', '.join(map(str, report.dropped_subgoals))}: each "
            "repeats an earlier subgoal)")
    if report.policy_choice:
        from tgpo_embodied.cli_plan import choice_line

        say(choice_line(report.policy_choice))
    say()
    say(f"{'#':>3}  {'subgoal':<58} {'status':<17} tries  actions")
    for sub in report.subgoals:
        n = sum(a.subgoal == sub.index for a in report.actions)
        say(f"{sub.index:>3}  {sub.description[:58]:<58} {sub.status:<17} {sub.attempts:>5}  {n:>7}")
        if sub.reason and sub.status != "skipped":
            say(f"     {sub.reason}")
    failed = [a for a in report.actions if not (a.ok and a.check_ok)]
    for a in failed:
        why = a.reason or f"check: missing {a.missing}, unexpected {a.unexpected}"
        say(f"     ! {a.action}: {why}")
    say()
    say(f"S_feas {report.s_feas:.0f}   S_comp {report.s_comp:.2f}   SR {report.sr:.2f}   "
        f"actions {len(report.plan)} ok / {len(report.actions)} run   replans {report.replans}")
    unmet = [check.condition for check in report.goal if not check.met]
    if unmet:   # which conditions S_comp misses, in the goal file's form
        say("not met   " + "\n          ".join(c if isinstance(c, str) else json.dumps(c) for c in unmet))
    say(f"time      policy {report.policy_s:.2f} s, planning {report.planning_s:.2f} s, "
        f"{report.sim_time_s:.1f} s simulated, {report.wall_s:.1f} s wall")
    say(f"report    {out / REPORT_NAME}")
    if report.recording:
        say(f"recording {report.recording}   (open with: rerun {report.recording})")
    if new_folder:
        say(f"latest    {out.parent / LATEST_NAME} -> {out.name}")
    for note in notes:
        say(f"note      {note}")


def add_episode_parser(sub: Any) -> None:
    e = sub.add_parser(
        "episode", help="run a task end to end in the simulated house and record it for Rerun",
        description="Build the task's house in PyBullet, extract the scene graph from physics, ask the policy "
                    "for a decomposition trace and subgoals, then for each subgoal: Construct, solve with Fast "
                    "Downward, execute the sub-plan through the skills with a state-transition check after "
                    "every action, and replan from the observed state when a skill or a check fails. Writes "
                    "report.json and episode.rrd (each atomically) to a new folder "
                    "runs/episode-<task id>/<UTC timestamp>/ (runs/episode-<task id>/latest names the newest), "
                    "or to --out DIR, and prints where. Without --task it runs the shipped example. Exit 0 when it "
                    "ran (whatever the outcome), 2 on unusable input.")
    e.add_argument("--task", metavar="TASK",
                   help="task file (.json or .jsonl in the task format), behavior:ACTIVITY or recombined:N "
                        f"(default: {DEFAULT_TASK.relative_to(REPO)})")
    e.add_argument("--task-id", help="the task's id within a file of several")
    e.add_argument("--policy", default="reference", metavar="PATH|default|decoder|reference",
                   help=policy_help(default="reference"))
    e.add_argument("--max-new-tokens", type=positive_int, default=768, metavar="N",
                   help="decoding budget of a learned policy, >= 1 (default 768)")
    add_relevance_option(e)
    add_llm_options(e)
    e.add_argument("--failure-prob", type=probability, default=0.0, metavar="P",
                   help="make each action fail with probability P in [0, 1] (seeded); the runner must recover")
    e.add_argument("--seed", type=int, default=0, help="seed of the layout and the failure injection (default 0)")
    e.add_argument("--max-replans", type=non_negative_int, default=5, metavar="N",
                   help="replans allowed per episode after failed actions, >= 0 (default 5)")
    e.add_argument("--time-limit", type=positive_float, default=10.0, metavar="S",
                   help="seconds per planner call, > 0 (default 10)")
    e.add_argument("--out", metavar="DIR",
                   help="output folder, new or empty (default: a new runs/episode-<task id>/<UTC timestamp>/)")
    e.add_argument("--no-record", action="store_true", help="do not write a Rerun recording")
    e.add_argument("--spawn", action="store_true", help="also open a Rerun viewer, where one can be started")
    e.add_argument("--json", action="store_true", help="print the report as JSON")
    e.set_defaults(func=cmd_episode)


__all__ = ["DEFAULT_TASK", "RUNS", "add_episode_parser", "cmd_episode", "output_folder", "resolve_task"]
