"""Tasks: an instruction over a scene with a goal specification (DESIGN.md §3), and their JSON / JSONL files.

A task carries its scene inline (a scene-graph object) or by path (relative to the task
file), so that one JSONL file can hold thousands of tasks over a few scenes. The goal
specification is what makes completion deterministic; the optional reference output is
the annotator's trace and subgoals.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.goals import GoalSpec, GoalSpecError
from planner.state import state_from_scene
from scenes.graph import SceneGraph, SceneGraphError
from scenes.reader import load_scene

CATEGORIES = ("easy", "complex", "abstract", "human", "real", "behavior", "recombined", "example")


class TaskError(ValueError):
    """A task that cannot be used, naming the file, the line and the problem."""


@dataclass
class Task:
    """One task; `scene` is the graph itself (a path in the file is resolved when reading)."""

    id: str
    category: str
    instruction: str
    scene: SceneGraph
    goal: GoalSpec
    reference_output: str | None = None
    persona: dict[str, Any] | None = None
    source: str = ""
    #: Atoms of the source task that the domain cannot express (BEHAVIOR-1K import), listed, never dropped.
    unsupported: list[str] = field(default_factory=list)
    scene_ref: str | None = None

    def to_dict(self, *, inline_scene: bool = True) -> dict[str, Any]:
        data: dict[str, Any] = {"id": self.id, "category": self.category, "instruction": self.instruction}
        data["scene"] = self.scene.to_dict() if inline_scene or self.scene_ref is None else self.scene_ref
        data["goal"] = self.goal.to_json()
        for key in ("reference_output", "persona"):
            if getattr(self, key) is not None:
                data[key] = getattr(self, key)
        if self.source:
            data["source"] = self.source
        if self.unsupported:
            data["unsupported"] = list(self.unsupported)
        return data


def task_from_dict(data: Any, *, base_dir: Path | None = None, where: str = "task") -> Task:
    """Read one task object; scene paths are relative to `base_dir`. Raises TaskError naming the problem."""
    if not isinstance(data, dict):
        raise TaskError(f"{where}: a task must be a JSON object, got {type(data).__name__}")
    missing = [k for k in ("id", "instruction", "scene", "goal") if k not in data]
    if missing:
        raise TaskError(f"{where}: missing {', '.join(missing)}")
    category = data.get("category", "human")
    if category not in CATEGORIES:
        raise TaskError(f"{where}: unknown category {category!r} (one of {', '.join(CATEGORIES)})")
    raw_scene, scene_ref = data["scene"], None
    if isinstance(raw_scene, str):
        scene_ref = raw_scene
        raw_scene = Path(raw_scene) if base_dir is None else base_dir / raw_scene
    elif not isinstance(raw_scene, dict):
        raise TaskError(f"{where}: 'scene' must be a scene-graph object or a path")
    try:
        scene = load_scene(raw_scene)
    except SceneGraphError as err:
        raise TaskError(f"{where}: {err}") from None
    try:
        goal = GoalSpec.from_json(data["goal"], object_types=state_from_scene(scene).objects)
    except GoalSpecError as err:
        raise TaskError(f"{where}: {err}") from None
    return Task(id=str(data["id"]), category=category, instruction=str(data["instruction"]), scene=scene,
                goal=goal, reference_output=data.get("reference_output"), persona=data.get("persona"),
                source=str(data.get("source", "")), unsupported=list(data.get("unsupported", [])),
                scene_ref=scene_ref)


def load_tasks(path: str | Path) -> list[Task]:
    """All tasks of a `.jsonl` file (one per line) or a `.json` file (one task or a list)."""
    return list(iter_tasks(path))


def iter_tasks(path: str | Path) -> Iterator[Task]:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise TaskError(f"cannot read {path}: {err.strerror}") from None
    if path.suffix == ".jsonl":
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                yield task_from_dict(_json(line, f"{path}:{n}"), base_dir=path.parent, where=f"{path}:{n}")
        return
    data = _json(text, str(path))
    for i, item in enumerate(data if isinstance(data, list) else [data]):
        yield task_from_dict(item, base_dir=path.parent, where=f"{path} task {i + 1}")


def _json(text: str, where: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise TaskError(f"{where}: not valid JSON: {err.msg} (line {err.lineno}, column {err.colno})") from None


def write_text_atomic(path: str | Path, lines: Iterable[str]) -> None:
    """Write a text file so that a reader never sees half of it: a temporary file in the same folder, then rename.

    The file gets the permissions a plain `open(path, "w")` would give (mkstemp's are 0600).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.writelines(lines)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json_atomic(path: str | Path, data: Any) -> None:
    """Pretty JSON, written atomically."""
    write_text_atomic(path, [json.dumps(data, indent=2), "\n"])


def write_tasks(path: str | Path, tasks: Iterable[Task], *, inline_scene: bool = True) -> None:
    """A JSONL file of tasks (one per line), written atomically."""
    write_text_atomic(path, (json.dumps(task.to_dict(inline_scene=inline_scene)) + "\n" for task in tasks))


__all__ = ["CATEGORIES", "Task", "TaskError", "iter_tasks", "load_tasks", "task_from_dict", "write_json_atomic",
           "write_tasks", "write_text_atomic"]
