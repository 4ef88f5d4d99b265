"""BEHAVIOR-1K import: scene graphs, goal specs, unsupported atoms, recombined tasks, plan export."""

from __future__ import annotations

import pytest

from planner.atoms import GroundAction, Literal
from planner.goals import AllOf, AnyOf, GoalSpec
from planner.state import object_types, state_from_scene
from scenes.graph import Link
from scenes.validate import validate
from tgpo_embodied.behavior import (
    CHALLENGE_ACTIVITIES,
    BehaviorImportError,
    import_activity,
    import_bddl,
    import_challenge_activities,
    instruction_for,
    summarise,
)
from tgpo_embodied.behavior.actions import ACTION_MAPPING, PlanExportError, export_plan
from tgpo_embodied.behavior.bddl import activity_names, parse_sexpr
from tgpo_embodied.behavior.recombine import RECOMBINED_TASKS, recombined_tasks
from tgpo_embodied.behavior.synsets import lemma


def lit(text: str) -> Literal:
    words = text.strip("()").split()
    if words[0] == "not":
        return Literal(tuple(w.strip("()") for w in words[1:]), False)
    return Literal(tuple(words))


def synthetic(objects: str, init: str, goal: str) -> str:
    return f"""(define (problem synthetic-0) (:domain omnigibson)
      (:objects {objects} floor.n.01_1 - floor.n.01 agent.n.01_1 - agent.n.01)
      (:init {init} (inroom floor.n.01_1 kitchen) (ontop agent.n.01_1 floor.n.01_1))
      (:goal {goal}))"""


BASKETS = """apple.n.01_1 apple.n.01_2 - apple.n.01 bowl.n.01_1 bowl.n.01_2 - bowl.n.01
             countertop.n.01_1 - countertop.n.01"""
BASKETS_INIT = """(ontop apple.n.01_1 countertop.n.01_1) (ontop apple.n.01_2 countertop.n.01_1)
                  (ontop bowl.n.01_1 countertop.n.01_1) (ontop bowl.n.01_2 countertop.n.01_1)
                  (inroom countertop.n.01_1 kitchen)"""


def conditions(goal: str) -> tuple:
    return import_bddl(synthetic(BASKETS, BASKETS_INIT, goal)).goal.conditions


# ---------------------------------------------------------------------- a known activity
def test_make_microwave_popcorn_scene_states_and_goal():
    task = import_activity("make_microwave_popcorn")
    scene = task.scene
    assert validate(scene) == [] and task.problems() == []
    assert [r.name for r in scene.rooms] == ["kitchen_1"]
    assert {f.name for f in scene.furnitures} == {"microwave_1", "countertop_1", "floor_1"}
    assert [o.name for o in scene.objects] == ["popcorn_bag_1"]
    assert scene.entity("popcorn_bag_1").type == "popcorn_bag"
    assert set(scene.links) == {Link("countertop_1", "popcorn_bag_1", "on"), Link("kitchen_1", "microwave_1", "in"),
                                Link("kitchen_1", "countertop_1", "in"), Link("kitchen_1", "floor_1", "in")}
    microwave = scene.entity("microwave_1").states
    assert microwave["can_be_opened"] and microwave["is_powerable"] and microwave["is_heating_device"]
    assert scene.agents[0].name == "agent_0" and scene.agents[0].location == "kitchen_1"
    # the goal: cooked popcorn in the bag -> the bag heated; the transition's product is unsupported
    assert task.goal.conditions == (lit("(is_heated popcorn_bag_1)"),)
    texts = {u.text for u in task.unsupported}
    assert "(real ?cooked__popcorn.n.01_1)" in texts
    assert "(filled popcorn__bag.n.01_1 popcorn.n.02_1)" in texts  # popcorn kernels are no liquid
    assert task.bddl_names["popcorn_bag_1"] == "popcorn__bag.n.01_1"
    assert task.instruction == "Make microwave popcorn."
    state = state_from_scene(scene)
    assert state.objects["microwave_1"] == "device"
    assert ("device_in_room", "microwave_1", "kitchen_1") in state.atoms
    assert ("item_on_surface", "popcorn_bag_1", "countertop_1") in state.atoms


