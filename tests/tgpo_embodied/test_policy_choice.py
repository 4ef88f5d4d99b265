"""`--policy` resolution shared by tgpo episode, plan and eval: the shipped default, the named policies, errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.verifier import Verifier
from tgpo_embodied.policy.choice import (
    DECODER_CHECKPOINT,
    DEFAULT_CHECKPOINT,
    PolicyChoiceError,
    default_checkpoint,
    make_policy,
)
from tgpo_embodied.policy.goal_reader import GoalReaderPolicy
from tgpo_embodied.policy.learned import LearnedPolicy
from tgpo_embodied.policy.random_policy import RandomPolicy
from tgpo_embodied.policy.reference import ReferencePolicy


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


def test_default_is_the_shipped_checkpoint_or_a_clear_error(verifier, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    with monkeypatch.context() as patch:  # a checkout without it (a sparse clone, a wheel)
        patch.setattr("tgpo_embodied.policy.choice.default_checkpoint", lambda: None)
        with pytest.raises(PolicyChoiceError, match="tgpo train reader"):
            make_policy("default", verifier)
    path = default_checkpoint()
    if path is None:
        pytest.skip("no shipped checkpoint in this checkout")
    assert path.parts[-2:] == DEFAULT_CHECKPOINT.parts
    policy = make_policy("default", verifier)
    assert isinstance(policy, GoalReaderPolicy) and not policy.is_oracle and policy.folder == path
    decoder = make_policy("decoder", verifier)    # the shipped trace-writing model, by name
    assert isinstance(decoder, LearnedPolicy) and decoder.path == default_checkpoint(DECODER_CHECKPOINT)


def test_a_trained_checkpoint_directory_is_a_learned_policy_that_knows_its_path(verifier, tmp_path):
    from scenes.reader import load_scene
    from tgpo_embodied.policy.models import build_tiny_model, save_checkpoint, train_tokenizer
    from tgpo_embodied.policy.prompt import corpus_texts

    scene = load_scene(Path(__file__).resolve().parents[2] / "examples" / "coffee_scene.json")
    tokenizer = train_tokenizer(corpus_texts([("do it", scene, None)]), vocab_size=400)
    model = build_tiny_model(tokenizer, hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
                             num_key_value_heads=1, intermediate_size=64)
    path = save_checkpoint(model, tokenizer, tmp_path / "micro", {"tier": "tiny", "stage": "sft"})
    policy = make_policy(str(path), verifier)
    assert isinstance(policy, LearnedPolicy) and not policy.is_oracle
    assert policy.name == "micro" and policy.path == path and policy.card["stage"] == "sft"


def test_named_policies(verifier):
    reference = make_policy("reference", verifier)
    assert isinstance(reference, ReferencePolicy) and reference.is_oracle
    assert isinstance(make_policy("random", verifier, allow_random=True), RandomPolicy)
    with pytest.raises(PolicyChoiceError, match="only for tgpo eval"):
        make_policy("random", verifier)


@pytest.mark.parametrize("spec, message", [
    ("no/such/dir", "not a checkpoint directory"),
    ("./missing", "not a checkpoint directory"),
    ("psychic", "cannot load the policy checkpoint psychic"),
])
def test_a_policy_that_does_not_exist_is_a_clear_error(spec, message, verifier):
    with pytest.raises(PolicyChoiceError, match=message):
        make_policy(spec, verifier)


def test_a_folder_without_weights_is_a_clear_error(tmp_path, verifier):
    with pytest.raises(PolicyChoiceError, match="cannot load the policy checkpoint"):
        make_policy(str(tmp_path), verifier)
