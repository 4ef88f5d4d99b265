"""Compatibility with the data published with the TGPO paper (../shared/fixtures/tgpo-demo).

Every model output must verify as feasible, the published plan must run in our domain,
and rebuilding the plan from the model output (Construct + incremental Fast Downward)
must give the published plan or an equally short one that unified-planning's validator
accepts on the full scene.
"""

from __future__ import annotations

import json

import pytest

from planner.atoms import GroundAction
from planner.domain import load_domain
from planner.policy_output import parse_policy_output
from planner.problem import PlanningProblem
from planner.simulator import Simulator
from planner.state import state_from_scene
from planner.up_validation import validate_plan
from planner.verifier import Verifier
from scenes.reader import load_scene


@pytest.fixture(scope="module")
def items(tgpo_demo_dir):
    return json.loads((tgpo_demo_dir / "items.json").read_text())


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


@pytest.mark.parametrize("index", range(5))
def test_published_plan_is_rebuilt_from_the_model_output(index, items, verifier, tgpo_demo_dir):
    item = items[index]
    graph = load_scene(tgpo_demo_dir / "scenes" / f"{item['scene']}.json")
    state = state_from_scene(graph)
    published = [GroundAction.parse(a) for a in item["plan"]]

    # The published plan runs in our domain from the scene's state.
    end, error = Simulator().run(state, published)
    assert error is None, f"published plan fails in our domain: {error}"

    result = verifier.verify(graph, item["model_output"])
    assert result.parsed and result.feasible, result.errors
    assert result.r_feas == 1.0 and result.reward == 1.0

    ours = [GroundAction.parse(a) for a in result.plan]
    if ours == published:
        return
    assert len(ours) <= len(published), f"ours has {len(ours)} steps, published {len(published)}"
    # Equally short and valid: it reaches every subgoal literal that the published plan reaches.
    subgoals = parse_policy_output(item["model_output"]).output.subgoals
    goal = [lit for sub in subgoals for lit in sub.goal if lit.holds(end.atoms)]
    full = PlanningProblem.build(dict(state.objects), state.atoms, goal)
    outcome = validate_plan(load_domain().text, full, ours)
    assert outcome.valid, outcome.reason
