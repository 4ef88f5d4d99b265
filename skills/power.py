"""Switching devices: power_on and power_off, on the state store's power flags, with the domain's heating effects."""

from __future__ import annotations

from scenes.extract import extract_scene_graph
from skills.base import ExecutionContext, SkillResult
from skills.geometry_helpers import in_reach


def _powerable(ctx: ExecutionContext, name: str) -> SkillResult | dict[str, bool]:
    fail = in_reach(ctx, name)
    if fail is not None:
        return fail
    states = ctx.world.states.get(name)
    if states is None or states.get("is_powerable") is not True:
        return SkillResult(False, f"{name} is not powerable")
    return states


def power_on(ctx: ExecutionContext, agent: str, name: str) -> SkillResult:
    """Switch `name` on; a heating device heats what the extractor sees on or in it, a heater heats itself."""
    states = _powerable(ctx, name)
    if isinstance(states, SkillResult):
        return states
    states["is_powered_on"] = True
    if states.get("is_heater") is True:
        states["is_heated"] = True
    if states.get("is_heating_device") is True:
        for link in extract_scene_graph(ctx.world).links:
            if link.parent == name and link.child in ctx.world.layout.objects:
                ctx.world.states.setdefault(link.child, {})["is_heated"] = True
    return SkillResult(True, "")


def power_off(ctx: ExecutionContext, agent: str, name: str) -> SkillResult:
    """Switch `name` off, which also puts its light out (the domain's power_off effect)."""
    states = _powerable(ctx, name)
    if isinstance(states, SkillResult):
        return states
    states["is_powered_on"] = False
    if "is_light_on" in states:
        states["is_light_on"] = False
    return SkillResult(True, "")

__all__ = ["power_off", "power_on"]
