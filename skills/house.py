"""Open the simulated house for a scene graph: layout, PyBullet world, robot at the agent's spot.

One place for the set-up that `tgpo sim run`, the tests and (later) the episode runner
share, so that they all execute plans in the same house.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from scenes.graph import SceneGraph
from scenes.layout import plan_layout, spawn_point
from scenes.world import build_world
from skills.base import ExecutionContext
from skills.household import ensure_person_body
from skills.robot import Robot


@contextmanager
def open_house(graph: SceneGraph, *, settle_s: float = 1.0, seed: int = 0) -> Iterator[ExecutionContext]:
    """Build and settle the house, spawn the robot at the agent's spawn point; closes the world on exit."""
    layout = plan_layout(graph, seed=seed)
    world = build_world(graph, layout, settle_s=settle_s)
    try:
        agent = world.agents[0].name if world.agents else None
        if agent is None:
            raise ValueError("the scene has no agent")
        x, y = spawn_point(layout, graph, agent)
        robot = Robot.spawn(world, x, y)
        ctx = ExecutionContext(world, robot, agent)
        for person in world.persons:  # a body from the start, so navigation plans around it
            ensure_person_body(ctx, person.name)
        yield ctx
    finally:
        world.close()
