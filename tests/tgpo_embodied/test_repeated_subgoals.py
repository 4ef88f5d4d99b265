"""Dropping repeated subgoals from a policy output: the planner's verdict before and after, what is kept, and that
the learned policy, `tgpo eval` and `tgpo plan` report what was dropped."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.goals import GoalSpec
from planner.policy_output import parse_policy_output
from planner.verifier import Verifier
from scenes.reader import load_scene
from tgpo_embodied.evaluation import evaluate_task
from tgpo_embodied.policy import Proposal
from tgpo_embodied.policy.learned import LearnedPolicy
from tgpo_embodied.policy.repeated_subgoals import drop_repeated_subgoals, repeated_subgoals
from tgpo_embodied.task import Task

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

#: What the shipped tiny policy decoded for the example task (greedy): it hands the glasses over, then loops
#: back to picking them up (from another armchair) and handing them over, then turns on the lamp.
LOOPING = """### Task Decomposition ###
1. Pick_up_reading_glasses_18_from_armchair_14
2. Hand_over_reading_glasses_18_to_person_0
3. Pick_up_reading_glasses_18_from_armchair_18
4. Hand_over_reading_glasses_18_to_person_0
5. Turn_on_table_lamp_15

### Subgoal Grounding ###
1. Pick_up_reading_glasses_18_from_armchair_14
   Subtask goal: ['(holding agent_0 reading_glasses_18)']
   Implicitly related object: []
2. Hand_over_reading_glasses_18_to_person_0
   Subtask goal: ['(p_holding person_0 reading_glasses_18)']
   Implicitly related object: []
3. Pick_up_reading_glasses_18_from_armchair_18
   Subtask goal: ['(holding agent_0 reading_glasses_18)']
   Implicitly related object: []
4. Hand_over_reading_glasses_18_to_person_0
   Subtask goal: ['(p_holding person_0 reading_glasses_18)']
   Implicitly related object: []
5. Turn_on_table_lamp_15
   Subtask goal: ['(is_powered_on table_lamp_15)']
   Implicitly related object: []
"""
GOAL = ["(p_holding person_0 reading_glasses_18)", "(is_powered_on table_lamp_15)"]


@pytest.fixture(scope="module")
def scene():
    return load_scene(EXAMPLES / "coffee_scene.json")


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


def test_the_loop_is_unsolvable_and_without_its_repeats_the_planner_reaches_the_goal(scene, verifier):
    goal = GoalSpec.from_json(GOAL)
    before = verifier.verify(scene, LOOPING, goal)
    assert before.r_feas == 0 and any("subgoal 3" in e for e in before.errors)   # the glasses cannot be re-taken

    kept = drop_repeated_subgoals(LOOPING)
    assert kept.dropped == (3, 4)
    after = verifier.verify(scene, kept.text, goal)
    assert after.r_feas == 1 and after.r_comp == 1.0
    output = parse_policy_output(kept.text).output
    assert output is not None
    assert output.trace == ("Pick_up_reading_glasses_18_from_armchair_14", "Hand_over_reading_glasses_18_to_person_0",
                            "Turn_on_table_lamp_15")
    assert [s.index for s in output.subgoals] == [1, 2, 3]
    assert [str(s.goal[0]) for s in output.subgoals] == ["(holding agent_0 reading_glasses_18)", *GOAL]


def test_an_output_without_repeats_and_a_malformed_one_are_returned_unchanged(reference):
    assert drop_repeated_subgoals(reference).text == reference and not drop_repeated_subgoals(reference).dropped
    broken = LOOPING.replace("### Subgoal Grounding ###", "### Grounding ###")
    assert drop_repeated_subgoals(broken).text == broken and drop_repeated_subgoals(broken).dropped == ()


def test_goals_compare_as_sets_of_literals_and_related_objects_do_not_count():
    two = """### Task Decomposition ###
1. Fill_mug_12
2. Fill_mug_12_again

### Subgoal Grounding ###
1. Fill_mug_12
   Subtask goal: ['(is_filled mug_12)', '(holding agent_0 mug_12)']
   Implicitly related object: ['sink_5']
2. Fill_mug_12_again
   Subtask goal: ['(holding agent_0 mug_12)', '(is_filled mug_12)']
   Implicitly related object: []
"""
    parsed = parse_policy_output(two).output
    assert parsed is not None and repeated_subgoals(parsed) == (2,)
    other = two.replace("['(holding agent_0 mug_12)', '(is_filled mug_12)']", "['(is_filled mug_12)']")
    assert drop_repeated_subgoals(other).dropped == ()      # a subset is another goal


def test_the_learned_policy_answers_without_repeats_unless_told_to_keep_them():
    dropping = LearnedPolicy.from_model(None, None, "looping")
    keeping = LearnedPolicy.from_model(None, None, "looping", drop_repeats=False)
    answer = dropping.answer(LOOPING)
    assert answer.raw == LOOPING and answer.dropped == (3, 4) and answer.text == drop_repeated_subgoals(LOOPING).text
    assert keeping.answer(LOOPING) == Proposal(LOOPING, LOOPING, ())


class _Looping:
    """A policy that decodes the loop; the learned policy's rule applied to it."""

    name, is_oracle = "looping", False

    def propose_detailed(self, request):
        return LearnedPolicy.from_model(None, None, "looping").answer(LOOPING)

    def propose(self, request):
        return self.propose_detailed(request).text


def test_an_eval_record_scores_the_answer_and_keeps_the_decoded_text_and_what_was_dropped(scene, verifier):
    task = Task("t-loop", "easy", "bring my glasses and give me some light", scene, GoalSpec.from_json(GOAL))
    record = evaluate_task(task, _Looping(), verifier, seed=0)
    assert record.sr == 1.0 and record.dropped_subgoals == [3, 4] and record.decoded_output == LOOPING
    assert record.to_dict()["dropped_subgoals"] == [3, 4]


def test_tgpo_eval_keep_repeats_turns_the_rule_off(verifier):
    from tgpo_embodied.cli import build_parser
    from tgpo_embodied.policy.choice import default_checkpoint, make_policy

    args = build_parser().parse_args(["eval", "--tasks", "test-easy", "--keep-repeats"])
    assert args.keep_repeats
    if default_checkpoint() is None:
        pytest.skip("no shipped checkpoint in this checkout")
    assert make_policy("decoder", verifier).drop_repeats
    assert not make_policy("decoder", verifier, keep_repeats=True).drop_repeats