def test_init_states_and_negations():
    task = import_activity("cook_bacon")
    bacon = task.scene.entity("bacon_1")
    assert bacon.states["is_heated"] is False and bacon.states["is_clean"] is True
    assert Link("electric_refrigerator_1", "tray_1", "in") in task.scene.links
    assert lit("(not (is_open electric_refrigerator_1))") in task.goal.conditions
    assert sum(1 for c in task.goal.conditions if isinstance(c, Literal) and c.atom[0] == "is_heated") == 6


def test_covered_dirt_and_liquids():
    text = synthetic("rag.n.01_1 - rag.n.01 mug.n.04_1 - mug.n.04 dust.n.01_1 - dust.n.01 water.n.06_1 - water.n.06 "
                     "frozen_thing.n.01_1 - apple.n.01 countertop.n.01_1 - countertop.n.01",
                     "(ontop rag.n.01_1 countertop.n.01_1) (ontop mug.n.04_1 countertop.n.01_1) "
                     "(ontop frozen_thing.n.01_1 countertop.n.01_1) (inroom countertop.n.01_1 kitchen) "
                     "(covered mug.n.04_1 dust.n.01_1) (frozen frozen_thing.n.01_1)",
                     "(and (not (covered ?mug.n.04_1 ?dust.n.01_1)) (filled ?mug.n.04_1 ?water.n.06_1) "
                     "(frozen ?frozen_thing.n.01_1))")
    task = import_bddl(text)
    assert task.scene.entity("mug_1").states["is_clean"] is False
    assert task.scene.entity("rag_1").states.get("is_cleaning_tool") is True
    assert task.goal.conditions == (lit("(is_clean mug_1)"), lit("(is_filled mug_1)"))
    assert [(u.section, u.text) for u in task.unsupported] == [
        ("init", "(frozen frozen_thing.n.01_1)"), ("goal", "(frozen ?frozen_thing.n.01_1)")]


# ---------------------------------------------------------------------- quantifiers
def test_forall_and_exists():
    assert conditions("(forall (?apple.n.01 - apple.n.01) (ontop ?apple.n.01 ?bowl.n.01_1))") == (
        lit("(item_on_surface apple_1 bowl_1)"), lit("(item_on_surface apple_2 bowl_1)"))
    assert conditions("(exists (?bowl.n.01 - bowl.n.01) (inside ?apple.n.01_1 ?bowl.n.01))") == (
        AnyOf((lit("(item_in_receptacle apple_1 bowl_1)"), lit("(item_in_receptacle apple_1 bowl_2)"))),)


def test_forall_over_hypernym_includes_hyponyms():
    # apple.n.01 is an edible_fruit.n.01 in bddl's hierarchy; the bowls are not
    got = conditions("(forall (?f - edible_fruit.n.01) (inside ?f ?bowl.n.01_1))")
    assert got == (lit("(item_in_receptacle apple_1 bowl_1)"), lit("(item_in_receptacle apple_2 bowl_1)"))


def test_negated_quantifiers_push_negation_down():
    assert conditions("(not (exists (?apple.n.01 - apple.n.01) (ontop ?apple.n.01 ?countertop.n.01_1)))") == (
        lit("(not (item_on_surface apple_1 countertop_1))"), lit("(not (item_on_surface apple_2 countertop_1))"))
    assert conditions("(not (forall (?apple.n.01 - apple.n.01) (ontop ?apple.n.01 ?countertop.n.01_1)))") == (
        AnyOf((lit("(not (item_on_surface apple_1 countertop_1))"),
               lit("(not (item_on_surface apple_2 countertop_1))"))),)


