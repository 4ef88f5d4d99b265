"""Benchmark: closed-loop episodes on task suites — SR, feasibility, completion, replans and time per task.

Suites: `example` (the shipped coffee task), `recombined` (the paper's 10 recombined
BEHAVIOR-1K tasks, table tab:combine_tasks), `behavior` (the 50 BEHAVIOR Challenge 2025
activities), `demo` (the five instructions published with the paper, on their real scenes,
`tgpo_embodied.demo_tasks`). `--policy` is the reference oracle by default (the upper bound;
it reads the goal, so what fails fails in the planner's model or in the simulated robot),
`default` for the shipped learned policy, or a checkpoint directory. `--failure-prob`
injects seeded action failures (paper: 0.1) to measure recovery by replanning. Prints a
markdown table and a summary (mean SR, and the symbolic SR of the same policy's output on
the task's scene from the verifier alone, as the in-run baseline: the gap is what physical
execution costs); writes JSON.

    python benchmarks/episodes.py --suite recombined [--policy default] [--failure-prob 0.1] [--seeds 1]
                                  [--json benchmarks/results/episodes-recombined.json]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from tqdm import tqdm

from planner.verifier import Verifier
from tgpo_embodied.episode import run_episode
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.choice import make_policy
from tgpo_embodied.task import Task, load_tasks, write_json_atomic

REPO = Path(__file__).resolve().parents[1]


def suite_tasks(name: str) -> list[Task]:
    if name == "example":
        return load_tasks(REPO / "examples" / "coffee_task.json")
    from tgpo_embodied.behavior import CHALLENGE_ACTIVITIES
    from tgpo_embodied.behavior.recombine import RECOMBINED_TASKS
    from tgpo_embodied.behavior.tasks import named_task

    if name == "recombined":
        return [named_task(f"recombined:{i}") for i in range(1, len(RECOMBINED_TASKS) + 1)]
    if name == "behavior":
        return [named_task(f"behavior:{a}") for a in CHALLENGE_ACTIVITIES]
    if name == "demo":
        import os

        from tgpo_embodied.demo_tasks import DEFAULT_DEMO_DIR, demo_tasks

        return demo_tasks(os.environ.get("TGPO_DEMO_DIR", DEFAULT_DEMO_DIR))
    raise SystemExit(f"unknown suite {name!r}: example, recombined, behavior or demo")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", default="recombined", choices=("example", "recombined", "behavior", "demo"))
    parser.add_argument("--policy", default="reference", help="reference (default), default (the shipped learned "
                        "policy) or a checkpoint directory")
    parser.add_argument("--failure-prob", type=float, default=0.0)
    parser.add_argument("--seeds", type=int, default=1, help="episodes per task, seeds 0..N-1")
    parser.add_argument("--max-replans", type=int, default=5)
    parser.add_argument("--time-limit", type=float, default=10.0, help="seconds per planner call")
    parser.add_argument("--json", default=None, help="results file (default benchmarks/results/episodes-SUITE.json)")
    args = parser.parse_args()
    tasks = suite_tasks(args.suite)
    rows: list[dict] = []
    skipped: list[dict] = []
    with Verifier(time_limit_s=args.time_limit) as verifier:
        policy = make_policy(args.policy, verifier)
        bar = tqdm(total=len(tasks) * args.seeds, desc=f"episodes ({args.suite})", unit="episode")
        for task in tasks:
            if not task.goal.conditions:    # every goal atom is outside the domain: nothing to measure
                skipped.append({"task": task.id, "unsupported": task.unsupported})
                bar.update(args.seeds)
                continue
            request = PolicyRequest(task.instruction, task.scene, task.goal if policy.is_oracle else None)
            symbolic = verifier.verify(task.scene, policy.propose(request), task.goal)
            for seed in range(args.seeds):
                report = run_episode(task, policy, verifier=verifier, failure_prob=args.failure_prob, seed=seed,
                                     max_replans=args.max_replans)
                failed = next((s for s in report.subgoals if s.status in ("infeasible", "execution_failed")), None)
                rows.append({
                    "task": task.id, "seed": seed, "s_feas": report.s_feas, "s_comp": report.s_comp,
                    "sr": report.sr, "symbolic_sr": symbolic.reward, "actions": len(report.plan),
                    "attempted": len(report.actions), "replans": report.replans, "wall_s": report.wall_s,
                    "sim_time_s": report.sim_time_s, "unsupported": len(task.unsupported),
                    "failure": f"{failed.description}: {failed.reason}" if failed else "",
                })
                bar.update(1)
        bar.close()
    print("\n| task | S_feas | S_comp | SR | symbolic SR | actions | replans | wall s | first failure |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['task']} | {r['s_feas']:.0f} | {r['s_comp']:.2f} | {r['sr']:.2f} | {r['symbolic_sr']:.2f} | "
              f"{r['actions']}/{r['attempted']} | {r['replans']} | {r['wall_s']:.1f} | {r['failure'][:90]} |")
    summary = {
        "suite": args.suite, "policy": policy.name + (" (oracle)" if policy.is_oracle else ""),
        "failure_prob": args.failure_prob, "episodes": len(rows),
        "mean_sr": statistics.fmean(r["sr"] for r in rows), "mean_symbolic_sr": statistics.fmean(
            r["symbolic_sr"] for r in rows), "mean_s_comp": statistics.fmean(r["s_comp"] for r in rows),
        "feasible": sum(r["s_feas"] == 1.0 for r in rows),
        "median_wall_s": statistics.median(r["wall_s"] for r in rows),
    }
    print(f"\nmean SR {summary['mean_sr']:.2f} (symbolic, verifier only: {summary['mean_symbolic_sr']:.2f}), "
          f"feasible {summary['feasible']}/{len(rows)}, median wall {summary['median_wall_s']:.1f} s per episode")
    if skipped:
        print(f"not expressible in the domain (empty goal after import, not counted): "
              f"{', '.join(s['task'] for s in skipped)}")
    summary["not_expressible"] = [s["task"] for s in skipped]
    out = Path(args.json) if args.json else REPO / "benchmarks" / "results" / f"episodes-{args.suite}.json"
    write_json_atomic(out, {"summary": summary, "rows": rows, "not_expressible": skipped})
    print(f"written {out}")


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - started:.1f} s")
