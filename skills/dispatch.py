"""From a ground PDDL action to its skill: the registry of all skills and the one call that runs them.

The registry lives apart from the skill modules so that they can share helpers without
import cycles; arities come from the domain file, the single source of truth.
"""

from __future__ import annotations

from planner.atoms import GroundAction
from planner.domain import load_domain
from skills import library
from skills.base import ExecutionContext, SkillResult
from skills.household import HOUSEHOLD_SKILLS
from skills.library import Skill

SKILLS: dict[str, Skill] = {**library.SKILLS, **HOUSEHOLD_SKILLS}


def run_action(ctx: ExecutionContext, action: GroundAction) -> SkillResult:
    """Run the skill of `action` and, on success, bring the agent record in step (location, holding)."""
    skill = SKILLS.get(action.name)
    schema = load_domain().actions.get(action.name)
    if skill is None or schema is None:
        return SkillResult(False, f"no skill for action {action.name}")
    arity = len(schema.parameters)
    if len(action.args) != arity:
        return SkillResult(False, f"{action.name} takes {arity} arguments, got {len(action.args)}")
    if action.args[0] != ctx.agent_name:
        return SkillResult(False, f"this robot acts for {ctx.agent_name}, not {action.args[0]}")
    result = skill(ctx, *action.args)
    ctx.sync(action if result.ok else None)  # a failed skill may still have changed the hand, never the location
    return result


__all__ = ["SKILLS", "run_action"]
