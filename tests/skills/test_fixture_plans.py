"""The five published TGPO plans, executed end to end in the PyBullet house with transition checks.

All five complete: every action's skill succeeds and every transition check passes. The
table keeps the form (actions that must succeed, the blocker after them) so that a plan
that regresses, or a new fixture that does not complete yet, can be held at its progress.
"""

from __future__ import annotations

import json

import pytest

from planner.atoms import GroundAction
from scenes.reader import load_scene
from skills.executor import execute_plan
from skills.house import open_house

#: index -> (actions that must succeed with checks ok, the blocker after them; None = the plan completes)
PROGRESS: dict[int, tuple[int, str | None]] = {
    0: (12, None),
    1: (18, None),
    2: (12, None),
    3: (24, None),
    4: (18, None),
}


@pytest.fixture(scope="module")
def items(tgpo_demo_dir):
    return json.loads((tgpo_demo_dir / "items.json").read_text())


@pytest.mark.parametrize("index", sorted(PROGRESS))
def test_published_plan_executes_with_every_check_ok(index, items, tgpo_demo_dir):
    item = items[index]
    graph = load_scene(tgpo_demo_dir / "scenes" / f"{item['scene']}.json")
    plan = [GroundAction.parse(a) for a in item["plan"]]
    required, blocker = PROGRESS[index]
    with open_house(graph) as ctx:
        report = execute_plan(ctx, plan)
    checked = [r for r in report.records if r.ok and r.check_ok]
    failed = next((r for r in report.records if not (r.ok and r.check_ok)), None)
    detail = (f"stopped at {failed.action}: {failed.reason} missing={failed.missing} "
              f"unexpected={failed.unexpected}") if failed else ""
    assert len(checked) >= required, detail
    if blocker is None:
        assert report.completed and report.executed == len(plan), detail
