"""Probe sets: the test split's houses with the training wording, and SR per intent."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from scenes.reader import load_scene
from tgpo_embodied.data import generate_personas, generate_tasks, task_meta
from tgpo_embodied.data.probes import intent, intent_markdown, retemplated_tasks, sr_by_intent
from tgpo_embodied.task import Task, write_tasks

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def test_split() -> list[Task]:
    """Test-split tasks over two houses (the example scene, and it again under another id)."""
    scene = load_scene(EXAMPLES / "coffee_scene.json")
    people = generate_personas(5, 50)
    tasks = []
    for category in ("easy", "abstract"):
        tasks += generate_tasks([scene, scene], people, category, 6, seed=3, split="test",
                                scene_ids=["house_a", "house_b"], scene_refs=["scenes/a.json", "scenes/b.json"])
    return tasks


def test_retemplated_tasks_keep_the_houses_and_categories_and_use_only_training_templates(test_split):
    probe = retemplated_tasks(test_split, split="train", seed=0)
    assert [t.category for t in probe].count("easy") == [t.category for t in test_split].count("easy")
    assert [t.category for t in probe].count("abstract") == [t.category for t in test_split].count("abstract")
    for task in probe:
        meta = task_meta(task)
        assert meta["split"] == "train" and meta["scene"] in ("scenes/a.json", "scenes/b.json")
        assert meta["templates"] and all(".train." in t for t in meta["templates"])
        assert task.scene_ref == meta["scene"] and task.id.startswith(f"probe-train-wording-{task.category}-")
        assert task.scene is test_split[0].scene
    assert all(".test." in t for task in test_split for t in task_meta(task)["templates"])
    again = retemplated_tasks(test_split, split="train", seed=0)
    assert [t.to_dict() for t in again] == [t.to_dict() for t in probe]
    other = retemplated_tasks(test_split, split="train", seed=1)
    assert [t.instruction for t in other] != [t.instruction for t in probe]


def test_retemplated_tasks_need_a_category(test_split):
    with pytest.raises(ValueError, match="has no category"):
        retemplated_tasks([replace(test_split[0], category="")])


def test_intent_is_the_first_unit_template_or_the_need(test_split):
    def with_templates(ids: str) -> Task:
        return replace(test_split[0], source=f"synthetic/test; scene=s; composition=x; templates={ids}")

    assert intent(with_templates("put_in.test.00,wrap.test.01")) == "put_in"
    assert intent(with_templates("context.test.00,turn_on.train.02")) == "turn_on"
    assert intent(with_templates("abstract.thirsty.train.01,frame.train.00")) == "thirsty"
    assert intent(replace(test_split[0], source="handwritten")) == ""
    assert all(intent(t) for t in test_split)


@dataclass
class _Record:
    task_id: str
    sr: float
    s_feas: float


def test_sr_by_intent_averages_per_category_and_intent(test_split):
    a = replace(test_split[0], id="a", source="synthetic/test; scene=s; composition=x; templates=put_in.test.00")
    b = replace(a, id="b")
    c = replace(a, id="c", source="synthetic/test; scene=s; composition=x; templates=turn_on.test.01")
    d = replace(a, id="d", source="handwritten")
    records = [_Record("a", 1.0, 1.0), _Record("b", 0.0, 1.0), _Record("c", 0.5, 0.5), _Record("d", 0.0, 0.0),
               _Record("elsewhere", 1.0, 1.0)]
    out = sr_by_intent(records, [a, b, c, d])
    assert list(out) == ["easy: put_in", "easy: (not generated)", "easy: turn_on"]
    assert out["easy: put_in"] == {"n": 2, "sr": 0.5, "feasibility": 1.0}
    assert out["easy: turn_on"] == {"n": 1, "sr": 0.5, "feasibility": 0.5}
    table = intent_markdown(out)
    assert "| easy: put_in | 2 | 50.0 | 100.0 |" in table


def test_tgpo_eval_reports_sr_per_intent_for_generated_tasks(tmp_path, test_split):
    from tgpo_embodied.cli import main

    tasks = [t for t in test_split if t.category == "easy"][:3]
    write_tasks(tmp_path / "tasks.jsonl", tasks)
    out = tmp_path / "eval"
    assert main(["eval", "--policy", "reference", "--tasks", str(tmp_path / "tasks.jsonl"), "--out", str(out)]) == 0
    intents = json.loads((out / "summary.json").read_text())["intents"]
    expected = {f"easy: {intent(t)}" for t in tasks}
    assert set(intents) == expected and all(row["sr"] == 1.0 for row in intents.values())
    assert "SR by intent" in (out / "summary.md").read_text()
