"""The registry of the domain's action skills, run on the physics world (args are entity names, as in household.pddl).

Why each skill checks physics, not symbols: the planner's preconditions are checked by
the transition check (skills/check.py) against observations; a skill's job is to make
the action *physically* happen or say honestly why it cannot (out of reach, a closed
door, a full hand, no free spot). Every manipulation requires the base within
`MANIP_RANGE` (1.5 m, the paper's navigation stop distance) of the target's AABB.

Implemented, one module per job: navigate (navigate_skill.py, driving with
navigation.py); pick_from_surface, place_on_surface, place_next_to_surface
(surfaces.py); pick_from_receptacle, place_in_receptacle, place_next_to_inside
(receptacles.py); open, close (doors.py); power_on, power_off (power.py). Moving the base
closer for the arm is approach.py; the helpers and constants they share (AABBs, the reach
check, settling, contact, cavity geometry) are geometry_helpers.py. The rest of the
domain's skills are in household.py; dispatch.py joins both registries.
"""

from __future__ import annotations

from collections.abc import Callable

from skills.base import SkillResult
from skills.doors import close, open_
from skills.navigate_skill import navigate
from skills.power import power_off, power_on
from skills.receptacles import pick_from_receptacle, place_in_receptacle, place_next_to_inside
from skills.surfaces import pick_from_surface, place_next_to_surface, place_on_surface

Skill = Callable[..., SkillResult]

SKILLS: dict[str, Skill] = {
    "navigate": navigate,
    "pick_from_surface": pick_from_surface,
    "place_on_surface": place_on_surface,
    "place_next_to_surface": place_next_to_surface,
    "pick_from_receptacle": pick_from_receptacle,
    "place_in_receptacle": place_in_receptacle,
    "place_next_to_inside": place_next_to_inside,
    "open": open_,
    "close": close,
    "power_on": power_on,
    "power_off": power_off,
}

__all__ = ["SKILLS", "Skill", "close", "navigate", "open_", "pick_from_receptacle", "pick_from_surface",
           "place_in_receptacle", "place_next_to_inside", "place_next_to_surface", "place_on_surface", "power_off",
           "power_on"]
