"""Scene-grounded instance numbers in decoding (`name_constraint`): what the constraint allows after a type,
inside a number and after a complete name, and that decoding under it only writes names of the scene."""

from __future__ import annotations

import pytest
import torch

from tgpo_embodied.policy.generation import generate
from tgpo_embodied.policy.models import build_tiny_model, train_tokenizer
from tgpo_embodied.policy.name_constraint import SceneNameConstraint, SceneNames
from tgpo_embodied.policy.prompt import build_prompt, corpus_texts

SMALL = {"hidden_size": 32, "num_hidden_layers": 2, "num_attention_heads": 2, "num_key_value_heads": 1,
         "intermediate_size": 64, "max_position_embeddings": 1024}
#: Two mugs and a two-digit number, so that both "which number" and "unfinished number" arise.
NAMES = SceneNames.of(["kitchen_1", "kitchen_counter_4", "mug_12", "mug_3", "agent_0", "sink"])


@pytest.fixture(scope="module")
def tokenizer(scene, reference):  # the example scene and its reference output: conftest.py
    numbers = "mug_12 mug_3 mug_1 mug_5 _1 _2 _3 _5 _12 _123"  # so that each is a token of its own
    texts = [*corpus_texts([("bring me the mug", scene, reference)]), numbers]
    return train_tokenizer(texts, vocab_size=800)


@pytest.fixture(scope="module")
def constraint(tokenizer):
    return SceneNameConstraint(tokenizer, [NAMES])


def _texts(tokenizer, ids):
    return {tokenizer.decode([i]) for i in ids}


def test_index_of_names():
    assert NAMES.types == {"kitchen", "kitchen_counter", "mug", "agent"}  # `sink` has no number
    assert "mug_1" in NAMES.prefixes and "mug_12" in NAMES.names and "mug_1" not in NAMES.names


def test_after_a_type_only_its_numbers_or_a_longer_name(constraint, tokenizer):
    decision = constraint.allowed_next("1. Pick_up_mug", NAMES)
    assert decision is not None and decision.only is not None
    allowed = _texts(tokenizer, decision.only)
    assert {"_1", "_12", "_3"} & allowed and allowed <= {"_", "_1", "_12", "_3"}  # mug_12 or mug_3, nothing else
    kitchen = _texts(tokenizer, constraint.allowed_next("1. Pick_up_mug_12_from_kitchen", NAMES).only)
    assert "_1" in kitchen and any(t.startswith("_c") for t in kitchen)  # kitchen_1, or on to kitchen_counter_4
    assert "_5" not in kitchen and "_from_" not in kitchen


def test_the_type_at_the_end_of_a_step_is_found(constraint, tokenizer):
    decision = constraint.allowed_next("1. Pick_up_mug_12_from_kitchen_counter", NAMES)
    assert decision is not None and decision.only is not None
    assert _texts(tokenizer, decision.only) <= {"_", "_4"} and "_3" not in _texts(tokenizer, decision.only)


def test_an_unfinished_number_may_only_continue_to_a_name(constraint, tokenizer):
    decision = constraint.allowed_next("1. Place_mug_1", NAMES)
    assert decision is not None and decision.only is not None
    assert _texts(tokenizer, decision.only) == {"2"}


def test_a_complete_name_may_end_and_only_digits_towards_another_name_are_forbidden(constraint, tokenizer):
    decision = constraint.allowed_next("1. Place_mug_12", NAMES)
    assert decision is not None and decision.only is None
    assert all(tokenizer.decode([i])[0].isdigit() for i in decision.forbid)


def test_a_new_line_after_a_name_is_free(constraint, tokenizer):
    """After `..._kitchen_counter_4` and a line break the next step's number follows: not a digit of the name."""
    for tail in ("1. Pick_up_mug_12_from_kitchen_counter_4\n", "   Implicitly related object: ['mug_3']\n"):
        decision = constraint.allowed_next(tail, NAMES)
        assert decision is None, (tail, decision)


