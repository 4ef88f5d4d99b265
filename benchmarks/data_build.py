"""Benchmark: `tgpo data build` throughput — verified training tasks per second, and the 20,000-task projection.

Builds the same small dataset (training split only, no test splits) twice in temporary
folders: with one worker (the baseline, measured in the same run) and with `--workers`
(default 2), and reports annotated tasks per second, the parallel speed-up and the
projected wall time of 20,000 verified training tasks against the issue's target of
45 minutes on 2 cores. Both builds must produce identical files (the build does not
depend on the worker count). Medians over `--repeats`. A small build overstates the
projection: start-up and the last chunk's overshoot (candidates annotated beyond the
count) weigh more; a full `--train 20000` build measured 37 min on 2 shared cores.

    python benchmarks/data_build.py [--train 200] [--workers 2] [--repeats 1]
"""

from __future__ import annotations

import argparse
import filecmp
import statistics
import tempfile
from pathlib import Path

from tgpo_embodied.data.build import BuildConfig, build_dataset
from tgpo_embodied.task import write_json_atomic

REPO = Path(__file__).resolve().parents[1]
TARGET_TASKS = 20_000
TARGET_S = 45 * 60


def timed_build(train: int, workers: int, folder: Path) -> tuple[float, int, int]:
    """(seconds, training tasks kept, tasks annotated) of one fresh build."""
    cfg = BuildConfig(seed=0, train=train, test_easy=0, test_complex=0, test_abstract=0)
    result = build_dataset(cfg, folder, workers=workers)
    return result.seconds, result.counts.get("train", 0), result.annotated_now


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--train", type=int, default=200, help="training tasks per build (default 200)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "results" / "data_build.json"))
    args = parser.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory(prefix="tgpo-bench-data-") as tmp:
        for workers in (1, args.workers):
            runs = [timed_build(args.train, workers, Path(tmp) / f"w{workers}-r{r}") for r in range(args.repeats)]
            seconds = statistics.median(r[0] for r in runs)
            kept, annotated = runs[0][1], runs[0][2]
            rows[workers] = {"seconds": seconds, "kept": kept, "annotated": annotated,
                             "kept_per_s": kept / seconds, "projected_20k_s": TARGET_TASKS / (kept / seconds)}
        same = filecmp.cmp(Path(tmp) / "w1-r0" / "train.jsonl", Path(tmp) / f"w{args.workers}-r0" / "train.jsonl",
                           shallow=False)
    base, par = rows[1], rows[args.workers]
    print(f"\n{'workers':>7} {'kept':>6} {'annotated':>9} {'seconds':>8} {'kept/s':>7} {'20k projected':>14}")
    for workers, r in rows.items():
        print(f"{workers:>7} {r['kept']:>6} {r['annotated']:>9} {r['seconds']:>8.1f} {r['kept_per_s']:>7.2f} "
              f"{r['projected_20k_s'] / 60:>11.1f} min")
    print(f"\nspeed-up with {args.workers} workers vs 1 (same run): {base['seconds'] / par['seconds']:.2f}x; "
          f"projected 20,000 tasks: {par['projected_20k_s'] / 60:.1f} min = "
          f"{par['projected_20k_s'] / TARGET_S:.2f} of the 45 min target; identical files: {same}")
    write_json_atomic(args.json, {"rows": {str(k): v for k, v in rows.items()}, "identical": same,
                                  "target_s": TARGET_S, "target_tasks": TARGET_TASKS})
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
