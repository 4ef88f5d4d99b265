"""Our domain's actions -> BEHAVIOR-1K action primitives (paper, table tab:action_mapping).

`ACTION_MAPPING` is the table, extended with the actions of our domain that the table
leaves out (mapped to None: BEHAVIOR has no primitive for them). The paper writes the
pouring primitive as "pour"; it is spelled `POUR` here, like the others. A BEHAVIOR
primitive takes one target object; `TARGET_ARGUMENT` says which argument of our action
that is (navigate: the destination, pick: the object, place: the support, ...).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from planner.atoms import GroundAction
from tgpo_embodied.behavior.bddl import BehaviorImportError

ACTION_MAPPING: dict[str, str | None] = {
    "navigate": "NAVIGATE_TO",
    "pick_from_surface": "GRASP",
    "pick_from_receptacle": "GRASP",
    "place_on_surface": "PLACE_ONTOP",
    "place_in_receptacle": "PLACE_INSIDE",
    "open": "OPEN",
    "close": "CLOSE",
    "power_on": "TOGGLE_ON",
    "power_off": "TOGGLE_OFF",
    "pour_into": "POUR",
    # no BEHAVIOR primitive in the paper's table
    "place_next_to_surface": None,
    "place_next_to_inside": None,
    "fill_from_faucet": None,
    "dispense_from_device": None,
    "fill_device_with_water": None,
    "pour": None,
    "clean_item_with_faucet": None,
    "clean_item": None,
    "clean_furniture": None,
    "clean_room_floor": None,
    "light_on": None,
    "move_furniture_to_room": None,
    "move_device_to_room": None,
    "hand_over_to_person": None,
}

#: Index into GroundAction.args of the object a primitive acts on.
TARGET_ARGUMENT = {"navigate": 2, "pick_from_surface": 1, "pick_from_receptacle": 1, "place_on_surface": 2,
                   "place_in_receptacle": 2, "open": 1, "close": 1, "power_on": 1, "power_off": 1, "pour_into": 2}


class PlanExportError(BehaviorImportError):
    """A plan step that has no BEHAVIOR primitive (strict export) or is malformed."""


@dataclass(frozen=True)
class BehaviorStep:
    """One exported step: the primitive (None when there is none), its target, the action it came from."""

    primitive: str | None
    target: str | None
    action: GroundAction

    def to_json(self) -> dict[str, object]:
        return {"primitive": self.primitive, "target": self.target, "action": str(self.action)}


def export_plan(plan: Iterable[GroundAction], *, names: Mapping[str, str] | None = None,
                strict: bool = True) -> list[BehaviorStep]:
    """A plan of our actions as BEHAVIOR primitive steps.

    `names` (e.g. `BehaviorTask.bddl_names`) translates targets back to bddl instances
    (`apple_1` -> `apple.n.01_1`); targets without an entry are kept as they are. With
    `strict`, an action without a primitive raises `PlanExportError`; otherwise it gives
    a step with primitive and target None, so that the caller sees the gap.
    """
    steps = []
    for i, action in enumerate(plan):
        if action.name not in ACTION_MAPPING:
            raise PlanExportError(f"plan step {i + 1} {action}: unknown action {action.name!r}")
        primitive = ACTION_MAPPING[action.name]
        if primitive is None:
            if strict:
                raise PlanExportError(f"plan step {i + 1} {action}: {action.name} has no BEHAVIOR primitive")
            steps.append(BehaviorStep(None, None, action))
            continue
        index = TARGET_ARGUMENT[action.name]
        if index >= len(action.args):
            raise PlanExportError(f"plan step {i + 1} {action}: {action.name} needs at least {index + 1} arguments")
        target = action.args[index]
        if names is not None:
            target = names.get(target, target)
        steps.append(BehaviorStep(primitive, target, action))
    return steps
