"""The household skills (skills/household.py) on the coffee house.

Each skill gets a success case, checked against the domain with `check_transition` on the
observed states before and after, and failure cases that leave the store and the physics
as they were. Capabilities the coffee scene lacks (a movable table, a floor cleaner, a
candle) are set in the state store, which is where the skills read them from.
"""

from __future__ import annotations

import math

import pybullet as p
import pytest

from planner.atoms import GroundAction
from planner.simulator import Simulator
from scenes.geometry import RoomPlan
from scenes.layout import spawn_point
from skills.base import ExecutionContext, SkillResult
from skills.check import check_transition, observe
from skills.dispatch import run_action
from skills.geometry_helpers import in_contact
from skills.household import PERSON_RADIUS, ensure_person_body, person_grasps
from skills.robot import static_bodies


def act(ctx: ExecutionContext, text: str) -> SkillResult:
    """Run an action through the dispatcher (agent record synced), as the executor does."""
    return run_action(ctx, GroundAction.parse(text))


def checked(ctx: ExecutionContext, text: str) -> SkillResult:
    """`act`, asserting success and that the observed transition is the domain's."""
    before = observe(ctx)
    result = act(ctx, text)
    assert result.ok, result.reason
    check = check_transition(before, GroundAction.parse(text), observe(ctx), Simulator())
    assert check.ok, (check.missing, check.unexpected, check.error)
    return result


def go(ctx: ExecutionContext, target: str) -> None:
    res = act(ctx, f"(navigate agent_0 {ctx.agent.location} {target})")
    assert res.ok, res.reason


def hold(ctx: ExecutionContext, obj: str, support: str) -> None:
    go(ctx, obj)
    res = act(ctx, f"(pick_from_surface agent_0 {obj} {support})")
    assert res.ok, res.reason


def states(ctx: ExecutionContext, name: str) -> dict[str, bool]:
    return ctx.world.states[name]


def n_constraints(ctx: ExecutionContext) -> int:
    return p.getNumConstraints(physicsClientId=ctx.world.client)


def pos(ctx: ExecutionContext, name: str) -> tuple[float, float, float]:
    return ctx.world.pose(name)[0]


# ---------------------------------------------------------------------- light
def test_light_on_lamp_and_candle(ctx: ExecutionContext) -> None:
    res = act(ctx, "(light_on agent_0 floor_lamp_8)")
    assert not res.ok and "out of reach" in res.reason
    go(ctx, "floor_lamp_8")
    res = act(ctx, "(light_on agent_0 floor_lamp_8)")
    assert not res.ok and res.reason == "floor_lamp_8 is not powered on"
    assert "is_light_on" not in states(ctx, "floor_lamp_8")
    assert act(ctx, "(power_on agent_0 floor_lamp_8)").ok
    pose = ctx.robot.pose()
    checked(ctx, "(light_on agent_0 floor_lamp_8)")
    assert states(ctx, "floor_lamp_8")["is_light_on"] is True
    assert ctx.robot.pose() == pose
    # A candle: a heating device without power.
    go(ctx, "table_lamp_15")
    states(ctx, "table_lamp_15").update(is_powerable=False, is_heating_device=True)
    checked(ctx, "(light_on agent_0 table_lamp_15)")
    assert states(ctx, "table_lamp_15")["is_light_on"] is True
    res = act(ctx, "(light_on agent_0 coffee_table_9)")
    assert not res.ok and "cannot be lit" in res.reason
    assert "is_light_on" not in states(ctx, "coffee_table_9")


# ---------------------------------------------------------------------- liquids
def test_fill_from_faucet(ctx: ExecutionContext) -> None:
    go(ctx, "sink_6")
    res = act(ctx, "(fill_from_faucet agent_0 mug_12 sink_6)")
    assert not res.ok and "not holding mug_12" in res.reason
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(fill_from_faucet agent_0 mug_12 sink_6)")
    assert not res.ok and "out of reach" in res.reason
    assert "is_filled" not in states(ctx, "mug_12")
    go(ctx, "sink_6")
    res = act(ctx, "(fill_from_faucet agent_0 mug_12 refrigerator_5)")
    assert not res.ok and res.reason == "refrigerator_5 has no faucet"
    n = n_constraints(ctx)
    checked(ctx, "(fill_from_faucet agent_0 mug_12 sink_6)")
    assert states(ctx, "mug_12")["is_filled"] is True
    assert ctx.robot.held == "mug_12" and n_constraints(ctx) == n


