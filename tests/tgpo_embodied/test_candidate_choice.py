"""Choosing among sampled answers: infeasible ones are out, the most agreed goal set wins, the encoder breaks a
tie, and the learned policy, `tgpo eval` and `tgpo plan` say what was chosen."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.goals import GoalSpec
from planner.verifier import Verifier
from tgpo_embodied.evaluation import EvalRecord, evaluate_task
from tgpo_embodied.policy import PolicyRequest, Proposal
from tgpo_embodied.policy.candidate_choice import (
    Candidate,
    answer_reading,
    choose,
    goal_phrase,
    needs_similarity,
)
from tgpo_embodied.policy.learned import LearnedPolicy, choose_proposal
from tgpo_embodied.task import Task

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

LAMP = ("(is_powered_on table_lamp_15)",)
MUG = ("(holding agent_0 mug_12)", "(p_holding person_0 mug_12)")


def output(steps: list[tuple[str, list[str]]]) -> str:
    """A policy output in the paper's format from (step, goal atoms) pairs."""
    lines = ["### Task Decomposition ###", *(f"{i}. {s}" for i, (s, _) in enumerate(steps, 1)), "",
             "### Subgoal Grounding ###"]
    for i, (step, goal) in enumerate(steps, 1):
        lines += [f"{i}. {step}", f"   Subtask goal: {goal!r}", "   Implicitly related object: []"]
    return "\n".join(lines) + "\n"


LAMP_TEXT = output([("Turn_on_table_lamp_15", ["(is_powered_on table_lamp_15)"])])
FLOOR_TEXT = output([("Turn_on_floor_lamp_8", ["(is_powered_on floor_lamp_8)"])])
MUG_TEXT = output([("Pick_up_mug_12_from_kitchen_counter_4", ["(holding agent_0 mug_12)"]),
                   ("Hand_over_mug_12_to_person_0", ["(p_holding person_0 mug_12)"])])
#: The example house has no oven: the verifier rejects this one.
BAD_TEXT = output([("Turn_on_oven_99", ["(is_powered_on oven_99)"])])


def test_goal_phrases_read_as_plain_requests_with_type_words():
    assert goal_phrase("(p_holding person_0 soda_can_60)") == "give me the soda can"
    assert goal_phrase("(item_in_receptacle loaf_of_bread_53 refrigerator_10)") == \
        "put the loaf of bread in the refrigerator"
    assert goal_phrase("(not (is_open refrigerator_42))") == "close the refrigerator"
    assert goal_phrase("(is_light_on candle_72)") == "light the candle"
    assert goal_phrase("(next_to remote_control_5 tv_7 couch_2)") == "put the remote control next to the tv"
    # a pick-up before a hand-over reads as the hand-over alone; pick-ups alone read as pick-ups
    assert answer_reading(MUG) == "give me the mug"
    assert answer_reading(("(holding agent_0 mug_12)",)) == "pick up the mug"
    assert answer_reading(MUG + LAMP + MUG) == "give me the mug, turn on the table lamp"


def test_infeasible_answers_are_out_and_the_most_agreed_goal_set_wins():
    candidates = [Candidate(False, LAMP), Candidate(True, MUG), Candidate(True, LAMP),
                  Candidate(True, tuple(reversed(MUG))), Candidate(False, MUG)]
    choice = choose(candidates)
    # the greedy answer is infeasible; the mug is asked for by two feasible answers (order does not matter)
    assert (choice.index, choice.feasible, choice.votes) == (1, 3, 2)
    assert needs_similarity(candidates) == []     # no tie: the encoder is not asked


def test_a_tie_is_broken_by_the_encoder_then_by_the_order():
    candidates = [Candidate(True, LAMP), Candidate(True, MUG)]
    assert needs_similarity(candidates) == [0, 1]
    assert choose(candidates, {0: 0.2, 1: 0.7}).index == 1
    assert choose(candidates, {0: 0.7, 1: 0.2}).index == 0
    assert choose(candidates, {0: 0.5, 1: 0.5}).index == 0      # the greedy answer first


def test_without_a_feasible_answer_the_greedy_one_stands():
    choice = choose([Candidate(False), Candidate(False, MUG)])
    assert (choice.index, choice.feasible, choice.votes) == (0, 0, 0)
    with pytest.raises(ValueError, match="no candidates"):
        choose([])


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


