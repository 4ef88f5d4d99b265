"""The hand-written real-scene task set: its composition, its goals against its scenes, and the oracle solving it."""

from __future__ import annotations

from collections import Counter

import pytest

from planner.atoms import Literal
from planner.goals import AllOf, AnyOf, Condition
from planner.state import state_from_scene
from planner.verifier import Verifier
from tgpo_embodied.cli_base import UsageError
from tgpo_embodied.cli_eval import resolve_tasks
from tgpo_embodied.data.real_scenes import real_scene_rows, real_scene_tasks
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.reference import ReferencePolicy
from tgpo_embodied.task import CATEGORIES, TaskError

SHORT, ABSTRACT = "hand-written, short", "hand-written, abstract"


@pytest.fixture(scope="module")
def tasks(tgpo_demo_dir):
    return real_scene_tasks(tgpo_demo_dir)


@pytest.fixture(scope="module")
def oracle():
    with Verifier() as verifier:
        yield ReferencePolicy(verifier)


def _literals(condition: Condition) -> list[Literal]:
    if isinstance(condition, (AnyOf, AllOf)):
        return [lit for member in condition.members for lit in _literals(member)]
    return [condition]


def _solve(oracle: ReferencePolicy, task) -> float:
    return oracle.answer(PolicyRequest(task.instruction, task.scene, task.goal)).verification.reward


def test_the_rows_are_well_formed():
    rows = real_scene_rows()
    assert all(row["category"] == "real" for row in rows) and "real" in CATEGORIES
    assert all(row["source"] in (SHORT, ABSTRACT) for row in rows)
    for row in rows:
        scene_number = row["id"].split(":")[1]
        assert row["id"].startswith("real:") and row["scene"] == f"scene_graph_{scene_number}.json"


def test_composition(tasks):
    assert len(tasks) >= 60
    assert len({t.id for t in tasks}) == len(tasks)
    per_scene = Counter(t.scene_ref for t in tasks)
    assert set(per_scene) == {f"scene_graph_{n}.json" for n in range(1, 21)}
    assert min(per_scene.values()) >= 3
    kinds = Counter(t.source for t in tasks)
    assert kinds[SHORT] >= 40 and kinds[ABSTRACT] >= 20 and set(kinds) == {SHORT, ABSTRACT}
    assert len({t.instruction for t in tasks}) >= 0.8 * len(tasks)   # mostly different wording


def test_short_instructions_are_short(tasks):
    for t in tasks:
        if t.source == SHORT:
            assert 3 <= len(t.instruction.split()) <= 8, t.instruction


def test_every_goal_names_objects_of_its_scene_and_is_not_met_at_the_start(tasks):
    for t in tasks:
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


def test_the_oracle_solves_the_first_tasks(tasks, oracle):
    for t in tasks[:5]:
        assert _solve(oracle, t) == 1.0, t.id


@pytest.mark.slow
def test_the_oracle_solves_every_task(tasks, oracle):
    failed = [t.id for t in tasks if _solve(oracle, t) < 1.0]
    assert not failed


def test_the_eval_suite_reads_the_set_where_tgpo_demo_dir_points(tgpo_demo_dir, monkeypatch, tmp_path):
    monkeypatch.setenv("TGPO_DEMO_DIR", str(tgpo_demo_dir))
    assert [t.id for t in resolve_tasks(["real"], tmp_path)] == [row["id"] for row in real_scene_rows()]
    monkeypatch.setenv("TGPO_DEMO_DIR", str(tmp_path / "absent"))
    with pytest.raises(UsageError, match="TGPO_DEMO_DIR"):
        resolve_tasks(["real"], tmp_path)


def test_a_missing_fixtures_folder_is_a_clear_error(tmp_path):
    with pytest.raises(TaskError, match="demo scenes"):
        real_scene_tasks(tmp_path)
