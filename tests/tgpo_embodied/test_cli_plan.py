"""`tgpo plan`: the reference policy on the example, a freshly trained micro checkpoint, and unusable input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tgpo_embodied.cli import main
from tgpo_embodied.cli_plan import default_checkpoint
from tgpo_embodied.task import load_tasks, write_tasks
from tgpo_embodied.training import config_from_dict
from tgpo_embodied.training.sft import run_sft

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
SCENE, GOAL = str(EXAMPLES / "coffee_scene.json"), str(EXAMPLES / "coffee_goal.json")
INSTRUCTION = "Bring my book and glasses, make me a coffee, and give me some light."


@pytest.fixture(scope="module")
def micro_checkpoint(tmp_path_factory) -> Path:
    """Two SFT steps of a micro model on the shipped example task and its reference output."""
    task = load_tasks(EXAMPLES / "coffee_task.json")[0]
    task.reference_output = (EXAMPLES / "coffee_output.txt").read_text(encoding="utf-8")
    data = tmp_path_factory.mktemp("plandata")
    write_tasks(data / "train.jsonl", [task])
    cfg = config_from_dict({
        "model": "tiny", "data": str(data), "out": str(data / "run"), "max_steps": 2, "batch_size": 1,
        "lr": 1e-3, "warmup_ratio": 0.0, "logging_steps": 1, "save_steps": 100, "max_length": 4096,
        "vocab_size": 400, "cpu_threads": 1, "tiny": {"hidden_size": 32, "num_hidden_layers": 1,
                                                       "num_attention_heads": 2, "num_key_value_heads": 1,
                                                       "intermediate_size": 64}})
    return run_sft(cfg, progress=False).final


def test_reference_policy_with_goal_prints_a_feasible_plan(capsys):
    assert main(["plan", "--scene", SCENE, "--instruction", INSTRUCTION, "--policy", "reference",
                 "--goal", GOAL]) == 0
    out = capsys.readouterr().out
    assert "### Task Decomposition ###" in out and "### Subgoal Grounding ###" in out
    assert "### Verification ###" in out and "feasible: True" in out and "R_comp = 1.000" in out
    assert "Plan (" in out and "  1. " in out


def test_reference_policy_json(capsys):
    assert main(["plan", "--scene", SCENE, "--instruction", INSTRUCTION, "--policy", "reference",
                 "--goal", GOAL, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["verification"]["feasible"] is True and data["trace"]
    assert data["verification"]["plan"]


def test_trained_micro_checkpoint_runs_and_prints_a_verification(micro_checkpoint, capsys):
    assert main(["plan", "--scene", SCENE, "--instruction", INSTRUCTION, "--policy", str(micro_checkpoint),
                 "--max-new-tokens", "24"]) == 0
    out = capsys.readouterr().out
    assert f"Policy: {micro_checkpoint.name}" in out
    assert "### Verification ###" in out and "feasible: " in out  # whatever the verdict


@pytest.mark.parametrize("argv, message", [
    (["--scene", "missing.json", "--instruction", "x", "--policy", "reference", "--goal", GOAL], "missing.json"),
    (["--scene", SCENE, "--instruction", "x", "--policy", "reference"], "needs the task's goal"),
    (["--scene", SCENE, "--instruction", "x", "--policy", "no/such/dir"], "not a checkpoint directory"),
    (["--scene", SCENE, "--instruction", "  ", "--policy", "reference", "--goal", GOAL], "empty"),
    (["--scene", SCENE, "--instruction", "x", "--policy", str(EXAMPLES), "--goal", GOAL], "reference"),
    (["--scene", SCENE, "--instruction", "x", "--policy", "reference", "--goal", str(EXAMPLES / "coffee_output.txt")],
     "goal"),
])
def test_bad_input_exits_2(argv, message, capsys):
    assert main(["plan", *argv]) == 2
    assert message in capsys.readouterr().err


def test_default_policy_is_the_shipped_checkpoint_or_a_clear_error(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    if default_checkpoint() is not None:
        pytest.skip("a checkpoint ships: the default resolves")
    assert main(["plan", "--scene", SCENE, "--instruction", "x"]) == 2
    err = capsys.readouterr().err
    assert "tgpo train reader" in err and "--policy reference" in err


def test_a_directory_that_is_not_a_checkpoint_exits_2(tmp_path, capsys):
    assert main(["plan", "--scene", SCENE, "--instruction", "x", "--policy", str(tmp_path)]) == 2
    assert "cannot load the policy checkpoint" in capsys.readouterr().err
