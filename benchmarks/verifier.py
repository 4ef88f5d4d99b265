"""Benchmark: time per subgoal planner call, naive unified-planning baseline vs the verifier.

For the same subgoal problems, in the same run:
  (a) baseline — a fresh unified-planning `OneshotPlanner(name="fast-downward")` per problem;
  (b) the verifier's solving path (Fast Downward worker pool + solution cache), cold cache
      (every problem new) and warm cache (every problem seen before).
Problems come from the fixture items (the subproblems the verifier poses when it rebuilds
the published plans; skipped when ../shared is absent), the shipped example, and
generated single-literal subgoals on the fixture and example scenes (some unsolvable).
Verdicts must be identical across (a) and (b). Prints a table of medians and ratios and
writes the numbers as JSON.

    python benchmarks/verifier.py [--generated 60] [--json benchmarks/results/verifier.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import random
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from planner.atoms import Literal, SymbolicState
from planner.construct import construct
from planner.domain import load_domain
from planner.problem import PlanningProblem
from planner.solver import SolveResult
from planner.specialise import DomainSpecialiser
from planner.state import state_from_scene
from planner.up_solver import UnifiedPlanningSolver
from planner.verifier import SolutionCache, Verifier
from scenes.reader import load_scene

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO.parent / "shared" / "fixtures" / "tgpo-demo"
TIME_LIMIT_S = 60.0


class RecordingSolver:
    """Wraps a solver and keeps every problem it is asked to solve."""

    def __init__(self, inner):  # type: ignore[no-untyped-def]
        self.inner = inner
        self.name = inner.name
        self.problems: list[PlanningProblem] = []

    def solve(self, domain_text: str, problem: PlanningProblem, time_limit_s: float) -> SolveResult:
        self.problems.append(problem)
        return self.inner.solve(domain_text, problem, time_limit_s)

    def close(self) -> None:
        self.inner.close()


@dataclass
class Row:
    source: str
    n: int
    baseline_s: float
    cold_s: float
    warm_s: float

    @property
    def cold_ratio(self) -> float:
        return self.baseline_s / self.cold_s

    @property
    def warm_ratio(self) -> float:
        return self.baseline_s / self.warm_s


def fixture_item_problems() -> list[PlanningProblem]:
    """The subproblems the verifier poses for the published model outputs (and the example)."""
    from planner.fast_downward import FastDownwardSolver

    cases = [(REPO / "examples" / "coffee_scene.json", (REPO / "examples" / "coffee_output.txt").read_text())]
    if FIXTURES.is_dir():
        for item in json.loads((FIXTURES / "items.json").read_text()):
            cases.append((FIXTURES / "scenes" / f"{item['scene']}.json", item["model_output"]))
    recorder = RecordingSolver(FastDownwardSolver())
    with Verifier(solver=recorder, cache=False) as verifier:
        for scene, text in cases:
            verifier.verify(load_scene(scene), text)
    return list(dict.fromkeys(recorder.problems))  # unique, in order


def generated_problems(count: int, seed: int) -> list[PlanningProblem]:
    """Random single-literal subgoals (holding, placing, opening, powering, handing over, some impossible)."""
    rng = random.Random(seed)
    scenes = [REPO / "examples" / "coffee_scene.json"]
    if FIXTURES.is_dir():
        scenes += sorted((FIXTURES / "scenes").glob("*.json"))
    states: list[SymbolicState] = [state_from_scene(load_scene(p)) for p in scenes]
    problems: list[PlanningProblem] = []
    while len(problems) < count:
        state = rng.choice(states)
        by_type: dict[str, list[str]] = {}
        for name, typ in state.objects.items():
            by_type.setdefault(typ, []).append(name)
        items = sorted(by_type.get("item", []) + by_type.get("container", []))
        supports = sorted(by_type.get("furniture", []) + by_type.get("device", []))
        agent = sorted(by_type["agent"])[0]
        kind = rng.choice(["holding", "place", "open", "power", "hand_over", "impossible"])
        if kind == "holding":
            atom: tuple[str, ...] = ("holding", agent, rng.choice(items))
        elif kind == "place":
            atom = ("item_on_surface", rng.choice(items), rng.choice(supports))
        elif kind == "open":
            openable = sorted(a[1] for a in state.atoms if a[0] == "can_be_opened" and a[1] in supports)
            atom = ("is_open", rng.choice(openable or supports))
        elif kind == "power":
            powerable = sorted(a[1] for a in state.atoms if a[0] == "is_powerable")
            atom = ("is_powered_on", rng.choice(powerable or supports))
        elif kind == "hand_over":
            atom = ("p_holding", sorted(by_type["person"])[0], rng.choice(items))
        else:
            closed = sorted(s for s in supports if ("can_be_opened", s) not in state.atoms)
            atom = ("is_open", rng.choice(closed or supports))
        problem = construct(state, [Literal(atom)])
        if problem.goal:
            problems.append(problem)
    return list(dict.fromkeys(problems))


def time_calls(solve, problems: list[PlanningProblem], label: str) -> tuple[list[float], list[str]]:  # type: ignore[no-untyped-def]
    times, verdicts = [], []
    for problem in tqdm(problems, desc=label, leave=False):
        start = time.perf_counter()
        result = solve(problem)
        times.append(time.perf_counter() - start)
        verdicts.append(result.status.value)
    return times, verdicts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--generated", type=int, default=60, help="number of generated subgoal problems")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "verifier.json"),
                        help="where to write the numbers")
    args = parser.parse_args(argv)

    from planner.fast_downward import FastDownwardSolver

    specialiser = DomainSpecialiser(load_domain())
    sets = {"fixture items": fixture_item_problems(), "generated": generated_problems(args.generated, args.seed)}
    baseline = UnifiedPlanningSolver("fast-downward")
    fast = FastDownwardSolver()
    first = sets["generated"][0]
    fast.solve(specialiser.text_for(first), first, TIME_LIMIT_S)  # start the worker pool outside the timings
    rows: list[Row] = []
    mismatches: list[str] = []
    for source, problems in sets.items():
        cache = SolutionCache()

        def cached(problem: PlanningProblem, cache: SolutionCache = cache) -> SolveResult:
            # The verifier's path: cache lookup, domain specialisation, worker-pool call.
            return cache.get_or_solve(
                problem.key, lambda: fast.solve(specialiser.text_for(problem), problem, TIME_LIMIT_S))[0]

        def naive(problem: PlanningProblem) -> SolveResult:
            return baseline.solve(specialiser.text_for(problem), problem, TIME_LIMIT_S)

        base_t, base_v = time_calls(naive, problems, f"{source}: baseline")
        cold_t, cold_v = time_calls(cached, problems, f"{source}: cold")
        # Fresh copies, as Construct makes them: the warm path pays for hashing the problem too.
        copies = [dataclasses.replace(p) for p in problems]
        warm_t, warm_v = time_calls(cached, copies, f"{source}: warm")
        for p, a, b, c in zip(problems, base_v, cold_v, warm_v, strict=True):
            if not (a == b == c):
                mismatches.append(f"{source}: {p.key[:10]} baseline={a} cold={b} warm={c}")
        rows.append(Row(source, len(problems), statistics.median(base_t), statistics.median(cold_t),
                        statistics.median(warm_t)))
    fast.close()
    baseline.close()

    print(f"\nMedian time per subgoal planner call ({os.cpu_count()} CPUs)\n")
    header = f"{'problems':<15}{'n':>5}{'UP fresh (a)':>15}{'cold (b)':>12}{'warm (b)':>12}{'a/cold':>9}{'a/warm':>10}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r.source:<15}{r.n:>5}{r.baseline_s * 1e3:>12.1f} ms{r.cold_s * 1e3:>9.1f} ms"
              f"{r.warm_s * 1e6:>9.1f} µs{r.cold_ratio:>8.1f}x{r.warm_ratio:>9.0f}x")
    print(f"\nverdicts identical: {not mismatches}")
    for m in mismatches:
        print("  MISMATCH", m)

    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {"rows": [{**r.__dict__, "cold_ratio": r.cold_ratio, "warm_ratio": r.warm_ratio} for r in rows],
               "verdicts_identical": not mismatches, "mismatches": mismatches, "cpus": os.cpu_count()}
    with tempfile.NamedTemporaryFile("w", dir=out.parent, delete=False, suffix=".tmp") as f:
        json.dump(payload, f, indent=2)
    os.replace(f.name, out)
    print(f"wrote {out}")
    return 0 if not mismatches else 1


if __name__ == "__main__":
    sys.exit(main())
