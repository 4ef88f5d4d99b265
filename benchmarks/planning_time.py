"""Benchmark: planning time per task (policy + solving) of the learned policy, against the reference oracle in
the same run.

For each task (default the Complex test split of a built data folder; `--split real` the 71 hand-written
tasks over the 20 demo houses): the policy writes its output (the learned policy as the commands run it: its
greedy answer and `--samples` sampled ones, the planner's feasibility check of each and its choice among them,
seeing only the instruction and the scene; with samples, also its greedy answer alone, in the same run), then
the verifier solves every subgoal with Fast Downward. Reports
median and 90th percentile of policy, solving and total seconds, the SR of the outputs, and the ratio of the
learned policy's median total to the oracle's (whose policy time is its own goal-driven search). A robot lives
in one house and the learned policy keeps a house's scene prefix, so the first instruction in a house and the
later ones are also reported apart (tasks in file order; the real set lists each house's tasks together).
Targets of the language-prior issue, 2 CPU cores: median total <= 3 s per generated Complex task, and on the
demo houses <= 6 s for a later instruction in a house and <= 10 s for the first. An infeasible output stops
at its first unsolvable subgoal, so while fewer than half the outputs are feasible the target is judged on
the median over the feasible ones.

    python benchmarks/planning_time.py --data data [--split test_complex.jsonl|real] [--limit 50]
                                       [--policy default] [--samples 8] [--fp32-baseline]
                                       [--json benchmarks/results/planning-time.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import time
from pathlib import Path

from task_args import load_split
from tqdm import tqdm

from planner.verifier import Verifier
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.choice import DEFAULT_SAMPLES, make_policy
from tgpo_embodied.task import write_json_atomic

REPO = Path(__file__).resolve().parents[1]


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _house_key(task) -> str:
    """Which house a task is in (its scene graph's content), to tell a first instruction in it from a later one."""
    return hashlib.sha256(json.dumps(task.scene.to_dict(), sort_keys=True).encode()).hexdigest()


def measure(policy, tasks, verifier) -> dict:
    """Per-task policy and solve seconds and SR; the summary of their distribution, also for the first
    instruction in each house and the later ones apart."""
    policy_s, solve_s, total_s, sr, feasible, first = [], [], [], [], [], []
    seen: set[str] = set()
    for task in tqdm(tasks, desc=policy.name, unit="task"):
        key = _house_key(task)
        first.append(key not in seen)
        seen.add(key)
        t0 = time.perf_counter()
        text = policy.propose(PolicyRequest(task.instruction, task.scene, task.goal if policy.is_oracle else None))
        t1 = time.perf_counter()
        result = verifier.verify(task.scene, text, task.goal)
        t2 = time.perf_counter()
        policy_s.append(t1 - t0)
        solve_s.append(t2 - t1)
        total_s.append(t2 - t0)
        sr.append(result.reward)
        feasible.append(result.feasible)
    # An infeasible output stops at its first unsolvable subgoal, so its time undercounts a full solve: the
    # median over feasible outputs (every subgoal solved) is the cost of a plan that works.
    feasible_total = [t for t, ok in zip(total_s, feasible, strict=True) if ok]
    return {"policy": policy.name, "oracle": policy.is_oracle, "tasks": len(tasks),
            "median_policy_s": statistics.median(policy_s), "median_solve_s": statistics.median(solve_s),
            "median_total_s": statistics.median(total_s), "p90_total_s": _quantile(total_s, 0.9),
            "median_total_feasible_s": statistics.median(feasible_total) if feasible_total else None,
            "sr": statistics.fmean(sr), "feasible": sum(feasible), "houses": len(seen),
            "median_total_first_in_house_s": _median_where(total_s, first, True),
            "median_total_later_in_house_s": _median_where(total_s, first, False)}


def _median_where(values: list[float], flags: list[bool], wanted: bool) -> float | None:
    chosen = [v for v, f in zip(values, flags, strict=True) if f is wanted]
    return statistics.median(chosen) if chosen else None


def _verdict(learned: dict, real: bool) -> str:
    """The issue's targets: Complex median total <= 3 s; demo houses <= 6 s later in a house, <= 10 s first.
    On all outputs when most are feasible; else on the feasible ones (at least 5), since failing outputs stop
    before most planner calls."""
    if real:
        later, first = learned["median_total_later_in_house_s"], learned["median_total_first_in_house_s"]
        parts = [f"later in a house {later:.2f} s (<= 6 s: {'met' if later <= 6.0 else 'NOT met'})"
                 if later is not None else "no later instructions",
                 f"first in a house {first:.2f} s (<= 10 s: {'met' if first <= 10.0 else 'NOT met'})"]
        return "; ".join(parts)
    if learned["feasible"] * 2 >= learned["tasks"]:
        return "met" if learned["median_total_s"] <= 3.0 else "NOT met"
    if learned["feasible"] < 5:
        return f"not measurable: only {learned['feasible']} of {learned['tasks']} outputs are feasible"
    met = "met" if learned["median_total_feasible_s"] <= 3.0 else "NOT met"
    return (f"{met} on the {learned['feasible']} feasible outputs of {learned['tasks']} "
            f"(median {learned['median_total_feasible_s']:.2f} s)")


def _tasks(args: argparse.Namespace) -> list:
    """The split's first --limit tasks, or the real-scene set (`--split real`)."""
    if args.split != "real":
        return load_split(args, "planning_time.py")   # a clear exit on a missing or malformed file
    import torch

    from tgpo_embodied.data.real_scenes import DEFAULT_DEMO_DIR, real_scene_tasks
    from tgpo_embodied.task import TaskError

    torch.set_num_threads(args.threads)
    try:
        return real_scene_tasks(os.environ.get("TGPO_DEMO_DIR", DEFAULT_DEMO_DIR))[: args.limit]
    except TaskError as err:
        raise SystemExit(f"planning_time.py: {err}") from None


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", default="data", help="built data folder")
    parser.add_argument("--split", default="test_complex.jsonl",
                        help="task file in --data, or real (the 71 tasks over the demo houses)")
    parser.add_argument("--limit", type=int, default=50, help="first N tasks of the split")
    parser.add_argument("--policy", default="default", help="learned policy: default (shipped) or a checkpoint")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                        help=f"sampled answers beside the greedy one (default {DEFAULT_SAMPLES}, as the commands)")
    parser.add_argument("--fp32-baseline", action="store_true",
                        help="also run the goal reader in fp32 (TGPO_READER_FP32=1) in the same run, the baseline of "
                             "its bf16 encoding on a CPU with native bf16")
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "planning-time.json"))
    args = parser.parse_args()
    tasks = _tasks(args)
    with Verifier() as verifier:  # a fresh verifier each: no subgoal solved by one is a cache hit for another
        learned = measure(make_policy(args.policy, verifier, samples=args.samples), tasks, verifier)
    learned["policy"] += f" (greedy + {args.samples} samples)" if args.samples else " (greedy)"
    rows = [learned]
    if args.samples:
        with Verifier() as verifier:
            greedy = measure(make_policy(args.policy, verifier, samples=0), tasks, verifier)
        greedy["policy"] += " (greedy alone)"
        rows.append(greedy)
    if args.fp32_baseline:
        os.environ["TGPO_READER_FP32"] = "1"       # read when the reader loads
        with Verifier() as verifier:
            fp32 = measure(make_policy(args.policy, verifier, samples=args.samples), tasks, verifier)
        del os.environ["TGPO_READER_FP32"]
        fp32["policy"] += " (fp32)"
        rows.append(fp32)
    with Verifier() as verifier:
        oracle = measure(make_policy("reference", verifier), tasks, verifier)
    rows.append(oracle)
    print(f"\n{args.split}, first {len(tasks)} tasks, {args.threads} torch threads\n")
    print("| policy | median policy s | median solve s | median total s | p90 total s | median total s, "
          "feasible outputs | first in a house | later in a house | SR | feasible |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        name = r["policy"]
        cells = [_cell(r[k]) for k in ("median_total_feasible_s", "median_total_first_in_house_s",
                                       "median_total_later_in_house_s")]
        print(f"| {name} | {r['median_policy_s']:.2f} | {r['median_solve_s']:.2f} | {r['median_total_s']:.2f} | "
              f"{r['p90_total_s']:.2f} | {' | '.join(cells)} | {r['sr']:.3f} | {r['feasible']}/{r['tasks']} |")
    ratio = learned["median_total_s"] / oracle["median_total_s"] if oracle["median_total_s"] else float("nan")
    verdict = _verdict(learned, args.split == "real")
    print(f"\n{learned['houses']} houses; learned / oracle median total: {ratio:.2f}x; target: {verdict}")
    if args.samples:
        print(f"with {args.samples} samples / greedy alone, median total: "
              f"{learned['median_total_s'] / max(rows[1]['median_total_s'], 1e-9):.2f}x")
    if args.fp32_baseline:
        print(f"as run / in fp32, median total: {learned['median_total_s'] / max(fp32['median_total_s'], 1e-9):.2f}x")
    write_json_atomic(Path(args.json), {"split": args.split, "threads": args.threads, "rows": rows,
                                        "ratio_learned_to_oracle": ratio})
    print(f"written {args.json}")


if __name__ == "__main__":
    main()
