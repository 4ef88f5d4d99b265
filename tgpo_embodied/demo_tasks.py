"""The five instructions published with the TGPO paper (`../shared/fixtures/tgpo-demo/items.json`) as tasks.

Each item has a real scene (42-220 objects), an instruction, the paper's policy output and the plan it
produced, but no goal specification. The goal here is what the published output achieves for the user:
every literal of its subgoals that still holds after the published plan runs in our domain (so a `Pick_up`
that is later placed does not count, the placing does), with two of its means not required as ends: an
opened container (opened to reach inside) is dropped, and `next_to a b s` (its choice of neighbour) is
judged as `item_on_surface a s` (the thing is on the asked-for furniture). A policy is then judged by the
same completion measure as every other task. These tasks are never used for training.
"""

from __future__ import annotations

import json
from pathlib import Path

from planner.atoms import GroundAction, Literal
from planner.goals import GoalSpec
from planner.policy_output import parse_policy_output
from planner.simulator import Simulator
from planner.state import state_from_scene
from scenes.reader import load_scene
from tgpo_embodied.task import Task, TaskError

#: Where the fixtures sit beside a checkout (`TGPO_DEMO_DIR` overrides it in the tests and benchmarks).
DEFAULT_DEMO_DIR = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "tgpo-demo"


def demo_tasks(demo_dir: str | Path = DEFAULT_DEMO_DIR) -> list[Task]:
    """One task per published item, ids `demo:1`..`demo:5`; TaskError when the folder or an item is unusable."""
    root = Path(demo_dir)
    try:
        items = json.loads((root / "items.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise TaskError(f"cannot read the TGPO demo items in {root}: {err}") from None
    tasks = []
    for index, item in enumerate(items, start=1):
        where = f"{root / 'items.json'} item {index}"
        graph = load_scene(root / "scenes" / f"{item['scene']}.json")
        state = state_from_scene(graph)
        end, error = Simulator().run(state, [GroundAction.parse(a) for a in item["plan"]])
        if error is not None:
            raise TaskError(f"{where}: the published plan does not run in our domain: {error}")
        parsed = parse_policy_output(item["model_output"])
        if parsed.output is None:
            raise TaskError(f"{where}: the published output does not parse")
        goal: list[Literal] = []
        for subgoal in parsed.output.subgoals:
            for lit in subgoal.goal:
                end_literal = _as_end(lit)
                if lit.holds(end.atoms) and end_literal is not None and end_literal not in goal:
                    goal.append(end_literal)
        tasks.append(Task(id=f"demo:{index}", category="demo", instruction=item["instruction"], scene=graph,
                          goal=GoalSpec(tuple(goal)), source=f"tgpo-demo/{item['scene']}",
                          scene_ref=f"{item['scene']}.json"))
    return tasks


def _as_end(lit: Literal) -> Literal | None:
    """The user-facing end a published subgoal literal stands for (None: a means only)."""
    if lit.positive and lit.atom[0] == "is_open":
        return None
    if lit.positive and lit.atom[0] == "next_to":
        return Literal(("item_on_surface", lit.atom[1], lit.atom[3]))
    return lit


__all__ = ["DEFAULT_DEMO_DIR", "demo_tasks"]
