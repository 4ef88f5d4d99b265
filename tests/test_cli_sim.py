"""`tgpo sim check`: output contract and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tgpo_embodied.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = str(EXAMPLES / "coffee_scene.json")


def test_sim_check_json_contract(capsys):
    pytest.importorskip("scenes.layout")
    assert main(["sim", "check", SCENE, "--json", "--settle", "0.5"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("differences", "build_s", "settle_s", "extract_s", "build_report", "counts", "round_trip"):
        assert key in out
    assert isinstance(out["differences"], list) and isinstance(out["build_report"], list)
    assert out["build_s"] > 0 and out["settle_s"] > 0 and out["extract_s"] >= 0
    assert out["round_trip"] == (out["differences"] == [])


def test_sim_check_human_report(capsys):
    pytest.importorskip("scenes.layout")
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
