"""Colours and labels for the recording: a base colour per kind (the world's visual palette), tinted by state.

Only presentation: which boolean state shows as which tint, and how an entity's label
reads. The states themselves come from the world's state store and door joints (read by
viz/scene.py); nothing here decides whether a state is true.
"""

from __future__ import annotations

from collections.abc import Mapping

from scenes.world import FLOOR_RGBA, WALL_RGBA, furniture_rgba, object_rgba

RGBA = tuple[float, float, float, float]
RGBA8 = tuple[int, int, int, int]

#: State tints, first match wins: (state, value that shows, tint, short tag in the label).
STATE_TINTS: tuple[tuple[str, bool, RGBA, str], ...] = (
    ("is_heated", True, (0.95, 0.25, 0.10, 1.0), "hot"),
    ("is_light_on", True, (1.00, 0.95, 0.40, 1.0), "light on"),
    ("is_powered_on", True, (1.00, 0.80, 0.10, 1.0), "on"),
    ("is_filled", True, (0.15, 0.45, 1.00, 1.0), "filled"),
    ("is_open", True, (0.20, 0.85, 0.35, 1.0), "open"),
    ("is_clean", False, (0.45, 0.30, 0.10, 1.0), "dirty"),
)
TINT_WEIGHT = 0.6
OPEN_RGBA: RGBA = next(tint for key, _, tint, _ in STATE_TINTS if key == "is_open")
HELD_RGBA: RGBA = (1.0, 0.2, 0.8, 1.0)

ROOM_RGBA: RGBA = (0.15, 0.15, 0.15, 1.0)
PATH_RGBA: RGBA = (1.0, 0.1, 0.1, 1.0)
ROBOT_RGBA: RGBA = (0.95, 0.95, 0.95, 1.0)
ARM_RGBA: RGBA = (1.0, 0.55, 0.0, 1.0)
PERSON_RGBA: RGBA = (0.95, 0.75, 0.55, 1.0)
WALLS_RGBA: RGBA = WALL_RGBA
FLOOR_COLOUR: RGBA = FLOOR_RGBA

#: Scene-graph node colour per category.
CATEGORY_RGBA: dict[str, RGBA] = {
    "room": (0.55, 0.55, 0.55, 1.0),
    "furniture": (0.80, 0.62, 0.40, 1.0),
    "object": (0.30, 0.70, 0.95, 1.0),
    "agent": (0.95, 0.35, 0.20, 1.0),
    "person": (0.95, 0.75, 0.55, 1.0),
}


def to_rgba8(rgba: RGBA) -> RGBA8:
    """A 0..1 colour as 0..255 integers (what Rerun stores)."""
    r, g, b, a = (max(0, min(255, round(c * 255))) for c in rgba)
    return (r, g, b, a)


def _mix(a: RGBA, b: RGBA, t: float) -> RGBA:
    return (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t, a[3])


def active_tags(states: Mapping[str, bool]) -> list[str]:
    """The short tags of the states that show ("open", "on", "dirty", ...), in `STATE_TINTS` order."""
    return [tag for key, shown, _, tag in STATE_TINTS if key in states and bool(states[key]) is shown]


def base_rgba(category: str, type_name: str | None) -> RGBA:
    """The untinted colour: the world's visual colour for furniture and objects."""
    if category == "furniture":
        return furniture_rgba(type_name)
    if category == "object":
        return object_rgba(type_name)
    return CATEGORY_RGBA.get(category, (0.6, 0.6, 0.6, 1.0))


def state_rgba(category: str, type_name: str | None, states: Mapping[str, bool], held: bool = False) -> RGBA:
    """The base colour tinted by the first state that shows (held objects are magenta)."""
    if held:
        return HELD_RGBA
    colour = base_rgba(category, type_name)
    for key, shown, tint, _ in STATE_TINTS:
        if key in states and bool(states[key]) is shown:
            return _mix(colour, tint, TINT_WEIGHT)
    return colour


def door_rgba(type_name: str | None, states: Mapping[str, bool]) -> RGBA:
    """A door panel shows only open/closed: the open tint, or the furniture colour darkened (as the world's
    visual has it), whatever else the furniture's states say (the carcass shows those)."""
    base = base_rgba("furniture", type_name)
    if states.get("is_open"):
        return _mix(base, OPEN_RGBA, TINT_WEIGHT)
    return (base[0] * 0.75, base[1] * 0.75, base[2] * 0.75, base[3])


def entity_label(name: str, states: Mapping[str, bool], held: bool = False) -> str:
    """`name` plus the tags of its showing states, e.g. "fridge_3 [open, on]"."""
    tags = active_tags(states) + (["held"] if held else [])
    return f"{name} [{', '.join(tags)}]" if tags else name


__all__ = ["ARM_RGBA", "CATEGORY_RGBA", "HELD_RGBA", "PATH_RGBA", "PERSON_RGBA", "ROBOT_RGBA", "ROOM_RGBA",
           "STATE_TINTS", "active_tags", "base_rgba", "door_rgba", "entity_label", "state_rgba", "to_rgba8"]
