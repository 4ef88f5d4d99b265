"""Behaviour of the household domain, through the forward simulator, cross-checked with UP and FD.

The domain file is the single source of truth for what a plan may do, and two other
programs read it besides our simulator: Fast Downward plans with it and unified-planning
validates with it. These tests pin down

* that both of them accept the file and that FD solves a small problem with it;
* the interface kept from the paper (predicate and action names, arities);
* each action's preconditions and exact effects on a small hand-made state, and the
  defects of the published file that this one fixes;
* that our simulator and unified-planning's agree, on every hand-made case and on random
  states and random walks (and mutations of them, most of which are invalid).
"""

from __future__ import annotations

import itertools
import random
import subprocess
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import pytest
import unified_planning.shortcuts as ups
from unified_planning.engines.results import ValidationResultStatus
from unified_planning.io import PDDLReader
from unified_planning.model import FNode, Problem, State
from unified_planning.plans import ActionInstance, SequentialPlan

from planner.atoms import Atom, GroundAction, Literal, SymbolicState
from planner.domain import domain_path, load_domain
from planner.problem import PlanningProblem
from planner.sexpr import parse
from planner.simulator import ActionNotApplicable, Simulator, StepError

ups.get_environment().credits_stream = None  # the engines' credit banners would flood the test log

DOMAIN = load_domain()
SIM = Simulator(DOMAIN)
READER = PDDLReader()

# UP 1.3's reader still calls pyparsing's deprecated camel-case API.
pytestmark = pytest.mark.filterwarnings("ignore:'parseString' deprecated:DeprecationWarning")


# ---------------------------------------------------------------------------- helpers


def atoms(text: str) -> frozenset[Atom]:
    """`"(a x) (b y z)"` -> {("a", "x"), ("b", "y", "z")}: hand-made states read like PDDL."""
    if not text.strip():
        return frozenset()
    expr = parse("(" + text + ")")
    assert isinstance(expr, list)
    return frozenset(tuple(a) for a in expr)  # type: ignore[misc]


def act(text: str) -> GroundAction:
    return GroundAction.parse(text)


def objects_of_type(objects: Mapping[str, str], typ: str) -> list[str]:
    return sorted(o for o, t in objects.items() if DOMAIN.is_subtype(t, typ))


def up_problem(objects: Mapping[str, str], init: Iterable[Atom], goal: Sequence[Literal]) -> Problem:
    """Write the state as PDDL with the project's own problem writer and parse it with UP."""
    text = PlanningProblem.build(dict(objects), frozenset(init), list(goal)).to_pddl()
    return READER.parse_problem_string(DOMAIN.text, text)


def up_fluent(problem: Problem, atom: Atom) -> FNode:
    return problem.fluent(atom[0])(*[problem.object(a) for a in atom[1:]])


def up_action(problem: Problem, action: GroundAction) -> ActionInstance:
    return ActionInstance(problem.action(action.name), tuple(problem.object(a) for a in action.args))


def set_up_goal(problem: Problem, goal: Sequence[Literal]) -> None:
    problem.clear_goals()
    for lit in goal:
        f = up_fluent(problem, lit.atom)
        problem.add_goal(f if lit.positive else ups.Not(f))


def up_valid(problem: Problem, plan: Sequence[GroundAction]) -> bool:
    with ups.PlanValidator(name="sequential_plan_validator") as validator:
        result = validator.validate(problem, SequentialPlan([up_action(problem, a) for a in plan]))
    return result.status == ValidationResultStatus.VALID


class UpReplay:
    """UP's sequential simulator on one problem, and its states read back as our atom sets."""

    def __init__(self, problem: Problem, universe: list[tuple[FNode, Atom]] | None = None) -> None:
        self.problem = problem
        self.sim = ups.SequentialSimulator(problem=problem, name="sequential_simulator")
        # Every ground fluent has an initial value (PDDL's closed world), so these are all of them.
        self.universe = universe if universe is not None else [
            (f, (f.fluent().name, *[a.object().name for a in f.args])) for f in problem.initial_values]

    def atoms(self, state: State) -> frozenset[Atom]:
        return frozenset(atom for f, atom in self.universe if state.get_value(f).bool_constant_value())

    def starting_from(self, init: Iterable[Atom]) -> UpReplay:
        """The same objects with another initial state: cheaper than writing and parsing a problem.

        A fresh simulator is needed (not just a fresh UP state): UP's grounder replaces the
        fluents that no action changes by their initial values.
        """
        problem = self.problem.clone()
        for atom in init:
            problem.set_initial_value(up_fluent(problem, atom), True)
        return UpReplay(problem, self.universe)

    def run(self, plan: Sequence[GroundAction]) -> frozenset[Atom] | None:
        """The final atoms, or None when some step is not applicable for UP."""
        state = self.sim.get_initial_state()
        for a in plan:
            ai = up_action(self.problem, a)
            if not self.sim.is_applicable(state, ai):
                return None
            state = self.sim.apply(state, ai)
        return self.atoms(state)


# ---------------------------------------------------------------------------- the file parses


SMALL_OBJECTS = {
    "agent_0": "agent", "kitchen_1": "room", "table_2": "furniture", "cup_3": "container",
    "microwave_4": "device", "person_5": "person", "sink_6": "furniture",
}
SMALL_INIT = atoms("""
    (agent_at agent_0 kitchen_1) (handempty agent_0) (item_on_surface cup_3 table_2)
    (furniture_in_room table_2 kitchen_1) (furniture_in_room sink_6 kitchen_1)
    (device_in_room microwave_4 kitchen_1) (is_powerable microwave_4) (is_heating_device microwave_4)
    (can_be_opened microwave_4) (has_faucet sink_6) (person_at person_5 kitchen_1)
""")
SMALL_GOAL = [Literal(("is_heated", "cup_3")), Literal(("is_filled", "cup_3")),
              Literal(("p_holding", "person_5", "cup_3")), Literal(("is_open", "microwave_4"), False)]