def test_other_positions_are_free(constraint):
    for tail in ("### Subgoal Grounding ###\n1.", "   Subtask goal: ['(holding", "Pick_up_", "mug_99",
                 "   Subtask goal: ['(not ", "   Subtask goal: ['(holding agent_0 cup"):
        assert constraint.allowed_next(tail, NAMES) is None, tail


def test_an_atom_argument_is_a_scene_name(constraint, tokenizer):
    start = constraint.allowed_next("1. Pick_up_mug_12\n   Subtask goal: ['(holding agent_0 ", NAMES)
    assert start is not None and start.only is not None
    texts = _texts(tokenizer, start.only)
    assert "mug" in texts and "kitchen" in texts and ")']" in texts  # a name starts, or the atom closes
    assert not {" ", "Pick_up", "\n", "is_clean"} & texts
    inside = constraint.allowed_next("   Subtask goal: ['(not (is_open kitchen_counter", NAMES)
    assert inside is not None and _texts(tokenizer, inside.only) <= {"_4", "_", "4"} and inside.only
    done = constraint.allowed_next("   Subtask goal: ['(holding agent_0 mug_12", NAMES)
    assert done is not None and ")']" in _texts(tokenizer, done.only) and "_5" not in _texts(tokenizer, done.only)
    first = constraint.allowed_next("   Subtask goal: ['(holding ", NAMES)
    assert first is not None and ")']" not in _texts(tokenizer, first.only)  # an atom has an argument


def test_an_argument_ends_only_into_a_scene_name(constraint, tokenizer):
    """After a complete argument, a token that writes the space and runs on must start the next scene name
    (a ` Pick`-like token would start an argument that no scene has)."""
    decision = constraint.allowed_next("   Subtask goal: ['(item_on_surface mug_12", NAMES)
    assert decision is not None and decision.only is not None
    run_ons = [t for t in _texts(tokenizer, decision.only) if t.startswith(" ") and len(t) > 1]
    spaced = [t for t in (tokenizer.decode([i]) for i in range(len(tokenizer))) if t.startswith(" ") and len(t) > 1]
    assert spaced and all(t[1:] in NAMES.prefixes for t in run_ons), run_ons
    assert " " in _texts(tokenizer, decision.only)


def test_an_implicitly_related_object_is_a_scene_name(constraint, tokenizer):
    decision = constraint.allowed_next("   Implicitly related object: ['kitchen_counter_4', 'mu", NAMES)
    assert decision is not None and _texts(tokenizer, decision.only) <= {"g", "g_", "g_1", "g_12", "g_3"}
    closed = constraint.allowed_next("   Implicitly related object: ['mug_3", NAMES)
    assert closed is not None and any(t.startswith("'") for t in _texts(tokenizer, closed.only))


def test_processor_masks_the_scores(constraint, tokenizer):
    ids = torch.tensor([tokenizer("1. Pick_up_mug", add_special_tokens=False)["input_ids"]])
    scores = constraint(ids, torch.zeros((1, len(tokenizer))))
    vocab = tokenizer.get_vocab()
    assert scores[0, vocab["_5"]] == float("-inf") and scores[0, vocab["_3"]] == 0
    assert scores[0, vocab["_from_"]] == float("-inf")  # a type in a step takes its number first
    ids = torch.tensor([tokenizer("1. Pick_up_", add_special_tokens=False)["input_ids"]])
    assert (constraint(ids, torch.zeros((1, len(tokenizer))))[0] == 0).all()  # no type yet: nothing masked


def test_decoding_under_the_constraint_writes_a_scene_name(scene, tokenizer):
    """A model pushed towards writing `_5` after a forced `Pick_up_mug` (a bias on the output layer) writes the
    unknown `mug_5` unconstrained; under the constraint it writes a mug the scene has, greedy and sampled."""
    torch.manual_seed(0)
    model = build_tiny_model(tokenizer, **SMALL)
    vocab = tokenizer.get_vocab()
    bias = torch.zeros(len(tokenizer))
    bias[vocab["_5"]], bias[vocab["_1"]], bias[vocab["2"]] = 60.0, 40.0, 20.0  # _5 first, then _1 then 2
    model.lm_head.register_forward_hook(lambda _module, _inputs, output: output + bias)
    prompt = build_prompt("bring me the mug", scene, tokenizer)
    names = SceneNames.of_scene(scene)
    assert "mug_12" in names.names and "mug_5" not in names.names
    free = generate(model, tokenizer, [prompt], forced_prefixes=["1. Pick_up_mug"], max_new_tokens=3)[0]
    assert free.text.startswith("1. Pick_up_mug_5")
    for greedy in (True, False):
        outs = generate(model, tokenizer, [prompt], forced_prefixes=["1. Pick_up_mug"], greedy=greedy,
                        max_new_tokens=3, num_samples=3, seed=1, scene_names=[names])
        for out in outs:
            assert out.text.startswith("1. Pick_up_mug_12"), out.text