def test_forn():
    got = conditions("(forn (1) (?apple.n.01 - apple.n.01) (inside ?apple.n.01 ?bowl.n.01_2))")
    assert got == (AnyOf((lit("(item_in_receptacle apple_1 bowl_2)"), lit("(item_in_receptacle apple_2 bowl_2)"))),)
    both = conditions("(forn (2) (?apple.n.01 - apple.n.01) (inside ?apple.n.01 ?bowl.n.01_2))")
    assert both == (lit("(item_in_receptacle apple_1 bowl_2)"), lit("(item_in_receptacle apple_2 bowl_2)"))


def test_forn_more_than_there_are_is_reported_unsatisfiable():
    task = import_bddl(synthetic(BASKETS, BASKETS_INIT,
                                 "(forn (3) (?apple.n.01 - apple.n.01) (inside ?apple.n.01 ?bowl.n.01_2))"))
    assert task.goal.conditions == ()
    assert any("cannot be met" in u.reason for u in task.unsupported)


def test_forpairs_is_a_one_to_one_pairing():
    got = conditions("(forpairs (?apple.n.01 - apple.n.01) (?bowl.n.01 - bowl.n.01) (inside ?apple.n.01 ?bowl.n.01))")
    a1b1, a1b2 = lit("(item_in_receptacle apple_1 bowl_1)"), lit("(item_in_receptacle apple_1 bowl_2)")
    a2b1, a2b2 = lit("(item_in_receptacle apple_2 bowl_1)"), lit("(item_in_receptacle apple_2 bowl_2)")
    assert got == (AnyOf((AllOf((a1b1, a2b2)), AllOf((a1b2, a2b1)))),)
    spec = GoalSpec(got)
    assert spec.completion({a1b1.atom, a2b2.atom}) == 1.0
    assert spec.completion({a1b1.atom, a2b1.atom}) == 0.0  # both apples in one bowl is no pairing


def test_or_and_unsupported_members():
    got = conditions("(or (frozen ?apple.n.01_1) (ontop ?apple.n.01_1 ?bowl.n.01_1))")
    assert got == (lit("(item_on_surface apple_1 bowl_1)"),)
    task = import_bddl(synthetic(BASKETS, BASKETS_INIT, "(and (touching ?apple.n.01_1 ?bowl.n.01_1) "
                                                      "(under ?apple.n.01_2 ?bowl.n.01_1))"))
    assert task.goal.conditions == ()
    assert {u.text for u in task.unsupported} == {"(touching ?apple.n.01_1 ?bowl.n.01_1)",
                                                  "(under ?apple.n.01_2 ?bowl.n.01_1)"}


def test_nextto_uses_the_initial_support():
    assert conditions("(nextto ?apple.n.01_1 ?apple.n.01_2)") == (
        AnyOf((lit("(next_to apple_1 apple_2 countertop_1)"), lit("(next_to apple_2 apple_1 countertop_1)"))),)


def test_objects_without_support_go_on_the_floor_with_a_note():
    task = import_bddl(synthetic("ball.n.01_1 - ball.n.01 table.n.02_1 - table.n.02",
                                 "(under ball.n.01_1 table.n.02_1) (inroom table.n.02_1 kitchen)",
                                 "(ontop ?ball.n.01_1 ?table.n.02_1)"))
    assert Link("floor_1", "ball_1", "on") in task.scene.links
    assert any("ball_1" in n and "floor_1" in n for n in task.notes)
    assert [u.text for u in task.unsupported] == ["(under ball.n.01_1 table.n.02_1)"]


# ---------------------------------------------------------------------- errors
def test_unknown_activity_is_a_clear_error():
    with pytest.raises(BehaviorImportError, match="unknown BEHAVIOR activity 'no_such_activity'"):
        import_activity("no_such_activity")


