"""`tgpo data build`: scenes, personas, tasks, oracle annotation and filtering, written as the dataset's splits.

Layout of the build folder DIR:

    scenes/train_NNNN.json, scenes/test_NNNN.json (procedural households),
    scenes/{train,test}_aug_<name>.json (augmented copies of --base-scenes)
    train.jsonl, test_easy.jsonl, test_complex.jsonl, test_abstract.jsonl
    stats.json, stats.md, plots/*.png
    .shards/config.json, .shards/<split>-NNNNN.jsonl (annotated chunks; what a rerun resumes from)

Tasks refer to their scene by path relative to DIR, so the JSONL stays small. The
training split keeps only tasks whose oracle annotation verifies with R = 1 (paper,
section `sec:data-generation` (c)); the test splits keep every task, with its verdict.

Determinism: every chunk is generated and annotated from (seed, split, chunk index)
alone, and the final files are assembled in chunk order, so the files do not depend on
the number of workers or on how often the build was interrupted. Resuming is automatic:
a rerun with the same arguments skips the shards that exist (each is written atomically).
"""

from __future__ import annotations

import json
import math
import random
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from scenes.procedural import MAX_NODES, MIN_NODES, generate_household
from tgpo_embodied.data.annotate import (
    Annotator,
    ChunkSpec,
    WorkerSetup,
    chunk_seed,
    init_worker,
    is_complete,
    run_in_worker,
)
from tgpo_embodied.task import write_json_atomic, write_text_atomic

TEST_SPLITS = ("test_easy", "test_complex", "test_abstract")
#: The paper's persona count (appendix `nips_app:synthetic_dataset`).
N_PERSONAS = 1677
CONFIG_VERSION = 1


class BuildError(ValueError):
    """Arguments that cannot be built (the CLI reports it as a usage error)."""


