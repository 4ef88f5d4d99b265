"""The real-scene task set: instructions a home robot's user would speak, written by hand over the 20 real houses.

The 20 scene graphs of the TGPO demo data (`<demo_dir>/scenes/scene_graph_{1..20}.json`: real HSSD houses with
42-220 objects) carry no tasks besides the five published instructions (`demo_tasks.py`, kept separate). This set
adds 71 tasks over them, three to five per house, in `real_scene_tasks.jsonl` beside this module
(`docs/real-scene-tasks.md` lists them all):

- 46 short direct instructions of three to eight words in everyday names ("Turn on the TV.", "Put the knife in
  the dishwasher.", "Get me a yogurt and shut the fridge."), `source` "hand-written, short";
- 25 abstract ones that state a need rather than a step ("Movie night!", "I cut my finger.", "It's too dark in
  here."), whose goals use `any-of` groups where several objects would satisfy the need, `source`
  "hand-written, abstract".

Each instruction was written by hand from the scene file (object names, types, states, parents) before and
independently of any policy's output; the goal states the end the user wants (not the means: a container opened
to reach inside need not stay open, but "shut the fridge" asks for it closed), with the conventions of the
generated data (`data/units.py`, `data/needs.py`): "bring / hand me X" is `(p_holding person_0 X)`, a drink is
a filled container handed over, a coffee or tea is that with its maker switched on, a lamp is lit by switching it
on, a candle by `is_light_on`. The reference oracle solves every task (R = 1, `tests/tgpo_embodied/
test_real_scenes.py`). The set is for evaluation reporting only (`tgpo eval --tasks real`) and is never used for
training.

A separate development set of 40 tasks over the same houses, two per house (`real_scene_dev_tasks.jsonl`, category
`real-dev`, ids `real-dev:<scene>:<k>`, `tgpo eval --tasks real-dev`), written the same way but with other objects
and needs, is where decoding rules and checkpoints are selected, so that the 71 stay untouched for reporting.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from tgpo_embodied.demo_tasks import DEFAULT_DEMO_DIR
from tgpo_embodied.task import Task, TaskError, task_from_dict

#: The shipped task file (package data of `tgpo_embodied`).
TASKS_FILE = "real_scene_tasks.jsonl"
#: The development set beside it (category `real-dev`): for selecting decoding rules and checkpoints.
DEV_TASKS_FILE = "real_scene_dev_tasks.jsonl"


def real_scene_rows(tasks_file: str = TASKS_FILE) -> list[dict]:
    """The task objects of a shipped JSONL (the evaluation set unless told), scenes still as file names."""
    text = resources.files("tgpo_embodied.data").joinpath(tasks_file).read_text(encoding="utf-8")
    rows = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as err:
                raise TaskError(f"{tasks_file}:{n}: not valid JSON: {err.msg}") from None
    return rows


def real_scene_dev_rows() -> list[dict]:
    """The task objects of the development set, scenes still as file names."""
    return real_scene_rows(DEV_TASKS_FILE)


def _load(tasks_file: str, demo_dir: str | Path) -> list[Task]:
    scenes = Path(demo_dir) / "scenes"
    if not scenes.is_dir():
        raise TaskError(f"the real-scene tasks need the TGPO demo scenes, but {scenes} is not a folder "
                        "(put the fixtures there or point TGPO_DEMO_DIR at the folder that holds scenes/)")
    return [task_from_dict(row, base_dir=scenes, where=f"{tasks_file}:{n}")
            for n, row in enumerate(real_scene_rows(tasks_file), 1)]


def real_scene_tasks(demo_dir: str | Path = DEFAULT_DEMO_DIR) -> list[Task]:
    """Every task of the set, each scene read from `<demo_dir>/scenes/`; TaskError when that folder is absent.

    Callers that honour `TGPO_DEMO_DIR` pass it here (as `tgpo eval --tasks real` does), like `demo_tasks`.
    """
    return _load(TASKS_FILE, demo_dir)


def real_scene_dev_tasks(demo_dir: str | Path = DEFAULT_DEMO_DIR) -> list[Task]:
    """Every task of the development set (`tgpo eval --tasks real-dev`), as `real_scene_tasks` reads its own."""
    return _load(DEV_TASKS_FILE, demo_dir)


__all__ = ["DEFAULT_DEMO_DIR", "DEV_TASKS_FILE", "TASKS_FILE", "real_scene_dev_rows", "real_scene_dev_tasks",
           "real_scene_rows", "real_scene_tasks"]