def test_dispense_from_device_needs_power(ctx: ExecutionContext) -> None:
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(dispense_from_device agent_0 coffee_maker_13 mug_12)")
    assert not res.ok and res.reason == "coffee_maker_13 is not powered on"
    res = act(ctx, "(dispense_from_device agent_0 kitchen_counter_4 mug_12)")
    assert not res.ok and res.reason == "kitchen_counter_4 cannot dispense"
    assert "is_filled" not in states(ctx, "mug_12")
    go(ctx, "coffee_maker_13")
    assert act(ctx, "(power_on agent_0 coffee_maker_13)").ok
    checked(ctx, "(dispense_from_device agent_0 coffee_maker_13 mug_12)")
    assert states(ctx, "mug_12")["is_filled"] is True
    assert ctx.robot.held == "mug_12"
    assert in_contact(ctx, "coffee_maker_13", "kitchen_counter_4")


def test_pour_into_moves_the_liquid(ctx: ExecutionContext) -> None:
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(pour_into agent_0 mug_12 coffee_maker_13)")
    assert not res.ok and res.reason == "mug_12 is empty"
    assert "is_filled" not in states(ctx, "coffee_maker_13")
    states(ctx, "mug_12")["is_filled"] = True
    res = act(ctx, "(pour_into agent_0 mug_12 coffee_table_9)")
    assert not res.ok and "out of reach" in res.reason
    go(ctx, "coffee_maker_13")
    checked(ctx, "(pour_into agent_0 mug_12 coffee_maker_13)")
    assert states(ctx, "mug_12")["is_filled"] is False
    assert states(ctx, "coffee_maker_13")["is_filled"] is True
    assert ctx.robot.held == "mug_12"


def test_pour_empties_into_a_sink(ctx: ExecutionContext) -> None:
    hold(ctx, "mug_12", "kitchen_counter_4")
    states(ctx, "mug_12")["is_filled"] = True
    res = act(ctx, "(pour agent_0 mug_12 kitchen_counter_4)")
    assert not res.ok and res.reason == "kitchen_counter_4 has no faucet to pour into"
    assert states(ctx, "mug_12")["is_filled"] is True
    go(ctx, "sink_6")
    checked(ctx, "(pour agent_0 mug_12 sink_6)")
    assert states(ctx, "mug_12")["is_filled"] is False
    assert "is_filled" not in states(ctx, "sink_6")


def test_fill_device_with_water(ctx: ExecutionContext) -> None:
    go(ctx, "coffee_maker_13")
    res = act(ctx, "(fill_device_with_water agent_0 coffee_maker_13)")
    assert not res.ok and res.reason == "holding nothing to fill from"
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(fill_device_with_water agent_0 coffee_maker_13)")
    assert not res.ok and res.reason == "mug_12 is empty"
    states(ctx, "mug_12")["is_filled"] = True
    res = act(ctx, "(fill_device_with_water agent_0 kitchen_counter_4)")
    assert not res.ok and "not powerable" in res.reason
    go(ctx, "coffee_maker_13")
    checked(ctx, "(fill_device_with_water agent_0 coffee_maker_13)")
    assert states(ctx, "coffee_maker_13")["is_filled"] is True
    assert states(ctx, "mug_12")["is_filled"] is False


# ---------------------------------------------------------------------- cleaning
def test_clean_item_with_faucet(ctx: ExecutionContext) -> None:
    states(ctx, "mug_12")["is_clean"] = False
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(clean_item_with_faucet agent_0 mug_12 sink_6)")
    assert not res.ok and "out of reach" in res.reason
    res = act(ctx, "(clean_item_with_faucet agent_0 mug_12 kitchen_counter_4)")
    assert not res.ok and res.reason == "kitchen_counter_4 has no faucet"
    assert states(ctx, "mug_12")["is_clean"] is False
    go(ctx, "sink_6")
    checked(ctx, "(clean_item_with_faucet agent_0 mug_12 sink_6)")
    assert states(ctx, "mug_12")["is_clean"] is True


