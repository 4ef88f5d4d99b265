"""Skills, the transition check and plan execution on the coffee house.

Every skill test asserts the physics afterwards (base pose, contacts with the support,
grasp constraints, door joint angles), not only the skill's flag.
"""

from __future__ import annotations

import math

import pybullet as p
import pytest

from planner.atoms import GroundAction
from planner.simulator import Simulator
from scenes.extract import NEXT_TO_M, footprint_gap
from scenes.world import World
from skills.base import ExecutionContext, SkillResult
from skills.check import check_transition, observe
from skills.dispatch import run_action
from skills.executor import execute_plan
from skills.geometry_helpers import MANIP_RANGE, distance_to, in_contact, inside_cavity
from skills.navigate_skill import ARM_STANDOFF
from skills.robot import ARM_MOUNT_X, BASE_HEIGHT, MAX_REACH, SHOULDER_Z
from skills.surfaces import free_spots


def act(ctx: ExecutionContext, text: str) -> SkillResult:
    return run_action(ctx, GroundAction.parse(text))


def constraints(world: World) -> int:
    return p.getNumConstraints(physicsClientId=world.client)


def go(ctx: ExecutionContext, target: str) -> None:
    assert act(ctx, f"(navigate agent_0 {ctx.agent.location} {target})").ok


# ---------------------------------------------------------------------- navigate
def test_navigate_reaches_target_and_updates_location(ctx: ExecutionContext) -> None:
    res = act(ctx, "(navigate agent_0 bedroom_3 nightstand_11)")
    assert res.ok, res.reason
    assert distance_to(ctx, "nightstand_11") <= ARM_STANDOFF + 1e-6
    assert ctx.robot.collision() is None
    assert ctx.agent.location == "nightstand_11"
    assert res.sim_time_s > 0


def test_navigate_from_wrong_location_fails_and_stays(ctx: ExecutionContext) -> None:
    before = ctx.robot.pose()
    res = act(ctx, "(navigate agent_0 kitchen_1 nightstand_11)")
    assert not res.ok and "not kitchen_1" in res.reason
    assert ctx.robot.pose() == before
    assert ctx.agent.location == "bedroom_3"


# ---------------------------------------------------------------------- open and close
def test_open_and_close_drive_the_door_joint(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "nightstand_11")
    res = act(ctx, "(open agent_0 nightstand_11)")
    assert res.ok, res.reason
    assert world.door_angle("nightstand_11") == pytest.approx(world.doors["nightstand_11"].plan.open_angle, abs=0.03)
    assert res.steps > 0
    world.step(240)                     # the hinge holds the door where it was driven
    assert world.is_open("nightstand_11")
    res = act(ctx, "(close agent_0 nightstand_11)")
    assert res.ok, res.reason
    assert world.door_angle("nightstand_11") == pytest.approx(0.0, abs=0.03)
    assert not world.is_open("nightstand_11")


def test_open_out_of_reach_leaves_the_door_closed(ctx: ExecutionContext) -> None:
    res = act(ctx, "(open agent_0 refrigerator_5)")
    assert not res.ok and "out of reach" in res.reason
    assert ctx.world.door_angle("refrigerator_5") == pytest.approx(0.0, abs=1e-3)


def test_close_with_a_full_hand_fails(ctx: ExecutionContext) -> None:
    world = ctx.world
    world.set_door_angle("refrigerator_5", world.doors["refrigerator_5"].plan.open_angle)
    go(ctx, "mug_12")
    assert act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)").ok
    res = act(ctx, "(close agent_0 refrigerator_5)")
    assert not res.ok and "hand is not empty" in res.reason
    assert world.door_angle("refrigerator_5") == pytest.approx(world.doors["refrigerator_5"].plan.open_angle, abs=1e-3)


