"""Benchmark: the PyBullet household — build and extraction against scene size, A*, skills.

1. For every fixture scene (../shared/fixtures/tgpo-demo/scenes, skipped when absent) and
   the shipped example: layout, build, settle (1 s of simulated time) and extract times,
   the number of nodes and bodies, and whether the round trip is exact (median of
   `--repeats` runs). Target: a 220-object scene builds and extracts in at most 10 s.
2. A* on the largest scene: occupancy-grid build and path planning from the agent's
   spawn point to every piece of furniture.
3. The 20-action plan benchmarks/plans/coffee_20_actions.txt executed in the example
   house with transition checks: wall time per skill and in all. Target: at most 30 s.

    python benchmarks/sim.py [--repeats 3] [--json benchmarks/results/sim.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

from planner.atoms import GroundAction
from scenes.extract import diff_scene_graphs, extract_scene_graph
from scenes.layout import plan_layout, spawn_point
from scenes.reader import load_scene
from scenes.world import build_world
from skills.executor import execute_plan
from skills.house import open_house
from skills.navigation import OccupancyGrid, plan_path

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO.parent / "shared" / "fixtures" / "tgpo-demo" / "scenes"
TARGET_S = 10.0
PLAN_TARGET_S = 30.0
PLAN = REPO / "benchmarks" / "plans" / "coffee_20_actions.txt"


def measure(path: Path) -> dict:
    graph = load_scene(path)
    start = time.perf_counter()
    layout = plan_layout(graph)
    layout_s = time.perf_counter() - start
    with build_world(graph, layout) as world:
        start = time.perf_counter()
        extracted = extract_scene_graph(world)
        extract_s = time.perf_counter() - start
        return {
            "scene": path.stem, "objects": len(graph.objects), "furniture": len(graph.furnitures),
            "rooms": len(graph.rooms), "bodies": len(world.bodies) + len(world.walls),
            "layout_s": layout_s, "build_s": world.timings.build_s, "settle_s": world.timings.settle_s,
            "extract_s": extract_s, "exact": not diff_scene_graphs(graph, extracted),
        }


def astar_timings(path: Path) -> dict:
    """Grid build and A* from the agent's spawn point to every piece of furniture of one scene."""
    graph = load_scene(path)
    layout = plan_layout(graph)
    with build_world(graph, layout, settle_s=0.0) as world:
        start = time.perf_counter()
        grid = OccupancyGrid.from_world(world)
        grid_s = time.perf_counter() - start
        origin = spawn_point(layout, graph, graph.agents[0].name)
        times, found = [], 0
        for plan in layout.furniture.values():
            room = next((r for r in layout.rooms if r.name == plan.room), None)
            start = time.perf_counter()
            found += plan_path(grid, origin, plan.body, region=room) is not None
            times.append(time.perf_counter() - start)
    return {"scene": path.stem, "grid_s": grid_s, "astar_median_s": statistics.median(times),
            "astar_max_s": max(times), "targets": len(times), "paths_found": found}


def plan_timings(repeats: int) -> dict:
    """Execute the 20-action plan in the example house; median wall time per skill and in all."""
    from tgpo_embodied.cli import read_plan

    actions: list[GroundAction] = read_plan(str(PLAN))
    per_skill: dict[str, list[float]] = {}
    totals, completed = [], True
    for _ in range(repeats):
        with open_house(load_scene(REPO / "examples" / "coffee_scene.json")) as ctx:
            start = time.perf_counter()
            report = execute_plan(ctx, actions)
            totals.append(time.perf_counter() - start)
        completed &= report.completed
        for record in report.records:
            per_skill.setdefault(GroundAction.parse(record.action).name, []).append(record.wall_s)
    return {"actions": len(actions), "completed": completed, "total_s": statistics.median(totals),
            "per_skill_s": {k: statistics.median(v) for k, v in sorted(per_skill.items())}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="runs per scene (median reported)")
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "sim.json"))
    args = parser.parse_args(argv)

    scenes = [REPO / "examples" / "coffee_scene.json"]
    if FIXTURES.is_dir():
        scenes += sorted(FIXTURES.glob("*.json"))
    rows = []
    for path in tqdm(scenes, desc="scenes"):
        runs = [measure(path) for _ in range(args.repeats)]
        row = dict(runs[0])
        for key in ("layout_s", "build_s", "settle_s", "extract_s"):
            row[key] = statistics.median(r[key] for r in runs)
        row["total_s"] = row["layout_s"] + row["build_s"] + row["settle_s"] + row["extract_s"]
        rows.append(row)
    rows.sort(key=lambda r: r["objects"])

    header = (f"{'scene':<16}{'rooms':>6}{'furn':>6}{'objs':>6}{'bodies':>8}{'layout':>9}{'build':>8}"
              f"{'settle':>8}{'extract':>9}{'total':>8}{'/target':>9}  exact")
    print(f"\nMedian of {args.repeats} runs per scene, seconds ({os.cpu_count()} CPUs)\n")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['scene']:<16}{r['rooms']:>6}{r['furniture']:>6}{r['objects']:>6}{r['bodies']:>8}"
              f"{r['layout_s']:>9.3f}{r['build_s']:>8.3f}{r['settle_s']:>8.3f}{r['extract_s']:>9.3f}"
              f"{r['total_s']:>8.2f}{r['total_s'] / TARGET_S:>9.2f}  {r['exact']}")
    largest = rows[-1]
    print(f"\nlargest scene ({largest['scene']}, {largest['objects']} objects): {largest['total_s']:.2f} s "
          f"= {largest['total_s'] / TARGET_S:.2f} of the {TARGET_S:.0f} s target; "
          f"exact round trips: {sum(r['exact'] for r in rows)}/{len(rows)}")

    largest_path = REPO / "examples" / "coffee_scene.json" if largest["scene"] == "coffee_scene" \
        else FIXTURES / f"{largest['scene']}.json"
    astar = astar_timings(largest_path)
    print(f"\nA* on {astar['scene']}: grid {astar['grid_s'] * 1e3:.1f} ms; to {astar['targets']} furniture "
          f"pieces: median {astar['astar_median_s'] * 1e3:.1f} ms, max {astar['astar_max_s'] * 1e3:.1f} ms, "
          f"{astar['paths_found']}/{astar['targets']} paths found")

    plan = plan_timings(args.repeats)
    print(f"\n{plan['actions']}-action plan in the example house (median of {args.repeats}): "
          f"{plan['total_s']:.2f} s = {plan['total_s'] / PLAN_TARGET_S:.3f} of the {PLAN_TARGET_S:.0f} s target; "
          f"completed: {plan['completed']}")
    print(f"{'skill':<24}{'median wall':>12}")
    for name, seconds in plan["per_skill_s"].items():
        print(f"{name:<24}{seconds * 1e3:>9.1f} ms")

    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=out.parent, delete=False, suffix=".tmp") as f:
        json.dump({"rows": rows, "target_s": TARGET_S, "astar": astar, "plan": plan, "cpus": os.cpu_count()},
                  f, indent=2)
    os.replace(f.name, out)
    print(f"wrote {out}")
    return 0 if all(r["exact"] for r in rows) and plan["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
