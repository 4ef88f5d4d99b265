"""Benchmark: building, settling and extracting the PyBullet household against scene size.

For every fixture scene (../shared/fixtures/tgpo-demo/scenes, skipped when absent) and the
shipped example: layout, build, settle (1 s of simulated time) and extract times, the
number of nodes and bodies, and whether the round trip is exact. Each scene is measured
`--repeats` times and the median is reported. The issue's target: a 220-object scene
builds and extracts in at most 10 s on 2 cores; the last column is the ratio to it.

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

from scenes.extract import diff_scene_graphs, extract_scene_graph
from scenes.layout import plan_layout
from scenes.reader import load_scene
from scenes.world import build_world

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO.parent / "shared" / "fixtures" / "tgpo-demo" / "scenes"
TARGET_S = 10.0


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

    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=out.parent, delete=False, suffix=".tmp") as f:
        json.dump({"rows": rows, "target_s": TARGET_S, "cpus": os.cpu_count()}, f, indent=2)
    os.replace(f.name, out)
    print(f"wrote {out}")
    return 0 if all(r["exact"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