def test_clean_item_with_a_tool(ctx: ExecutionContext) -> None:
    states(ctx, "coffee_maker_13")["is_clean"] = False
    states(ctx, "mug_12")["is_clean"] = False
    hold(ctx, "dish_sponge_17", "sink_6")
    res = act(ctx, "(clean_item agent_0 dish_sponge_17 coffee_maker_13)")
    assert not res.ok and "out of reach" in res.reason
    go(ctx, "coffee_maker_13")
    res = act(ctx, "(clean_item agent_0 dish_sponge_17 mug_12)")
    assert not res.ok and res.reason == "mug_12 requires water to clean (use a faucet)"
    assert states(ctx, "mug_12")["is_clean"] is False
    checked(ctx, "(clean_item agent_0 dish_sponge_17 coffee_maker_13)")
    assert states(ctx, "coffee_maker_13")["is_clean"] is True
    assert ctx.robot.held == "dish_sponge_17"


def test_clean_item_needs_a_cleaning_tool(ctx: ExecutionContext) -> None:
    states(ctx, "coffee_maker_13")["is_clean"] = False
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(clean_item agent_0 mug_12 coffee_maker_13)")
    assert not res.ok and res.reason == "mug_12 is not a cleaning tool"
    assert states(ctx, "coffee_maker_13")["is_clean"] is False


def test_clean_furniture(ctx: ExecutionContext) -> None:
    go(ctx, "coffee_table_9")
    res = act(ctx, "(clean_furniture agent_0 dish_sponge_17 coffee_table_9)")
    assert not res.ok and "not holding dish_sponge_17" in res.reason
    hold(ctx, "dish_sponge_17", "sink_6")
    res = act(ctx, "(clean_furniture agent_0 dish_sponge_17 coffee_table_9)")
    assert not res.ok and "out of reach" in res.reason
    assert states(ctx, "coffee_table_9")["is_clean"] is False
    go(ctx, "coffee_table_9")
    checked(ctx, "(clean_furniture agent_0 dish_sponge_17 coffee_table_9)")
    assert states(ctx, "coffee_table_9")["is_clean"] is True


def test_clean_room_floor(ctx: ExecutionContext) -> None:
    hold(ctx, "dish_sponge_17", "sink_6")
    res = act(ctx, "(clean_room_floor agent_0 dish_sponge_17 living_room_2)")
    assert not res.ok and "is not inside living_room_2" in res.reason
    go(ctx, "living_room_2")
    x, y, _ = ctx.robot.pose()
    room = next(r for r in ctx.world.layout.rooms if r.name == "living_room_2")
    assert room.contains(x, y)
    res = act(ctx, "(clean_room_floor agent_0 dish_sponge_17 living_room_2)")
    assert not res.ok and "requires a floor cleaner" in res.reason
    assert states(ctx, "living_room_2")["is_clean"] is False
    states(ctx, "dish_sponge_17")["is_floor_cleaner"] = True
    checked(ctx, "(clean_room_floor agent_0 dish_sponge_17 living_room_2)")
    assert states(ctx, "living_room_2")["is_clean"] is True


