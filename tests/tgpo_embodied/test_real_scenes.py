"""The hand-written real-scene task sets (the evaluation set `real` and the development set `real-dev`): their
composition, their goals against their scenes, their separation, and the oracle solving them."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from planner.atoms import Literal
from planner.goals import AllOf, AnyOf, Condition
from planner.state import state_from_scene
from planner.verifier import Verifier
from tgpo_embodied.cli_base import UsageError
from tgpo_embodied.cli_eval import resolve_tasks
from tgpo_embodied.data.real_scenes import (
    real_scene_dev_rows,
    real_scene_dev_tasks,
    real_scene_rows,
    real_scene_tasks,
)
from tgpo_embodied.evaluation import evaluate, summarise, summary_markdown
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.reference import ReferencePolicy
from tgpo_embodied.task import CATEGORIES, TaskError

SHORT, ABSTRACT = "hand-written, short", "hand-written, abstract"
#: Each set by its suite name (= its category and id prefix): its rows and its loader.
SETS = {"real": (real_scene_rows, real_scene_tasks), "real-dev": (real_scene_dev_rows, real_scene_dev_tasks)}
BOTH = pytest.mark.parametrize("name", list(SETS))


@pytest.fixture(scope="module")
def load(tgpo_demo_dir):
    """The tasks of a set by name, each set read once."""
    cache: dict[str, list] = {}

    def tasks_of(name: str) -> list:
        if name not in cache:
            cache[name] = SETS[name][1](tgpo_demo_dir)
        return cache[name]
    return tasks_of


@pytest.fixture(scope="module")
def tasks(load):
    return load("real")


@pytest.fixture(scope="module")
def dev_tasks(load):
    return load("real-dev")


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


@pytest.fixture(scope="module")
def oracle(verifier):
    return ReferencePolicy(verifier)


def _literals(condition: Condition) -> list[Literal]:
    if isinstance(condition, (AnyOf, AllOf)):
        return [lit for member in condition.members for lit in _literals(member)]
    return [condition]


def _solve(oracle: ReferencePolicy, task) -> float:
    return oracle.answer(PolicyRequest(task.instruction, task.scene, task.goal)).verification.reward


@BOTH
def test_the_rows_are_well_formed(name):
    rows = SETS[name][0]()
    assert all(row["category"] == name for row in rows) and name in CATEGORIES
    assert all(row["source"] in (SHORT, ABSTRACT) for row in rows)
    for row in rows:
        scene_number = row["id"].split(":")[1]
        assert row["id"].startswith(f"{name}:") and row["scene"] == f"scene_graph_{scene_number}.json"


def test_composition(tasks):
    assert len(tasks) >= 60
    assert len({t.id for t in tasks}) == len(tasks)
    per_scene = Counter(t.scene_ref for t in tasks)
    assert set(per_scene) == {f"scene_graph_{n}.json" for n in range(1, 21)}
    assert min(per_scene.values()) >= 3
    kinds = Counter(t.source for t in tasks)
    assert kinds[SHORT] >= 40 and kinds[ABSTRACT] >= 20 and set(kinds) == {SHORT, ABSTRACT}
    assert len({t.instruction for t in tasks}) >= 0.8 * len(tasks)   # mostly different wording


def test_dev_composition(dev_tasks):
    assert len(dev_tasks) == 40
    assert len({t.id for t in dev_tasks}) == len(dev_tasks)
    per_scene = Counter(t.scene_ref for t in dev_tasks)
    assert per_scene == {f"scene_graph_{n}.json": 2 for n in range(1, 21)}
    kinds = Counter(t.source for t in dev_tasks)
    assert kinds[SHORT] >= 20 and kinds[ABSTRACT] >= 10 and set(kinds) == {SHORT, ABSTRACT}
    assert len({t.instruction for t in dev_tasks}) == len(dev_tasks)


def test_the_dev_set_is_separate_from_the_evaluation_set():
    """No instruction of the evaluation set is reused, and no house gets one of its evaluation goals again."""
    def words(text: str) -> str:
        return " ".join(text.lower().split())

    rows, dev = real_scene_rows(), real_scene_dev_rows()
    assert not {row["id"] for row in rows} & {row["id"] for row in dev}
    assert not {words(row["instruction"]) for row in rows} & {words(row["instruction"]) for row in dev}
    goals = {(row["scene"], json.dumps(row["goal"], sort_keys=True)) for row in rows}
    assert not [row["id"] for row in dev if (row["scene"], json.dumps(row["goal"], sort_keys=True)) in goals]


@BOTH
def test_short_instructions_are_short(name, load):
    for t in load(name):
        if t.source == SHORT:
            assert 3 <= len(t.instruction.split()) <= 8, t.instruction


@BOTH
def test_every_goal_names_objects_of_its_scene_and_is_not_met_at_the_start(name, load):
    for t in load(name):
        names = set(t.scene.names())
        for condition in t.goal.conditions:
            for lit in _literals(condition):
                missing = [arg for arg in lit.atom[1:] if arg not in names]
                assert not missing, f"{t.id}: {missing} not in {t.scene_ref}"
        assert t.goal.completion(state_from_scene(t.scene).atoms) < 1.0, f"{t.id} is met before anything is done"


def test_abstract_tasks_offer_choices(tasks):
    abstract = [t for t in tasks if t.source == ABSTRACT]
    with_choice = [t for t in abstract if any(isinstance(c, AnyOf) for c in t.goal.conditions)]
    assert len(with_choice) >= 0.6 * len(abstract)


@BOTH
def test_the_oracle_solves_the_first_tasks(name, load, oracle):
    for t in load(name)[:5]:
        assert _solve(oracle, t) == 1.0, t.id


# the 40 development tasks take seconds, so they are checked in the default run; the 71 are slow
@pytest.mark.parametrize("name", [pytest.param("real", marks=pytest.mark.slow), "real-dev"])
def test_the_oracle_solves_every_task(name, load, oracle):
    failed = [t.id for t in load(name) if _solve(oracle, t) < 1.0]
    assert not failed


def test_the_dev_set_is_its_own_column_after_real_in_the_summary(load, verifier, oracle):
    records = evaluate([*load("real-dev")[:2], *load("real")[:2]], oracle, verifier)
    summary = summarise(records)
    assert list(summary) == ["real", "real-dev"]
    assert summary["real-dev"].n == 2 and summary["real-dev"].sr_mean == 1.0
    assert "| Policy | Real | Real-dev |" in summary_markdown("reference", summary)


@BOTH
def test_the_eval_suite_reads_the_set_where_tgpo_demo_dir_points(name, tgpo_demo_dir, monkeypatch, tmp_path):
    monkeypatch.setenv("TGPO_DEMO_DIR", str(tgpo_demo_dir))
    tasks = resolve_tasks([name], tmp_path)
    assert [t.id for t in tasks] == [row["id"] for row in SETS[name][0]()]
    assert {t.category for t in tasks} == {name}
    monkeypatch.setenv("TGPO_DEMO_DIR", str(tmp_path / "absent"))
    with pytest.raises(UsageError, match="TGPO_DEMO_DIR"):
        resolve_tasks([name], tmp_path)


@BOTH
def test_a_missing_fixtures_folder_is_a_clear_error(name, tmp_path):
    with pytest.raises(TaskError, match="demo scenes"):
        SETS[name][1](tmp_path)
