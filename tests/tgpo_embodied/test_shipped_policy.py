"""The shipped decoder checkpoints/tgpo-tiny-prior (the tiny model with the MiniLM language prior, `--policy decoder`):
what ships, and that it plans real tasks end to end. The default policy, the goal reader, has test_shipped_reader.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planner.policy_output import parse_policy_output
from planner.verifier import Verifier
from tgpo_embodied.cli import main
from tgpo_embodied.demo_tasks import demo_tasks
from tgpo_embodied.policy import PolicyRequest
from tgpo_embodied.policy.choice import DECODER_CHECKPOINT, default_checkpoint, make_policy

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "checkpoints" / "tgpo-tiny-prior"
SPLITS = ("test-easy", "test-complex", "test-abstract")

# What the shipped checkpoint must satisfy (skipped in a checkout without it, e.g. a sparse clone).
pytestmark = pytest.mark.skipif(not (SHIPPED / "config.json").is_file(), reason="no shipped checkpoint yet")


@pytest.fixture(scope="module")
def verifier():
    with Verifier() as v:
        yield v


@pytest.fixture(scope="module")
def policy(verifier):
    return make_policy("decoder", verifier)


def test_what_ships_is_small_safetensors_with_a_card_that_says_how_it_was_made_and_measured():
    assert default_checkpoint(DECODER_CHECKPOINT) is not None
    files = {p.name: p.stat().st_size for p in SHIPPED.iterdir() if p.is_file()}
    assert "model.safetensors" in files and "tokenizer.json" in files and "config.json" in files
    assert not [n for n in files if n.endswith((".bin", ".pt", ".pth", ".pkl", ".ckpt"))]
    assert sum(files.values()) <= 20 * 1024 * 1024
    card = json.loads((SHIPPED / "tgpo_card.json").read_text())
    assert card["command"].startswith("tgpo train sft") and card["data_seed"] is not None
    assert card["tier"] == "tiny" and card["stage"] == "sft"
    assert card["prompt"]["language_prior"]
    assert (ROOT / card["config"]["model"] / "config.json").is_file()  # the checkpoint it was trained from ships
    measured = card["measured_results"]
    assert isinstance(measured, dict) and set(SPLITS) <= {s for key in measured for s in key.split()}


def test_the_shipped_policy_plans_a_fixture_task(policy, verifier, tgpo_demo_dir):
    """A real scene it never saw in training: the policy reads it and writes an output in the paper's format
    that the verifier takes through Construct and Fast Downward."""
    task = demo_tasks(tgpo_demo_dir)[2]
    text = policy.propose(PolicyRequest(task.instruction, task.scene, None))
    parsed = parse_policy_output(text)
    assert parsed.ok, [e.message for e in parsed.errors[:3]]
    assert parsed.output.subgoals
    result = verifier.verify(task.scene, text, task.goal)
    assert result.parsed and len(result.subgoals) == len(parsed.output.subgoals)


def test_tgpo_episode_runs_the_shipped_policy(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["episode", "--policy", "decoder", "--no-record", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "loading the policy (decoder)" in err        # the seconds of loading torch and the weights are shown
    assert "Loading weights" not in err                  # transformers' own bar is not
    report = json.loads((out / "report.json").read_text())
    assert report["policy"] == "tgpo-tiny-prior" and report["oracle"] is False
    assert parse_policy_output(report["policy_output"]).ok


def test_tgpo_eval_evaluates_the_shipped_decoder_by_name(tmp_path):
    out = tmp_path / "eval"
    assert main(["eval", "--policy", "decoder", "--tasks", str(ROOT / "examples" / "coffee_task.json"),
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy"] == "tgpo-tiny-prior" and summary["oracle"] is False
    record = json.loads((out / "records.jsonl").read_text().splitlines()[0])
    assert parse_policy_output(record["output"]).ok