@pytest.mark.parametrize("text, message", [
    ("(define (problem x) (:objects a.n.01_1 - a.n.01) (:init (ontop a.n.01_1", "unclosed"),
    ("(define (problem x) (:objects a.n.01_1 - a.n.01) (:init))", "no :goal"),
    ("(define (problem x) (:objects a.n.01_1) (:init) (:goal (and)))", "have no type"),
    ("(define (problem x) (:objects a.n.01_1 - a.n.01) (:init (ontop a.n.01_1 b.n.01_1)) (:goal (and)))",
     "does not declare"),
    ("(define (problem x) (:objects a.n.01_1 - a.n.01) (:init) (:goal (ontop ?zzz.n.01_1 ?a.n.01_1)))",
     "neither a declared object"),
    ("(define (problem x) (:objects a.n.01_1 - a.n.01) (:init) (:goal (forall (?x) (open ?x))))",
     "malformed quantified variable"),
    ("(problem x)", "expected \\(define"),
])
def test_malformed_bddl_is_a_clear_error(text, message):
    with pytest.raises(BehaviorImportError, match=message):
        import_bddl(text)


def test_sexpr_reader():
    assert parse_sexpr("(a (b c) ; comment\n d)") == ["a", ["b", "c"], "d"]
    with pytest.raises(BehaviorImportError, match="unbalanced"):
        parse_sexpr("(a))")


def test_names_and_instruction():
    assert lemma("popcorn__bag.n.01") == "popcorn_bag"
    assert lemma("can__of__soda.n.01") == "can_of_soda"
    assert instruction_for("putting_away_Halloween_decorations") == "Putting away Halloween decorations."


# ---------------------------------------------------------------------- the challenge and the whole package
def _goal_types_ok(task) -> None:
    types = object_types(task.scene)
    GoalSpec.from_json(task.goal.to_json(), object_types=types)  # raises on unknown or ill-typed atoms
    state = state_from_scene(task.scene)
    assert state.objects == types


def test_all_50_challenge_activities_import_and_validate():
    tasks = import_challenge_activities()
    assert [t.name for t in tasks] == list(CHALLENGE_ACTIVITIES) and len(tasks) == 50
    for task in tasks:
        assert task.problems() == [], task.name
        _goal_types_ok(task)
    counts = summarise(tasks)
    assert counts["non_empty_goal"] >= 40
    assert counts["unsupported_atoms"] > 0
    assert all(u.text.startswith("(") and u.reason for t in tasks for u in t.unsupported)


def test_every_bddl_activity_imports_or_fails_clearly():
    names = activity_names()
    assert len(names) >= 1000
    for name in names:
        try:
            task = import_activity(name)
        except BehaviorImportError:
            continue
        assert validate(task.scene) == [], name


# ---------------------------------------------------------------------- recombined tasks
def test_recombined_tasks_build_validate_and_and_their_goals():
    tasks = recombined_tasks()
    assert len(tasks) == 10 == len(RECOMBINED_TASKS)
    for task, spec in zip(tasks, RECOMBINED_TASKS, strict=True):
        assert task.instruction == spec.instruction and task.sources == spec.sources
        assert task.category == "recombined"
        assert task.problems() == [], task.name
        _goal_types_ok(task)
        assert len(task.scene.agents) == 1
        names = task.scene.names()
        assert len(names) == len(set(names))
        first, second = (import_activity(s) for s in spec.sources)
        assert task.goal.conditions[:len(first.goal.conditions)] == first.goal.conditions
        assert len(task.goal.conditions) == len(first.goal.conditions) + len(second.goal.conditions)
    popcorn = tasks[0]
    assert popcorn.goal.conditions == (lit("(is_heated popcorn_bag_1)"), lit("(is_powered_on radio_receiver_1)"))
    assert sorted(r.type for r in popcorn.scene.rooms) == ["kitchen", "living_room"]


