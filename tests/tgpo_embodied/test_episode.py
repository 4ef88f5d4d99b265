"""The episode runner: policy → planning per subgoal → skills with checks → replanning → completion on physics."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planner.goals import GoalSpec
from planner.verifier import Verifier
from scenes.reader import load_scene
from tgpo_embodied.episode import run_episode, write_report
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.reference_policy import ReferencePolicy
from tgpo_embodied.task import Task, load_tasks

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


class FixedPolicy:
    """A policy that always answers the same text: to drive the runner with outputs a learned model might write."""

    is_oracle = False

    def __init__(self, text: str):
        self.name = "fixed"
        self.text = text

    def propose(self, request: PolicyRequest) -> str:
        return self.text


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


def mug_task() -> Task:
    goal = GoalSpec.from_json(["(item_on_surface mug_12 coffee_table_9)", "(is_powered_on floor_lamp_8)"])
    return Task("mug_and_lamp", "example", "Bring the mug to the coffee table and switch the floor lamp on.",
                load_scene(EXAMPLES / "coffee_scene.json"), goal)


def test_the_reference_policy_completes_a_task_in_the_house(verifier, tmp_path):
    report = run_episode(mug_task(), ReferencePolicy(verifier), verifier=verifier, settle_s=0.2)
    assert report.parsed and report.s_feas == 1.0 and report.s_comp == 1.0 and report.sr == 1.0
    assert report.goal_met == [True, True]
    assert report.actions and all(a.ok and a.check_ok for a in report.actions)
    assert report.plan[-1] == "(power_on agent_0 floor_lamp_8)"
    assert [s.status for s in report.subgoals] == ["done", "done", "done"]   # pick, place, switch on
    write_report(report, tmp_path / "report.json")
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["sr"] == 1.0 and data["oracle"] is True and data["executed_plan"] == report.plan
    assert not list(tmp_path.glob(".report.json.*"))        # no temporary file left behind


def test_injected_failures_are_recovered_by_replanning(verifier):
    report = run_episode(mug_task(), ReferencePolicy(verifier), verifier=verifier, failure_prob=0.3, seed=3,
                         max_replans=30, settle_s=0.2)
    injected = [a for a in report.actions if a.reason == "injected failure"]
    assert injected and report.replans == len(injected)
    assert report.sr == 1.0 and report.goal_met == [True, True]


def test_a_spent_replan_budget_fails_the_episode_honestly(verifier):
    report = run_episode(mug_task(), ReferencePolicy(verifier), verifier=verifier, failure_prob=1.0, max_replans=2,
                         settle_s=0.2)
    assert report.s_feas == 0.0 and report.sr == 0.0 and report.replans == 2
    assert report.subgoals[0].status == "execution_failed" and "replan budget spent" in report.subgoals[0].reason
    assert all(s.status == "skipped" for s in report.subgoals[1:])


def test_a_malformed_policy_output_scores_zero_without_raising(verifier):
    report = run_episode(mug_task(), FixedPolicy("### Task Decomposition ###\n1. do it\n"), verifier=verifier,
                         settle_s=0.2)
    assert not report.parsed and report.sr == 0.0 and report.errors and not report.actions


def test_an_infeasible_subgoal_stops_the_episode(verifier):
    text = ("### Task Decomposition ###\n1. Turn_on_coffee_table_9\n\n### Subgoal Grounding ###\n"
            "1. Turn_on_coffee_table_9\n   Subtask goal: ['(is_powered_on coffee_table_9)']\n"
            "   Implicitly related object: []\n")
    report = run_episode(mug_task(), FixedPolicy(text), verifier=verifier, settle_s=0.2)
    assert report.parsed and report.s_feas == 0.0 and report.subgoals[0].status == "infeasible"
    assert not report.actions and report.s_comp == 0.0


def test_the_shipped_example_task_reads():
    (task,) = load_tasks(EXAMPLES / "coffee_task.json")
    assert task.id == "coffee_reading" and len(task.goal.conditions) == 7
