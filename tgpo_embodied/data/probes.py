"""Probe sets that separate why a policy fails on the test split: unseen houses, or unseen wording.

The test split differs from training in two ways at once (`data/wording.py`, `data/tasks.py`): its
houses are other houses, and its instructions come from template families (and, for some two-part
tasks, compositions) that training never uses ("stow the slippers in the closet organizer" where
training says "put ... in the ..."). A low test SR alone cannot say which of the two a model fails
on. `retemplated_tasks` makes new tasks on the test split's own houses, worded with another split's
templates; a policy's SR there, beside its SR on the test split, splits the gap. `sr_by_intent`
breaks SR down by what the instruction asks for, so that an intent whose test wording is never
understood (`turn_on`: "fire up the TV") stands out.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from scenes.graph import SceneGraph
from tgpo_embodied.data.personas import generate_personas
from tgpo_embodied.data.tasks import generate_tasks, task_meta
from tgpo_embodied.task import Task

#: Template ids that word a whole instruction rather than say what it asks for (politeness, joins, context).
_FRAMING = ("wrap.", "join.", "context.", "frame.")


def retemplated_tasks(tasks: Sequence[Task], *, split: str = "train", seed: int = 0,
                      personas: int = 200) -> list[Task]:
    """As many new tasks per category as `tasks` has, on the same houses, worded with `split`'s templates.

    Deterministic by `seed`. The new tasks are drawn, not rewritten: each has its own intent, objects and
    goal (the generator's draw over those houses), so the set compares to `tasks` as a sample of the same
    houses, not task by task. Ids are `probe-<split>-wording-<category>-<i>`; `source` records the split
    whose templates were used, as for any generated task. Tasks without a category are an error."""
    by_category: dict[str, list[Task]] = {}
    for task in tasks:
        if not task.category:
            raise ValueError(f"task {task.id!r} has no category to draw new tasks of")
        by_category.setdefault(task.category, []).append(task)
    people = generate_personas(seed, personas)
    out: list[Task] = []
    for category, group in by_category.items():
        houses: list[SceneGraph] = []
        keys: list[str] = []
        refs: list[str | None] = []
        for task in group:
            key = task.scene_ref or task_meta(task)["scene"] or task.id
            if key not in keys:
                keys.append(key)
                houses.append(task.scene)
                refs.append(task.scene_ref)
        drawn = generate_tasks(houses, people, category, len(group), seed, split, scene_ids=keys, scene_refs=refs)
        out.extend(replace(t, id=f"probe-{split}-wording-{category}-{i:06d}") for i, t in enumerate(drawn))
    return out


def intent(task: Task) -> str:
    """What a generated task's instruction asks for first: the intent of its first unit template (`put_in` for
    `put_in.test.00`, template ids being `<intent>.<split>.<k>`), the need for an abstract task (`thirsty` for
    `abstract.thirsty.train.01`); '' for a task that was not generated."""
    for template in task_meta(task)["templates"]:
        if not template.startswith(_FRAMING):
            return template.rsplit(".", 2)[0].removeprefix("abstract.")
    return ""


def sr_by_intent(records: Sequence[Any], tasks: Sequence[Task]) -> dict[str, dict[str, float]]:
    """Per category and intent (`easy: put_in`; `easy: (not generated)` for other tasks): tasks, mean SR and
    feasibility over the records (any objects with `task_id`, `sr`, `s_feas`) of those tasks, all seeds
    together; most tasks first. Records of tasks not in `tasks` are ignored."""
    intents = {t.id: f"{t.category}: {intent(t) or '(not generated)'}" for t in tasks}
    rows: dict[str, list[Any]] = {}
    for record in records:
        if record.task_id in intents:
            rows.setdefault(intents[record.task_id], []).append(record)
    ordered = sorted(rows.items(), key=lambda kv: (-len(kv[1]), kv[0]))
    return {name: {"n": len({r.task_id for r in group}), "sr": statistics.fmean(r.sr for r in group),
                   "feasibility": statistics.fmean(r.s_feas for r in group)}
            for name, group in ordered}


def intent_markdown(intents: dict[str, dict[str, float]]) -> str:
    """The `sr_by_intent` breakdown as a markdown table."""
    lines = ["SR by intent (what the instruction asks for first)", "", "| category: intent | n | SR (%) | S_feas (%) |",
             "|---|---|---|---|"]
    lines += [f"| {name} | {row['n']} | {100 * row['sr']:.1f} | {100 * row['feasibility']:.1f} |"
              for name, row in intents.items()]
    return "\n".join(lines) + "\n"


__all__ = ["intent", "intent_markdown", "retemplated_tasks", "sr_by_intent"]
