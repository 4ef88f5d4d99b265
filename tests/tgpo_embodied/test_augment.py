"""Scene cuts for SFT (`training.augment`): the reference output's objects stay where they were, with their
ancestors and states; the cut has the drawn size; it is deterministic and off by default."""

from __future__ import annotations

import random
from pathlib import Path

from scenes.reader import load_scene
from tgpo_embodied.policy.prompt import count_nodes, serialize_scene
from tgpo_embodied.task import Task
from tgpo_embodied.training.augment import names_needed, subsample_tasks, subsampled_task
from tgpo_embodied.training.config import SFTRunConfig

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "coffee_scene.json"
OUTPUT = (ROOT / "examples" / "coffee_output.txt").read_text(encoding="utf-8")


def _task() -> Task:
    from planner.goals import GoalSpec

    return Task(id="t", category="complex", instruction="Bring my book and glasses, make me a coffee.",
                scene=load_scene(SCENE), goal=GoalSpec.from_json({"conditions": []}), reference_output=OUTPUT)


def test_needed_names_are_the_outputs_objects():
    needed = names_needed(_task())
    assert {"book_16", "reading_glasses_18", "mug_12", "coffee_maker_13", "nightstand_11"} <= needed
    assert "agent_0" not in needed and "couch_7" not in needed  # actors are kept anyway; couch is not named


def test_cut_keeps_needed_nodes_with_their_lines_and_fills_to_size():
    task = _task()
    full_lines = set(serialize_scene(task.scene).splitlines())
    cut = subsampled_task(task, len(names_needed(task)) + 3, random.Random(0))
    lines = serialize_scene(cut.scene).splitlines()
    kept = {e.name for e in (*cut.scene.rooms, *cut.scene.furnitures, *cut.scene.objects)}
    assert names_needed(task) <= kept
    assert set(lines) <= full_lines  # every kept node's line (parent, states) is the full house's line
    assert "in nightstand_11: book_16 is_clean" in lines and "in bedroom_3: nightstand_11" in " ".join(lines)
    assert count_nodes(cut.scene) < count_nodes(task.scene)
    assert cut.reference_output == task.reference_output and cut.goal == task.goal
    bigger = subsampled_task(task, 1000, random.Random(0))
    assert count_nodes(bigger.scene) == count_nodes(task.scene)  # asks for more than there is: the whole house


def test_subsample_tasks_is_seeded_and_off_by_default():
    tasks = [_task() for _ in range(6)]
    assert subsample_tasks(tasks, 0.0, (5, 8), seed=1) == tasks
    a = subsample_tasks(tasks, 0.5, (5, 8), seed=1)
    b = subsample_tasks(tasks, 0.5, (5, 8), seed=1)
    assert [count_nodes(t.scene) for t in a] == [count_nodes(t.scene) for t in b]
    assert any(count_nodes(t.scene) < count_nodes(tasks[0].scene) for t in a)
    assert SFTRunConfig().subsample_share == 0.0