def test_recombination_shares_rooms_and_renames_clashes():
    toys = recombined_tasks()[3]  # collecting_childrens_toys + picking_up_toys, both in one childs_room
    assert [r.name for r in toys.scene.rooms] == ["childs_room_1"]
    assert [f.name for f in toys.scene.furnitures if f.type == "floor"] == ["floor_1"]
    games = sorted(o.name for o in toys.scene.objects if o.type == "board_game")
    assert games == ["board_game_1", "board_game_2", "board_game_3", "board_game_4", "board_game_5"]
    assert toys.bddl_names["board_game_3"] == "picking_up_toys:board_game.n.01_1"


# ---------------------------------------------------------------------- plan export
def test_action_mapping_matches_the_paper():
    assert ACTION_MAPPING["navigate"] == "NAVIGATE_TO"
    assert ACTION_MAPPING["pick_from_surface"] == ACTION_MAPPING["pick_from_receptacle"] == "GRASP"
    assert ACTION_MAPPING["place_on_surface"] == "PLACE_ONTOP"
    assert ACTION_MAPPING["place_in_receptacle"] == "PLACE_INSIDE"
    assert (ACTION_MAPPING["open"], ACTION_MAPPING["close"]) == ("OPEN", "CLOSE")
    assert (ACTION_MAPPING["power_on"], ACTION_MAPPING["power_off"]) == ("TOGGLE_ON", "TOGGLE_OFF")
    assert ACTION_MAPPING["pour_into"] == "POUR"
    assert ACTION_MAPPING["clean_item"] is None and ACTION_MAPPING["hand_over_to_person"] is None
    from planner.domain import load_domain
    assert set(ACTION_MAPPING) == set(load_domain().actions)


def test_export_plan():
    task = import_activity("make_microwave_popcorn")
    plan = [GroundAction.parse(s) for s in (
        "(navigate agent_0 kitchen_1 popcorn_bag_1)", "(pick_from_surface agent_0 popcorn_bag_1 countertop_1)",
        "(navigate agent_0 popcorn_bag_1 microwave_1)", "(open agent_0 microwave_1)",
        "(place_in_receptacle agent_0 popcorn_bag_1 microwave_1)", "(close agent_0 microwave_1)",
        "(power_on agent_0 microwave_1)")]
    steps = export_plan(plan, names=task.bddl_names)
    assert [(s.primitive, s.target) for s in steps] == [
        ("NAVIGATE_TO", "popcorn__bag.n.01_1"), ("GRASP", "popcorn__bag.n.01_1"),
        ("NAVIGATE_TO", "microwave.n.02_1"), ("OPEN", "microwave.n.02_1"), ("PLACE_INSIDE", "microwave.n.02_1"),
        ("CLOSE", "microwave.n.02_1"), ("TOGGLE_ON", "microwave.n.02_1")]
    assert steps[0].to_json()["action"] == "(navigate agent_0 kitchen_1 popcorn_bag_1)"
    cleaning = [GroundAction("clean_item", ("agent_0", "rag_1", "mug_1"))]
    with pytest.raises(PlanExportError, match="no BEHAVIOR primitive"):
        export_plan(cleaning)
    assert export_plan(cleaning, strict=False)[0].primitive is None


def test_named_tasks_for_the_cli():
    from tgpo_embodied.behavior.tasks import named_task

    popcorn = named_task("recombined:1")
    assert popcorn.id == "preparing_popcorn_for_a_radio_evening" and popcorn.category == "recombined"
    assert popcorn.instruction.startswith("Heat a popcorn bag")
    assert named_task("recombined:prep_vegetables_and_cook").id == "prep_vegetables_and_cook"
    radio = named_task("behavior:turning_on_radio")
    assert radio.category == "behavior" and radio.goal.conditions
    for bad, message in (("recombined:11", "give 1-10"), ("behavior:no_such_activity", "no_such_activity"),
                         ("bddl:x", "expected behavior:ACTIVITY")):
        with pytest.raises(ValueError, match=message):
            named_task(bad)