# ---------------------------------------------------------------------- the person
def test_hand_over_to_person(ctx: ExecutionContext) -> None:
    world = ctx.world
    hold(ctx, "mug_12", "kitchen_counter_4")
    res = act(ctx, "(hand_over_to_person agent_0 person_0 mug_12)")
    assert not res.ok and "person_0 is out of reach" in res.reason
    assert ctx.robot.held == "mug_12" and world.persons[0].held == ()
    n = n_constraints(ctx)
    go(ctx, "person_0")
    checked(ctx, "(hand_over_to_person agent_0 person_0 mug_12)")
    body = world.bodies["person_0"]
    assert ensure_person_body(ctx, "person_0") == body          # created once
    (px, py, _), _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
    assert (px, py) == pytest.approx(spawn_point(world.layout, world.graph, "person_0"))
    assert ctx.robot.held is None and ctx.agent.held == ()
    assert world.persons[0].held == ("mug_12",)
    assert n_constraints(ctx) == n            # the robot's grasp went, the person's came
    grasps = person_grasps(ctx, "person_0")
    assert list(grasps) == ["mug_12"]
    uid = grasps["mug_12"]
    info = p.getConstraintInfo(uid, physicsClientId=world.client)
    assert info[0] == body and info[2] == world.bodies["mug_12"] and info[4] == p.JOINT_FIXED
    at_hand = pos(ctx, "mug_12")
    world.step(240)                           # the constraint holds it against gravity
    assert pos(ctx, "mug_12") == pytest.approx(at_hand, abs=0.01)
    assert at_hand[2] == pytest.approx(1.0, abs=0.01)
    assert math.hypot(at_hand[0] - px, at_hand[1] - py) > PERSON_RADIUS
    state = observe(ctx)
    assert ("p_holding", "person_0", "mug_12") in state.atoms
    assert not any(a[0] in ("item_on_surface", "item_in_receptacle") and a[1] == "mug_12" for a in state.atoms)
    assert ctx.robot.collision() is None


def test_hand_over_failures(ctx: ExecutionContext) -> None:
    go(ctx, "person_0")
    res = act(ctx, "(hand_over_to_person agent_0 person_0 mug_12)")
    assert not res.ok and "not holding mug_12" in res.reason
    res = act(ctx, "(hand_over_to_person agent_0 nobody_9 mug_12)")
    assert not res.ok and "not a person" in res.reason
    assert ctx.world.persons[0].held == ()


def test_a_person_can_be_handed_a_second_object(ctx: ExecutionContext) -> None:
    world = ctx.world
    hold(ctx, "mug_12", "kitchen_counter_4")
    go(ctx, "person_0")
    checked(ctx, "(hand_over_to_person agent_0 person_0 mug_12)")
    hold(ctx, "dish_sponge_17", "sink_6")
    go(ctx, "person_0")
    checked(ctx, "(hand_over_to_person agent_0 person_0 dish_sponge_17)")
    assert world.persons[0].held == ("mug_12", "dish_sponge_17")
    assert set(person_grasps(ctx, "person_0")) == {"mug_12", "dish_sponge_17"}
    world.step(240)
    mug, sponge = pos(ctx, "mug_12"), pos(ctx, "dish_sponge_17")
    assert mug[2] == pytest.approx(1.0, abs=0.01) and sponge[2] == pytest.approx(1.0, abs=0.01)
    lo_m, hi_m = p.getAABB(world.bodies["mug_12"], physicsClientId=world.client)
    lo_s, hi_s = p.getAABB(world.bodies["dish_sponge_17"], physicsClientId=world.client)
    assert any(hi_m[k] <= lo_s[k] + 1e-3 or hi_s[k] <= lo_m[k] + 1e-3 for k in (0, 1))   # side by side
    atoms = observe(ctx).atoms
    assert {("p_holding", "person_0", "mug_12"), ("p_holding", "person_0", "dish_sponge_17")} <= atoms


def test_person_body_refuses_an_occupied_spawn_point(ctx: ExecutionContext) -> None:
    world = ctx.world
    x, y = spawn_point(world.layout, world.graph, "person_0")
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=(0.2, 0.2, 0.5), physicsClientId=world.client)
    p.createMultiBody(0.0, shape, -1, (x, y, 0.5), physicsClientId=world.client)
    n = p.getNumBodies(physicsClientId=world.client)
    with pytest.raises(ValueError, match="no room for person_0"):
        ensure_person_body(ctx, "person_0")
    assert "person_0" not in world.bodies and p.getNumBodies(physicsClientId=world.client) == n


# ---------------------------------------------------------------------- rearranging
def _room(ctx: ExecutionContext, name: str) -> RoomPlan:
    return next(r for r in ctx.world.layout.rooms if r.name == name)


