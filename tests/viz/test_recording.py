"""The Rerun episode recording and the camera images, in the example house.

The recording test writes a short episode (house, robot, a navigate path, both cameras,
the instruction/plan document, two action log lines, the scene graph, scalars) and then
checks the file with the `rerun` CLI that ships in rerun-sdk: `rerun rrd verify` must
pass and `rerun rrd print` must list the expected entity paths.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from planner.atoms import GroundAction
from scenes.extract import extract_scene_graph
from scenes.reader import load_scene
from skills.base import ExecutionContext
from skills.house import open_house
from skills.navigation import navigate
from viz.camera import robot_image, top_down_image
from viz.recording import EpisodeRecorder
from viz.scene import entity_states, furniture_views
from viz.style import door_rgba, entity_label, state_rgba
from viz.text import action_level, plan_markdown

COFFEE = Path(__file__).resolve().parents[2] / "examples" / "coffee_scene.json"
CLI_TIMEOUT_S = 60


def rerun_cli() -> str:
    found = shutil.which("rerun")
    if found is None:
        candidate = Path(sys.executable).with_name("rerun")
        found = str(candidate) if candidate.exists() else None
    if found is None:
        pytest.skip("the rerun CLI (shipped with rerun-sdk) is not on PATH nor next to the interpreter")
    return found


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([rerun_cli(), *args], capture_output=True, text=True, timeout=CLI_TIMEOUT_S, check=False)


def entity_paths(rrd: Path) -> set[str]:
    """Entity paths of the chunks `rerun rrd print` lists ("Chunk(...) with N rows (...) - /path - data columns")."""
    out = run_cli("rrd", "print", str(rrd))
    assert out.returncode == 0, out.stderr
    return {m.group(1) for m in re.finditer(r" - (/\S+) - data columns", out.stdout)}


@pytest.fixture(scope="module")
def house() -> Iterator[ExecutionContext]:
    with open_house(load_scene(COFFEE), settle_s=0.2) as ctx:
        yield ctx


def record_episode(ctx: ExecutionContext, path: Path, **kwargs: object) -> EpisodeRecorder:
    world, robot = ctx.world, ctx.robot
    target = next(name for name, plan in world.layout.furniture.items() if plan.door is None)
    plan = [GroundAction("navigate", ("agent_0", ctx.agent.location, target)),
            GroundAction("open", ("agent_0", "refrigerator_5"))]
    with EpisodeRecorder(path, **kwargs) as rec:  # type: ignore[arg-type]
        rec.log_house(world)
        rec.log_instruction_and_plan("Make me a coffee", ["Go to the counter", "Open the fridge"],
                                     [{"description": "Go_to_counter", "goal": ["(agent_at agent_0 x)"],
                                       "related_objects": []}, "Open_fridge"], plan)
        rec.log_scene_graph(extract_scene_graph(world))
        rec.log_robot(robot)
        rec.log_cameras(world, robot)
        nav = navigate(world, robot, target)
        assert nav.ok, nav.reason
        rec.set_step(1, nav.sim_time_s)
        rec.log_path(nav.path, label=f"to {target}")
        rec.log_state(world)
        rec.log_robot(robot)
        rec.log_cameras(world, robot)
        rec.log_action(1, plan[0], True, "", True, [], [], nav.sim_time_s)
        rec.log_scalars(1, 0.5)
        rec.log_action(2, plan[1], False, "door blocked", False, ["(is_open refrigerator_5)"], [], nav.sim_time_s + 2)
        rec.log_state(world, names=["refrigerator_5"])
        rec.log_scalars(1, 0.5, replans=1)
    return rec


def test_episode_recording_verifies_and_has_the_expected_entities(house: ExecutionContext, tmp_path: Path):
    rrd = tmp_path / "episode.rrd"
    rec = record_episode(house, rrd)
    assert rrd.is_file() and rrd.stat().st_size > 0
    assert rec.camera_ms["robot"] > 0 and rec.camera_ms["top_down"] > 0
    verify = run_cli("rrd", "verify", str(rrd))
    assert verify.returncode == 0, verify.stdout + verify.stderr
    found = entity_paths(rrd)
    world = house.world
    expected = {"/camera/robot", "/camera/top_down", "/plan", "/log", "/scene_graph", "/metrics/subgoals_done",
                "/metrics/completion", "/metrics/replans", "/world/path", "/world/walls", "/world/robot/base",
                "/world/robot/arm", "/world/robot/ee", "/world/furniture/refrigerator_5/door",
                *(f"/world/rooms/{r.name}" for r in world.layout.rooms),
                *(f"/world/furniture/{n}" for n in world.layout.furniture),
                *(f"/world/objects/{n}" for n in world.layout.objects),
                *(f"/world/persons/{a.name}" for a in world.persons)}
    assert expected <= found, sorted(expected - found)


def test_spawn_without_a_viewer_reports_and_still_writes_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the no-display check is for Linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rrd = tmp_path / "spawned.rrd"
    with EpisodeRecorder(rrd, spawn=True) as rec:
        rec.log_instruction_and_plan("Nothing to do")
        rec.log_action(1, "(navigate agent_0 a b)", True)
    assert not rec.viewer and rec.notes and "viewer not opened" in rec.notes[0]
    verify = run_cli("rrd", "verify", str(rrd))
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert {"/plan", "/log"} <= entity_paths(rrd)


def test_top_down_image_shows_the_house(house: ExecutionContext):
    img = top_down_image(house.world)
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    colours = np.unique(img.reshape(-1, 3), axis=0)
    assert len(colours) > 20
    background = (img == 255).all(axis=2).mean()                # the renderer's clear colour is white
    _, counts = np.unique(img.reshape(-1, 3), axis=0, return_counts=True)
    assert background < 0.5                                       # the house (floor, walls) fills the view
    assert counts.max() / counts.sum() < 0.8                      # furniture and walls differ from the floor
    room = top_down_image(house.world, (64, 64), robot=house.robot, region="room")
    assert room.shape == (64, 64, 3) and len(np.unique(room.reshape(-1, 3), axis=0)) > 3


def test_robot_camera_image_is_rgb_and_not_blank(house: ExecutionContext):
    img = robot_image(house.robot)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 3
    hand = robot_image(house.robot, (32, 24), mount="hand")
    assert hand.shape == (24, 32, 3)
    with pytest.raises(ValueError):
        robot_image(house.robot, mount="tail")


def test_door_state_changes_the_colour(house: ExecutionContext):
    world = house.world
    name = "refrigerator_5"
    angle = world.door_angle(name)
    try:
        world.set_door_angle(name, 0.0)
        closed = next(v for v in furniture_views(world, [name]))
        world.set_door_angle(name, world.doors[name].plan.open_angle)
        opened = next(v for v in furniture_views(world, [name]))
    finally:
        world.set_door_angle(name, angle)
    assert not closed.states["is_open"] and opened.states["is_open"]
    assert entity_states(world, name)["is_open"] == world.is_open(name)
    assert door_rgba("refrigerator", closed.states) != door_rgba("refrigerator", opened.states)
    assert state_rgba("furniture", "cabinet", {"is_open": True}) != state_rgba("furniture", "cabinet", {})
    assert state_rgba("object", "mug", {"is_clean": False}) != state_rgba("object", "mug", {"is_clean": True})
    assert entity_label("mug_1", {"is_filled": True, "is_clean": False}, held=True) == "mug_1 [filled, dirty, held]"


def test_plan_markdown_and_levels():
    text = plan_markdown("Serve tea", "1. Boil water\n2. Pour", ["Boil_water"], ["(power_on agent_0 kettle_1)"])
    assert "> Serve tea" in text and "Boil water" in text and "(power_on agent_0 kettle_1)" in text
    assert "## PDDL plan (1 actions)" in text
    assert [action_level(True, True), action_level(True, False), action_level(False, False)] == ["INFO", "WARN",
                                                                                               "ERROR"]
