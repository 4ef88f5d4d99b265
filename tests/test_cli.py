"""The `tgpo` command line: output contract and exit codes."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from tgpo_embodied.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = str(EXAMPLES / "coffee_scene.json")
OUTPUT = str(EXAMPLES / "coffee_output.txt")
GOAL = str(EXAMPLES / "coffee_goal.json")


def run_json(capsys, *argv: str) -> tuple[int, dict]:
    code = main(list(argv))
    return code, json.loads(capsys.readouterr().out)


def test_verify_json_contract(capsys):
    code, out = run_json(capsys, "verify", "--scene", SCENE, "--output", OUTPUT, "--goal", GOAL, "--json")
    assert code == 0
    for key in ("parsed", "errors", "feasible", "subgoals", "plan", "r_feas", "r_comp", "reward"):
        assert key in out
    assert out["parsed"] and out["feasible"] and out["reward"] == 1.0
    assert all({"status", "goal", "plan"} <= set(s) for s in out["subgoals"])
    assert out["plan"][0] == "(navigate agent_0 bedroom_3 book_16)"


def test_verify_human_report(capsys):
    assert main(["verify", "--scene", SCENE, "--output", OUTPUT, "--goal", GOAL]) == 0
    text = capsys.readouterr().out
    assert "[    solved] 1. Take_book_16_from_nightstand_11" in text
    assert "Plan (" in text and "R = 1.000" in text


def test_infeasible_output_still_exits_zero(capsys, tmp_path):
    bad = tmp_path / "out.txt"
    bad.write_text(Path(OUTPUT).read_text().replace("(is_powered_on floor_lamp_8)", "(is_open couch_7)"))
    code, out = run_json(capsys, "verify", "--scene", SCENE, "--output", str(bad), "--json")
    assert code == 0 and out["parsed"] and not out["feasible"] and out["reward"] == 0.0
    assert out["r_comp"] is None
    garbage = tmp_path / "garbage.txt"
    garbage.write_text("I think you should just do it yourself.")
    code, out = run_json(capsys, "verify", "--scene", SCENE, "--output", str(garbage), "--json")
    assert code == 0 and not out["parsed"] and out["errors"]


def test_unusable_input_exits_two_with_a_message(capsys, tmp_path):
    assert main(["verify", "--scene", str(tmp_path / "missing.json"), "--output", OUTPUT]) == 2
    assert "missing.json" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text('{"rooms": [], "furnitures": [], "objects": [], "agent": [], "person": [], "links": [')
    assert main(["verify", "--scene", str(broken), "--output", OUTPUT]) == 2
    assert "JSON" in capsys.readouterr().err
    bad_goal = tmp_path / "goal.json"
    bad_goal.write_text('{"conditions": ["(is_open no_such_thing_1)"]}')
    assert main(["verify", "--scene", SCENE, "--output", OUTPUT, "--goal", str(bad_goal)]) == 2
    assert "no_such_thing_1" in capsys.readouterr().err
    assert main(["verify", "--scene", SCENE, "--output", str(tmp_path / "nope.txt")]) == 2
    assert main(["verify", "--scene", SCENE, "--output", OUTPUT, "--engine", "fast-dowward"]) == 2
    assert "unknown planner engine 'fast-dowward'" in capsys.readouterr().err


def test_scene_check_reports_normalisations_and_problems(capsys, tmp_path, tgpo_demo_dir):
    code, out = run_json(capsys, "scene", "check", str(tgpo_demo_dir / "scenes" / "scene_graph_11.json"), "--json")
    assert code == 0 and out["valid"]
    assert any("is_opened" in n for n in out["normalisations"])
    scene = json.loads(Path(SCENE).read_text())
    scene["links"].append(["kitchen_1", "ghost_9", "on"])
    scene["objects"][0]["states"]["is_clean"] = "yes"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(scene))
    code, out = run_json(capsys, "scene", "check", str(path), "--json")
    assert code == 2 and not out["valid"]
    text = " ".join(out["errors"])
    assert "ghost_9" in text and "is_clean" in text


@pytest.mark.parametrize("argv", [["--help"], ["verify", "--help"], ["scene", "--help"], ["scene", "check", "--help"]])
def test_help_everywhere(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_console_script_is_installed():
    exe = shutil.which("tgpo")
    if exe is None:
        pytest.skip("the tgpo console script is not on PATH (package not installed)")
    proc = subprocess.run([exe, "verify", "--scene", SCENE, "--output", OUTPUT, "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["feasible"] is True
