"""`tgpo episode`: run one task end to end in the simulated house and record it for Rerun.

Without arguments it runs the shipped example task (examples/coffee_task.json) with the
reference policy (`--policy default` or a checkpoint directory runs a learned one),
writes `runs/episode-<task>/report.json` and `episode.rrd`, and prints
the subgoals, the executed actions and S_feas / S_comp / SR.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tgpo_embodied.cli_base import EXIT_OK, UsageError, resolve_policy
from tgpo_embodied.policy.choice import policy_help

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TASK = REPO / "examples" / "coffee_task.json"


def resolve_task(spec: str | None, task_id: str | None) -> Any:
    """A task from a JSON/JSONL file (first task, or the one with `task_id`) or a named BEHAVIOR-1K task.

    `behavior:NAME` imports a BEHAVIOR-1K activity from the bddl package; `recombined:N`
    (1-10) is one of the paper's ten recombined tasks.
    """
    from tgpo_embodied.task import TaskError, load_tasks

    if spec is not None and spec.startswith(("behavior:", "recombined:")):
        from tgpo_embodied.behavior.tasks import named_task

        try:
            return named_task(spec)
        except (KeyError, ValueError) as err:
            raise UsageError(str(err)) from None
    path = Path(spec) if spec is not None else DEFAULT_TASK
    if spec is None and not path.exists():
        raise UsageError(f"the default task {path} is missing (run from a source checkout, or give --task FILE)")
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
    raise UsageError(f"{path} has no task with id {task_id!r} (ids: {', '.join(t.id for t in tasks[:10])}"
                     f"{', ...' if len(tasks) > 10 else ''})")


def cmd_episode(args: argparse.Namespace) -> int:
    """Run the episode, write the report (atomically) and the recording; exit 0 whatever the outcome."""
    from tqdm import tqdm

    from planner.verifier import Verifier
    from tgpo_embodied.episode import run_episode, write_report

    if not 0.0 <= args.failure_prob <= 1.0:
        raise UsageError(f"--failure-prob must be in [0, 1], got {args.failure_prob}")
    if args.max_replans < 0:
        raise UsageError(f"--max-replans must be >= 0, got {args.max_replans}")
    task = resolve_task(args.task, args.task_id)
    out = Path(args.out) if args.out else Path("runs") / f"episode-{task.id}"
    out.mkdir(parents=True, exist_ok=True)
    rrd = None if args.no_record else out / "episode.rrd"
    recorder = None
    if rrd is not None:
        from viz.recording import EpisodeRecorder

        recorder = EpisodeRecorder(rrd, spawn=args.spawn)
    try:
        with Verifier(time_limit_s=args.time_limit) as verifier, \
                tqdm(desc=f"episode {task.id}", unit="action", file=sys.stderr, disable=args.json) as bar:
            policy: Any = resolve_policy(args.policy, verifier, max_new_tokens=args.max_new_tokens)
            report = run_episode(task, policy, verifier=verifier, failure_prob=args.failure_prob, seed=args.seed,
                                 max_replans=args.max_replans, recorder=recorder, progress=bar)
    finally:
        if recorder is not None:
            recorder.close()
    report.recording = str(rrd) if rrd is not None else None
    write_report(report, out / "report.json")
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
        return EXIT_OK
    _print_report(report, out, recorder)
    return EXIT_OK


def _print_report(report: Any, out: Path, recorder: Any) -> None:
    print(f"task      {report.task_id} ({report.category}): {report.instruction}")
    print(f"policy    {report.policy}" + ("  [oracle: reads the goal specification]" if report.oracle else ""))
    if report.errors:
        print("errors    " + "\n          ".join(report.errors))
    if report.dropped_subgoals:
        print(f"(the policy dropped its decoded subgoals {', '.join(map(str, report.dropped_subgoals))}: each "
              "repeats an earlier subgoal)")
    print()
    print(f"{'#':>3}  {'subgoal':<58} {'status':<17} tries  actions")
    for sub in report.subgoals:
        n = sum(a.subgoal == sub.index for a in report.actions)
        print(f"{sub.index:>3}  {sub.description[:58]:<58} {sub.status:<17} {sub.attempts:>5}  {n:>7}")
        if sub.reason and sub.status != "skipped":
            print(f"     {sub.reason}")
    failed = [a for a in report.actions if not (a.ok and a.check_ok)]
    for a in failed:
        why = a.reason or f"check: missing {a.missing}, unexpected {a.unexpected}"
        print(f"     ! {a.action}: {why}")
    print()
    print(f"S_feas {report.s_feas:.0f}   S_comp {report.s_comp:.2f}   SR {report.sr:.2f}   "
          f"actions {len(report.plan)} ok / {len(report.actions)} run   replans {report.replans}")
    print(f"time      policy {report.policy_s:.2f} s, planning {report.planning_s:.2f} s, "
          f"{report.sim_time_s:.1f} s simulated, {report.wall_s:.1f} s wall")
    print(f"report    {out / 'report.json'}")
    if report.recording:
        print(f"recording {report.recording}   (open with: rerun {report.recording})")
    for note in getattr(recorder, "notes", []) or []:
        print(f"note      {note}")


def add_episode_parser(sub: Any) -> None:
    e = sub.add_parser(
        "episode", help="run a task end to end in the simulated house and record it for Rerun",
        description="Build the task's house in PyBullet, extract the scene graph from physics, ask the policy "
                    "for a decomposition trace and subgoals, then for each subgoal: Construct, solve with Fast "
                    "Downward, execute the sub-plan through the skills with a state-transition check after "
                    "every action, and replan from the observed state when a skill or a check fails. Writes "
                    "OUT/report.json (atomically) and OUT/episode.rrd. Without --task it runs the shipped "
                    "example. Exit 0 when it ran (whatever the outcome), 2 on unusable input.")
    e.add_argument("--task", metavar="TASK",
                   help="task file (.json or .jsonl in the task format), behavior:ACTIVITY or recombined:N "
                        f"(default: {DEFAULT_TASK.relative_to(REPO)})")
    e.add_argument("--task-id", help="the task's id within a file of several")
    e.add_argument("--policy", default="reference", metavar="PATH|default|reference",
                   help=policy_help(default="reference"))
    e.add_argument("--max-new-tokens", type=int, default=768, help="decoding budget of a learned policy")
    e.add_argument("--failure-prob", type=float, default=0.0, metavar="P",
                   help="make each action fail with probability P (seeded); the runner must recover")
    e.add_argument("--seed", type=int, default=0, help="seed of the layout and the failure injection (default 0)")
    e.add_argument("--max-replans", type=int, default=5, metavar="N",
                   help="replans allowed per episode after failed actions (default 5)")
    e.add_argument("--time-limit", type=float, default=10.0, help="seconds per planner call (default 10)")
    e.add_argument("--out", metavar="DIR", help="output folder (default runs/episode-<task id>)")
    e.add_argument("--no-record", action="store_true", help="do not write a Rerun recording")
    e.add_argument("--spawn", action="store_true", help="also open a Rerun viewer, where one can be started")
    e.add_argument("--json", action="store_true", help="print the report as JSON")
    e.set_defaults(func=cmd_episode)


__all__ = ["DEFAULT_TASK", "add_episode_parser", "cmd_episode", "resolve_task"]