# ---------------------------------------------------------------------- pick and place
def test_pick_from_surface_grasps_and_lifts(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    n = constraints(world)
    res = act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    assert res.ok, res.reason
    assert ctx.robot.held == "mug_12" and ctx.agent.held == ("mug_12",)
    assert constraints(world) == n + 1
    info = p.getConstraintInfo(p.getConstraintUniqueId(n, physicsClientId=world.client), physicsClientId=world.client)
    assert info[0] == ctx.robot.arm and info[2] == world.bodies["mug_12"]
    assert not in_contact(ctx, "mug_12", "kitchen_counter_4")
    lo, _ = p.getAABB(world.bodies["mug_12"], physicsClientId=world.client)
    assert lo[2] > world.layout.furniture["kitchen_counter_4"].support_z + 0.05
    state = observe(ctx)
    assert ("holding", "agent_0", "mug_12") in state.atoms
    assert not any(a[0] == "item_on_surface" and a[1] == "mug_12" for a in state.atoms)


def test_pick_out_of_reach_leaves_the_object(ctx: ExecutionContext) -> None:
    world = ctx.world
    before = world.pose("mug_12")
    n = constraints(world)
    res = act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    assert not res.ok and "out of reach" in res.reason
    assert ctx.robot.held is None and constraints(world) == n
    assert in_contact(ctx, "mug_12", "kitchen_counter_4")
    assert world.pose("mug_12")[0] == pytest.approx(before[0], abs=1e-4)


def test_pick_with_a_full_hand_fails(ctx: ExecutionContext) -> None:
    go(ctx, "mug_12")
    assert act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)").ok
    n = constraints(ctx.world)
    res = act(ctx, "(pick_from_surface agent_0 coffee_maker_13 kitchen_counter_4)")
    assert not res.ok and "hand is not empty" in res.reason
    assert constraints(ctx.world) == n
    assert in_contact(ctx, "coffee_maker_13", "kitchen_counter_4")


def test_place_on_surface_rests_on_the_support(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    assert act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)").ok
    n = constraints(world)
    go(ctx, "coffee_table_9")
    res = act(ctx, "(place_on_surface agent_0 mug_12 coffee_table_9)")
    assert res.ok, res.reason
    assert ctx.robot.held is None and ctx.agent.held == ()
    assert constraints(world) == n - 1
    assert in_contact(ctx, "mug_12", "coffee_table_9")
    lo, hi = p.getAABB(world.bodies["mug_12"], physicsClientId=world.client)
    assert lo[2] == pytest.approx(world.layout.furniture["coffee_table_9"].support_z, abs=0.02)
    tlo, thi = p.getAABB(world.bodies["table_lamp_15"], physicsClientId=world.client)
    assert hi[0] <= tlo[0] or lo[0] >= thi[0] or hi[1] <= tlo[1] or lo[1] >= thi[1]   # not on the lamp
    assert in_contact(ctx, "table_lamp_15", "coffee_table_9")
    assert ("item_on_surface", "mug_12", "coffee_table_9") in observe(ctx).atoms


def test_place_out_of_reach_keeps_holding(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    assert act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)").ok
    n = constraints(world)
    res = act(ctx, "(place_on_surface agent_0 mug_12 coffee_table_9)")
    assert not res.ok and "out of reach" in res.reason
    assert ctx.robot.held == "mug_12" and constraints(world) == n
    assert not in_contact(ctx, "mug_12", "coffee_table_9")


def test_place_without_a_free_spot_fails_honestly(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    assert act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)").ok
    go(ctx, "sink_6")
    held_at = world.pose("mug_12")[0]
    # The sponge's top (0.10 x 0.07 m) is smaller than the mug's footprint.
    res = act(ctx, "(place_on_surface agent_0 mug_12 dish_sponge_17)")
    assert not res.ok and res.reason == "no free spot on dish_sponge_17"
    assert ctx.robot.held == "mug_12"
    assert world.pose("mug_12")[0] == pytest.approx(held_at, abs=1e-6)


def checked(ctx: ExecutionContext, text: str) -> SkillResult:
    """Run `text` and assert that the skill succeeded and the transition check agrees."""
    action = GroundAction.parse(text)
    before = observe(ctx)
    res = run_action(ctx, action)
    assert res.ok, res.reason
    check = check_transition(before, action, observe(ctx), Simulator())
    assert check.ok, check
    return res