def test_domain_parses_in_unified_planning() -> None:
    problem = up_problem(SMALL_OBJECTS, SMALL_INIT, SMALL_GOAL)
    assert len(problem.fluents) == 29
    assert len(problem.actions) == 24
    kind = problem.kind
    for feature in ("CONDITIONAL_EFFECTS", "FORALL_EFFECTS", "EXISTENTIAL_CONDITIONS",
                    "DISJUNCTIVE_CONDITIONS", "NEGATIVE_CONDITIONS", "EQUALITIES", "HIERARCHICAL_TYPING"):
        assert feature in kind.features, feature


def test_fast_downward_solves_a_small_problem(tmp_path: Path) -> None:
    """FD's translator accepts the file (axioms for the negated `exists` included) and LAMA plans."""
    driver = Path(str(resources.files("up_fast_downward").joinpath("downward", "fast-downward.py")))
    prob = tmp_path / "problem.pddl"
    prob.write_text(PlanningProblem.build(SMALL_OBJECTS, SMALL_INIT, SMALL_GOAL).to_pddl())
    plan_file = tmp_path / "plan"
    proc = subprocess.run(
        [sys.executable, str(driver), "--plan-file", str(plan_file), "--alias", "lama-first",
         str(domain_path()), str(prob)],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    plan = [act(line) for line in plan_file.read_text().splitlines() if line.startswith("(")]
    final, error = SIM.run(SymbolicState(SMALL_OBJECTS, SMALL_INIT), plan)
    assert error is None
    assert all(lit.holds(final.atoms) for lit in SMALL_GOAL)


# ---------------------------------------------------------------------------- the interface


PREDICATES = {
    "person_at": 2, "p_holding": 2, "agent_at": 2, "holding": 2, "handempty": 1,
    "item_on_surface": 2, "item_in_receptacle": 2, "furniture_in_room": 2, "device_in_room": 2,
    "next_to": 3, "can_only_place_one_object": 1, "can_be_moved": 1, "can_be_opened": 1,
    "is_open": 1, "is_cleaning_tool": 1, "is_clean": 1, "requires_water_to_clean": 1,
    "require_floor_cleaner": 1, "is_floor_cleaner": 1, "has_faucet": 1, "is_filled": 1,
    "can_dispense": 1, "is_powerable": 1, "is_powered_on": 1, "is_heating_device": 1,
    "is_heater": 1, "is_heated": 1, "is_light_on": 1, "is_receptacle": 1,
}
ACTIONS = {
    "navigate": 3, "pick_from_surface": 3, "pick_from_receptacle": 3, "place_on_surface": 3,
    "place_in_receptacle": 3, "place_next_to_surface": 4, "place_next_to_inside": 4, "open": 2,
    "close": 2, "power_on": 2, "power_off": 2, "light_on": 2, "fill_from_faucet": 3,
    "dispense_from_device": 3, "pour_into": 3, "fill_device_with_water": 2, "pour": 3,
    "clean_item_with_faucet": 3, "clean_item": 3, "clean_furniture": 3, "clean_room_floor": 3,
    "move_furniture_to_room": 4, "move_device_to_room": 4, "hand_over_to_person": 3,
}


def test_interface_predicates_and_actions() -> None:
    assert len(PREDICATES) == 29 and len(ACTIONS) == 24   # the published 28 and our is_receptacle
    assert {p: len(args) for p, args in DOMAIN.predicates.items()} == PREDICATES
    assert {a: len(s.parameters) for a, s in DOMAIN.actions.items()} == ACTIONS


# ---------------------------------------------------------------------------- one case per action

# One universe for all hand-made cases, so that UP parses it once.
OBJECTS = {
    "agent_0": "agent", "kitchen_1": "room", "bedroom_2": "room",
    "table_3": "furniture", "fridge_4": "furniture", "sink_5": "furniture", "chair_6": "furniture",
    "microwave_7": "device", "lamp_8": "device", "coffee_machine_9": "device", "kettle_10": "device",
    "oven_11": "device", "cup_12": "container", "mug_13": "container", "apple_14": "item",
    "sponge_15": "item", "mop_16": "item", "candle_17": "item", "person_18": "person",
}


@dataclass(frozen=True)
class Violation:
    """A change to a case's state (or action) that falsifies the named precondition conjunct."""

    conjunct: str
    add: str = ""
    remove: str = ""
    action: str | None = None


@dataclass(frozen=True)
class Case:
    """An action on a state where it applies, its exact adds/deletes, and ways to make it fail."""

    action: str
    before: str
    add: str
    delete: str
    violations: tuple[Violation, ...] = field(default=())

    @property
    def name(self) -> str:
        return act(self.action).name

    def state(self) -> SymbolicState:
        return SymbolicState(OBJECTS, atoms(self.before))

    def violated(self, v: Violation) -> tuple[SymbolicState, GroundAction]:
        state = SymbolicState(OBJECTS, (atoms(self.before) - atoms(v.remove)) | atoms(v.add))
        return state, act(v.action or self.action)


CASES = [
    Case("(navigate agent_0 kitchen_1 table_3)",
         before="(agent_at agent_0 kitchen_1) (handempty agent_0)",
         add="(agent_at agent_0 table_3)", delete="(agent_at agent_0 kitchen_1)",
         violations=(Violation("(not (= kitchen_1 kitchen_1))",
                               action="(navigate agent_0 kitchen_1 kitchen_1)"),
                     Violation("(agent_at agent_0 kitchen_1)", remove="(agent_at agent_0 kitchen_1)"))),
    Case("(pick_from_surface agent_0 apple_14 table_3)",
         before="""(agent_at agent_0 apple_14) (handempty agent_0) (item_on_surface apple_14 table_3)
                   (item_on_surface cup_12 table_3) (item_on_surface sponge_15 table_3)
                   (next_to apple_14 cup_12 table_3) (next_to sponge_15 apple_14 table_3)
                   (next_to cup_12 sponge_15 table_3)""",
         add="(holding agent_0 apple_14)",
         delete="""(handempty agent_0) (item_on_surface apple_14 table_3) (next_to apple_14 cup_12 table_3)
                   (next_to sponge_15 apple_14 table_3)""",
         violations=(Violation("(handempty agent_0)", remove="(handempty agent_0)"),
                     Violation("(item_on_surface apple_14 fridge_4)",
                               action="(pick_from_surface agent_0 apple_14 fridge_4)"))),
    Case("(pick_from_receptacle agent_0 apple_14 fridge_4)",
         before="""(agent_at agent_0 apple_14) (handempty agent_0) (item_in_receptacle apple_14 fridge_4)
                   (item_in_receptacle cup_12 fridge_4) (next_to apple_14 cup_12 fridge_4)
                   (can_be_opened fridge_4) (is_open fridge_4)""",
         add="(holding agent_0 apple_14)",
         delete="""(handempty agent_0) (item_in_receptacle apple_14 fridge_4)
                   (next_to apple_14 cup_12 fridge_4)""",
         violations=(Violation("(or (not (can_be_opened fridge_4)) (is_open fridge_4))",
                               remove="(is_open fridge_4)"),
                     Violation("(agent_at agent_0 apple_14)", remove="(agent_at agent_0 apple_14)",
                               add="(agent_at agent_0 fridge_4)"))),
    Case("(place_on_surface agent_0 apple_14 table_3)",
         before="(agent_at agent_0 table_3) (holding agent_0 apple_14) (item_on_surface cup_12 table_3)",
         add="(handempty agent_0) (item_on_surface apple_14 table_3)", delete="(holding agent_0 apple_14)",
         violations=(Violation("(or (not (can_only_place_one_object table_3)) "
                               "(not (exists (?x - physobj) (item_on_surface ?x table_3))))",
                               add="(can_only_place_one_object table_3)"),
                     Violation("(holding agent_0 apple_14)", remove="(holding agent_0 apple_14)",
                               add="(handempty agent_0)"))),
    Case("(place_in_receptacle agent_0 apple_14 fridge_4)",
         before="""(agent_at agent_0 fridge_4) (holding agent_0 apple_14) (can_be_opened fridge_4)
                   (is_open fridge_4) (is_receptacle fridge_4)""",
         add="(handempty agent_0) (item_in_receptacle apple_14 fridge_4)",
         delete="(holding agent_0 apple_14)",
         violations=(Violation("(or (not (can_be_opened fridge_4)) (is_open fridge_4))",
                               remove="(is_open fridge_4)"),
                     Violation("(is_receptacle fridge_4)", remove="(is_receptacle fridge_4)"),
                     Violation("(not (= cup_12 cup_12))",
                               add="(agent_at agent_0 cup_12) (holding agent_0 cup_12)",
                               action="(place_in_receptacle agent_0 cup_12 cup_12)"))),
    Case("(place_next_to_surface agent_0 apple_14 cup_12 table_3)",
         before="(agent_at agent_0 table_3) (holding agent_0 apple_14) (item_on_surface cup_12 table_3)",
         add="""(handempty agent_0) (item_on_surface apple_14 table_3) (next_to apple_14 cup_12 table_3)""",
         delete="(holding agent_0 apple_14)",
         violations=(Violation("(item_on_surface cup_12 table_3)", remove="(item_on_surface cup_12 table_3)"),
                     Violation("(not (can_only_place_one_object table_3))",
                               add="(can_only_place_one_object table_3)"))),
    Case("(place_next_to_inside agent_0 apple_14 cup_12 fridge_4)",
         before="""(agent_at agent_0 fridge_4) (holding agent_0 apple_14) (item_in_receptacle cup_12 fridge_4)
                   (can_be_opened fridge_4) (is_open fridge_4) (is_receptacle fridge_4)""",
         add="""(handempty agent_0) (item_in_receptacle apple_14 fridge_4)
                (next_to apple_14 cup_12 fridge_4)""",
         delete="(holding agent_0 apple_14)",
         violations=(Violation("(or (not (can_be_opened fridge_4)) (is_open fridge_4))",
                               remove="(is_open fridge_4)"),
                     Violation("(item_in_receptacle cup_12 fridge_4)",
                               remove="(item_in_receptacle cup_12 fridge_4)"))),
    Case("(open agent_0 fridge_4)",
         before="(agent_at agent_0 fridge_4) (handempty agent_0) (can_be_opened fridge_4)",
         add="(is_open fridge_4)", delete="",
         violations=(Violation("(handempty agent_0)", remove="(handempty agent_0)",
                               add="(holding agent_0 apple_14)"),
                     Violation("(not (is_open fridge_4))", add="(is_open fridge_4)"),
                     Violation("(can_be_opened fridge_4)", remove="(can_be_opened fridge_4)"))),
    Case("(close agent_0 fridge_4)",
         before="(agent_at agent_0 fridge_4) (handempty agent_0) (can_be_opened fridge_4) (is_open fridge_4)",
         add="", delete="(is_open fridge_4)",
         violations=(Violation("(is_open fridge_4)", remove="(is_open fridge_4)"),
                     Violation("(handempty agent_0)", remove="(handempty agent_0)"))),
    Case("(power_on agent_0 lamp_8)",
         before="(agent_at agent_0 lamp_8) (is_powerable lamp_8) (item_on_surface cup_12 lamp_8)",
         add="(is_powered_on lamp_8)", delete="",  # not a heating device: the cup stays cold
         violations=(Violation("(is_powerable lamp_8)", remove="(is_powerable lamp_8)"),
                     Violation("(not (is_powered_on lamp_8))", add="(is_powered_on lamp_8)"))),
    Case("(power_off agent_0 lamp_8)",
         before="(agent_at agent_0 lamp_8) (is_powerable lamp_8) (is_powered_on lamp_8) (is_light_on lamp_8)",
         add="", delete="(is_powered_on lamp_8) (is_light_on lamp_8)",
         violations=(Violation("(is_powered_on lamp_8)", remove="(is_powered_on lamp_8)"),)),
    Case("(light_on agent_0 candle_17)",
         before="(agent_at agent_0 candle_17) (is_heating_device candle_17)",
         add="(is_light_on candle_17)", delete="",
         violations=(Violation("(or (and (is_powerable candle_17) (is_powered_on candle_17)) "
                               "(and (not (is_powerable candle_17)) (is_heating_device candle_17)))",
                               remove="(is_heating_device candle_17)"),
                     Violation("(not (is_light_on candle_17))", add="(is_light_on candle_17)"))),
    Case("(fill_from_faucet agent_0 cup_12 sink_5)",
         before="(agent_at agent_0 sink_5) (holding agent_0 cup_12) (has_faucet sink_5)",
         add="(is_filled cup_12)", delete="",
         violations=(Violation("(has_faucet sink_5)", remove="(has_faucet sink_5)"),
                     Violation("(not (is_filled cup_12))", add="(is_filled cup_12)"))),
    Case("(dispense_from_device agent_0 coffee_machine_9 mug_13)",
         before="""(agent_at agent_0 coffee_machine_9) (holding agent_0 mug_13)
                   (can_dispense coffee_machine_9) (is_powerable coffee_machine_9)
                   (is_powered_on coffee_machine_9)""",
         add="(is_filled mug_13)", delete="",
         violations=(Violation("(or (not (is_powerable coffee_machine_9)) (is_powered_on coffee_machine_9))",
                               remove="(is_powered_on coffee_machine_9)"),
                     Violation("(can_dispense coffee_machine_9)", remove="(can_dispense coffee_machine_9)"))),
    Case("(pour_into agent_0 cup_12 kettle_10)",
         before="(agent_at agent_0 kettle_10) (holding agent_0 cup_12) (is_filled cup_12)",
         add="(is_filled kettle_10)", delete="(is_filled cup_12)",
         violations=(Violation("(is_filled cup_12)", remove="(is_filled cup_12)"),
                     Violation("(not (= cup_12 cup_12))", add="(agent_at agent_0 cup_12)",
                               action="(pour_into agent_0 cup_12 cup_12)"))),
    Case("(fill_device_with_water agent_0 kettle_10)",
         before="""(agent_at agent_0 kettle_10) (is_powerable kettle_10) (holding agent_0 cup_12)
                   (is_filled cup_12)""",
         add="(is_filled kettle_10)", delete="(is_filled cup_12)",
         violations=(Violation("(exists (?c - container) (and (holding agent_0 ?c) (is_filled ?c)))",
                               remove="(is_filled cup_12)"),
                     Violation("(not (is_filled kettle_10))", add="(is_filled kettle_10)"))),
    Case("(pour agent_0 cup_12 sink_5)",
         before="(agent_at agent_0 sink_5) (holding agent_0 cup_12) (is_filled cup_12) (has_faucet sink_5)",
         add="", delete="(is_filled cup_12)",
         violations=(Violation("(has_faucet sink_5)", remove="(has_faucet sink_5)"),)),
    Case("(clean_item_with_faucet agent_0 apple_14 sink_5)",
         before="(agent_at agent_0 sink_5) (holding agent_0 apple_14) (has_faucet sink_5)",
         add="(is_clean apple_14)", delete="",
         violations=(Violation("(not (is_clean apple_14))", add="(is_clean apple_14)"),
                     Violation("(holding agent_0 apple_14)", remove="(holding agent_0 apple_14)"))),
    Case("(clean_item agent_0 sponge_15 apple_14)",
         before="(agent_at agent_0 apple_14) (holding agent_0 sponge_15) (is_cleaning_tool sponge_15)",
         add="(is_clean apple_14)", delete="",
         violations=(Violation("(not (requires_water_to_clean apple_14))",
                               add="(requires_water_to_clean apple_14)"),
                     Violation("(is_cleaning_tool sponge_15)", remove="(is_cleaning_tool sponge_15)"))),
    Case("(clean_furniture agent_0 sponge_15 table_3)",
         before="(agent_at agent_0 table_3) (holding agent_0 sponge_15) (is_cleaning_tool sponge_15)",
         add="(is_clean table_3)", delete="",
         violations=(Violation("(is_cleaning_tool sponge_15)", remove="(is_cleaning_tool sponge_15)"),
                     Violation("(not (is_clean table_3))", add="(is_clean table_3)"))),
    Case("(clean_room_floor agent_0 mop_16 kitchen_1)",
         before="""(agent_at agent_0 kitchen_1) (holding agent_0 mop_16) (is_cleaning_tool mop_16)
                   (require_floor_cleaner kitchen_1) (is_floor_cleaner mop_16)""",
         add="(is_clean kitchen_1)", delete="",
         violations=(Violation("(or (not (require_floor_cleaner kitchen_1)) (is_floor_cleaner mop_16))",
                               remove="(is_floor_cleaner mop_16)"),
                     Violation("(not (is_clean kitchen_1))", add="(is_clean kitchen_1)"))),
    Case("(move_furniture_to_room agent_0 chair_6 kitchen_1 bedroom_2)",
         before="""(agent_at agent_0 chair_6) (handempty agent_0) (can_be_moved chair_6)
                   (furniture_in_room chair_6 kitchen_1)""",
         add="(furniture_in_room chair_6 bedroom_2)", delete="(furniture_in_room chair_6 kitchen_1)",
         violations=(Violation("(can_be_moved chair_6)", remove="(can_be_moved chair_6)"),
                     Violation("(not (= kitchen_1 kitchen_1))",
                               action="(move_furniture_to_room agent_0 chair_6 kitchen_1 kitchen_1)"))),
    Case("(move_device_to_room agent_0 lamp_8 kitchen_1 bedroom_2)",
         before="""(agent_at agent_0 lamp_8) (handempty agent_0) (can_be_moved lamp_8)
                   (device_in_room lamp_8 kitchen_1)""",
         add="(device_in_room lamp_8 bedroom_2)", delete="(device_in_room lamp_8 kitchen_1)",
         violations=(Violation("(device_in_room lamp_8 kitchen_1)",
                               remove="(device_in_room lamp_8 kitchen_1)"),
                     Violation("(handempty agent_0)", remove="(handempty agent_0)"))),
    Case("(hand_over_to_person agent_0 person_18 apple_14)",
         before="(agent_at agent_0 person_18) (holding agent_0 apple_14)",
         add="(handempty agent_0) (p_holding person_18 apple_14)", delete="(holding agent_0 apple_14)",
         violations=(Violation("(holding agent_0 apple_14)", remove="(holding agent_0 apple_14)"),
                     Violation("(agent_at agent_0 person_18)", remove="(agent_at agent_0 person_18)"))),
]


def test_every_action_has_a_case() -> None:
    assert sorted(c.name for c in CASES) == sorted(ACTIONS)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_action(case: Case) -> None:
    """The action applies, changes exactly the expected atoms, and each violation is named."""
    before = case.state()
    action = act(case.action)
    assert SIM.check(before, action) is None
    after = SIM.apply(before, action)
    assert after.atoms - before.atoms == atoms(case.add)
    assert before.atoms - after.atoms == atoms(case.delete)
    assert after.objects is before.objects
    assert case.violations
    for v in case.violations:
        state, bad = case.violated(v)
        assert SIM.check(state, bad) == f"precondition {v.conjunct} is false", v


@pytest.fixture(scope="module")
def up_universe() -> UpReplay:
    """The hand-made cases' objects, parsed by UP once; each case starts from its own state."""
    return UpReplay(up_problem(OBJECTS, set(), [Literal(("handempty", "agent_0"))]))


def test_action_cases_agree_with_unified_planning(up_universe: UpReplay) -> None:
    """UP's simulator gives the same successor on every case and rejects every violation."""
    for case in CASES:
        ours = SIM.apply(case.state(), act(case.action)).atoms
        assert up_universe.starting_from(case.state().atoms).run([act(case.action)]) == ours, case.name
        for v in case.violations:
            state, bad = case.violated(v)
            assert up_universe.starting_from(state.atoms).run([bad]) is None, (case.name, v)


# ---------------------------------------------------------------------------- the fixed defects


def test_place_in_receptacle_releases_the_object() -> None:
    state = SymbolicState(OBJECTS, atoms("(agent_at agent_0 fridge_4) (holding agent_0 apple_14) "
                                         "(is_receptacle fridge_4)"))
    after = SIM.apply(state, act("(place_in_receptacle agent_0 apple_14 fridge_4)"))
    assert not after.holds(("holding", "agent_0", "apple_14"))
    assert after.holds(("handempty", "agent_0"))
    assert after.holds(("item_in_receptacle", "apple_14", "fridge_4"))


def test_hand_over_to_person_releases_the_object() -> None:
    state = SymbolicState(OBJECTS, atoms("(agent_at agent_0 person_18) (holding agent_0 apple_14)"))
    after = SIM.apply(state, act("(hand_over_to_person agent_0 person_18 apple_14)"))
    assert not after.holds(("holding", "agent_0", "apple_14"))
    assert after.holds(("handempty", "agent_0"))
    assert after.holds(("p_holding", "person_18", "apple_14"))


def test_power_on_heating_device_heats_items_on_and_in_it() -> None:
    state = SymbolicState(OBJECTS, atoms("""
        (agent_at agent_0 microwave_7) (is_powerable microwave_7) (is_heating_device microwave_7)
        (item_in_receptacle cup_12 microwave_7) (item_on_surface mug_13 microwave_7)
        (item_on_surface apple_14 table_3)
        (is_powerable lamp_8) (item_on_surface sponge_15 lamp_8)"""))
    after = SIM.apply(state, act("(power_on agent_0 microwave_7)"))
    assert after.atoms - state.atoms == atoms(
        "(is_powered_on microwave_7) (is_heated cup_12) (is_heated mug_13)")
    # A device that is not a heating device heats nothing.
    state = state.with_atoms(state.atoms | atoms("(agent_at agent_0 lamp_8)"))
    assert SIM.apply(state, act("(power_on agent_0 lamp_8)")).atoms - state.atoms == atoms(
        "(is_powered_on lamp_8)")


@pytest.mark.parametrize("action, receptacle", [
    ("(place_on_surface agent_0 apple_14 microwave_7)", False),
    ("(place_in_receptacle agent_0 apple_14 microwave_7)", True),
    ("(place_next_to_surface agent_0 apple_14 cup_12 microwave_7)", False),
    ("(place_next_to_inside agent_0 apple_14 cup_12 microwave_7)", True),
])
def test_placing_on_or_in_a_powered_on_heating_device_heats_the_item(action: str, receptacle: bool) -> None:
    support = "item_in_receptacle" if receptacle else "item_on_surface"
    before = atoms(f"""(agent_at agent_0 microwave_7) (holding agent_0 apple_14)
                       (is_heating_device microwave_7) (is_powerable microwave_7) (is_receptacle microwave_7)
                       ({support} cup_12 microwave_7)""")
    on = SymbolicState(OBJECTS, before | atoms("(is_powered_on microwave_7)"))
    assert SIM.apply(on, act(action)).holds(("is_heated", "apple_14"))
    off = SymbolicState(OBJECTS, before)
    assert not SIM.apply(off, act(action)).holds(("is_heated", "apple_14"))


def test_power_on_heater_heats_the_heater_itself() -> None:
    state = SymbolicState(OBJECTS, atoms(
        "(agent_at agent_0 oven_11) (is_powerable oven_11) (is_heater oven_11)"))
    after = SIM.apply(state, act("(power_on agent_0 oven_11)"))
    assert after.atoms - state.atoms == atoms("(is_powered_on oven_11) (is_heated oven_11)")
    # Only heaters heat themselves.
    state = SymbolicState(OBJECTS, atoms("(agent_at agent_0 lamp_8) (is_powerable lamp_8)"))
    assert not SIM.apply(state, act("(power_on agent_0 lamp_8)")).holds(("is_heated", "lamp_8"))


def test_a_lamp_is_lit_only_while_switched_on_and_power_off_puts_it_out() -> None:
    off = SymbolicState(OBJECTS, atoms("(agent_at agent_0 lamp_8) (is_powerable lamp_8)"))
    assert SIM.check(off, act("(light_on agent_0 lamp_8)")) is not None
    on = SIM.apply(off, act("(power_on agent_0 lamp_8)"))
    lit = SIM.apply(on, act("(light_on agent_0 lamp_8)"))
    assert lit.holds(("is_light_on", "lamp_8"))
    dark = SIM.apply(lit, act("(power_off agent_0 lamp_8)"))
    assert not dark.holds(("is_light_on", "lamp_8")) and not dark.holds(("is_powered_on", "lamp_8"))


@pytest.mark.parametrize("pick, support", [("pick_from_surface", "item_on_surface"),
                                           ("pick_from_receptacle", "item_in_receptacle")])
def test_pick_clears_next_to_in_both_directions(pick: str, support: str) -> None:
    state = SymbolicState(OBJECTS, atoms(f"""
        (agent_at agent_0 apple_14) (handempty agent_0) ({support} apple_14 table_3)
        (next_to apple_14 cup_12 table_3) (next_to mug_13 apple_14 table_3)
        (next_to cup_12 mug_13 table_3)"""))
    after = SIM.apply(state, act(f"({pick} agent_0 apple_14 table_3)"))
    assert not any(a[0] == "next_to" and "apple_14" in a for a in after.atoms)
    assert after.holds(("next_to", "cup_12", "mug_13", "table_3"))


def test_can_only_place_one_object_blocks_a_second_item() -> None:
    state = SymbolicState(OBJECTS, atoms("""
        (agent_at agent_0 table_3) (holding agent_0 apple_14) (can_only_place_one_object table_3)"""))
    state = SIM.apply(state, act("(place_on_surface agent_0 apple_14 table_3)"))
    state = state.with_atoms(state.atoms - atoms("(handempty agent_0)") | atoms("(holding agent_0 cup_12)"))
    with pytest.raises(ActionNotApplicable, match="can_only_place_one_object table_3"):
        SIM.apply(state, act("(place_on_surface agent_0 cup_12 table_3)"))
    assert SIM.check(state, act("(place_next_to_surface agent_0 cup_12 apple_14 table_3)")) == (
        "precondition (not (can_only_place_one_object table_3)) is false")
    # Whatever is on it counts, also something that is not an item.
    state = state.with_atoms(state.atoms - atoms("(item_on_surface apple_14 table_3)")
                             | atoms("(item_on_surface lamp_8 table_3)"))
    assert SIM.check(state, act("(place_on_surface agent_0 cup_12 table_3)")) is not None


# ---------------------------------------------------------------------------- simulator API


def test_malformed_actions_are_rejected_with_a_reason() -> None:
    state = SymbolicState(OBJECTS, atoms(
        "(agent_at agent_0 sink_5) (holding agent_0 cup_12) (has_faucet sink_5)"))
    assert SIM.check(state, act("(fly agent_0 sink_5)")) == "unknown action 'fly'"
    assert SIM.check(state, act("(fill_from_faucet agent_0 cup_12)")).startswith("wrong number of arguments")
    assert SIM.check(state, act("(fill_from_faucet agent_0 apple_14 sink_5)")) == (
        "argument apple_14 is an item, but ?c must be a container")
    assert SIM.check(state, act("(fill_from_faucet agent_0 cup_12 kitchen_1)")) == (
        "argument kitchen_1 is a room, but ?f must be a thing")
    assert SIM.check(state, act("(fill_from_faucet agent_0 x cup_12)")) == "unknown object 'x'"
    with pytest.raises(ActionNotApplicable, match="unknown action"):
        SIM.apply(state, act("(fly agent_0)"))


def test_run_stops_at_the_first_failing_step() -> None:
    state = SymbolicState(OBJECTS, atoms("(agent_at agent_0 kitchen_1) (handempty agent_0) "
                                         "(item_on_surface apple_14 table_3)"))
    plan = [act("(navigate agent_0 kitchen_1 apple_14)"), act("(pick_from_surface agent_0 apple_14 table_3)"),
            act("(pick_from_surface agent_0 apple_14 table_3)"), act("(navigate agent_0 apple_14 table_3)")]
    final, error = SIM.run(state, plan)
    assert error == StepError(2, "(pick_from_surface agent_0 apple_14 table_3)",
                              "precondition (handempty agent_0) is false")
    assert final == SIM.run(state, plan[:2])[0]
    assert final.holds(("holding", "agent_0", "apple_14"))
    assert SIM.run(state, [])[0] == state


def test_add_wins_over_delete_like_fast_downward_and_unified_planning(up_universe: UpReplay) -> None:
    """fill_device_with_water on a held (empty) powerable container, while another full one is held.

    The forall deletes `is_filled` of every held container, the device among them, and the
    action adds it for the device: the add wins (FD's semantics; UP resolves the Boolean
    conflict as "add after delete" too).
    """
    state = SymbolicState(OBJECTS, atoms("""
        (agent_at agent_0 mug_13) (is_powerable mug_13) (holding agent_0 mug_13)
        (holding agent_0 cup_12) (is_filled cup_12)"""))
    action = act("(fill_device_with_water agent_0 mug_13)")
    after = SIM.apply(state, action)
    assert after.holds(("is_filled", "mug_13")) and not after.holds(("is_filled", "cup_12"))
    assert up_universe.starting_from(state.atoms).run([action]) == after.atoms


def test_quantifiers_give_the_same_result_whether_bound_from_atoms_or_objects() -> None:
    """Many unrelated atoms make the simulator loop over objects instead of atoms: same effects."""
    base = atoms("""(agent_at agent_0 apple_14) (handempty agent_0) (item_on_surface apple_14 table_3)
                    (next_to apple_14 cup_12 table_3) (next_to mug_13 apple_14 table_3)
                    (item_on_surface cup_12 table_3) (next_to cup_12 mug_13 table_3)""")
    padding = frozenset(("person_at", "person_18", f"nowhere_{i}") for i in range(2000))
    pick = act("(pick_from_surface agent_0 apple_14 table_3)")
    small = SIM.apply(SymbolicState(OBJECTS, base), pick).atoms
    large = SIM.apply(SymbolicState(OBJECTS, base | padding), pick).atoms
    assert large - padding == small
    assert not any(a[0] == "next_to" and "apple_14" in a for a in small)
    full = atoms("(item_on_surface cup_12 table_3) (agent_at agent_0 table_3) (holding agent_0 apple_14) "
                 "(can_only_place_one_object table_3)")
    place = act("(place_on_surface agent_0 apple_14 table_3)")
    assert SIM.check(SymbolicState(OBJECTS, full), place) is not None
    assert SIM.check(SymbolicState(OBJECTS, full | padding), place) is not None
    emptied = full - atoms("(item_on_surface cup_12 table_3)")
    assert SIM.check(SymbolicState(OBJECTS, emptied), place) is None
    assert SIM.check(SymbolicState(OBJECTS, emptied | padding), place) is None


def brute_force_applicable(state: SymbolicState) -> list[GroundAction]:
    """Every type-correct grounding, filtered by `check`: the reference for `applicable_actions`."""
    out = []
    for name, schema in sorted(DOMAIN.actions.items()):
        domains = [objects_of_type(state.objects, typ) for _, typ in schema.parameters]
        for args in itertools.product(*domains):
            a = GroundAction(name, args)
            if SIM.check(state, a) is None:
                out.append(a)
    return out


@pytest.mark.parametrize("seed", range(8))
def test_applicable_actions_matches_brute_force(seed: int) -> None:
    rng = random.Random(seed)
    state = random_state(rng)
    for _ in range(6):
        applicable = SIM.applicable_actions(state)
        assert applicable == brute_force_applicable(state)
        state = SIM.apply(state, rng.choice(applicable))


# ---------------------------------------------------------------------------- random cross-check

FURNITURE_FLAGS = ("can_be_opened", "is_open", "has_faucet", "can_only_place_one_object", "can_be_moved",
                   "is_powerable", "is_powered_on", "is_heating_device", "is_heater", "can_dispense",
                   "is_clean", "is_filled", "is_light_on", "is_heated")
ITEM_FLAGS = ("is_cleaning_tool", "is_clean", "requires_water_to_clean", "is_floor_cleaner", "is_filled",
              "is_heated", "can_be_opened", "is_open", "is_powerable", "is_powered_on", "has_faucet",
              "can_dispense", "is_heating_device", "is_heater", "can_only_place_one_object")
ROOM_FLAGS = ("is_clean", "require_floor_cleaner", "is_light_on")


def random_state(rng: random.Random) -> SymbolicState:
    """A few rooms, furniture and devices with random capabilities, items on/in them, agent, person."""
    objects: dict[str, str] = {"agent_0": "agent", "person_1": "person"}
    counts = {"room": rng.randint(1, 2), "furniture": rng.randint(2, 3), "device": rng.randint(1, 2),
              "item": rng.randint(1, 3), "container": rng.randint(1, 2)}
    n = 2
    for typ, k in counts.items():
        for _ in range(k):
            objects[f"{typ}_{n}"] = typ
            n += 1
    of = {t: [o for o, ot in objects.items() if ot == t] for t in counts}
    init: set[Atom] = {("person_at", "person_1", rng.choice(of["room"]))}
    for r in of["room"]:
        init |= {(flag, r) for flag in ROOM_FLAGS if rng.random() < 0.3}
    for f in of["furniture"] + of["device"]:
        kind = "furniture_in_room" if objects[f] == "furniture" else "device_in_room"
        init.add((kind, f, rng.choice(of["room"])))
        init |= {(flag, f) for flag in FURNITURE_FLAGS if rng.random() < 0.35}
    holding: str | None = None
    placed: dict[tuple[str, str], list[str]] = {}
    for x in of["item"] + of["container"]:
        init |= {(flag, x) for flag in ITEM_FLAGS if rng.random() < 0.25}
        roll = rng.random()
        supports = [s for s in of["furniture"] + of["device"] + of["container"] if s != x]
        if roll < 0.3 and holding is None:
            holding = x
            init.add(("holding", "agent_0", x))
        elif roll < 0.35:
            init.add(("p_holding", "person_1", x))
        else:
            rel = "item_on_surface" if roll < 0.7 else "item_in_receptacle"
            s = rng.choice(supports)
            init.add((rel, x, s))
            placed.setdefault((rel, s), []).append(x)
    for (_, s), xs in placed.items():
        for a in xs:
            for b in xs:
                if a != b and rng.random() < 0.4:
                    init.add(("next_to", a, b, s))
    if holding is None:
        init.add(("handempty", "agent_0"))
    locations = sorted(o for o in objects if o != "agent_0")
    init.add(("agent_at", "agent_0", rng.choice(locations)))
    return SymbolicState(objects, frozenset(init))


def random_walk(rng: random.Random, state: SymbolicState, length: int) -> list[GroundAction]:
    """Applicable actions chosen at random: mostly an action name first, then one of its groundings,
    so that rare actions get their turn (most groundings navigate, many light or power things)."""
    plan: list[GroundAction] = []
    for _ in range(length):
        actions = SIM.applicable_actions(state)
        if not actions:
            break
        names = sorted({a.name for a in actions} - {"navigate"})
        if names and rng.random() < 0.75:
            name = rng.choice(names)
            a = rng.choice([a for a in actions if a.name == name])
        else:
            a = rng.choice(actions)
        plan.append(a)
        state = SIM.apply(state, a)
    return plan


def random_grounding(rng: random.Random, objects: Mapping[str, str]) -> GroundAction:
    name = rng.choice(sorted(DOMAIN.actions))
    return GroundAction(name, tuple(rng.choice(objects_of_type(objects, typ))
                                    for _, typ in DOMAIN.actions[name].parameters))


def mutate(rng: random.Random, state: SymbolicState, plan: list[GroundAction]) -> list[GroundAction]:
    """Drop, swap or insert a step (an inserted step is random, or applicable where it goes)."""
    plan = list(plan)
    kind = rng.choice(("drop", "swap", "insert") if len(plan) > 1 else ("drop", "insert"))
    if kind == "drop":
        del plan[rng.randrange(len(plan))]
    elif kind == "swap":
        i, j = rng.sample(range(len(plan)), 2)
        plan[i], plan[j] = plan[j], plan[i]
    else:
        pos = rng.randint(0, len(plan))
        reached, error = SIM.run(state, plan[:pos])
        applicable = SIM.applicable_actions(reached) if error is None else []
        if applicable and rng.random() < 0.5:
            plan.insert(pos, rng.choice(applicable))
        else:
            plan.insert(pos, random_grounding(rng, state.objects))
    return plan


def changed_goal(before: SymbolicState, after: SymbolicState) -> list[Literal]:
    """The atoms a plan changed, as goal literals; a true atom when nothing changed."""
    goal = [Literal(a) for a in sorted(after.atoms - before.atoms)]
    goal += [Literal(a, False) for a in sorted(before.atoms - after.atoms)]
    return goal or [Literal(min(after.atoms))]


def ours_valid(state: SymbolicState, plan: Sequence[GroundAction], goal: Sequence[Literal]) -> bool:
    final, error = SIM.run(state, plan)
    return error is None and all(lit.holds(final.atoms) for lit in goal)


def cross_check(seed: int, n_states: int, walks_per_state: int) -> int:
    """Random walks must be valid for UP with identical final states; mutants must agree on validity."""
    rng = random.Random(seed)
    n_plans = 0
    for _ in range(n_states):
        state = random_state(rng)
        walks = [random_walk(rng, state, rng.randint(1, 15)) for _ in range(walks_per_state)]
        first_final, _ = SIM.run(state, walks[0])
        problem = up_problem(state.objects, state.atoms, changed_goal(state, first_final))
        replay = UpReplay(problem)
        assert replay.atoms(replay.sim.get_initial_state()) == state.atoms
        for plan in walks:
            final, error = SIM.run(state, plan)
            assert error is None
            goal = changed_goal(state, final)
            set_up_goal(problem, goal)
            pddl = PlanningProblem.build(dict(state.objects), state.atoms, goal).to_pddl()
            context = f"\n{pddl}\nplan: " + " ".join(map(str, plan))
            assert up_valid(problem, plan), context
            up_final = replay.run(plan)
            assert up_final == final.atoms, (context, up_final and sorted(up_final ^ final.atoms))
            mutant = mutate(rng, state, plan)
            context += "\nmutant: " + " ".join(map(str, mutant))
            assert up_valid(problem, mutant) == ours_valid(state, mutant, goal), context
            mutant_final, error = SIM.run(state, mutant)
            assert replay.run(mutant) == (mutant_final.atoms if error is None else None), context
            n_plans += 1
    return n_plans


def test_random_walks_agree_with_unified_planning() -> None:
    assert cross_check(seed=1, n_states=10, walks_per_state=10) == 100


@pytest.mark.slow
def test_random_walks_agree_with_unified_planning_many() -> None:
    assert cross_check(seed=2, n_states=100, walks_per_state=10) == 1000
