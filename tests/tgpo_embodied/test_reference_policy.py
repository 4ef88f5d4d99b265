"""The reference (oracle) policy: its outputs verify feasible and complete, in an order that keeps earlier steps."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.goals import AnyOf, GoalSpec
from planner.policy_output import parse_policy_output
from planner.verifier import Verifier
from scenes.reader import load_scene
from tgpo_embodied.policy import PolicyError, PolicyRequest, SubgoalPolicy
from tgpo_embodied.policy.reference import ReferencePolicy, order_literals, realisations

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def policy():
    with Verifier() as verifier:
        yield ReferencePolicy(verifier)


@pytest.fixture(scope="module")
def scene():
    return load_scene(EXAMPLES / "coffee_scene.json")


def test_the_coffee_task_is_decomposed_feasibly_and_completely(policy, scene):
    goal = GoalSpec.load(str(EXAMPLES / "coffee_goal.json"))
    answer = policy.answer(PolicyRequest("read with coffee", scene, goal))
    assert answer.verification.feasible and answer.verification.r_comp == 1.0
    trace = list(answer.output.trace)
    # the mug is picked, then filled while in hand, then handed over; closing and switching off come last
    assert trace.index("Pick_up_mug_12_from_kitchen_counter_4") < trace.index("Fill_mug_12") \
        < trace.index("Hand_over_mug_12_to_person_0")
    assert trace[-2:] == ["Close_nightstand_11", "Turn_off_coffee_maker_13"]
    assert trace.index("Place_book_16_on_coffee_table_9") \
        < trace.index("Place_reading_glasses_18_next_to_book_16_on_coffee_table_9")
    # the text it returns is what the verifier and parser accept
    text = policy.propose(PolicyRequest("read with coffee", scene, goal))
    assert parse_policy_output(text).ok
    assert isinstance(policy, SubgoalPolicy) and policy.is_oracle


def test_an_any_of_group_is_realised_by_a_feasible_member(policy, scene):
    # a coffee table cannot be switched on; the floor lamp can
    goal = GoalSpec.from_json([{"any-of": ["(is_powered_on coffee_table_9)", "(is_powered_on floor_lamp_8)"]}])
    answer = policy.answer(PolicyRequest("light please", scene, goal))
    assert answer.verification.feasible and answer.verification.r_comp == 1.0
    assert [str(g) for s in answer.output.subgoals for g in s.goal] == ["(is_powered_on floor_lamp_8)"]
    assert answer.candidates_tried > 1


def test_an_unreachable_goal_returns_the_best_attempt_not_a_success(policy, scene):
    goal = GoalSpec.from_json(["(is_powered_on coffee_table_9)", "(is_powered_on floor_lamp_8)"])
    answer = policy.answer(PolicyRequest("impossible", scene, goal))
    assert not (answer.verification.feasible and answer.verification.r_comp == 1.0)


def test_the_oracle_refuses_a_request_without_a_goal(policy, scene):
    with pytest.raises(PolicyError, match="needs the task's goal specification"):
        policy.propose(PolicyRequest("anything", scene, None))


def test_next_to_follows_the_placement_of_its_reference():
    spec = GoalSpec.from_json(["(next_to a_1 b_2 t_3)", "(is_open f_4)", "(item_on_surface b_2 t_3)",
                               "(not (is_open f_4))"])
    order = [str(x) for x in order_literals(list(spec.conditions))]
    assert order == ["(is_open f_4)", "(item_on_surface b_2 t_3)", "(next_to a_1 b_2 t_3)", "(not (is_open f_4))"]


def test_realisations_expand_every_any_of_combination():
    spec = GoalSpec.from_json([{"any-of": ["(is_open a_1)", "(is_open b_2)"]},
                               {"any-of": ["(is_clean c_3)", "(is_clean d_4)", {"all-of": ["(is_clean e_5)",
                                                                                             "(is_clean f_6)"]}]}])
    assert isinstance(spec.conditions[0], AnyOf)
    options = [[str(x) for x in r] for r in realisations(spec.conditions)]
    assert len(options) == 6
    assert ["(is_open b_2)", "(is_clean e_5)", "(is_clean f_6)"] in options
