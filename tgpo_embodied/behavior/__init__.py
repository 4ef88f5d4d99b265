"""BEHAVIOR-1K activities (the `bddl` package) as our tasks: scene graph + goal specification.

    task = import_activity("make_microwave_popcorn")
    task.scene        # SceneGraph, valid for scenes.validate
    task.goal         # planner.goals.GoalSpec over the scene's entities
    task.unsupported  # atoms with no counterpart in our domain, with their bddl text

The pieces, one job each:

* `tgpo_embodied.behavior.bddl`     reading BDDL files (s-expressions, :objects/:init/:goal);
* `tgpo_embodied.behavior.synsets`  synset names, kinds and abilities from bddl's synset table;
* `tgpo_embodied.behavior.scene`    :objects/:init -> SceneGraph (mapping decisions in its docstring);
* `tgpo_embodied.behavior.goals`    :goal -> GoalSpec (quantifier expansion, atom mapping);
* `tgpo_embodied.behavior.recombine` the paper's 10 recombined tasks (merge two activities);
* `tgpo_embodied.behavior.actions`  our actions -> BEHAVIOR primitives (paper table tab:action_mapping).

Note on layering: the goal side produces `planner.goals.GoalSpec` / `planner.atoms.Literal`
(pure data modules), so this importer reaches from `scenes` into `planner`'s data types.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from planner.goals import GoalSpec
from scenes.graph import SceneGraph
from scenes.validate import validate
from tgpo_embodied.behavior.bddl import BddlProblem, BehaviorImportError, activity_names, parse_problem, read_activity
from tgpo_embodied.behavior.goals import GoalContext, UnsupportedAtom, translate_goal
from tgpo_embodied.behavior.scene import build_scene

#: The 50 activities of the 2025 BEHAVIOR Challenge, in its index order (DESIGN.md §7).
CHALLENGE_ACTIVITIES: tuple[str, ...] = (
    "turning_on_radio", "picking_up_trash", "putting_away_Halloween_decorations", "cleaning_up_plates_and_food",
    "can_meat", "setting_mousetraps", "hiding_Easter_eggs", "picking_up_toys", "rearranging_kitchen_furniture",
    "putting_up_Christmas_decorations_inside", "set_up_a_coffee_station_in_your_kitchen",
    "putting_dishes_away_after_cleaning", "preparing_lunch_box", "loading_the_car", "carrying_in_groceries",
    "bringing_in_wood", "moving_boxes_to_storage", "bringing_water", "tidying_bedroom", "outfit_a_basic_toolbox",
    "sorting_vegetables", "collecting_childrens_toys", "putting_shoes_on_rack", "boxing_books_up_for_storage",
    "storing_food", "clearing_food_from_table_into_fridge", "assembling_gift_baskets", "sorting_household_items",
    "getting_organized_for_work", "clean_up_your_desk", "setting_the_fire", "clean_boxing_gloves",
    "wash_a_baseball_cap", "wash_dog_toys", "hanging_pictures", "attach_a_camera_to_a_tripod", "clean_a_patio",
    "clean_a_trumpet", "spraying_for_bugs", "spraying_fruit_trees", "make_microwave_popcorn", "cook_cabbage",
    "chop_an_onion", "slicing_vegetables", "chopping_wood", "cook_hot_dogs", "cook_bacon", "freeze_pies",
    "canning_food", "make_pizza",
)


@dataclass
class BehaviorTask:
    """One imported task: what to do, where, how completion is judged, and what was lost on the way.

    `bddl_names` maps each of our entity names to the bddl instance it came from (for
    recombined tasks `activity:instance`), so plans can be exported back.
    """

    name: str
    instruction: str
    scene: SceneGraph
    goal: GoalSpec
    unsupported: list[UnsupportedAtom] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    sources: tuple[str, ...] = ()
    category: str = "behavior"
    bddl_names: dict[str, str] = field(default_factory=dict)

    def problems(self) -> list[str]:
        """Validator problems of the scene plus goal atoms that do not type-check over it (empty: usable)."""
        from planner.goals import GoalSpecError
        from planner.state import object_types

        problems = validate(self.scene)
        try:
            GoalSpec.from_json(self.goal.to_json(), object_types=object_types(self.scene))
        except GoalSpecError as exc:
            problems.extend(exc.problems)
        return problems

    def to_json(self) -> dict[str, Any]:
        """The task in the project's task JSON layout (DESIGN.md §3)."""
        return {
            "id": self.name,
            "category": self.category,
            "instruction": self.instruction,
            "scene": self.scene.to_dict(),
            "goal": self.goal.to_json(),
            "source": {"benchmark": "BEHAVIOR-1K (bddl 3.6.0)", "activities": list(self.sources)},
            "unsupported": [{"section": u.section, "atom": u.text, "reason": u.reason,
                             **({"activity": u.source} if u.source else {})} for u in self.unsupported],
            "notes": list(self.notes),
        }


