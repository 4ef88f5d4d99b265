"""Synthetic task generation: personas, wording splits, goal specs that type-check and that the oracle completes."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from planner.atoms import GroundAction
from planner.goals import AllOf, AnyOf, GoalSpec
from planner.state import object_types, state_from_scene
from planner.verifier import Verifier
from scenes.reader import load_scene
from tgpo_embodied.data import generate_personas, generate_tasks, task_meta
from tgpo_embodied.data import wording as W
from tgpo_embodied.data.personas import Persona
from tgpo_embodied.data.tasks import HELD_OUT_NEED_PAIRS, composition_held_out, need_conditions, scene_info
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.reference import ReferencePolicy

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def scene():
    return load_scene(EXAMPLES / "coffee_scene.json")


@pytest.fixture(scope="module")
def personas():
    return generate_personas(7, 200)


@pytest.fixture(scope="module")
def policy():
    with Verifier() as verifier:
        yield ReferencePolicy(verifier)


def test_personas_are_seeded_varied_and_round_trip():
    a, b = generate_personas(3, 2000), generate_personas(3, 2000)
    assert [p.to_dict() for p in a] == [p.to_dict() for p in b]
    assert generate_personas(4, 50) != a[:50]
    assert len({p.describe() for p in a}) == 2000
    assert len({p.occupation for p in a}) >= 50 and len({p.situation for p in a}) >= 50
    assert all(18 <= p.age <= 90 for p in a)
    assert Persona.from_dict(a[5].to_dict()) == a[5]


def test_generation_is_deterministic_by_seed(scene, personas):
    for category in ("easy", "complex", "abstract"):
        one = generate_tasks([scene], personas, category, 15, seed=1, split="train")
        two = generate_tasks([scene], personas, category, 15, seed=1, split="train")
        assert [t.to_dict() for t in one] == [t.to_dict() for t in two]
        assert [t.id for t in one] == [f"train-{category}-{i:06d}" for i in range(len(one))]
        other = generate_tasks([scene], personas, category, 15, seed=2, split="train")
        assert [t.instruction for t in other] != [t.instruction for t in one]


def test_goal_specs_type_check_on_the_example_scene(scene, personas):
    types = object_types(scene)
    for split in ("train", "test"):
        for category in ("easy", "complex", "abstract"):
            tasks = generate_tasks([scene], personas, category, 20, seed=0, split=split)
            assert tasks, category
            for task in tasks:
                again = GoalSpec.from_json(task.goal.to_json(), object_types=types)
                assert again == task.goal
                assert task.persona and task.instruction and task_meta(task)["split"] == split
                assert len(task.goal.conditions) <= 10


def test_reference_annotation_completes_an_easy_task_and_bad_plans_do_not(scene, personas, policy):
    task = generate_tasks([scene], personas, "easy", 1, seed=5, split="train")[0]
    answer = policy.answer(PolicyRequest(task.instruction, task.scene, task.goal))
    assert answer.verification.feasible and answer.verification.r_comp == 1.0
    # the plan replayed through the simulator reaches a state that meets the goal
    state = state_from_scene(task.scene)
    final, error = policy.verifier.simulator.run(state, [_action(a) for a in answer.verification.plan])
    assert error is None and task.goal.completion(final.atoms) == 1.0
    # doing nothing does not complete it
    empty = policy.verifier.verify(task.scene, "### Task Decomposition ###\n### Subgoal Grounding ###\n", task.goal)
    assert (empty.r_comp or 0.0) < 1.0 and empty.reward < 1.0
    # a wrong but feasible plan (switch the floor lamp on) does not either, unless that was the task
    wrong = policy.verifier.verify(task.scene, "### Task Decomposition ###\n1. Turn_on_floor_lamp_8\n"
                                   "### Subgoal Grounding ###\n1. Turn_on_floor_lamp_8\n"
                                   "   Subtask goal: ['(is_powered_on floor_lamp_8)']\n"
                                   "   Implicitly related object: []\n",
                                   task.goal)
    assert wrong.feasible
    if "floor_lamp_8" not in str(task.goal.to_json()):
        assert wrong.r_comp < 1.0


def _action(text):
    return GroundAction.parse(text)


def test_test_split_templates_and_compositions_never_occur_in_train(scene, personas):
    assert W.check_disjoint() == []
    assert not (W.all_template_ids("train") & W.all_template_ids("test"))
    train_ids, test_ids, train_comps = set(), set(), []
    for category in ("easy", "complex", "abstract"):
        for t in generate_tasks([scene], personas, category, 40, seed=0, split="train"):
            train_ids |= set(task_meta(t)["templates"])
            train_comps.append(task_meta(t)["composition"])
        for t in generate_tasks([scene], personas, category, 40, seed=0, split="test"):
            test_ids |= set(task_meta(t)["templates"])
    assert train_ids and test_ids and not (train_ids & test_ids)
    assert all(i.split(".")[-2] == "train" for i in train_ids)
    for comp in train_comps:
        assert not composition_held_out(comp)
        assert frozenset(comp) not in HELD_OUT_NEED_PAIRS


def test_abstract_goals_offer_several_realisations(scene, personas):
    tasks = generate_tasks([scene], personas, "abstract", 30, seed=0, split="train")
    assert tasks
    with_groups = [t for t in tasks if any(isinstance(c, (AnyOf, AllOf)) for c in t.goal.conditions)]
    assert len(with_groups) >= 0.6 * len(tasks)
    words = [len(t.instruction.split()) for t in tasks]
    assert sum(words) / len(words) <= 9


def test_persona_who_dislikes_coffee_is_not_served_coffee(scene):
    info = scene_info(scene)
    lover = Persona("p1", "Ana", 40, "nurse", ["loves coffee"], "just woke up")
    hater = Persona("p2", "Ben", 40, "nurse", ["dislikes coffee"], "just woke up")
    coffee = need_conditions("warm_drink", info, lover, random.Random(0))
    assert "coffee_maker_13" in str([c for c in coffee])
    tea = need_conditions("warm_drink", info, hater, random.Random(0))
    assert "coffee_maker_13" not in str(tea)


def test_wording_humanises_types_and_fills_templates():
    assert W.humanise("coffee_table") == "coffee table" and W.humanise("living_room_15") == "living room"
    text = W.expand("[a|b] {x}[, please|]", random.Random(0), {"x": "mug"})
    assert text in {"a mug", "b mug", "a mug, please", "b mug, please"}


def test_generation_does_not_depend_on_the_hash_seed():
    """Sets iterated in scene analysis (receptacles) once made the tasks depend on PYTHONHASHSEED."""
    import os
    import subprocess
    import sys

    code = ("import json; from scenes.procedural import generate_household; "
            "from tgpo_embodied.data import generate_personas, generate_tasks; "
            "s = [generate_household(k, 120) for k in range(3)]; p = generate_personas(1, 50); "
            "print(json.dumps([t.to_dict(inline_scene=False) for c in ('easy', 'complex', 'abstract') "
            "for t in generate_tasks(s, p, c, 20, seed=5)]))")
    outs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": h}).stdout for h in ("1", "2")]
    assert outs[0] == outs[1] and len(outs[0]) > 1000


def test_energy_savers_get_no_contradictory_switch_off(scene):
    """A drink's all-of needs the maker on at the end; an added 'maker off' made R_comp = 1 impossible."""
    info = scene_info(scene)
    saver = Persona(id="p-eva", name="Eva", age=40, occupation="nurse", preferences=["saves energy"], situation="")
    makers = 0
    for k in range(20):
        conds = need_conditions("coffee", info, saver, random.Random(k))
        on = {a for c in conds if isinstance(c, dict) for m in c.get("any-of", [c])
              for a in (m.get("all-of", []) if isinstance(m, dict) else [m]) if a.startswith("(is_powered_on")}
        offs = {c for c in conds if isinstance(c, str) and c.startswith("(not (is_powered_on")}
        assert not any(o.removeprefix("(not ").removesuffix(")") in on for o in offs)
        makers += bool(on)
    assert makers      # the scene has a coffee maker: the check above was exercised