def test_mismatched_names_are_an_error(scene, tokenizer):
    model = build_tiny_model(tokenizer, **SMALL)
    with pytest.raises(ValueError, match="scene name sets"):
        generate(model, tokenizer, ["a", "b"], scene_names=[None], max_new_tokens=1)


def test_an_atom_argument_has_its_parameters_pddl_type(scene, tokenizer):
    """With the scene's types (`of_scene`), `(holding` takes the agent first and a physical object second:
    the ill-typed atoms the verifier rejects (`(holding mug_12 ...)`) cannot be written."""
    names = SceneNames.of_scene(scene)
    constraint = SceneNameConstraint(tokenizer, [names])
    assert names.for_parameter("holding", 0).names == {"agent_0"}
    holder = names.for_parameter("holding", 1).names
    assert not {"agent_0", "person_0"} & holder and {"mug_12", "kitchen_1"} <= holder  # physobj: not actors
    assert names.for_parameter("no_such_predicate", 0) is names and names.for_parameter("holding", 2) is names
    first = constraint.allowed_next("   Subtask goal: ['(holding ", names)
    assert first is not None and all("agent_0".startswith(t) for t in _texts(tokenizer, first.only))
    second = constraint.allowed_next("   Subtask goal: ['(holding agent_0 ", names)
    assert second is not None and not any("agent_0".startswith(t) for t in _texts(tokenizer, second.only))
    after_agent = constraint.allowed_next("   Subtask goal: ['(holding agent_0", names)
    run_ons = [t for t in _texts(tokenizer, after_agent.only) if t.startswith(" ") and len(t) > 1]
    assert all(t[1:] in names.for_parameter("holding", 1).prefixes for t in run_ons)  # typed as argument 2


def test_a_goal_atom_names_only_objects_an_action_can_make_it_true_for(scene, tokenizer):
    """`(holding ?a ?o - physobj)` is declared over furniture and rooms too, but only items are ever picked up,
    so a goal atom outside `(not ...)` names an item there; a negated one keeps its declared type."""
    names = SceneNames.of_scene(scene)
    constraint = SceneNameConstraint(tokenizer, [names])
    declared = names.for_parameter("holding", 1).names
    reachable = names.for_parameter("holding", 1, reachable=True).names
    assert "kitchen_counter_4" in declared - reachable and "mug_12" in reachable and reachable < declared
    positive = constraint.allowed_next("   Subtask goal: ['(holding agent_0 kitchen", names)
    assert positive is None or not any("kitchen_counter_4".startswith("kitchen" + t)
                                       for t in _texts(tokenizer, positive.only))
    negated = constraint.allowed_next("   Subtask goal: ['(not (holding agent_0 kitchen", names)
    assert negated is not None and any("kitchen_counter_4".startswith("kitchen" + t) and t
                                       for t in _texts(tokenizer, negated.only))


def test_a_predicate_head_that_runs_on_into_its_first_argument_types_it(scene):
    from tgpo_embodied.policy.format_constraint import format_step

    text = ("### Task Decomposition ###\n1. Pick_up_mug_12\n\n### Subgoal Grounding ###\n1. Pick_up_mug_12\n"
            "   Subtask goal: ['(hold")
    step = format_step(text)
    assert step is not None and {(f.text, f.predicate) for f in step.fixed} == {("ing ", "holding")}
    negation = format_step(text[:-len("hold")] + "no")
    assert {(f.text, f.predicate) for f in negation.fixed} == {("t (", None)}