def instruction_for(activity: str) -> str:
    """A readable sentence from an activity name: `make_microwave_popcorn` -> "Make microwave popcorn."."""
    words = [w for w in activity.split("_") if w]
    if not words:
        return ""
    text = " ".join(words)
    return text[0].upper() + text[1:] + "."


def import_problem(problem: BddlProblem, name: str | None = None) -> BehaviorTask:
    """A parsed activity definition as a task; raises `BehaviorImportError` when it cannot be one."""
    name = name or problem.activity or "behavior_task"
    built = build_scene(problem)
    problems = validate(built.graph)
    if problems:
        raise BehaviorImportError(f"activity {name}: the imported scene is invalid:\n  " + "\n  ".join(problems))
    ctx = GoalContext(names=built.names, objects=problem.objects, category=built.graph.category,
                      support=built.support, contents=built.contents, future=built.future)
    goal = translate_goal(problem.goal, ctx)
    return BehaviorTask(
        name=name, instruction=instruction_for(name), scene=built.graph, goal=goal.spec,
        unsupported=built.unsupported + goal.unsupported, notes=[*problem.notes, *built.notes, *goal.notes],
        sources=(name,), bddl_names={ours: inst for inst, ours in built.names.items()},
    )


def import_bddl(text: str, name: str = "behavior_task") -> BehaviorTask:
    """Import an activity definition given as BDDL text (tests, custom activities)."""
    return import_problem(parse_problem(text, name), name)


def import_activity(name: str) -> BehaviorTask:
    """Import the bddl package's activity `name` (e.g. "make_microwave_popcorn")."""
    return import_problem(read_activity(name), name)


def import_challenge_activities() -> list[BehaviorTask]:
    """The 50 activities of the 2025 BEHAVIOR Challenge, in index order."""
    return [import_activity(name) for name in CHALLENGE_ACTIVITIES]


def summarise(tasks: list[BehaviorTask]) -> dict[str, int]:
    """Counts for a report: tasks, tasks with a non-empty goal, unsupported atoms (init and goal)."""
    return {
        "tasks": len(tasks),
        "non_empty_goal": sum(1 for t in tasks if t.goal.conditions),
        "unsupported_atoms": sum(len(t.unsupported) for t in tasks),
        "unsupported_goal_atoms": sum(1 for t in tasks for u in t.unsupported if u.section == "goal"),
        "goal_conditions": sum(len(t.goal.conditions) for t in tasks),
    }


def __getattr__(name: str) -> Any:
    # Re-exported lazily so that `tgpo_embodied.behavior` stays the one entry point.
    if name in ("recombined_tasks", "RECOMBINED_TASKS", "merge_tasks"):
        from tgpo_embodied.behavior import recombine as behavior_recombine
        return getattr(behavior_recombine, name)
    if name in ("ACTION_MAPPING", "export_plan", "BehaviorStep", "PlanExportError"):
        from tgpo_embodied.behavior import actions as behavior_actions
        return getattr(behavior_actions, name)
    raise AttributeError(name)


__all__ = ["CHALLENGE_ACTIVITIES", "BehaviorImportError", "BehaviorTask", "UnsupportedAtom", "activity_names",
           "import_activity", "import_bddl", "import_challenge_activities", "import_problem", "instruction_for",
           "summarise"]