def test_the_policy_gives_the_feasible_answer_the_samples_agree_on(scene, verifier):
    request = PolicyRequest("bring me my mug", scene)
    proposals = [Proposal(BAD_TEXT, BAD_TEXT), Proposal(LAMP_TEXT, LAMP_TEXT), Proposal(MUG_TEXT, MUG_TEXT),
                 Proposal(MUG_TEXT, MUG_TEXT)]
    chosen = choose_proposal(proposals, request, verifier)
    assert chosen.text == MUG_TEXT and chosen.choice == {"chosen": 2, "candidates": 4, "feasible": 3, "votes": 2,
                                                         "similarity": None}
    # the chosen answer is one the planner reaches, and it is what the instruction asks for
    result = verifier.verify(scene, chosen.text, GoalSpec.from_json(["(p_holding person_0 mug_12)"]))
    assert result.feasible and result.reward == 1.0


def test_the_encoder_breaks_a_tie_between_two_feasible_answers(scene, verifier):
    proposals = [Proposal(LAMP_TEXT, LAMP_TEXT), Proposal(MUG_TEXT, MUG_TEXT)]
    mug = choose_proposal(proposals, PolicyRequest("could you hand me my mug", scene), verifier)
    lamp = choose_proposal(proposals, PolicyRequest("switch on the table lamp", scene), verifier)
    assert mug.text == MUG_TEXT and lamp.text == LAMP_TEXT
    assert mug.choice["similarity"] > 0.3 and lamp.choice["votes"] == 1


class _Sampler:
    """A stand-in decoder: the greedy answer turns on a lamp, the samples hand over the mug."""

    def __init__(self, greedy: str, samples: list[str]):
        self.greedy_text, self.sample_texts, self.calls, self.budgets = greedy, samples, [], []

    def __call__(self, requests, *, num_samples=1, greedy=None, temperature=None, forced_prefixes=None,
                 max_new_tokens=None):
        from types import SimpleNamespace

        self.calls.append((num_samples, greedy, temperature))
        self.budgets.append(max_new_tokens)
        texts = self.sample_texts[:num_samples] if greedy is False else [self.greedy_text]
        return [SimpleNamespace(text=t, generated_ids=(0,) * 40) for t in texts]


def test_the_learned_policy_samples_only_when_asked_and_records_its_choice(scene, verifier):
    policy = LearnedPolicy.from_model(None, None, "stand-in")
    policy.complete = _Sampler(FLOOR_TEXT, [MUG_TEXT, BAD_TEXT, MUG_TEXT])   # type: ignore[method-assign]
    request = PolicyRequest("bring me my mug", scene)
    assert policy.propose_detailed(request).text == FLOOR_TEXT and policy.complete.calls == [(1, None, None)]
    with pytest.raises(ValueError, match="needs a verifier"):
        policy.set_candidates(3)
    policy.set_candidates(3, 0.8, verifier)
    chosen = policy.propose_detailed(request)
    assert chosen.text == MUG_TEXT and chosen.choice["chosen"] == 1 and chosen.choice["feasible"] == 3
    assert policy.complete.calls[-1] == (3, False, 0.8)
    assert policy.complete.budgets[-1] == 2 * 40 + 64     # a sample may run to twice the greedy answer


def test_an_eval_record_says_which_answer_was_chosen(scene, verifier):
    policy = LearnedPolicy.from_model(None, None, "stand-in")
    policy.complete = _Sampler(BAD_TEXT, [MUG_TEXT, MUG_TEXT])   # type: ignore[method-assign]
    policy.set_candidates(2, 1.0, verifier)
    task = Task("t-mug", "easy", "bring me my mug", scene, GoalSpec.from_json(["(p_holding person_0 mug_12)"]))
    record = evaluate_task(task, policy, verifier, seed=0)
    assert record.sr == 1.0 and (record.candidates, record.chosen, record.feasible_candidates) == (3, 1, 2)
    assert EvalRecord.from_dict(record.to_dict()) == record


def test_the_commands_take_samples_and_a_temperature():
    from tgpo_embodied.cli import build_parser
    from tgpo_embodied.policy.choice import DEFAULT_SAMPLES

    for command in (["eval", "--tasks", "real-dev"], ["plan", "--scene", "s.json", "--instruction", "x"],
                    ["episode"]):
        args = build_parser().parse_args(command)
        assert args.samples == DEFAULT_SAMPLES and args.sample_temperature == 1.0
        args = build_parser().parse_args([*command, "--samples", "0", "--sample-temperature", "0.5"])
        assert args.samples == 0 and args.sample_temperature == 0.5
    from tgpo_embodied.cli_base import UsageError

    with pytest.raises(UsageError, match="--samples: must be >= 0"):
        build_parser().parse_args(["eval", "--tasks", "real-dev", "--samples", "-1"])