def test_place_next_to_surface_then_pick_again(ctx: ExecutionContext) -> None:
    world = ctx.world
    cid = world.client
    go(ctx, "mug_12")
    checked(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    n = constraints(world)
    go(ctx, "kitchen_counter_4")
    checked(ctx, "(place_next_to_surface agent_0 mug_12 coffee_maker_13 kitchen_counter_4)")
    assert ctx.robot.held is None and ctx.agent.held == () and constraints(world) == n - 1
    assert in_contact(ctx, "mug_12", "kitchen_counter_4")
    assert in_contact(ctx, "coffee_maker_13", "kitchen_counter_4")
    mug = p.getAABB(world.bodies["mug_12"], physicsClientId=cid)
    maker = p.getAABB(world.bodies["coffee_maker_13"], physicsClientId=cid)
    assert footprint_gap(mug, maker) <= NEXT_TO_M
    assert mug[0][2] == pytest.approx(world.layout.furniture["kitchen_counter_4"].support_z, abs=0.02)
    _, orn = p.getBasePositionAndOrientation(world.bodies["mug_12"], physicsClientId=cid)
    assert math.degrees(math.acos(min(1.0, p.getMatrixFromQuaternion(orn)[8]))) < 10.0    # upright
    atom = ("next_to", "mug_12", "coffee_maker_13", "kitchen_counter_4")
    assert atom in observe(ctx).atoms
    assert world.next_to == {("mug_12", "coffee_maker_13", "kitchen_counter_4")}
    # picking the mug again breaks the relation, as the domain's pick effect says
    go(ctx, "mug_12")
    checked(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    assert atom not in observe(ctx).atoms and world.next_to == set()


def test_place_next_to_a_ref_not_on_that_surface_fails(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    assert act(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)").ok
    n = constraints(world)
    go(ctx, "kitchen_counter_4")
    held_at = world.pose("mug_12")[0]
    res = act(ctx, "(place_next_to_surface agent_0 mug_12 dish_sponge_17 kitchen_counter_4)")
    assert not res.ok and res.reason == "dish_sponge_17 is not on kitchen_counter_4"
    assert ctx.robot.held == "mug_12" and constraints(world) == n
    assert world.pose("mug_12")[0] == pytest.approx(held_at, abs=1e-6)
    assert world.next_to == set()


def shoulder_distances(ctx: ExecutionContext, spots, z: float) -> list[float]:
    x, y, yaw = ctx.robot.pose()
    shoulder = (x + ARM_MOUNT_X * math.cos(yaw), y + ARM_MOUNT_X * math.sin(yaw), BASE_HEIGHT + SHOULDER_Z)
    return [math.dist(shoulder, (sx, sy, z)) for sx, sy in spots]


def test_place_next_to_moves_the_base_when_no_free_spot_is_in_the_arms_reach(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    checked(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    go(ctx, "kitchen_counter_4")
    # stand off the counter's west end: within MANIP_RANGE of it, but every free spot next to the
    # coffee maker lies beyond the arm's reach from there
    assert ctx.robot.set_base(0.85, 4.5, 0.0), ctx.robot.last_reason
    start = ctx.robot.pose()
    top = world.layout.furniture["kitchen_counter_4"].support_z
    spots = free_spots(ctx, "mug_12", "kitchen_counter_4", near="coffee_maker_13")
    assert spots and min(shoulder_distances(ctx, spots, top)) > MAX_REACH
    checked(ctx, "(place_next_to_surface agent_0 mug_12 coffee_maker_13 kitchen_counter_4)")
    assert math.dist(ctx.robot.pose()[:2], start[:2]) > 0.3        # the base moved to place
    assert ctx.robot.collision() is None
    assert ctx.agent.location == "kitchen_counter_4"
    assert distance_to(ctx, "kitchen_counter_4") <= MANIP_RANGE
    assert ctx.robot.held is None
    assert in_contact(ctx, "mug_12", "kitchen_counter_4")
    assert footprint_gap(world_aabb(world, "mug_12"), world_aabb(world, "coffee_maker_13")) <= NEXT_TO_M
    assert ("next_to", "mug_12", "coffee_maker_13", "kitchen_counter_4") in observe(ctx).atoms



def test_place_on_surface_from_afar_moves_the_base_within_the_arms_reach(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "mug_12")
    checked(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    go(ctx, "kitchen_counter_4")
    # within MANIP_RANGE of the counter (navigation's 1.5 m fallback), but out of the arm's reach
    assert ctx.robot.set_base(2.3, 6.1, -math.pi / 2), ctx.robot.last_reason
    assert distance_to(ctx, "kitchen_counter_4") <= MANIP_RANGE
    start = ctx.robot.pose()
    top = world.layout.furniture["kitchen_counter_4"].support_z
    assert min(shoulder_distances(ctx, free_spots(ctx, "mug_12", "kitchen_counter_4"), top)) > MAX_REACH
    checked(ctx, "(place_on_surface agent_0 mug_12 kitchen_counter_4)")
    assert math.dist(ctx.robot.pose()[:2], start[:2]) > 0.3
    assert ctx.robot.collision() is None and ctx.robot.held is None
    assert ctx.agent.location == "kitchen_counter_4"
    assert in_contact(ctx, "mug_12", "kitchen_counter_4")
    assert world_aabb(world, "mug_12")[0][2] == pytest.approx(top, abs=0.02)


# ---------------------------------------------------------------------- power
def test_power_on_and_off(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "floor_lamp_8")
    pose = ctx.robot.pose()
    world.states["floor_lamp_8"]["is_heater"] = True
    world.states["floor_lamp_8"]["is_light_on"] = True
    assert act(ctx, "(power_on agent_0 floor_lamp_8)").ok
    assert world.states["floor_lamp_8"]["is_powered_on"] is True
    assert world.states["floor_lamp_8"]["is_heated"] is True
    assert act(ctx, "(power_off agent_0 floor_lamp_8)").ok
    assert world.states["floor_lamp_8"]["is_powered_on"] is False
    assert world.states["floor_lamp_8"]["is_light_on"] is False
    assert ctx.robot.pose() == pose


def test_power_on_heating_device_heats_what_is_on_it(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "coffee_table_9")
    world.states["coffee_table_9"].update(is_powerable=True, is_heating_device=True, is_powered_on=False)
    assert act(ctx, "(power_on agent_0 coffee_table_9)").ok
    assert world.states["table_lamp_15"].get("is_heated") is True
    assert "is_heated" not in world.states["mug_12"]
    assert in_contact(ctx, "table_lamp_15", "coffee_table_9")


def test_power_failures(ctx: ExecutionContext) -> None:
    world = ctx.world
    res = act(ctx, "(power_on agent_0 floor_lamp_8)")
    assert not res.ok and "out of reach" in res.reason
    assert world.states["floor_lamp_8"]["is_powered_on"] is False
    go(ctx, "coffee_table_9")
    res = act(ctx, "(power_on agent_0 coffee_table_9)")
    assert not res.ok and "not powerable" in res.reason
    assert "is_powered_on" not in world.states["coffee_table_9"]


def test_unknown_action_is_reported(ctx: ExecutionContext) -> None:
    res = act(ctx, "(teleport agent_0 book_16 nightstand_11)")
    assert not res.ok and res.reason == "no skill for action teleport"


# ---------------------------------------------------------------------- placing inside
MUG_TO_FRIDGE = ["(navigate agent_0 bedroom_3 mug_12)", "(pick_from_surface agent_0 mug_12 kitchen_counter_4)",
                 "(navigate agent_0 mug_12 refrigerator_5)"]


def test_place_in_receptacle_puts_the_mug_in_the_fridge(ctx: ExecutionContext) -> None:
    world = ctx.world
    # open needs a free hand: the plan opens first, then fetches the mug
    plan = ["(navigate agent_0 bedroom_3 refrigerator_5)", "(open agent_0 refrigerator_5)",
            "(navigate agent_0 refrigerator_5 mug_12)", "(pick_from_surface agent_0 mug_12 kitchen_counter_4)",
            "(navigate agent_0 mug_12 refrigerator_5)", "(place_in_receptacle agent_0 mug_12 refrigerator_5)"]
    report = execute_plan(ctx, [GroundAction.parse(s) for s in plan])
    bad = [r for r in report.records if not (r.ok and r.check_ok)]
    assert not bad, bad
    assert ctx.robot.held is None and constraints(world) == 0
    assert inside_cavity(ctx, "mug_12", "refrigerator_5") and inside_cavity(ctx, "milk_carton_14", "refrigerator_5")
    assert not in_contact(ctx, "mug_12", "kitchen_counter_4")
    assert ("item_in_receptacle", "mug_12", "refrigerator_5") in observe(ctx).atoms
    assert ctx.robot.collision() is None


def test_place_in_a_closed_receptacle_fails_and_keeps_holding(ctx: ExecutionContext) -> None:
    world = ctx.world
    assert execute_plan(ctx, [GroundAction.parse(s) for s in MUG_TO_FRIDGE]).completed
    res = act(ctx, "(place_in_receptacle agent_0 mug_12 refrigerator_5)")
    assert not res.ok and res.reason == "refrigerator_5 is closed"
    assert ctx.robot.held == "mug_12" and constraints(world) == 1
    assert world.door_angle("refrigerator_5") == pytest.approx(0.0, abs=0.03)
    assert not inside_cavity(ctx, "mug_12", "refrigerator_5")


def test_place_in_something_without_a_cavity_or_not_held_fails(ctx: ExecutionContext) -> None:
    assert execute_plan(ctx, [GroundAction.parse(s) for s in MUG_TO_FRIDGE[:2]]).completed
    res = act(ctx, "(place_in_receptacle agent_0 mug_12 kitchen_counter_4)")
    assert not res.ok and res.reason == "kitchen_counter_4 is not a receptacle (it has no cavity)"
    res = act(ctx, "(place_in_receptacle agent_0 book_16 kitchen_counter_4)")
    assert not res.ok and res.reason.startswith("not holding book_16")
    assert ctx.robot.held == "mug_12" and constraints(ctx.world) == 1


def test_place_next_to_inside_records_the_relation(ctx: ExecutionContext) -> None:
    world = ctx.world
    plan = [*BOOK_PICK, "(navigate agent_0 book_16 nightstand_11)",
            "(place_next_to_inside agent_0 book_16 reading_glasses_18 nightstand_11)"]
    report = execute_plan(ctx, [GroundAction.parse(s) for s in plan])
    bad = [r for r in report.records if not (r.ok and r.check_ok)]
    assert not bad, bad
    assert ctx.robot.held is None and constraints(world) == 0
    assert inside_cavity(ctx, "book_16", "nightstand_11")
    assert footprint_gap(world_aabb(world, "book_16"), world_aabb(world, "reading_glasses_18")) <= NEXT_TO_M
    assert ("next_to", "book_16", "reading_glasses_18", "nightstand_11") in observe(ctx).atoms


def test_place_next_to_inside_a_ref_elsewhere_fails(ctx: ExecutionContext) -> None:
    assert execute_plan(ctx, [GroundAction.parse(s) for s in BOOK_PICK]).completed
    go(ctx, "nightstand_11")
    res = act(ctx, "(place_next_to_inside agent_0 book_16 milk_carton_14 nightstand_11)")
    assert not res.ok and res.reason == "milk_carton_14 is not in nightstand_11"
    assert ctx.robot.held == "book_16" and constraints(ctx.world) == 1


def world_aabb(world: World, name: str):
    return p.getAABB(world.bodies[name], physicsClientId=world.client)


# ---------------------------------------------------------------------- check and executor
def test_check_transition_reports_missing_and_unexpected(ctx: ExecutionContext) -> None:
    before = observe(ctx)
    action = GroundAction.parse("(navigate agent_0 bedroom_3 nightstand_11)")
    check = check_transition(before, action, before, Simulator())
    assert not check.ok
    assert check.missing == ["(agent_at agent_0 nightstand_11)"]
    assert check.unexpected == ["(agent_at agent_0 bedroom_3)"]
    bad = check_transition(before, GroundAction.parse("(open agent_0 refrigerator_5)"), before, Simulator())
    assert not bad.ok and "not applicable" in bad.error


PLAN = [
    "(navigate agent_0 bedroom_3 nightstand_11)",
    "(open agent_0 nightstand_11)",
    "(close agent_0 nightstand_11)",
    "(navigate agent_0 nightstand_11 mug_12)",
    "(pick_from_surface agent_0 mug_12 kitchen_counter_4)",
    "(navigate agent_0 mug_12 coffee_table_9)",
    "(place_on_surface agent_0 mug_12 coffee_table_9)",
    "(navigate agent_0 coffee_table_9 floor_lamp_8)",
    "(power_on agent_0 floor_lamp_8)",
    "(power_off agent_0 floor_lamp_8)",
]


def test_execute_plan_end_to_end(ctx: ExecutionContext) -> None:
    report = execute_plan(ctx, [GroundAction.parse(s) for s in PLAN])
    bad = [r for r in report.records if not (r.ok and r.check_ok)]
    assert not bad, bad
    assert report.completed and report.executed == len(PLAN)
    assert all(r.wall_s > 0 for r in report.records)
    assert in_contact(ctx, "mug_12", "coffee_table_9")
    assert ctx.world.door_angle("nightstand_11") == pytest.approx(0.0, abs=0.03)
    assert ctx.robot.held is None and constraints(ctx.world) == 0


BOOK_PICK = ["(navigate agent_0 bedroom_3 nightstand_11)", "(open agent_0 nightstand_11)",
             "(navigate agent_0 nightstand_11 book_16)", "(pick_from_receptacle agent_0 book_16 nightstand_11)"]
BOOK_PLAN = [*BOOK_PICK, "(navigate agent_0 book_16 coffee_table_9)",
             "(place_on_surface agent_0 book_16 coffee_table_9)"]


def test_brief_plan_moves_the_book_to_the_coffee_table(ctx: ExecutionContext) -> None:
    world = ctx.world
    report = execute_plan(ctx, [GroundAction.parse(s) for s in BOOK_PLAN])
    bad = [r for r in report.records if not (r.ok and r.check_ok)]
    assert not bad, bad
    assert report.completed and report.executed == 6
    assert ctx.robot.held is None and constraints(world) == 0
    assert world.is_open("nightstand_11")
    assert not inside_cavity(ctx, "book_16", "nightstand_11")
    assert in_contact(ctx, "book_16", "coffee_table_9")
    assert distance_to(ctx, "coffee_table_9") <= ARM_STANDOFF + 1e-6
    _, orn = p.getBasePositionAndOrientation(world.bodies["book_16"], physicsClientId=world.client)
    up = p.getMatrixFromQuaternion(orn)[8]          # z component of the book's local z axis
    assert math.degrees(math.acos(min(1.0, up))) < 10.0
    lo, _ = p.getAABB(world.bodies["book_16"], physicsClientId=world.client)
    assert lo[2] == pytest.approx(world.layout.furniture["coffee_table_9"].support_z, abs=0.02)
    assert ("item_on_surface", "book_16", "coffee_table_9") in observe(ctx).atoms
    assert ctx.robot.collision() is None


def test_pick_from_the_fridge(ctx: ExecutionContext) -> None:
    plan = ["(navigate agent_0 bedroom_3 refrigerator_5)", "(open agent_0 refrigerator_5)",
            "(navigate agent_0 refrigerator_5 milk_carton_14)",
            "(pick_from_receptacle agent_0 milk_carton_14 refrigerator_5)"]
    report = execute_plan(ctx, [GroundAction.parse(s) for s in plan])
    bad = [r for r in report.records if not (r.ok and r.check_ok)]
    assert not bad, bad
    assert ctx.robot.held == "milk_carton_14" and constraints(ctx.world) == 1
    assert not inside_cavity(ctx, "milk_carton_14", "refrigerator_5")
    assert distance_to(ctx, "refrigerator_5") <= 1.5


def test_pick_from_a_closed_receptacle_fails_and_leaves_everything(ctx: ExecutionContext) -> None:
    world = ctx.world
    go(ctx, "nightstand_11")
    go(ctx, "book_16")
    pose = ctx.robot.pose()
    book = world.pose("book_16")[0]
    res = act(ctx, "(pick_from_receptacle agent_0 book_16 nightstand_11)")
    assert not res.ok and res.reason == "nightstand_11 is closed"
    assert world.door_angle("nightstand_11") == pytest.approx(0.0, abs=0.03)
    assert ctx.robot.pose() == pose and ctx.robot.held is None and constraints(world) == 0
    assert world.pose("book_16")[0] == pytest.approx(book, abs=1e-6)
    assert inside_cavity(ctx, "book_16", "nightstand_11") and in_contact(ctx, "book_16", "nightstand_11")


def test_pick_from_receptacle_with_a_full_hand_or_out_of_reach_fails(ctx: ExecutionContext) -> None:
    world = ctx.world
    pose = ctx.robot.pose()
    res = act(ctx, "(pick_from_receptacle agent_0 milk_carton_14 refrigerator_5)")
    assert not res.ok and "out of reach" in res.reason
    assert ctx.robot.pose() == pose and constraints(world) == 0
    assert inside_cavity(ctx, "milk_carton_14", "refrigerator_5")
    assert execute_plan(ctx, [GroundAction.parse(s) for s in BOOK_PICK]).completed
    res = act(ctx, "(pick_from_receptacle agent_0 book_16 nightstand_11)")
    assert not res.ok and "hand is not empty" in res.reason
    assert ctx.robot.held == "book_16" and constraints(world) == 1


def test_injected_failure_stops_at_the_first_action(ctx: ExecutionContext) -> None:
    pose = ctx.robot.pose()
    report = execute_plan(ctx, [GroundAction.parse(s) for s in PLAN], failure_prob=1.0, seed=3)
    assert report.executed == 0 and len(report.records) == 1 and not report.completed
    assert report.records[0].reason == "injected failure" and not report.records[0].ok
    assert ctx.robot.pose() == pose and ctx.agent.location == "bedroom_3"
    assert math.isfinite(report.records[0].wall_s)


# ---------------------------------------------------------------------- approaching within the arm's reach
def test_pick_whose_lift_fails_at_the_edge_of_reach_moves_the_base_closer_and_retries(
        ctx: ExecutionContext, monkeypatch: pytest.MonkeyPatch) -> None:
    import skills.robot as robot_mod

    world = ctx.world
    go(ctx, "mug_12")
    lo, hi = world_aabb(world, "mug_12")
    top = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.01)
    # the base far back from the counter, facing the mug: its top lies at the edge of the arm's reach
    assert ctx.robot.set_base(top[0], top[1] + 0.88, -math.pi / 2), ctx.robot.last_reason
    start = ctx.robot.pose()
    (d_top,) = shoulder_distances(ctx, [top[:2]], top[2])
    (d_lift,) = shoulder_distances(ctx, [top[:2]], top[2] + 0.03)
    assert d_lift > d_top + 0.008
    # an arm whose reach ends just past the grasp point: every lift from here is out of reach
    monkeypatch.setattr(robot_mod, "MAX_REACH", d_top + 0.004)
    n = constraints(world)
    checked(ctx, "(pick_from_surface agent_0 mug_12 kitchen_counter_4)")
    assert ctx.robot.held == "mug_12" and constraints(world) == n + 1
    assert math.dist(ctx.robot.pose()[:2], top[:2]) < math.dist(start[:2], top[:2]) - 0.1
    assert ctx.robot.collision() is None
    assert world_aabb(world, "mug_12")[0][2] > world.layout.furniture["kitchen_counter_4"].support_z + 0.02
    assert not in_contact(ctx, "mug_12", "kitchen_counter_4")


def test_place_in_receptacle_from_beside_the_fridge_drives_in_front_of_the_opening(ctx: ExecutionContext) -> None:
    world = ctx.world
    plan = ["(navigate agent_0 bedroom_3 refrigerator_5)", "(open agent_0 refrigerator_5)",
            "(navigate agent_0 refrigerator_5 mug_12)", "(pick_from_surface agent_0 mug_12 kitchen_counter_4)",
            "(navigate agent_0 mug_12 refrigerator_5)"]
    report = execute_plan(ctx, [GroundAction.parse(s) for s in plan])
    assert all(r.ok and r.check_ok for r in report.records), report.records
    # off the fridge's corner, within MANIP_RANGE of it but with every cavity spot beyond the arm's reach, and a
    # crate (a static box) in the way of every straight or L-shaped move to the front: only A* gets round it
    cid = world.client
    crate = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_BOX, halfExtents=(0.15, 0.4, 0.4),
                                                          physicsClientId=cid),
                              -1, (1.2, 6.4, 0.4), physicsClientId=cid)
    assert ctx.robot.set_base(0.7, 6.0, 0.0), ctx.robot.last_reason
    assert distance_to(ctx, "refrigerator_5") <= MANIP_RANGE
    cav = world.layout.furniture["refrigerator_5"].cavity
    floor = cav.z - cav.hz
    corners = [(cav.x + sx * cav.hx, cav.y + sy * cav.hy) for sx in (-1, 1) for sy in (-1, 1)]
    assert min(shoulder_distances(ctx, corners, floor)) > MAX_REACH
    checked(ctx, "(place_in_receptacle agent_0 mug_12 refrigerator_5)")
    assert ctx.robot.held is None and constraints(world) == 0
    assert inside_cavity(ctx, "mug_12", "refrigerator_5")
    assert ctx.robot.collision() is None
    assert p.getClosestPoints(ctx.robot.base, crate, 0.0, physicsClientId=cid) == ()
    x, y, _ = ctx.robot.pose()
    # it stands in front of the opening (the fridge opens towards -y), not beside the carcass
    assert cav.x - cav.hx - 0.15 <= x <= cav.x + cav.hx + 0.15 and y < 7.42


# ---------------------------------------------------------------------- carrying a container with its contents
def test_a_picked_container_carries_its_contents_along() -> None:
    import json
    from pathlib import Path

    from scenes.reader import read_scene
    from skills.house import open_house

    data = json.loads((Path(__file__).resolve().parents[2] / "examples" / "coffee_scene.json").read_text())
    data["objects"] += [{"name": "fruit_bowl_19", "type": "fruit_bowl", "states": {"is_clean": True}},
                        {"name": "apple_20", "type": "apple", "states": {"is_clean": True}}]
    data["links"] += [["kitchen_counter_4", "fruit_bowl_19", "on"], ["fruit_bowl_19", "apple_20", "in"]]
    plan = ["(navigate agent_0 bedroom_3 fruit_bowl_19)",
            "(pick_from_surface agent_0 fruit_bowl_19 kitchen_counter_4)",
            "(navigate agent_0 fruit_bowl_19 coffee_table_9)",
            "(place_on_surface agent_0 fruit_bowl_19 coffee_table_9)"]
    with open_house(read_scene(data).graph, settle_s=0.2) as ctx:
        report = execute_plan(ctx, [GroundAction.parse(s) for s in plan[:2]])
        assert report.completed, report.records[-1]
        assert ctx.robot.riders == ["apple_20"]
        assert ("item_in_receptacle", "apple_20", "fruit_bowl_19") in observe(ctx).atoms
        report = execute_plan(ctx, [GroundAction.parse(s) for s in plan[2:]])
        bad = [r for r in report.records if not (r.ok and r.check_ok)]
        assert not bad, bad
        assert inside_cavity(ctx, "apple_20", "fruit_bowl_19") and in_contact(ctx, "fruit_bowl_19", "coffee_table_9")
        assert ctx.robot.riders == [] and ("item_in_receptacle", "apple_20", "fruit_bowl_19") in observe(ctx).atoms


# ---------------------------------------------------------------------- reserve_from_goal
def test_reserve_drops_any_of_members_the_goal_itself_rules_out() -> None:
    """Regression (recombined task 7): "keyboard next to monitor on the notebook" reserved room for the monitor and
    keyboard on the notebook although the goal puts both on the desk; the notebook, and the folder under it, grew
    to 0.79 x 0.61 m, and no spot of the desk next to the mouse could take the folder."""
    from skills.house import reserve_from_goal
    from tgpo_embodied.behavior.tasks import named_task

    task = named_task("recombined:7")
    reserve = reserve_from_goal(task.goal, task.scene)
    assert reserve["notebook_1"] == [("pen_1", "on")]
    assert reserve["folder_1"] == [("notebook_1", "on")]
    assert "swivel_chair_1" not in reserve      # folder next to the mouse there would need the mouse there too
    assert {o for o, _ in reserve["desk_1"]} == {"monitor_1", "keyboard_1", "mouse_1", "folder_1"}


def test_reserve_puts_heated_things_on_the_heating_devices() -> None:
    """Regression (recombined task 8): `is_heated` goals reserved nothing, and eight bacons and hotdogs did not fit on
    the reachable front strip of a 0.6 m oven top; every heating device now has room for them (an any-of)."""
    from skills.house import reserve_from_goal
    from tgpo_embodied.behavior.tasks import named_task

    task = named_task("recombined:8")
    reserve = reserve_from_goal(task.goal, task.scene)
    heated = {f"bacon_{i}" for i in range(1, 7)} | {"hotdog_1", "hotdog_2"}
    for device in ("oven_1", "stove_1"):
        assert {o for o, _ in reserve[device]} == heated
    assert reserve_from_goal(task.goal) == {}     # without a graph there are no devices to put them on


def test_cavity_spots_pack_against_a_side_not_in_the_middle(ctx: ExecutionContext) -> None:
    """Regression (recombined task 10): the first tupperware went into the middle of the fridge (the spot nearest the
    robot), leaving 0.29 m and 0.19 m either side, and the second one (0.26 m) fitted in neither; the front band's
    spots snug against a side wall or a neighbour now come first."""
    from skills.geometry_helpers import SPOT_STEP_M, aabb, cavity_now, opening_direction
    from skills.receptacles import CAVITY_SIDE_M, cavity_free_spots

    cav, facing = cavity_now(ctx, "refrigerator_5"), opening_direction(ctx, "refrigerator_5")
    assert cav is not None and facing is not None
    # the robot straight in front of the middle of the opening: the nearest spot is the middle one
    assert ctx.robot.set_base(cav.x + facing[0] * (cav.hy + 0.8), cav.y + facing[1] * (cav.hy + 0.8), 0.0)
    spots = cavity_free_spots(ctx, "mug_12", "refrigerator_5")
    assert spots
    lo, hi = aabb(ctx, "mug_12")
    hx, hy = (hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2
    x, y = spots[0]
    edges = [cav.x - cav.hx, cav.x + cav.hx]
    edges += [e for a, b in (aabb(ctx, n) for n in ("milk_carton_14",))
              if a[1] < y + hy and b[1] > y - hy for e in (a[0], b[0])]
    gap = min(abs(x - hx - e) if e <= x else abs(e - x - hx) for e in edges)
    assert gap <= CAVITY_SIDE_M + SPOT_STEP_M + 0.02, (spots[:3], cav)


def test_reach_refuses_to_sink_the_arm_into_a_given_dynamic_obstacle(ctx: ExecutionContext) -> None:
    """Regression (recombined task 4): the arm's check saw only static bodies, so reaching into a toy box on a table
    put the forearm 10 cm through its wall and the box, and the toys in it, were shoved aside when the world stepped.
    `reach(obstacles=...)` (what `_reach_in` passes for an object container) refuses such a pose."""
    go(ctx, "mug_12")
    cid = ctx.world.client
    lo, hi = p.getAABB(ctx.world.bodies["mug_12"], physicsClientId=cid)
    target = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.1)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=(0.1, 0.1, 0.1), physicsClientId=cid)
    box = p.createMultiBody(1.0, shape, basePosition=target, physicsClientId=cid)    # dynamic: no static obstacle
    robot = ctx.robot
    assert not robot.reach(target, obstacles=[box])
    assert f"body {box}" in robot.last_reason
    assert robot.reach(target)                     # without it the box is no obstacle to the check


def test_an_object_container_is_reached_clear_of_its_rim_first_then_as_before(ctx: ExecutionContext) -> None:
    """Into an object container the arm first keeps clear of it; only where no such pose exists (a sack on the floor,
    recombined task 3) the same attempt runs once more without, as before. Furniture cavities are never retried."""
    from skills import receptacles

    seen: list[bool] = []

    def attempt() -> SkillResult:
        seen.append(ctx.keep_clear_of_containers)
        return SkillResult(len(seen) > 1, "first try failed")

    assert receptacles._clear_of_container_first(ctx, "mug_12", attempt, None).ok
    assert seen == [True, False] and ctx.keep_clear_of_containers
    seen.clear()
    assert not receptacles._clear_of_container_first(ctx, "refrigerator_5", attempt, None).ok
    assert seen == [True]
    seen.clear()
    assert not receptacles._clear_of_container_first(ctx, "mug_12", attempt, "mug_12").ok   # the hand changed: no retry
    assert seen == [True]
