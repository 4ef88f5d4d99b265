"""`tgpo sim check`: output contract and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tgpo_embodied.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = str(EXAMPLES / "coffee_scene.json")


def test_sim_check_json_contract(capsys):
    assert main(["sim", "check", SCENE, "--json", "--settle", "0.5"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("differences", "build_s", "settle_s", "extract_s", "build_report", "counts", "round_trip"):
        assert key in out
    assert isinstance(out["differences"], list) and isinstance(out["build_report"], list)
    assert out["build_s"] > 0 and out["settle_s"] > 0 and out["extract_s"] >= 0
    assert out["round_trip"] == (out["differences"] == [])


def test_sim_check_human_report(capsys):
    assert main(["sim", "check", SCENE, "--settle", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "Timings:" in text and "Build report (" in text and "Differences between" in text
    assert "round trip:" in text


def test_sim_check_unusable_input_exits_two(capsys, tmp_path):
    assert main(["sim", "check", str(tmp_path / "missing.json")]) == 2
    assert "missing.json" in capsys.readouterr().err
    broken = tmp_path / "broken.json"
    broken.write_text('{"rooms": [')
    assert main(["sim", "check", str(broken), "--json"]) == 2
    assert "JSON" in capsys.readouterr().err
    assert main(["sim", "check", SCENE, "--settle", "-1"]) == 2
    assert "--settle" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["sim", "--help"], ["sim", "check", "--help"]])
def test_sim_help(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    assert "check" in capsys.readouterr().out


PLAN = """\
  1. (navigate agent_0 bedroom_3 mug_12)
  2. (pick_from_surface agent_0 mug_12 kitchen_counter_4)
; comments and blank lines are skipped

  3. (navigate agent_0 mug_12 coffee_table_9)
  4. (place_on_surface agent_0 mug_12 coffee_table_9)
"""


def test_sim_run_json_contract(capsys, tmp_path):
    plan = tmp_path / "plan.txt"
    plan.write_text(PLAN)
    assert main(["sim", "run", "--scene", SCENE, "--plan", str(plan), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] is True and out["executed"] == 4
    for record in out["actions"]:
        assert {"action", "ok", "reason", "check_ok"} <= set(record)
        assert record["ok"] and record["check_ok"]
    assert out["actions"][3]["action"] == "(place_on_surface agent_0 mug_12 coffee_table_9)"


def test_sim_run_reports_a_failed_skill_and_stops(capsys, tmp_path):
    plan = tmp_path / "plan.txt"
    # The agent is not at the mug: picking from here fails physically (out of reach).
    plan.write_text("(pick_from_surface agent_0 mug_12 kitchen_counter_4)\n(navigate agent_0 bedroom_3 mug_12)\n")
    assert main(["sim", "run", "--scene", SCENE, "--plan", str(plan), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] is False and out["executed"] == 0 and len(out["actions"]) == 1
    assert not out["actions"][0]["ok"] and "reach" in out["actions"][0]["reason"]


def test_sim_run_injected_failure_and_bad_plans(capsys, tmp_path):
    plan = tmp_path / "plan.txt"
    plan.write_text(PLAN)
    assert main(["sim", "run", "--scene", SCENE, "--plan", str(plan), "--json", "--failure-prob", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["actions"][0]["reason"] == "injected failure" and not out["completed"]
    bad = tmp_path / "bad.txt"
    bad.write_text("(navigate agent_0 bedroom_3 mug_12)\nwalk to the kitchen please\n")
    assert main(["sim", "run", "--scene", SCENE, "--plan", str(bad)]) == 2
    assert "line 2" in capsys.readouterr().err
    assert main(["sim", "run", "--scene", SCENE, "--plan", str(plan), "--failure-prob", "2"]) == 2


def test_sim_run_twenty_action_plan_completes(capsys):
    plan = Path(__file__).resolve().parents[1] / "benchmarks" / "plans" / "coffee_20_actions.txt"
    assert main(["sim", "run", "--scene", SCENE, "--plan", str(plan), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["completed"] and out["executed"] == out["planned"] == 20
    assert all(r["check_ok"] for r in out["actions"])
