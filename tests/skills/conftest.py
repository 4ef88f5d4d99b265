"""Shared set-up of the skill tests: the example house with the robot at the agent's spawn point."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from scenes.layout import plan_layout, spawn_point
from scenes.reader import load_scene
from scenes.world import build_world
from skills.base import ExecutionContext
from skills.robot import Robot

COFFEE = Path(__file__).resolve().parents[2] / "examples" / "coffee_scene.json"


@pytest.fixture
def ctx() -> Iterator[ExecutionContext]:
    graph = load_scene(COFFEE)
    with build_world(graph, plan_layout(graph), settle_s=0.2) as world:
        x, y = spawn_point(world.layout, world.graph, "agent_0")
        yield ExecutionContext(world, Robot.spawn(world, x, y))
