"""Shared types of the execution layer: what a skill returns and what it runs against.

Why a context object: a skill changes the *physics* (base pose, constraints, door joints)
and, for facts physics cannot show, the world's state store. The symbolic agent record
(`World.agents`: location and holding) is the one thing neither of those holds, yet the
extractor reads it to produce `agent_at` / `holding`. `ExecutionContext.sync` keeps that
record in step with what the skill really did, so an observation after a skill is honest.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from scenes.graph import Actor

if TYPE_CHECKING:
    from planner.atoms import GroundAction
    from scenes.world import World
    from skills.robot import Robot


@dataclass
class SkillResult:
    """Outcome of one skill: success, why not, simulated seconds it took and physics steps taken.

    `path` is the planned (x, y) route of a navigation (what a recording draws); empty otherwise.
    """

    ok: bool
    reason: str = ""
    sim_time_s: float = 0.0
    steps: int = 0
    path: list[tuple[float, float]] = field(default_factory=list)


@dataclass
class ExecutionContext:
    """The world and the robot acting in it for the agent `agent_name` (default: the world's first agent)."""

    world: World
    robot: Robot
    agent_name: str = ""
    #: Reaching into an object container keeps the arm out of its walls and contents; a skill's second try
    #: (skills/receptacles.py) turns this off for its duration.
    keep_clear_of_containers: bool = True

    def __post_init__(self) -> None:
        if not self.agent_name:
            if not self.world.agents:
                raise ValueError("the world has no agent record to act for")
            self.agent_name = self.world.agents[0].name

    @property
    def agent(self) -> Actor:
        """The world's record of the acting agent (what the extractor turns into agent_at / holding)."""
        for actor in self.world.agents:
            if actor.name == self.agent_name:
                return actor
        raise KeyError(f"no agent {self.agent_name} in the world")

    def sync(self, action: GroundAction | None = None) -> None:
        """After a successful skill: location as the domain's effect says, holding as the robot's hand is.

        Only `navigate` moves the agent symbolically (to its `to` argument); every other
        action keeps the location. `holding` is always read from the robot, never from the
        action, so a grasp that did not happen cannot show up as (holding ...).
        """
        agent = self.agent
        if action is not None and action.name == "navigate" and len(action.args) == 3:
            agent.location = action.args[2]
        agent.held = () if self.robot.held is None else (self.robot.held,)


__all__ = ["ExecutionContext", "SkillResult"]