def test_move_furniture_to_room_carries_what_is_on_it(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "coffee_table_9")
    res = act(ctx, "(move_furniture_to_room agent_0 coffee_table_9 living_room_2 bedroom_3)")
    assert not res.ok and res.reason == "coffee_table_9 cannot be moved"
    states(ctx, "coffee_table_9")["can_be_moved"] = True
    table0, lamp0 = pos(ctx, "coffee_table_9"), pos(ctx, "table_lamp_15")
    pose = ctx.robot.pose()
    checked(ctx, "(move_furniture_to_room agent_0 coffee_table_9 living_room_2 bedroom_3)")
    table1, lamp1 = pos(ctx, "coffee_table_9"), pos(ctx, "table_lamp_15")
    assert _room(ctx, "bedroom_3").contains(table1[0], table1[1])
    assert table1[2] == pytest.approx(table0[2])
    # The lamp travelled with the table and still stands on it.
    assert lamp1[0] - lamp0[0] == pytest.approx(table1[0] - table0[0], abs=0.01)
    assert lamp1[1] - lamp0[1] == pytest.approx(table1[1] - table0[1], abs=0.01)
    assert in_contact(ctx, "table_lamp_15", "coffee_table_9")
    assert world.layout.furniture["coffee_table_9"].room == "bedroom_3"
    assert world.layout.furniture["coffee_table_9"].body.x == pytest.approx(table1[0])
    assert ctx.robot.pose() == pose
    # It overlaps nothing static in its new place, and the robot can drive back to it.
    body = world.bodies["coffee_table_9"]
    for s in static_bodies(world, exclude=[body]):
        assert not p.getClosestPoints(body, s, 0.04, physicsClientId=world.client)
    go(ctx, "coffee_table_9")


def test_move_device_to_room(ctx: ExecutionContext) -> None:
    go(ctx, "floor_lamp_8")
    states(ctx, "floor_lamp_8")["can_be_moved"] = True
    res = act(ctx, "(move_device_to_room agent_0 floor_lamp_8 kitchen_1 bedroom_3)")
    assert not res.ok and res.reason == "floor_lamp_8 at (2.80, 2.40) is not in kitchen_1"
    checked(ctx, "(move_device_to_room agent_0 floor_lamp_8 living_room_2 kitchen_1)")
    x, y, _ = pos(ctx, "floor_lamp_8")
    assert _room(ctx, "kitchen_1").contains(x, y)


def test_move_furniture_failures_leave_everything_in_place(ctx: ExecutionContext) -> None:
    world = ctx.world
    states(ctx, "coffee_table_9")["can_be_moved"] = True
    res = act(ctx, "(move_furniture_to_room agent_0 coffee_table_9 living_room_2 bedroom_3)")
    assert not res.ok and "out of reach" in res.reason
    go(ctx, "coffee_table_9")
    # Fill the bedroom's floor with a static slab: no spot is left for the table.
    room = _room(ctx, "bedroom_3")
    half = ((room.x1 - room.x0) / 2, (room.y1 - room.y0) / 2, 0.05)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=world.client)
    p.createMultiBody(0.0, shape, -1, ((room.x0 + room.x1) / 2, (room.y0 + room.y1) / 2, 0.05),
                      physicsClientId=world.client)
    table0, lamp0 = pos(ctx, "coffee_table_9"), pos(ctx, "table_lamp_15")
    plan0 = world.layout.furniture["coffee_table_9"]
    res = act(ctx, "(move_furniture_to_room agent_0 coffee_table_9 living_room_2 bedroom_3)")
    assert not res.ok and res.reason == "no free spot in bedroom_3 for coffee_table_9"
    assert pos(ctx, "coffee_table_9") == pytest.approx(table0, abs=1e-9)
    assert pos(ctx, "table_lamp_15") == pytest.approx(lamp0, abs=1e-6)
    assert world.layout.furniture["coffee_table_9"] == plan0
    assert in_contact(ctx, "table_lamp_15", "coffee_table_9")
    # A full hand fails too, and moves nothing.
    hold(ctx, "mug_12", "kitchen_counter_4")
    go(ctx, "coffee_table_9")
    res = act(ctx, "(move_furniture_to_room agent_0 coffee_table_9 living_room_2 kitchen_1)")
    assert not res.ok and res.reason == "hand is not empty: holding mug_12"
    assert pos(ctx, "coffee_table_9") == pytest.approx(table0, abs=1e-9)
