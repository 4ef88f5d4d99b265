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
from scenes.bounded_io import MAX_TASK_FILE_BYTES, InputFileError, parse_json, read_input_text
from scenes.graph import SceneGraph, SceneGraphError, json_type
from scenes.reader import load_scene
from scenes.validate import has_controls

CATEGORIES = ("easy", "complex", "abstract", "human", "real", "real-dev", "demo", "behavior", "recombined",
              "example")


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
    """Read one task object; scene paths are relative to `base_dir`. Raises TaskError naming `where`, the field
    and the problem. Every field is type-checked, never coerced: `"instruction": null` must not become the
    text "None" (which a policy can "solve"), nor `"unsupported": "abc"` the list ['a', 'b', 'c']."""
    if not isinstance(data, dict):
        raise TaskError(f"{where}: a task must be a JSON object, got {json_type(data)}")
    missing = [k for k in ("id", "instruction", "scene", "goal") if k not in data]
    if missing:
        raise TaskError(f"{where}: missing {', '.join(missing)}")
    task_id = _task_id(data["id"], where)
    instruction = _text_field(data, "instruction", where, required=True)
    category = _category(data.get("category", "human"), where)
    reference_output = _optional_field(data, "reference_output", str, "a string", where)
    persona = _optional_field(data, "persona", dict, "an object", where)
    source = _text_field(data, "source", where, required=False)
    unsupported = _string_list(data.get("unsupported", []), "unsupported", where)
    scene, scene_ref = _scene(data["scene"], base_dir, where)
    try:
        goal = GoalSpec.from_json(data["goal"], object_types=state_from_scene(scene).objects, allow_empty=False)
    except GoalSpecError as err:
        raise TaskError(f"{where}: {err}") from None
    return Task(id=task_id, category=category, instruction=instruction, scene=scene, goal=goal,
                reference_output=reference_output, persona=persona, source=source, unsupported=unsupported,
                scene_ref=scene_ref)


def _task_id(value: Any, where: str) -> str:
    """A non-empty printable string; an integer id (`"id": 7`) is the string "7". Anything else (null, a list,
    true) is an error: two tasks must not both become "None"."""
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if not isinstance(value, str):
        raise TaskError(f"{where}: 'id' must be a string (or an integer), got {json_type(value)}")
    if not value.strip():
        raise TaskError(f"{where}: 'id' must not be empty")
    if has_controls(value):
        raise TaskError(f"{where}: 'id' {value!r} contains control characters; an id must be printable text")
    return value


def _text_field(data: dict[str, Any], key: str, where: str, *, required: bool) -> str:
    """A string field; `required` ones must hold more than white space (an absent optional one is "")."""
    value = data.get(key, "")
    if not isinstance(value, str):
        raise TaskError(f"{where}: '{key}' must be a string, got {json_type(value)}")
    if required and not value.strip():
        raise TaskError(f"{where}: '{key}' must not be empty")
    return value


