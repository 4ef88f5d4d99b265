"""Annotation of one chunk of tasks: the reference policy writes each task's output, the verifier judges it.

Runs inside a worker process (or inline with one worker): every worker has its own
Verifier and ReferencePolicy and loads the scenes it needs from the build folder, so
the annotation of a chunk depends only on the chunk, never on the worker that ran it.
A chunk is described by a `ChunkSpec`; its candidates are generated here from the seed
(train) or taken from the split's fixed list (test), then annotated in order.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scenes.graph import SceneGraph
from scenes.reader import load_scene
from tgpo_embodied.data.personas import Persona, generate_personas
from tgpo_embodied.data.tasks import generate_tasks
from tgpo_embodied.task import Task

TRAIN_CATEGORIES = ("easy", "complex", "abstract")


@dataclass(frozen=True)
class ChunkSpec:
    """One unit of work: `split` is train / test_easy / test_complex / test_abstract; `index` numbers the chunk."""

    split: str
    index: int
    size: int           # train: candidates per category in this chunk; test: tasks in this chunk
    start: int = 0      # test: the first task of the split in this chunk

    @property
    def name(self) -> str:
        return f"{self.split}-{self.index:05d}"


@dataclass(frozen=True)
class WorkerSetup:
    """What every worker needs to rebuild the same candidates: the build folder, scene files and seeds."""

    out: str
    seed: int
    n_personas: int
    train_scenes: tuple[str, ...]     # scene refs relative to `out`
    test_scenes: tuple[str, ...]
    test_counts: tuple[tuple[str, int], ...]
    time_limit_s: float


class LazyScenes(Sequence):
    """Scenes read from the build folder on first use (a training build has hundreds of them)."""

    def __init__(self, root: Path, refs: Sequence[str]):
        self.root, self.refs = root, list(refs)
        self._cache: dict[int, SceneGraph] = {}

    def __len__(self) -> int:
        return len(self.refs)

    def __getitem__(self, k: int) -> SceneGraph:  # type: ignore[override]
        if k not in self._cache:
            self._cache[k] = load_scene(self.root / self.refs[k])
        return self._cache[k]


def chunk_seed(seed: int, split: str, index: int) -> int:
    """A seed per chunk that does not collide with another chunk's or another build seed's."""
    return int(hashlib.sha256(f"tgpo-data:{seed}:{split}:{index}".encode()).hexdigest()[:15], 16)


class Annotator:
    """The per-process state: verifier, oracle, personas, scenes and the fixed test task lists."""

    def __init__(self, setup: WorkerSetup):
        from planner.verifier import Verifier
        from tgpo_embodied.policy.reference import ReferencePolicy

        self.setup = setup
        root = Path(setup.out)
        self.personas: list[Persona] = generate_personas(setup.seed, setup.n_personas)
        self.train_scenes = LazyScenes(root, setup.train_scenes)
        self.test_scenes = LazyScenes(root, setup.test_scenes)
        self.verifier = Verifier(workers=1, time_limit_s=setup.time_limit_s)
        self.policy = ReferencePolicy(self.verifier)
        self._test: dict[str, list[Task]] = {}
        self.train_ids = [Path(r).stem for r in setup.train_scenes]
        self.test_ids = [Path(r).stem for r in setup.test_scenes]

    def close(self) -> None:
        self.verifier.close()

    def test_tasks(self, split: str) -> list[Task]:
        """The whole test split, generated once per process (ids `test-<category>-NNNNNN`)."""
        if split not in self._test:
            category = split.removeprefix("test_")
            n = dict(self.setup.test_counts)[split]
            self._test[split] = generate_tasks(self.test_scenes, self.personas, category, n, self.setup.seed,
                                               split="test", scene_ids=self.test_ids,
                                               scene_refs=self.setup.test_scenes)
        return self._test[split]

    def candidates(self, spec: ChunkSpec) -> list[Task]:
        if spec.split != "train":
            return self.test_tasks(spec.split)[spec.start: spec.start + spec.size]
        seed = chunk_seed(self.setup.seed, spec.split, spec.index)
        per_cat = [generate_tasks(self.train_scenes, self.personas, c, spec.size, seed, split="train",
                                  scene_ids=self.train_ids, scene_refs=self.setup.train_scenes)
                   for c in TRAIN_CATEGORIES]
        out: list[Task] = []
        for j in range(max(len(ts) for ts in per_cat)):     # interleaved: easy, complex, abstract, easy, ...
            for ts in per_cat:
                if j < len(ts):
                    t = ts[j]
                    t.id = f"train-{spec.index:05d}-{t.id.removeprefix('train-')}"
                    out.append(t)
        return out

    def annotate(self, task: Task) -> dict[str, Any]:
        from tgpo_embodied.policy import PolicyRequest

        answer = self.policy.answer(PolicyRequest(task.instruction, task.scene, task.goal))
        v = answer.verification
        task.reference_output = answer.output.to_text()
        record = task.to_dict(inline_scene=False)
        record["reference_verdict"] = {
            "feasible": v.feasible, "r_comp": v.r_comp, "reward": v.reward, "plan_length": len(v.plan),
            "candidates_tried": answer.candidates_tried, "errors": v.errors[:3],
        }
        return record

    def run_chunk(self, spec: ChunkSpec, shard_path: Path) -> dict[str, Any]:
        """Annotate the chunk and write its shard (JSONL, atomically); returns its summary."""
        from tgpo_embodied.task import write_text_atomic

        records = [self.annotate(t) for t in self.candidates(spec)]
        write_text_atomic(shard_path, (json.dumps(r, sort_keys=True) + "\n" for r in records))
        return {"name": spec.name, "n": len(records), "kept": sum(1 for r in records if is_complete(r))}


def is_complete(record: dict[str, Any]) -> bool:
    """R = 1: the oracle's annotation is feasible and meets the whole goal."""
    v = record["reference_verdict"]
    return bool(v["feasible"]) and v["r_comp"] == 1.0


# ---------------------------------------------------------------------- worker-process entry points
_ANNOTATOR: Annotator | None = None


def init_worker(setup: WorkerSetup) -> None:
    global _ANNOTATOR
    _ANNOTATOR = Annotator(setup)


def run_in_worker(job: tuple[ChunkSpec, str]) -> dict[str, Any]:
    assert _ANNOTATOR is not None, "init_worker was not called"
    spec, path = job
    return _ANNOTATOR.run_chunk(spec, Path(path))


__all__ = ["Annotator", "ChunkSpec", "LazyScenes", "WorkerSetup", "chunk_seed", "init_worker", "is_complete",
           "run_in_worker"]
