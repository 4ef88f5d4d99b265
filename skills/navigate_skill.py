"""The navigate action skill: the domain's navigate, driven by skills/navigation.py (A* on the occupancy grid).

Objects and furniture are approached close enough for the arm (`ARM_STANDOFF`, or
`CLOSE_STANDOFF` facing a side for a door-less target) when a path exists, else to the
1.5 m of the paper; rooms are entered.
"""

from __future__ import annotations

from skills import navigation
from skills.base import ExecutionContext, SkillResult

#: Navigation first tries to stop this close to a manipulation target, so the arm (about
#: 1 m from the shoulder) can reach it; the 1.5 m of the paper is the fallback.
ARM_STANDOFF = 0.8
#: Tried before ARM_STANDOFF for a target without a door (a surface, an object): the goal
#: region is "any cell within the stop distance of the footprint", and A* ends at the first
#: such cell, often diagonal to a corner, from where little of a table lies in the arm's
#: reach (about 0.85 m for the Panda). A door-less target gets no swing to keep clear of.
CLOSE_STANDOFF = 0.55


def navigate(ctx: ExecutionContext, agent: str, source: str, target: str) -> SkillResult:
    """Drive to `target`; the agent's recorded location must be `source` (the domain's precondition).

    Objects and furniture are approached to ARM_STANDOFF when a path exists (so a pick can
    reach), else to the 1.5 m of `navigation.navigate`; rooms are entered. A door-less
    target is first approached to CLOSE_STANDOFF facing one of its sides (the arm reaches
    further into a top from a side than across a corner), then from anywhere. A piece with
    a door gets a stop pose outside the door's swing.
    """
    if agent != ctx.agent_name:
        return SkillResult(False, f"this robot acts for {ctx.agent_name}, not {agent}")
    if ctx.agent.location != source:
        return SkillResult(False, f"{agent} is at {ctx.agent.location}, not {source}")
    res = None
    if target in ctx.world.bodies:
        world = ctx.world
        doorless = target not in world.doors and world.states.get(target, {}).get("can_be_opened") is not True
        tries = ((CLOSE_STANDOFF, True), (CLOSE_STANDOFF, False), (ARM_STANDOFF, False)) if doorless else \
            ((ARM_STANDOFF, False),)
        for stop, beside in tries:
            res = navigation.navigate(world, ctx.robot, target, stop_within=stop, beside=beside)
            if res.ok:
                break
            if res.poses:   # it moved and then failed: report that, do not retry from elsewhere
                return SkillResult(False, res.reason, res.sim_time_s, res.steps)
    if res is None or not res.ok:
        res = navigation.navigate(ctx.world, ctx.robot, target)
    return SkillResult(res.ok, res.reason, res.sim_time_s, res.steps, [(float(x), float(y)) for x, y in res.path])

__all__ = ["ARM_STANDOFF", "CLOSE_STANDOFF", "navigate"]
