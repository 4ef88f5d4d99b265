"""The verifier end to end on the shipped example: feasibility, plans, rewards, speed paths."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.domain import load_domain
from planner.goals import GoalSpec
from planner.problem import PlanningProblem
from planner.state import object_types, state_from_scene
from planner.up_validation import validate_plan
from planner.verifier import Verifier
from scenes.reader import load_scene

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def graph():
    return load_scene(EXAMPLES / "coffee_scene.json")


@pytest.fixture(scope="module")
def output_text():
    return (EXAMPLES / "coffee_output.txt").read_text()


@pytest.fixture(scope="module")
def goal(graph):
    return GoalSpec.load(str(EXAMPLES / "coffee_goal.json"), object_types=object_types(graph))


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


def replace_subgoal(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


def test_example_is_feasible_complete_and_valid(graph, output_text, goal, verifier):
    result = verifier.verify(graph, output_text, goal)
    assert result.parsed and result.feasible, result.errors
    assert [s.status for s in result.subgoals] == ["solved"] * 8
    assert result.r_feas == 1.0 and result.r_comp == 1.0 and result.reward == 1.0
    assert result.plan == [a for s in result.subgoals for a in s.plan]
    # Multi-literal subgoal 6 is solved incrementally: (A) then (A and B).
    assert [c.goal for c in result.subgoals[5].calls] == [
        ["(is_filled mug_12)"], ["(is_filled mug_12)", "(not (is_powered_on coffee_maker_13))"]]
    state = state_from_scene(graph)
    # The composed plan is valid on the full, unpruned problem for the goal specification's literals.
    literals = [c for c in goal.conditions if hasattr(c, "atom")]
    full = PlanningProblem.build(dict(state.objects), state.atoms, literals)
    outcome = validate_plan(load_domain().text, full, result.plan)
    assert outcome.valid, outcome.reason


def test_unparsable_output_scores_zero_without_raising(graph, goal, verifier):
    result = verifier.verify(graph, "### Task Decomposition ###\n1. Do_it\n", goal)
    assert not result.parsed and not result.feasible
    assert result.reward == 0.0 and result.r_feas == 0.0
    assert result.errors


def test_unknown_object_is_a_parse_error(graph, output_text, verifier):
    bad = replace_subgoal(output_text, "(is_powered_on floor_lamp_8)", "(is_powered_on lava_lamp_99)")
    result = verifier.verify(graph, bad)
    assert not result.parsed
    assert any("lava_lamp_99" in e for e in result.errors)


def test_unsolvable_subgoal_stops_and_names_the_reason(graph, output_text, verifier):
    # A couch cannot be opened: subgoal 4 becomes unsolvable; later subgoals are skipped.
    bad = replace_subgoal(output_text, "['(not (is_open nightstand_11))']", "['(is_open couch_7)']")
    result = verifier.verify(graph, bad)
    assert result.parsed and not result.feasible
    statuses = [s.status for s in result.subgoals]
    assert statuses[:3] == ["solved"] * 3 and statuses[3] == "unsolvable" and set(statuses[4:]) == {"skipped"}
    assert result.subgoals[3].reason
    assert result.reward == 0.0
    assert result.plan == [a for s in result.subgoals[:3] for a in s.plan]


def test_already_true_subgoal_needs_no_planner_call(graph, verifier):
    text = ("### Task Decomposition ###\n1. Check_the_mug\n### Subgoal Grounding ###\n1. Check_the_mug\n"
            "   Subtask goal: ['(item_on_surface mug_12 kitchen_counter_4)']\n   Implicitly related object: []\n")
    result = verifier.verify(graph, text)
    assert result.feasible and result.subgoals[0].status == "satisfied" and result.subgoals[0].calls == []
    assert result.plan == []


def test_partial_completion_from_goal_spec(graph, output_text, goal, verifier):
    # Dropping the lamp subgoal leaves 6 of 7 goal conditions met: R_comp = 6/7, still feasible.
    head = output_text.split("8. Turn_on_floor_lamp_8")[0]
    ground = output_text.split("### Subgoal Grounding ###")[1].split("8. Turn_on_floor_lamp_8")[0]
    text = head.split("### Subgoal Grounding ###")[0] + "### Subgoal Grounding ###" + ground
    result = verifier.verify(graph, text, goal)
    assert result.feasible and result.r_comp == pytest.approx(6 / 7) and result.reward == pytest.approx(6 / 7)
    assert result.goal_met == [True] * 6 + [False]


def test_cache_and_parallel_paths_give_identical_verdicts(graph, output_text, goal):
    variants = [output_text,
                replace_subgoal(output_text, "['(not (is_open nightstand_11))']", "['(is_open couch_7)']"),
                replace_subgoal(output_text, "(is_powered_on floor_lamp_8)", "(is_powered_on table_lamp_15)")]
    with Verifier(cache=False) as plain:
        expected = [plain.verify(graph, v, goal).to_dict() for v in variants]
    with Verifier(workers=2) as fast:
        state = fast.initial_state(graph)
        cold = fast.verify_many([(state, v, goal) for v in variants])
        warm = fast.verify_many([(state, v, goal) for v in variants])
        assert fast.cache.hits > 0
    strip = lambda d: {k: v for k, v in d.items() if k != "time_s" and k != "subgoals"}  # noqa: E731
    for e, c, w in zip(expected, cold, warm, strict=True):
        assert strip(e) == strip(c.to_dict()) == strip(w.to_dict())
        assert [s["status"] for s in e["subgoals"]] == [s.status for s in c.subgoals]


def test_any_unified_planning_engine_can_be_selected(graph, output_text, goal, verifier):
    fast = verifier.verify(graph, output_text, goal)
    with Verifier(engine="up:fast-downward") as through_up:
        other = through_up.verify(graph, output_text, goal)
    assert other.feasible == fast.feasible and other.reward == fast.reward
    assert [s.status for s in other.subgoals] == [s.status for s in fast.subgoals]
    assert other.plan == fast.plan   # same planner, same input: the fast path changes nothing but speed


def test_planner_time_out_is_an_infeasible_subgoal_with_the_reason(graph, output_text):
    with Verifier(time_limit_s=0.001, cache=False) as hurried:
        result = hurried.verify(graph, output_text)
    assert result.parsed and not result.feasible and result.reward == 0.0
    first = result.subgoals[0]
    assert first.status == "timeout" and "time" in first.reason.lower()
    assert all(s.status == "skipped" for s in result.subgoals[1:])
