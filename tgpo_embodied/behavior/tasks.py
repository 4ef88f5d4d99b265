"""BEHAVIOR-1K imports as project tasks: `behavior:ACTIVITY` and `recombined:N` names for the CLI and evaluation."""

from __future__ import annotations

from tgpo_embodied.behavior import BehaviorImportError, BehaviorTask, import_activity
from tgpo_embodied.behavior.recombine import RECOMBINED_TASKS, recombined_task
from tgpo_embodied.task import Task


def to_task(imported: BehaviorTask) -> Task:
    """The imported activity as a `Task`; what the domain cannot express stays listed in `unsupported`."""
    return Task(id=imported.name, category=imported.category, instruction=imported.instruction,
                scene=imported.scene, goal=imported.goal,
                source="BEHAVIOR-1K (bddl 3.6.0): " + " + ".join(imported.sources or (imported.name,)),
                unsupported=[f"{u.section}: {u.text} ({u.reason})" for u in imported.unsupported])


def named_task(spec: str) -> Task:
    """`behavior:ACTIVITY` (any of bddl's activities) or `recombined:N` (1-10, or the task's name).

    Raises ValueError naming the problem (unknown activity, index out of range).
    """
    kind, _, name = spec.partition(":")
    if kind == "behavior":
        try:
            return to_task(import_activity(name))
        except BehaviorImportError as err:
            raise ValueError(str(err)) from None
    if kind == "recombined":
        if name.isdigit() and 1 <= int(name) <= len(RECOMBINED_TASKS):
            return to_task(recombined_task(RECOMBINED_TASKS[int(name) - 1]))
        for rspec in RECOMBINED_TASKS:
            if rspec.name == name:
                return to_task(recombined_task(rspec))
        names = ", ".join(r.name for r in RECOMBINED_TASKS)
        raise ValueError(f"unknown recombined task {name!r}: give 1-{len(RECOMBINED_TASKS)} or one of {names}")
    raise ValueError(f"unknown task name {spec!r}: expected behavior:ACTIVITY or recombined:N")


__all__ = ["named_task", "to_task"]