@dataclass(frozen=True)
class BuildConfig:
    """Everything that determines the files; `workers` and the progress bar do not."""

    seed: int
    train: int
    test_easy: int = 146
    test_complex: int = 94
    test_abstract: int = 108
    base_scenes: str | None = None
    scene_nodes: tuple[int, int] = (50, 350)
    train_scenes: int | None = None     # procedural training households (default: about one per 20 tasks)
    test_scenes: int | None = None      # procedural test households (default: about one per 10 tasks)
    personas: int = N_PERSONAS
    chunk: int = 20                     # training candidates per category per chunk (test: 3 * chunk per chunk)
    time_limit_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("train", "test_easy", "test_complex", "test_abstract"):
            if getattr(self, name) < 0:
                raise BuildError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(self, name)}")
        lo, hi = self.scene_nodes
        if not MIN_NODES <= lo <= hi <= MAX_NODES:
            raise BuildError(f"--scene-nodes must be LO:HI with {MIN_NODES} <= LO <= HI <= {MAX_NODES}, "
                             f"got {lo}:{hi}")
        for name in ("train_scenes", "test_scenes"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise BuildError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.personas < 1 or self.chunk < 1:
            raise BuildError("--personas and --chunk must be >= 1")

    @property
    def n_train_scenes(self) -> int:
        return self.train_scenes or max(4, min(1000, math.ceil(self.train / 20)))

    @property
    def n_test_scenes(self) -> int:
        n = self.test_easy + self.test_complex + self.test_abstract
        return self.test_scenes or max(4, min(200, math.ceil(n / 10)))

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["scene_nodes"] = list(self.scene_nodes)
        data["version"] = CONFIG_VERSION
        return data


def parse_nodes(text: str) -> tuple[int, int]:
    try:
        lo, hi = (int(x) for x in text.split(":"))
    except ValueError:
        raise BuildError(f"--scene-nodes must be LO:HI (two integers), got {text!r}") from None
    return lo, hi


# ---------------------------------------------------------------------- scenes
def scene_sizes(cfg: BuildConfig, split: str, n: int) -> list[int]:
    """Node counts in the configured range, log-normal around 130 (mean about 142 for 50:350, as in the paper)."""
    lo, hi = cfg.scene_nodes
    rng = random.Random(f"tgpo-data-sizes:{cfg.seed}:{split}")
    centre = min(max(130, lo), hi)
    return [min(hi, max(lo, round(rng.lognormvariate(math.log(centre), 0.4)))) for _ in range(n)]


def _base_scene_files(cfg: BuildConfig) -> list[Path]:
    if cfg.base_scenes is None:
        return []
    folder = Path(cfg.base_scenes)
    if not folder.is_dir():
        raise BuildError(f"--base-scenes {folder}: not a readable folder")
    try:
        files = sorted(folder.glob("*.json"))
    except OSError as err:
        raise BuildError(f"--base-scenes {folder}: {err.strerror or err}") from None
    if not files:
        raise BuildError(f"--base-scenes {folder} holds no *.json scene graphs")
    return files


def write_scenes(cfg: BuildConfig, out: Path) -> dict[str, list[str]]:
    """Write the scenes of both splits (skipping files that exist: they are deterministic); refs per split."""
    from scenes.augment import augment_scene
    from scenes.graph import SceneGraphError
    from scenes.reader import read_scene

    base = _base_scene_files(cfg)
    base_graphs = []
    for f in base:
        try:
            base_graphs.append((f.stem, read_scene(f).graph))
        except (SceneGraphError, OSError) as err:
            raise BuildError(f"--base-scenes: cannot read {f}: {err}") from None
    refs: dict[str, list[str]] = {}
    for split, n in (("train", cfg.n_train_scenes), ("test", cfg.n_test_scenes)):
        refs[split] = []
        # different seeds per split: no test household is a training one
        for i, nodes in enumerate(scene_sizes(cfg, split, n)):
            ref = f"scenes/{split}_{i:04d}.json"
            if not (out / ref).exists():
                graph = generate_household(chunk_seed(cfg.seed, f"scene-{split}", i), nodes)
                write_json_atomic(out / ref, graph.to_dict())
            refs[split].append(ref)
        for k, (stem, graph) in enumerate(base_graphs):
            ref = f"scenes/{split}_aug_{stem}.json"
            if not (out / ref).exists():
                aug, _ = augment_scene(graph, seed=chunk_seed(cfg.seed, f"augment-{split}", k))
                write_json_atomic(out / ref, aug.to_dict())
            refs[split].append(ref)
    return refs


# ---------------------------------------------------------------------- the build
@dataclass
class BuildResult:
    out: Path
    counts: dict[str, int]
    candidates: int
    annotated_now: int
    seconds: float
    stats: dict[str, Any] = field(default_factory=dict)


def check_out_dir(cfg: BuildConfig, out: Path) -> bool:
    """True when `out` holds a build (finished or not) of the same config; BuildError when it holds anything else."""
    config_file = out / ".shards" / "config.json"
    if out.exists() and not out.is_dir():
        raise BuildError(f"--out {out} is a file")
    if not out.exists() or not any(out.iterdir()):
        return False
    if not config_file.exists():
        raise BuildError(f"--out {out} is not empty and holds no build (no .shards/config.json); use an empty folder")
    try:
        old = json.loads(config_file.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as err:
        raise BuildError(f"{config_file} does not read: {err}") from None
    if old != cfg.to_json():
        diff = sorted(k for k in set(old) | set(cfg.to_json()) if old.get(k) != cfg.to_json().get(k))
        raise BuildError(f"--out {out} holds a build with different arguments ({', '.join(diff)}); "
                         "use another folder or remove it")
    return True


def _jobs(cfg: BuildConfig) -> Iterator[ChunkSpec]:
    for split in TEST_SPLITS:
        n, size = getattr(cfg, split), 3 * cfg.chunk
        for k in range(math.ceil(n / size)):
            yield ChunkSpec(split, k, min(size, n - k * size), k * size)


def build_dataset(cfg: BuildConfig, out: str | Path, *, workers: int = 2,
                  progress: Callable[[int], None] | None = None, log: Callable[[str], None] | None = None,
                  max_train_chunks: int | None = None) -> BuildResult:
    """Build (or resume) the dataset in `out`; see the module docstring. `progress` is called with the task
    count of every finished chunk, those a resumed build reads back included."""
    import time

    from tgpo_embodied.data.stats import dataset_stats, stats_markdown, write_plots

    if workers < 1:
        raise BuildError(f"--workers must be >= 1, got {workers}")
    out = Path(out)
    t0 = time.perf_counter()
    resumed = check_out_dir(cfg, out)
    shards = out / ".shards"
    shards.mkdir(parents=True, exist_ok=True)
    write_json_atomic(shards / "config.json", cfg.to_json())
    if log and resumed:
        log(f"resuming the build in {out} (finished shards are kept)")
    refs = write_scenes(cfg, out)
    setup = WorkerSetup(out=str(out), seed=cfg.seed, n_personas=cfg.personas, train_scenes=tuple(refs["train"]),
                        test_scenes=tuple(refs["test"]),
                        test_counts=tuple((s, getattr(cfg, s)) for s in TEST_SPLITS), time_limit_s=cfg.time_limit_s)
    runner = _Runner(setup, workers)
    annotated_now = 0
    summaries: dict[str, dict[str, Any]] = {}

    def done(summary: dict[str, Any], fresh: bool) -> None:
        nonlocal annotated_now
        summaries[summary["name"]] = summary
        if fresh:
            annotated_now += summary["n"]
        if progress:  # a resumed shard counts too, so the bar shows the build's position, not the rerun's
            progress(summary["n"])

    train: list[dict[str, Any]] = []
    used = 0
    try:
        # test splits: a fixed number of chunks
        runner.run([(s, shards / f"{s.name}.jsonl") for s in _jobs(cfg)], done)
        # train: chunks until enough tasks verified with R = 1; a chunk's candidates come from its seed alone
        train, used, k, cap = [], 0, 0, max_train_chunks or 10 ** 6
        while len(train) < cfg.train and k < cap:
            need = cfg.train - len(train)
            guess = max(1, math.ceil(need / (3 * cfg.chunk * _yield(summaries))))
            batch = [ChunkSpec("train", i, cfg.chunk) for i in range(k, min(cap, k + max(guess, workers)))]
            runner.run([(s, shards / f"{s.name}.jsonl") for s in batch], done)
            k += len(batch)
            train, used = _assemble_train(shards, k, cfg.train)
        if len(train) < cfg.train:
            raise BuildError(f"only {len(train)} of {cfg.train} training tasks verified after {k} chunks")
        runner.close()
    except BaseException:
        runner.close(abort=True)
        raise

    splits: dict[str, list[dict[str, Any]]] = {"train": train}
    for split in TEST_SPLITS:
        splits[split] = [r for s in _jobs(cfg) if s.split == split for r in _read_shard(shards, s.name)]
    counts: dict[str, int] = {}
    for split, records in splits.items():
        write_text_atomic(out / f"{split}.jsonl", (json.dumps(r) + "\n" for r in records))
        counts[split] = len(records)
    # candidates of the chunks the training split drew from (not of chunks computed ahead: those depend on workers)
    candidates = sum(summaries[f"train-{i:05d}"]["n"] for i in range(used))
    stats = dataset_stats(out, splits, refs, candidates=candidates)
    write_json_atomic(out / "stats.json", stats)
    write_text_atomic(out / "stats.md", [stats_markdown(stats)])
    write_plots(stats, splits, out / "plots")
    return BuildResult(out, counts, candidates, annotated_now, time.perf_counter() - t0, stats)


def _yield(summaries: dict[str, dict[str, Any]]) -> float:
    n = sum(s["n"] for name, s in summaries.items() if name.startswith("train-"))
    kept = sum(s["kept"] for name, s in summaries.items() if name.startswith("train-"))
    return max(0.2, kept / n) if n >= 30 else 0.8


def _assemble_train(shards: Path, chunks: int, n: int) -> tuple[list[dict[str, Any]], int]:
    """The first `n` distinct tasks with R = 1, in chunk order, and how many chunks they came from."""
    train: list[dict[str, Any]] = []
    seen: set[str] = set()
    for i in range(chunks):
        if len(train) >= n:
            return train, i
        for r in _read_shard(shards, f"train-{i:05d}"):
            key = f"{r['scene']}\n{r['instruction']}"
            if len(train) < n and is_complete(r) and key not in seen:
                seen.add(key)
                train.append(r)
    return train, chunks


def _read_shard(shards: Path, name: str) -> list[dict[str, Any]]:
    text = (shards / f"{name}.jsonl").read_text(encoding="utf-8")
    return [json.loads(line) for line in text.splitlines() if line.strip()]


class _Runner:
    """Runs chunks inline (one worker) or in a process pool; a chunk whose shard exists is read, not redone."""

    def __init__(self, setup: WorkerSetup, workers: int):
        self.setup, self.workers = setup, workers
        self._pool: Any = None
        self._inline: Annotator | None = None

    def run(self, jobs: list[tuple[ChunkSpec, Path]], done: Callable[[dict[str, Any], bool], None]) -> None:
        todo = []
        for spec, path in jobs:
            if path.exists():
                records = _read_shard(path.parent, spec.name)
                done({"name": spec.name, "n": len(records), "kept": sum(map(is_complete, records))}, False)
            else:
                todo.append((spec, str(path)))
        if not todo:
            return
        if self.workers == 1:
            if self._inline is None:
                self._inline = Annotator(self.setup)
            for spec, path in todo:
                done(self._inline.run_chunk(spec, Path(path)), True)
            return
        if self._pool is None:
            import multiprocessing

            self._pool = multiprocessing.get_context("spawn").Pool(self.workers, init_worker, (self.setup,))
        for summary in self._pool.imap_unordered(run_in_worker, todo):
            done(summary, True)

    def close(self, *, abort: bool = False) -> None:
        if self._inline is not None:
            self._inline.close()
            self._inline = None
        if self._pool is not None:
            if abort:
                self._pool.terminate()
            else:
                self._pool.close()
            self._pool.join()
            self._pool = None


__all__ = ["N_PERSONAS", "TEST_SPLITS", "BuildConfig", "BuildError", "BuildResult", "build_dataset",
           "check_out_dir", "parse_nodes", "scene_sizes", "write_scenes"]