def _category(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise TaskError(f"{where}: 'category' must be a string, got {json_type(value)}")
    if value not in CATEGORIES:
        raise TaskError(f"{where}: unknown category {value!r} (one of {', '.join(CATEGORIES)})")
    return value


def _optional_field(data: dict[str, Any], key: str, kind: type, described: str, where: str) -> Any:
    """`data[key]` when it is a `kind` or null/absent (None); anything else is an error naming the field."""
    value = data.get(key)
    if value is not None and not isinstance(value, kind):
        raise TaskError(f"{where}: '{key}' must be {described} or null, got {json_type(value)}")
    return value


def _string_list(value: Any, key: str, where: str) -> list[str]:
    if not isinstance(value, list):
        raise TaskError(f"{where}: '{key}' must be a list of strings, got {json_type(value)}")
    for i, item in enumerate(value):
        if not isinstance(item, str):
            raise TaskError(f"{where}: '{key}' item {i + 1} must be a string, got {json_type(item)}")
    return list(value)


def _scene(raw: Any, base_dir: Path | None, where: str) -> tuple[SceneGraph, str | None]:
    """The task's scene graph (inline, or a path relative to `base_dir`) and the path as written, if any."""
    scene_ref = None
    if isinstance(raw, str):
        scene_ref = raw
        raw = Path(raw) if base_dir is None else base_dir / raw
    elif not isinstance(raw, dict):
        raise TaskError(f"{where}: 'scene' must be a scene-graph object or a path, got {json_type(raw)}")
    try:
        return load_scene(raw), scene_ref
    except SceneGraphError as err:
        raise TaskError(f"{where}: {err}") from None


def load_tasks(path: str | Path) -> list[Task]:
    """All tasks of a `.jsonl` file (one per line) or a `.json` file (one task or a list); the first unusable
    task is a TaskError."""
    return list(iter_tasks(path))


@dataclass(frozen=True)
class BadTask:
    """A task of a file that could not be read: where (`file:line` or `file task N`) and why."""

    where: str
    problem: str


@dataclass
class TaskFile:
    """What `load_task_file` read: the usable tasks, in file order, and the unusable ones."""

    path: Path
    tasks: list[Task]
    bad: list[BadTask]


def load_task_file(path: str | Path, *, strict: bool = True) -> TaskFile:
    """The tasks of a file. `strict`: the first unusable task is a TaskError (as `load_tasks`); otherwise every
    usable task is kept and each unusable one is listed in `bad` (a file that cannot be read at all, or whose
    JSON document is broken as a whole, is still a TaskError). A task whose id an earlier usable task of the
    file already has is unusable: results are keyed by id, so the two would overwrite each other."""
    path = Path(path)
    tasks: list[Task] = []
    bad: list[BadTask] = []
    for where, item in _read_tasks(path):
        if isinstance(item, Task):
            tasks.append(item)
        elif strict:
            raise item
        else:
            bad.append(BadTask(where, str(item)))
    return TaskFile(path, tasks, bad)


def iter_tasks(path: str | Path) -> Iterator[Task]:
    """The tasks of a file, one at a time; the first unusable one (a duplicate id too) is a TaskError."""
    for _, item in _read_tasks(Path(path)):
        if isinstance(item, TaskError):
            raise item
        yield item


def _read_tasks(path: Path) -> Iterator[tuple[str, Task | TaskError]]:
    """(where, the task or why it is unusable) for every task of the file, in order."""
    first_at: dict[str, str] = {}
    for where, item in _task_items(path):
        try:
            if isinstance(item, TaskError):
                raise item
            task = task_from_dict(item, base_dir=path.parent, where=where)
            if task.id in first_at:
                raise TaskError(f"{where}: duplicate id {task.id!r}, first at {first_at[task.id]}")
        except TaskError as err:
            yield where, err
            continue
        first_at[task.id] = where
        yield where, task


def _task_items(path: Path) -> Iterator[tuple[str, Any]]:
    """(where, parsed JSON item) for every task of the file; an item that is not valid JSON comes as its
    TaskError, so that a caller can go on past it."""
    try:
        text = read_input_text(path, "task file", max_bytes=MAX_TASK_FILE_BYTES)
    except InputFileError as err:
        raise TaskError(str(err)) from None
    if path.suffix == ".jsonl":
        for n, line in enumerate(text.splitlines(), 1):
            if line.strip():
                where = f"{path}:{n}"
                try:
                    yield where, _json(line, where)
                except TaskError as err:
                    yield where, err
        return
    data = _json(text, str(path))
    for i, item in enumerate(data if isinstance(data, list) else [data]):
        yield f"{path} task {i + 1}", item


def _json(text: str, where: str) -> Any:
    try:
        return parse_json(text, where)
    except InputFileError as err:
        raise TaskError(str(err)) from None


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


__all__ = ["CATEGORIES", "BadTask", "Task", "TaskError", "TaskFile", "iter_tasks", "load_task_file", "load_tasks",
           "task_from_dict", "write_json_atomic", "write_tasks", "write_text_atomic"]
