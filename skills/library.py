"""Skills for the domain's actions, run on the physics world (args are entity names, as in household.pddl).

Why each skill checks physics, not symbols: the planner's preconditions are checked by
the transition check (skills/check.py) against observations; a skill's job is to make
the action *physically* happen or say honestly why it cannot (out of reach, a closed
door, a full hand, no free spot). Every manipulation requires the base within
`MANIP_RANGE` (1.5 m, the paper's navigation stop distance) of the target's AABB.

Implemented: navigate, pick_from_surface, place_on_surface, place_next_to_surface,
pick_from_receptacle, place_in_receptacle, place_next_to_inside, open, close, power_on,
power_off. Cavity floors stand on a 0.30 m plinth (scenes/layout.py), so
the arm reaches into them. A receptacle must be open: a door past half its open angle
(`World.is_open`), or, with no door, `is_open` in the state store. The hand reaches in
top-down, from the base's pose or from a collision-checked pose in front of the opening,
grasps, lifts 1 cm off the floor and withdraws through the open front; placing inside
goes the same way in reverse, to a free spot of the cavity floor nearest the opening.
Every place heats what it puts on or in a powered-on heating device (the domain's
conditional effect). place_next_to_surface places like
place_on_surface, on a free spot within NEXT_TO_M of the reference, and records the
relation in `World.next_to` (the extractor keeps it while it is physically true).
A place whose free spots all lie beyond the arm's reach from where the base stopped (the
far side of a large table, the wrong end of a sofa) drives the base, collision-checked
on the occupancy grid, to within reach of one and tries again (then one spot at a time,
spread over the surface, and the base edges a few centimetres closer than the grid's
inflation, every pose collision-checked); an object skewed in the
hand may be turned to stand squared to the surface's edges, which can free a spot. A pick
whose lift fails at the edge of the arm's reach puts the object back and retries from
closer. Placing into (or picking from) a cavity the arm cannot reach drives the base the
same way into the band straight in front of the opening (`_front_band`), then reaches in.
Reaching into an object container (a toy box on a table) the arm and the held object must
not sink into the container or what is in it (`_container_obstacles`): those are dynamic
bodies the arm's static-body check does not see, and the arm would shove them aside.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from scenes.extract import CAVITY_MARGIN_M, NEXT_TO_M, extract_scene_graph, footprint_gap
from scenes.geometry import Box
from scenes.world import DOOR_HOLD_TORQUE, TIME_STEP, box_contains
from skills import navigation
from skills.base import ExecutionContext, SkillResult
from skills.robot import ARM_MOUNT_X, BASE_HEIGHT, MAX_REACH, SHOULDER_Z, body_aabb

if TYPE_CHECKING:
    pass

MANIP_RANGE = 1.5
#: Navigation first tries to stop this close to a manipulation target, so the arm (about
#: 1 m from the shoulder) can reach it; the 1.5 m of the paper is the fallback.
ARM_STANDOFF = 0.8
#: Tried before ARM_STANDOFF for a target without a door (a surface, an object): the goal
#: region is "any cell within the stop distance of the footprint", and A* ends at the first
#: such cell, often diagonal to a corner, from where little of a table lies in the arm's
#: reach (about 0.85 m for the Panda). A door-less target gets no swing to keep clear of.
CLOSE_STANDOFF = 0.55
LIFT_M = 0.12
#: Lift inside a furniture cavity before withdrawing through its front (the hand is under the top panel).
INNER_LIFT_M = 0.01
#: Gap between a placed object's bottom and the surface when it is released.
PLACE_DROP_M = 0.01
SPOT_STEP_M = 0.05
#: A pick whose hand reaches a flat object only tilted more than this from top-down first tries from closer...
GRASP_TILT_DEG = 20.0
#: ... when the object is flat: no taller than this fraction of its smaller footprint side (a board game, a tray).
FLAT_RATIO = 0.5
#: A held object tilted more than this from its planned upright pose is turned upright to be placed.
UPRIGHT_TOL_DEG = 10.0
SPOT_CLEARANCE_M = 0.01
SETTLE_MAX_S = 2.0
REST_SPEED = 0.01
DOOR_TOL_RAD = 0.03
DOOR_MAX_S = 4.0
DOOR_FORCE = 100.0
CONTACT_M = 0.005
#: A spot on a cavity floor keeps this far from the cavity's side walls (the fingers need room).
CAVITY_SIDE_M = 0.03
#: A place with no free spot in the arm's reach moves the base to within these distances of a
#: free spot (tried in turn), so the spot lies about 0.6-0.8 m from the shoulder.
APPROACH_STOPS = (0.6, 0.75, 0.9)
#: How many free spots (nearest the robot first) are goals of that move.
ARM_SPOTS_GOAL = 40
#: When that fails, the base approaches single spots at least SPREAD_M apart, at most SPREAD_TRIES of them.
SPREAD_M = 0.25
SPREAD_TRIES = 4
#: After such a move the base edges toward the spot it faces in NUDGE_STEP_M steps, at most NUDGE_MAX_M, while
#: every pose is collision-free, and stops NUDGE_KEEP_M short of the spot (the arm needs room to bend).
NUDGE_STEP_M = 0.02
NUDGE_MAX_M = 0.1
NUDGE_KEEP_M = 0.45
#: Placing into (or picking from) a cavity the arm cannot reach drives the base into the band in front of the
#: opening (`_front_band`), out to these depths off the front face (tried in turn), within FRONT_REACH_M of a spot.
FRONT_BANDS = (0.65, 0.85)
FRONT_REACH_M = 1.0
#: How far beyond the cavity's width to either side that band reaches.
FRONT_SIDE_M = 0.1

Skill = Callable[..., SkillResult]


# ---------------------------------------------------------------------- helpers
def _aabb(ctx: ExecutionContext, name: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    return body_aabb(ctx.world.client, ctx.world.bodies[name])


def distance_to(ctx: ExecutionContext, name: str) -> float:
    """Horizontal distance from the robot's base centre to `name`'s current AABB footprint."""
    lo, hi = _aabb(ctx, name)
    x, y, _ = ctx.robot.pose()
    dx = max(lo[0] - x, 0.0, x - hi[0])
    dy = max(lo[1] - y, 0.0, y - hi[1])
    return math.hypot(dx, dy)


def _in_reach(ctx: ExecutionContext, name: str) -> SkillResult | None:
    """None when `name` has a body within MANIP_RANGE of the base, else the failure to return."""
    if name not in ctx.world.bodies:
        return SkillResult(False, f"{name} has no body in the world")
    d = distance_to(ctx, name)
    if d > MANIP_RANGE:
        return SkillResult(False, f"{name} is out of reach ({d:.2f} m from the robot, needs <= {MANIP_RANGE} m)")
    return None


def _settle(ctx: ExecutionContext, body: int) -> int:
    """Step until `body` is at rest (or SETTLE_MAX_S); the number of steps taken."""
    cid = ctx.world.client
    still = 0
    max_steps = round(SETTLE_MAX_S / TIME_STEP)
    for k in range(1, max_steps + 1):
        ctx.world.step()
        lin, ang = p.getBaseVelocity(body, physicsClientId=cid)
        still = still + 1 if math.hypot(*lin) < REST_SPEED and math.hypot(*ang) < 10 * REST_SPEED else 0
        if still >= 24:
            return k
    return max_steps


def in_contact(ctx: ExecutionContext, a: str, b: str) -> bool:
    """Whether the bodies of `a` and `b` touch now (collision detection refreshed first)."""
    cid = ctx.world.client
    p.performCollisionDetection(physicsClientId=cid)
    pts = p.getContactPoints(ctx.world.bodies[a], ctx.world.bodies[b], physicsClientId=cid)
    return any(pt[8] <= CONTACT_M for pt in pts)


# ---------------------------------------------------------------------- navigate
def navigate(ctx: ExecutionContext, agent: str, source: str, target: str) -> SkillResult:
    """Drive to `target`; the agent's recorded location must be `source` (the domain's precondition).

    Objects and furniture are approached to ARM_STANDOFF when a path exists (so a pick can
    reach), else to the 1.5 m of `navigation.navigate`; rooms are entered. A door-less
    target is first approached to CLOSE_STANDOFF facing one of its sides (the arm reaches
    further into a top from a side than across a corner), then from anywhere. A piece with
    a door gets a stop pose outside the door's swing.
    """
    if agent != ctx.agent_name:
        return SkillResult(False, f"this robot acts for {ctx.agent_name}, not {agent}")
    if ctx.agent.location != source:
        return SkillResult(False, f"{agent} is at {ctx.agent.location}, not {source}")
    res = None
    if target in ctx.world.bodies:
        world = ctx.world
        doorless = target not in world.doors and world.states.get(target, {}).get("can_be_opened") is not True
        tries = ((CLOSE_STANDOFF, True), (CLOSE_STANDOFF, False), (ARM_STANDOFF, False)) if doorless else \
            ((ARM_STANDOFF, False),)
        for stop, beside in tries:
            res = navigation.navigate(world, ctx.robot, target, stop_within=stop, beside=beside)
            if res.ok:
                break
            if res.poses:   # it moved and then failed: report that, do not retry from elsewhere
                return SkillResult(False, res.reason, res.sim_time_s, res.steps)
    if res is None or not res.ok:
        res = navigation.navigate(ctx.world, ctx.robot, target)
    return SkillResult(res.ok, res.reason, res.sim_time_s, res.steps, [(float(x), float(y)) for x, y in res.path])


# ---------------------------------------------------------------------- pick and place
def _ready_to_pick(ctx: ExecutionContext, obj: str, support: str) -> SkillResult | None:
    """The physical preconditions every pick shares: a free hand, and `obj` and its support within reach."""
    if ctx.robot.held is not None:
        return SkillResult(False, f"hand is not empty: holding {ctx.robot.held}")
    for name in (obj, support):
        fail = _in_reach(ctx, name)
        if fail is not None:
            return fail
    return None


def pick_from_surface(ctx: ExecutionContext, agent: str, obj: str, surface: str) -> SkillResult:
    """Reach the top of `obj`, grasp it and lift it clear of `surface`.

    When the arm cannot reach it from where the base stopped, or reaches it only at the
    edge of its reach, where the lift then fails (the object is released where it stood,
    unmoved), the base moves closer (collision-checked, as for placing) and the whole
    reach-grasp-lift is tried again; the agent stays "at" `obj`. A flat object the hand
    reaches only steeply tilted is first grasped top-down from closer, if it can be (held
    at that tilt it could only be put down flat with the hand so tilted, which does not get
    over the rim of a box); else from the first pose with any hand, as before.
    """
    robot = ctx.robot
    fail = _ready_to_pick(ctx, obj, surface)
    if fail is not None:
        return fail
    lo, hi = _aabb(ctx, obj)
    top = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.01)
    start = robot.pose()
    why = _reach_grasp_lift(ctx, obj, top)
    if why is not None and why[0] == "tilted":
        # a top-down grasp from closer first: an object grasped at a tilt must be held at that tilt to be put
        # down upright, and a steeply tilted hand does not get over a box's rim; else back, and any hand
        for stop in APPROACH_STOPS:
            if _approach_spots(ctx, surface, [top[:2]], stop) and _reach_grasp_lift(ctx, obj, top) is None:
                return SkillResult(True, "")
        _line_clear_move(ctx, *start)
        why = _reach_grasp_lift(ctx, obj, top, top_down=False)
    if why is not None:
        # from a closer base pose, as placing does: the navigation stop is chosen for the support, not the
        # object, and a grasp at the edge of the arm's reach may leave no room for the lift
        for stop in APPROACH_STOPS:
            if not _approach_spots(ctx, surface, [top[:2]], stop):
                why = why if why[0] != "reach" else ("reach", robot.last_reason or why[1])
                continue
            again = _reach_grasp_lift(ctx, obj, top, top_down=False)
            if again is None:
                break
            why = again
        else:
            kind, reason = why
            if kind == "reach":
                return SkillResult(False, f"{obj} is out of reach of the arm: {reason}")
            return SkillResult(False, f"cannot {kind} {obj}: {reason}")
    return SkillResult(True, "")


def contents(ctx: ExecutionContext, obj: str) -> list[str]:
    """Everything on or in `obj`, transitively, as the extractor sees it: what a pick carries along."""
    children: dict[str, list[str]] = {}
    for link in extract_scene_graph(ctx.world).links:
        children.setdefault(link.parent, []).append(link.child)
    out, todo = [], list(children.get(obj, ()))
    while todo:
        name = todo.pop()
        out.append(name)
        todo.extend(children.get(name, ()))
    return out


def _reach_grasp_lift(ctx: ExecutionContext, obj: str, top: tuple[float, float, float],
                      top_down: bool = True) -> tuple[str, str] | None:
    """From the base's pose: reach `top` (the top of `obj`), grasp, lift; None on success, else (step, reason).

    With `top_down`, a reach to a flat object (`_flat`) that gets there only with a
    tilted hand is undone and reported as step "tilted" (the caller may grasp from closer
    first): a board game held at 60 degrees has to be held so to be put down flat, and
    that hand does not get over a box's rim (a bottle grasped from the side is fine). A failed grasp or
    lift leaves the hand empty and the arm stowed, `obj` where it was (the lift that
    failed left the arm, and so the object, unmoved).
    """
    robot = ctx.robot
    if not robot.reach(top):
        return "reach", robot.last_reason
    if top_down and _flat(ctx, obj) and _hand_tilt_deg(ctx) > GRASP_TILT_DEG:
        reason = f"{obj} reached only with the hand {_hand_tilt_deg(ctx):.0f} deg from top-down"
        robot.stow()
        return "tilted", reason
    err = robot.grasp(obj)
    if err is not None:
        robot.stow()
        return "grasp", err
    robot.carry_along(contents(ctx, obj))
    # a high shelf at the edge of the arm's reach: a shorter lift still clears the surface
    if not any(robot.reach((top[0], top[1], top[2] + lift)) for lift in (LIFT_M, LIFT_M / 2, LIFT_M / 4)):
        reason = robot.last_reason
        robot.release()
        _settle(ctx, ctx.world.bodies[obj])
        robot.stow()
        return "lift", reason
    return None


def _flat(ctx: ExecutionContext, obj: str) -> bool:
    """Whether `obj` (as planned) is flat: its height at most FLAT_RATIO of its smaller footprint side."""
    plan = ctx.world.layout.objects.get(obj)
    return plan is not None and plan.body.hz <= FLAT_RATIO * min(plan.body.hx, plan.body.hy)


def _hand_tilt_deg(ctx: ExecutionContext) -> float:
    """How far the hand's approach axis leans from pointing straight down."""
    _, orn = ctx.robot._ee_pose()
    return math.degrees(math.acos(max(-1.0, min(1.0, -p.getMatrixFromQuaternion(orn)[8]))))


def free_spots(ctx: ExecutionContext, obj: str, surface: str,
               half: tuple[float, float] | None = None, near: str | None = None) -> list[tuple[float, float]]:
    """Points on `surface`'s top where `obj`'s footprint overlaps no other object's AABB, nearest the robot first.

    The top face is the surface's planned body top (furniture) or its AABB top (an object
    used as a surface); the footprint is the held object's current AABB size, or the half
    extents `half` (x, y) when given (the object as it will stand, see `_upright_half`).
    With `near`, only spots whose footprint is within NEXT_TO_M of `near`'s AABB footprint
    are kept, nearest to `near` first (in SPOT_STEP_M bands, each nearest the robot first).
    """
    world = ctx.world
    if half is None:
        lo, hi = _aabb(ctx, obj)
        half = ((hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2)
    hx, hy = half[0] + SPOT_CLEARANCE_M, half[1] + SPOT_CLEARANCE_M
    slo, shi = _aabb(ctx, surface)
    top = surface_top(ctx, surface)
    others = []
    for name in world.layout.objects:
        if name in (obj, surface) or name not in world.bodies:
            continue
        a, b = _aabb(ctx, name)
        # stands on (or just above) that top; what lies under it (the surface's own support) is not in the way
        if a[2] >= top - 0.03 and a[2] <= top + 0.5:
            others.append((a, b))
    xs = np.arange(slo[0] + hx, shi[0] - hx + 1e-9, SPOT_STEP_M)
    ys = np.arange(slo[1] + hy, shi[1] - hy + 1e-9, SPOT_STEP_M)
    spots = []
    for x in xs:
        for y in ys:
            if all(x + hx <= a[0] or x - hx >= b[0] or y + hy <= a[1] or y - hy >= b[1] for a, b in others):
                spots.append((float(x), float(y)))
    rx, ry, _ = ctx.robot.pose()
    spots.sort(key=lambda s: math.hypot(s[0] - rx, s[1] - ry))
    if near is not None:
        ref = _aabb(ctx, near)
        fx, fy = half

        def gap(s: tuple[float, float]) -> float:
            return footprint_gap(((s[0] - fx, s[1] - fy, 0.0), (s[0] + fx, s[1] + fy, 0.0)), ref)

        # nearest `near` first at the grid's resolution; within a band the robot's order stays (the sort is
        # stable), so the spots on the robot's side of `near` come before those behind it
        gaps = {s: gap(s) for s in spots}
        spots = sorted((s for s in spots if gaps[s] <= NEXT_TO_M), key=lambda s: math.ceil(gaps[s] / SPOT_STEP_M))
    return spots


def surface_top(ctx: ExecutionContext, surface: str) -> float:
    """Height of `surface`'s top face."""
    plan = ctx.world.layout.furniture.get(surface)
    if plan is not None:
        return plan.support_z
    return _aabb(ctx, surface)[1][2]


def _upright_half(ctx: ExecutionContext, obj: str, yaw: float) -> tuple[float, float]:
    """Half extents (x, y) of `obj`'s footprint standing upright with its local x axis at world heading `yaw`."""
    b = ctx.world.layout.objects[obj].body
    c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
    return b.hx * c + b.hy * s, b.hx * s + b.hy * c


def _held_yaw(ctx: ExecutionContext, obj: str) -> float:
    """World heading of `obj`'s local x axis, projected on the floor."""
    _, orn = p.getBasePositionAndOrientation(ctx.world.bodies[obj], physicsClientId=ctx.world.client)
    m = p.getMatrixFromQuaternion(orn)
    return math.atan2(m[3], m[0])


def _place_upright(ctx: ExecutionContext, obj: str, top: float,
                   spots_for: Callable[[tuple[float, float]], list[tuple[float, float]]],
                   reach: Callable[[tuple[float, float, float], tuple[float, float, float, float]], bool],
                   axis_yaw: float | None = None) -> bool | None:
    """Bring the held `obj` upright (its planned orientation, any yaw) just above a free spot at height `top`.

    `spots_for(half)` lists the free spots for a footprint of half extents `half` (the
    object as it will stand at a tried yaw); `reach(hand_position, hand_orientation)` moves
    the hand there. The hand orientation follows from the grasp: a hand that grasped at a
    tilt (inside a cavity) must be tilted back, else the object lands on its edge. The
    yaws tried are the held heading and its quarter turns, or, with `axis_yaw`, that
    axis's quarter turns nearest the held heading first (an object squared to a cavity's
    walls fits where a skewed one does not). None when no spot is free at any tried yaw,
    else whether one was reached.
    """
    robot = ctx.robot
    offset = robot.grasp_offset
    plan = ctx.world.layout.objects.get(obj)
    if offset is None or plan is None:
        return False
    inv_pos, inv_orn = p.invertTransform(*offset)
    z = top + plan.body.hz + PLACE_DROP_M
    heading = _held_yaw(ctx, obj)
    any_free = False
    tried = 0
    if axis_yaw is None:
        yaws = [heading + turn for turn in (0.0, math.pi / 2, -math.pi / 2, math.pi)]
    else:
        yaws = sorted((axis_yaw + k * math.pi / 2 for k in range(4)),
                      key=lambda a: abs(math.atan2(math.sin(a - heading), math.cos(a - heading))))
    for psi in yaws:
        spots = spots_for(_upright_half(ctx, obj, psi))
        any_free = any_free or bool(spots)
        obj_orn = p.getQuaternionFromEuler((0.0, 0.0, psi))
        for sx, sy in spots[:6]:
            ee_pos, ee_orn = p.multiplyTransforms((sx, sy, z), obj_orn, inv_pos, inv_orn)
            tried += 1
            if reach(tuple(ee_pos), tuple(ee_orn)):
                return True
            if tried >= 12:
                return False
    return None if not any_free else False


def _reach_from_base(ctx: ExecutionContext, ee_pos: tuple[float, float, float],
                     ee_orn: tuple[float, float, float, float]) -> bool:
    """Reach a hand pose from where the base stands (poses farther than 0.9 m from the shoulder are skipped)."""
    x, y, yaw = ctx.robot.pose()
    shoulder = (x + ARM_MOUNT_X * math.cos(yaw), y + ARM_MOUNT_X * math.sin(yaw), BASE_HEIGHT + SHOULDER_Z)
    if math.dist(shoulder, ee_pos) > 0.9:
        return False
    return ctx.robot.reach(ee_pos, tolerance=0.01, orientation=ee_orn)


def _tilt_deg(ctx: ExecutionContext, obj: str) -> float:
    """How far `obj`'s local z axis leans from the vertical."""
    _, orn = p.getBasePositionAndOrientation(ctx.world.bodies[obj], physicsClientId=ctx.world.client)
    return math.degrees(math.acos(max(-1.0, min(1.0, p.getMatrixFromQuaternion(orn)[8]))))


def place_on_surface(ctx: ExecutionContext, agent: str, obj: str, surface: str) -> SkillResult:
    """Lower the held `obj` onto a free spot of `surface`, release it, let it settle, verify the contact.

    An object hanging tilted in the hand (grasped at a tilt inside a cavity) is brought
    upright first (`_place_upright`); otherwise, or when no upright pose is reachable, it is
    lowered as it hangs.
    """
    if ctx.robot.held != obj:
        return SkillResult(False, f"not holding {obj} (holding {ctx.robot.held})")
    fail = _in_reach(ctx, surface)
    if fail is not None:
        return fail
    return _place(ctx, obj, surface)


def place_next_to_surface(ctx: ExecutionContext, agent: str, obj: str, ref: str, surface: str) -> SkillResult:
    """Place the held `obj` on `surface` like `place_on_surface`, on a free spot within NEXT_TO_M of `ref`.

    `ref` must be on `surface` as the extractor sees it now; the spots nearest `ref` are
    tried first. On success `(obj, ref, surface)` is recorded in `World.next_to`; an object
    that came to rest farther than NEXT_TO_M from `ref` fails (it stays on `surface`).
    """
    world = ctx.world
    if ctx.robot.held != obj:
        return SkillResult(False, f"not holding {obj} (holding {ctx.robot.held})")
    fail = _in_reach(ctx, surface)
    if fail is not None:
        return fail
    if not any(lk.parent == surface and lk.child == ref and lk.kind == "on" for lk in extract_scene_graph(world).links):
        return SkillResult(False, f"{ref} is not on {surface}")
    fail = _in_reach(ctx, ref)
    if fail is not None:
        return fail
    res = _place(ctx, obj, surface, near=ref)
    if not res.ok:
        return res
    gap = footprint_gap(_aabb(ctx, obj), _aabb(ctx, ref))
    if gap > NEXT_TO_M:
        return SkillResult(False, f"{obj} came to rest {gap:.2f} m from {ref} (next to needs <= {NEXT_TO_M} m)",
                           res.sim_time_s, res.steps)
    world.next_to.add((obj, ref, surface))
    return res


def _place(ctx: ExecutionContext, obj: str, surface: str, near: str | None = None) -> SkillResult:
    """The placing shared by place_on_surface and place_next_to_surface (spots next to `near` when given).

    First from where the base stands (`_place_from_here`). When free spots exist but none
    is within the arm's reach from there (the robot stopped at the far side of a large
    table, or beside the wrong end of a sofa), the base drives, collision-checked, to a
    pose from which free spots lie within the arm's reach (`_approach_spots`) and tries
    again; the agent stays at `surface` symbolically (it is still beside it).
    """
    where = f"next to {near} on {surface}" if near is not None else f"on {surface}"
    res = _place_from_here(ctx, obj, surface, near)
    if res is not None:
        return res
    spots = _all_yaw_spots(ctx, obj, surface, near)
    if not spots:
        return SkillResult(False, f"no free spot {where}")
    last = ctx.robot.last_reason
    for stop in APPROACH_STOPS:
        if not _approach_spots(ctx, surface, spots, stop):
            last = ctx.robot.last_reason or last
            continue
        res = _place_from_here(ctx, obj, surface, near)
        if res is not None:
            return res
        last = ctx.robot.last_reason
        spots = _all_yaw_spots(ctx, obj, surface, near)     # nearest the new base pose first
    # A* ends at the first goal cell it meets, which may face the spots at an angle the hand cannot take
    # (the held object's yaw is fixed by the grasp): one spot at a time, spread over the surface
    for spot in _spread(spots, SPREAD_M)[:SPREAD_TRIES]:
        if not _approach_spots(ctx, surface, [spot], APPROACH_STOPS[1]):
            continue
        res = _place_from_here(ctx, obj, surface, near)
        if res is not None:
            return res
        last = ctx.robot.last_reason
    return SkillResult(False, f"no free spot {where} within reach of the arm ({len(spots)} free): {last}")


def _spread(spots: list[tuple[float, float]], apart: float) -> list[tuple[float, float]]:
    """Spots in their order, each at least `apart` from those kept before it."""
    out: list[tuple[float, float]] = []
    for s in spots:
        if all(math.dist(s, t) >= apart for t in out):
            out.append(s)
    return out


def _all_yaw_spots(ctx: ExecutionContext, obj: str, surface: str, near: str | None) -> list[tuple[float, float]]:
    """Free spots for `obj` as it hangs or squared to `surface` at any quarter turn, nearest the robot first."""
    halves = [None, *(_upright_half(ctx, obj, _surface_yaw(ctx, surface) + k * math.pi / 2) for k in (0, 1))]
    out: dict[tuple[float, float], None] = {}
    for half in halves:
        out.update(dict.fromkeys(free_spots(ctx, obj, surface, half, near)))
    rx, ry, _ = ctx.robot.pose()
    return sorted(out, key=lambda s: math.hypot(s[0] - rx, s[1] - ry))


def _surface_yaw(ctx: ExecutionContext, surface: str) -> float:
    """Heading of `surface`'s local x axis (its edges), 0 for a surface without a plan."""
    plan = ctx.world.layout.furniture.get(surface) or ctx.world.layout.objects.get(surface)
    return plan.body.yaw if plan is not None else 0.0


def _place_from_here(ctx: ExecutionContext, obj: str, surface: str, near: str | None) -> SkillResult | None:
    """Place `obj` on a free spot of `surface` the arm reaches from the base's pose; None when it reaches none.

    A tilted object is brought upright first. Else it is lowered as it hangs; when no
    spot fits it as it hangs (or none of those is reached), the hand turns it to stand
    squared to the surface's edges at a quarter turn (an object skewed in the hand needs
    a larger axis-aligned footprint than it covers). A result is returned once the object
    is released (success or not).
    """
    robot = ctx.robot
    top = surface_top(ctx, surface)

    def upright(axis_yaw: float | None) -> bool | None:
        return _place_upright(ctx, obj, top, lambda half: free_spots(ctx, obj, surface, half, near),
                              lambda pos, orn: _reach_from_base(ctx, pos, orn), axis_yaw)

    if _tilt_deg(ctx, obj) > UPRIGHT_TOL_DEG and upright(None):
        return _release_and_settle(ctx, obj, surface)
    spots = free_spots(ctx, obj, surface, near=near)
    lo, hi = _aabb(ctx, obj)
    ee = robot.ee_position()
    off_x, off_y = ee[0] - (lo[0] + hi[0]) / 2, ee[1] - (lo[1] + hi[1]) / 2
    drop = ee[2] - lo[2]
    x, y, yaw = robot.pose()
    shoulder = (x + ARM_MOUNT_X * math.cos(yaw), y + ARM_MOUNT_X * math.sin(yaw), BASE_HEIGHT + SHOULDER_Z)
    last = ""
    for sx, sy in spots:
        target = (sx + off_x, sy + off_y, top + drop + PLACE_DROP_M)
        if math.dist(shoulder, target) > MAX_REACH:
            continue
        if robot.reach(target):
            return _release_and_settle(ctx, obj, surface)
        last = robot.last_reason
    if upright(_surface_yaw(ctx, surface)):
        return _release_and_settle(ctx, obj, surface)
    robot.last_reason = last or robot.last_reason
    return None


def _approach_spots(ctx: ExecutionContext, surface: str, spots: list[tuple[float, float]], stop: float,
                    keep: np.ndarray | None = None) -> bool:
    """Drive the base (collision-checked, A* on the occupancy grid) to within `stop` of one of `spots`, facing it.

    The arm takes its driving pose first (a held object lifted over the base when it would
    stick out, the grid inflated to cover it, as `navigation.navigate` does). The goal cells
    are in `surface`'s room and within MANIP_RANGE of it, and, with `keep` (a function of
    the grid giving a mask of its shape), among the cells it keeps. False, with the reason
    in `robot.last_reason`, when no such pose is reachable or a step is blocked (the base
    then stays where it got to, every pose it took collision-free).
    """
    robot, world = ctx.robot, ctx.world
    radius = navigation._carrying_radius(robot, navigation.ROBOT_RADIUS)
    if radius is None:
        return False
    grid = navigation.OccupancyGrid.from_world(world, robot_radius=radius)
    plan = world.layout.furniture.get(surface)
    region = navigation._room(world, plan.room) if plan is not None else None
    box = navigation._aabb_box(*_aabb(ctx, surface))
    gx, gy = grid.centres()
    avoid = navigation.footprint_distance(box, gx, gy) > MANIP_RANGE
    if keep is not None:
        avoid |= ~keep(grid)
    x0, y0, _ = robot.pose()
    path = navigation.plan_path(grid, (x0, y0), spots[:ARM_SPOTS_GOAL], stop, region, avoid)
    if path is None:
        where = "in front of the opening of" if keep is not None else "on"
        robot.last_reason = f"no base pose within {stop:.2f} m of a free spot {where} {surface} is reachable"
        return False
    cx, cy = x0, y0
    for wx, wy in path:
        if math.hypot(wx - cx, wy - cy) < 1e-9:
            continue
        if not robot.set_base(wx, wy, math.atan2(wy - cy, wx - cx)):
            return False
        cx, cy = wx, wy
    fx, fy = min(spots[:ARM_SPOTS_GOAL], key=lambda s: math.hypot(s[0] - cx, s[1] - cy))
    heading = math.atan2(fy - cy, fx - cx)
    robot.set_base(cx, cy, heading)     # turning in place; keep the heading if blocked
    # the grid's inflation keeps a few centimetres more than the base needs: edge closer, collision-checked
    for _ in range(round(NUDGE_MAX_M / NUDGE_STEP_M)):
        nx, ny = cx + NUDGE_STEP_M * math.cos(heading), cy + NUDGE_STEP_M * math.sin(heading)
        if math.hypot(fx - nx, fy - ny) < NUDGE_KEEP_M or not robot.set_base(nx, ny, heading):
            break
        cx, cy = nx, ny
    robot.last_reason = ""
    return True


def _front_band(ctx: ExecutionContext, r: str, far: float) -> Callable[[navigation.OccupancyGrid], np.ndarray] | None:
    """For a piece with an open front: a mask maker for the grid cells straight in front of the opening.

    The band runs from FRONT_NEAR to `far` off the front face, across the cavity's width
    plus FRONT_SIDE_M a side (`_approach_spots`' `keep`): from there the hand goes in
    through the opening, not through a side panel. None for an open-topped container.
    """
    facing = _facing(ctx, r)
    plan = ctx.world.layout.furniture.get(r)
    cav = _cavity_now(ctx, r)
    if facing is None or plan is None or cav is None:
        return None
    fx, fy = facing
    b = plan.body
    face = (b.x + fx * b.hy, b.y + fy * b.hy)      # the opening is in the body's local +-y face

    def keep(grid: navigation.OccupancyGrid) -> np.ndarray:
        gx, gy = grid.centres()
        depth = (gx - face[0]) * fx + (gy - face[1]) * fy
        lateral = (gx - cav.x) * -fy + (gy - cav.y) * fx
        return (depth >= navigation.FRONT_NEAR) & (depth <= far) & (np.abs(lateral) <= cav.hx + FRONT_SIDE_M)

    return keep


def _release_and_settle(ctx: ExecutionContext, obj: str, surface: str) -> SkillResult:
    """Open the hand over `surface`, let `obj` settle, stow, and verify it rests on `surface`."""
    robot, world = ctx.robot, ctx.world
    robot.release()
    body = world.bodies[obj]
    # a body carried by resets may have been put to sleep by Bullet: wake it, or it hangs in the air
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=world.client)
    steps = _settle(ctx, body)
    robot.stow()
    steps += _settle(ctx, body)
    if not in_contact(ctx, obj, surface):
        (px, py, pz), _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
        return SkillResult(False, f"{obj} did not come to rest on {surface} (it is at ({px:.2f}, {py:.2f}, "
                                  f"{pz:.2f}))", steps * TIME_STEP, steps)
    _heat_if_on(ctx, obj, surface)
    return SkillResult(True, "", steps * TIME_STEP, steps)


# ---------------------------------------------------------------------- receptacles
def _cavity_now(ctx: ExecutionContext, r: str) -> Box | None:
    """`r`'s cavity (furniture or object container) in its body's current pose, as scenes/extract.py sees it."""
    world = ctx.world
    plan = world.layout.furniture.get(r) or world.layout.objects.get(r)
    cavity = getattr(plan, "cavity", None)
    if plan is None or cavity is None or r not in world.bodies:
        return None
    body = plan.body
    c, s = math.cos(-body.yaw), math.sin(-body.yaw)
    dx, dy = cavity.x - body.x, cavity.y - body.y
    local = (c * dx - s * dy, s * dx + c * dy, cavity.z - body.z)
    pos, orn = p.getBasePositionAndOrientation(world.bodies[r], physicsClientId=world.client)
    centre, _ = p.multiplyTransforms(pos, orn, local, (0.0, 0.0, 0.0, 1.0))
    yaw = p.getEulerFromQuaternion(orn)[2] + cavity.yaw - body.yaw
    return Box(centre[0], centre[1], centre[2], cavity.hx, cavity.hy, cavity.hz, yaw)


def inside_cavity(ctx: ExecutionContext, obj: str, r: str) -> bool:
    """Whether `obj`'s centre lies in `r`'s cavity (the extractor's containment test)."""
    cavity = _cavity_now(ctx, r)
    if cavity is None:
        return False
    pos, _ = p.getBasePositionAndOrientation(ctx.world.bodies[obj], physicsClientId=ctx.world.client)
    return box_contains(cavity, *pos, CAVITY_MARGIN_M)


def _receptacle_ready(ctx: ExecutionContext, r: str) -> SkillResult | None:
    """None when `r` has a cavity that is open (door past half-open, or store is_open), else the failure."""
    world = ctx.world
    if _cavity_now(ctx, r) is None:
        return SkillResult(False, f"{r} is not a receptacle (it has no cavity)")
    if r in world.doors:
        if not world.is_open(r):
            return SkillResult(False, f"{r} is closed")
    elif world.states.get(r, {}).get("can_be_opened") is True and world.states[r].get("is_open") is not True:
        return SkillResult(False, f"{r} is closed")
    return None


def _facing(ctx: ExecutionContext, r: str) -> tuple[float, float] | None:
    """Unit (x, y) direction out of `r`'s open front (None for an open-topped object container)."""
    plan = ctx.world.layout.furniture.get(r)
    if plan is None or plan.cavity is None:
        return None
    b, cav = plan.body, plan.cavity
    c, s = math.cos(-b.yaw), math.sin(-b.yaw)
    ly = s * (cav.x - b.x) + c * (cav.y - b.y)
    sign = 1.0 if ly >= 0 else -1.0
    return -math.sin(b.yaw) * sign, math.cos(b.yaw) * sign


def _line_clear_move(ctx: ExecutionContext, x: float, y: float, yaw: float) -> bool:
    """Drive the base to (x, y, yaw) straight or along an L (x first or y first), collision-checked every 5 cm.

    False, and the base put back, when every such route is blocked.
    """
    robot = ctx.robot
    x0, y0, yaw0 = robot.pose()

    def leg(xa: float, ya: float, xb: float, yb: float, ya_yaw: float, yb_yaw: float) -> bool:
        n = max(1, math.ceil(math.hypot(xb - xa, yb - ya) / 0.05))
        dyaw = math.atan2(math.sin(yb_yaw - ya_yaw), math.cos(yb_yaw - ya_yaw))
        return all(robot.set_base(xa + k / n * (xb - xa), ya + k / n * (yb - ya), ya_yaw + k / n * dyaw)
                   for k in range(1, n + 1))

    for via in (None, (x, y0), (x0, y)):
        if via is None:
            ok = leg(x0, y0, x, y, yaw0, yaw)
        else:
            ok = leg(x0, y0, via[0], via[1], yaw0, yaw0) and leg(via[0], via[1], x, y, yaw0, yaw)
        if ok:
            return True
        robot.set_base(x0, y0, yaw0)
    return False


def _front_poses(ctx: ExecutionContext, r: str, point: tuple[float, float]) -> list[tuple[float, float, float]]:
    """Base poses in front of `r`'s opening, facing `point`, within MANIP_RANGE of `r`, nearest the robot first."""
    facing = _facing(ctx, r)
    if facing is None:
        return []
    fx, fy = facing
    lo, hi = _aabb(ctx, r)
    plan = ctx.world.layout.furniture[r]
    b = plan.body
    front = (b.x + fx * b.hy, b.y + fy * b.hy) if abs(fy) >= abs(fx) else (b.x + fx * b.hx, b.y + fy * b.hx)
    out = []
    for back in (0.35, 0.4, 0.5, 0.6):
        for side in (0.0, -0.1, 0.1, -0.2, 0.2):
            bx = point[0] * abs(fy) + front[0] * abs(fx) + fx * back + side * -fy
            by = point[1] * abs(fx) + front[1] * abs(fy) + fy * back + side * fx
            yaw = math.atan2(point[1] - by, point[0] - bx)
            dx = max(lo[0] - bx, 0.0, bx - hi[0])
            dy = max(lo[1] - by, 0.0, by - hi[1])
            if math.hypot(dx, dy) <= MANIP_RANGE:
                out.append((bx, by, yaw))
    rx, ry, _ = ctx.robot.pose()
    out.sort(key=lambda q: math.hypot(q[0] - rx, q[1] - ry))
    return out


#: Whether `_container_obstacles` is in force; `_clear_of_container_first` turns it off for its second try.
_KEEP_CLEAR = [True]


def _clear_of_container_first(ctx: ExecutionContext, r: str, attempt: Callable[[], SkillResult],
                              held: str | None) -> SkillResult:
    """Run `attempt` with the arm kept clear of the object container `r` (`_container_obstacles`); if that fails,
    once more without (the arm may then press into the container, and physics pushes it, as before).
    The second try runs only while the hand holds `held` as before (a failed place still
    holds its object, a failed pick still has an empty hand).

    Reaching over the rim is what a careful arm does and what keeps a toy box in place; but a
    sack on the floor or a bowl beside the base may leave no pose clear of the rim, and a rim
    pushed aside a few centimetres still leaves the action physically done.
    """
    res = attempt()
    if res.ok or r not in ctx.world.layout.objects or not _KEEP_CLEAR[0] or ctx.robot.held != held:
        return res
    _KEEP_CLEAR[0] = False
    try:
        again = attempt()
    finally:
        _KEEP_CLEAR[0] = True
    return again if again.ok else res


def _container_obstacles(ctx: ExecutionContext, r: str, exclude: str | None = None) -> list[int]:
    """What the arm must not sink into when it reaches into the object container `r` (none for furniture).

    An open-topped container is a dynamic body, and so is what lies in it: the arm's
    static-body check does not see them, and an arm through a toy box's wall would shove
    the box, and everything in it, across the table. `exclude` (the object to grasp) and
    the held object are left out.
    """
    world = ctx.world
    if not _KEEP_CLEAR[0] or r not in world.layout.objects or r not in world.bodies:
        return []
    out = [world.bodies[r]]
    for name in world.layout.objects:
        if name not in (r, exclude, ctx.robot.held) and name in world.bodies and inside_cavity(ctx, name, r):
            out.append(world.bodies[name])
    return out


def _reach_in(ctx: ExecutionContext, r: str, target: tuple[float, float, float],
              orientation: tuple[float, float, float, float] | None = None, exclude: str | None = None) -> bool:
    """Reach `target` inside `r`: from where the base is, else from a base pose in front of the opening.

    With `orientation`, the hand must arrive in it (placing an object upright). Into an
    object container, the arm and the held object must not sink into it or its other
    contents (`_container_obstacles`; `exclude` is the object to be grasped).
    """
    robot = ctx.robot
    tol = 0.03 if orientation is None else 0.01
    avoid = _container_obstacles(ctx, r, exclude)
    if robot.reach(target, tol, orientation, avoid):
        return True
    last = robot.last_reason
    start = robot.pose()
    for pose in _front_poses(ctx, r, target[:2]):
        if not _line_clear_move(ctx, *pose):
            continue
        if robot.reach(target, tol, orientation, avoid):
            return True
        last = robot.last_reason
        _line_clear_move(ctx, *start)
    robot.last_reason = last
    return False


def _withdraw(ctx: ExecutionContext, r: str, z: float) -> bool:
    """Pull the hand (and what it holds) straight out of `r`'s opening at height `z`, then stow."""
    robot = ctx.robot
    facing = _facing(ctx, r)
    ee = robot.ee_position()
    if facing is not None:
        cav = _cavity_now(ctx, r)
        assert cav is not None
        # the hand leaves the cavity box past its front face, plus a margin (layout yaws are 0 or pi)
        half = cav.hy if abs(facing[1]) >= abs(facing[0]) else cav.hx
        d = half - ((ee[0] - cav.x) * facing[0] + (ee[1] - cav.y) * facing[1]) + 0.12
        if not robot.reach((ee[0] + facing[0] * d, ee[1] + facing[1] * d, z)):
            return False
    return robot.stow()


def pick_from_receptacle(ctx: ExecutionContext, agent: str, obj: str, r: str) -> SkillResult:
    """Reach `obj` on `r`'s cavity floor (from the open front when needed), grasp it, lift it and pull it out.

    `r` must be open: its door past half its open angle (`World.is_open`), or, with no
    door, `is_open` true in the state store when it `can_be_opened`. From an object
    container, a reach clear of its rim is tried first (`_clear_of_container_first`).
    """
    return _clear_of_container_first(ctx, r, lambda: _pick_from_receptacle(ctx, obj, r), None)


def _pick_from_receptacle(ctx: ExecutionContext, obj: str, r: str) -> SkillResult:
    robot = ctx.robot
    fail = _ready_to_pick(ctx, obj, r)
    if fail is not None:
        return fail
    fail = _receptacle_ready(ctx, r)
    if fail is not None:
        return fail
    if not inside_cavity(ctx, obj, r):
        return SkillResult(False, f"{obj} is not in {r}")
    lo, hi = _aabb(ctx, obj)
    top = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.01)
    start = robot.pose()
    if not _reach_in(ctx, r, top, exclude=obj):
        last = robot.last_reason
        # as placing inside does: into the band in front of the opening, within reach of the object
        for keep, stop in _cavity_approaches(ctx, r):
            if _approach_spots(ctx, r, [top[:2]], stop, keep):
                start = robot.pose()
                if _reach_in(ctx, r, top, exclude=obj):
                    break
            last = f"{last}; {robot.last_reason}"
        else:
            return SkillResult(False, f"{obj} is out of reach of the arm in {r}: {last}")
    err = robot.grasp(obj)
    if err is not None:
        robot.stow()
        _line_clear_move(ctx, *start)
        return SkillResult(False, f"cannot grasp {obj}: {err}")
    robot.carry_along(contents(ctx, obj))
    cav = _cavity_now(ctx, r)
    assert cav is not None
    # under a top panel the lift only clears the floor; an open-topped container is lifted out
    lift = min(INNER_LIFT_M, max(0.0, cav.z + cav.hz - hi[2]) / 2) if _facing(ctx, r) is not None else LIFT_M
    z = top[2] + lift
    if not robot.reach((top[0], top[1], z)) or not _withdraw(ctx, r, z):
        robot.release()
        _settle(ctx, ctx.world.bodies[obj])
        robot.stow()
        return SkillResult(False, f"cannot lift {obj} out of {r}: {robot.last_reason}")
    return SkillResult(True, "")


def cavity_free_spots(ctx: ExecutionContext, obj: str, r: str, half: tuple[float, float] | None = None,
                      near: str | None = None) -> list[tuple[float, float]]:
    """Points on `r`'s cavity floor where the held `obj` fits beside what is already inside.

    The footprint is the held object's current AABB (as it hangs), or the half extents
    `half` (x, y) of the object as it will stand; it keeps CAVITY_SIDE_M off the cavity
    walls, and the object must fit under the cavity's top. Spots nearest the
    opening come first (a furniture cavity is reached through its front), then those snug
    against a side wall or a neighbour (so the free width left stays in one piece), then
    nearest the robot. With `near`, only spots within NEXT_TO_M of `near` count, nearest it first.
    """
    cav = _cavity_now(ctx, r)
    if cav is None:
        return []
    lo, hi = _aabb(ctx, obj)
    height = hi[2] - lo[2]
    if half is None:
        half = ((hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2)
    else:
        height = 2 * ctx.world.layout.objects[obj].body.hz
    hx, hy = half[0] + SPOT_CLEARANCE_M, half[1] + SPOT_CLEARANCE_M
    if height + PLACE_DROP_M > 2 * cav.hz:
        return []
    swap = abs(math.sin(cav.yaw)) > 0.5              # layout yaws are multiples of pi/2
    cx, cy = (cav.hy, cav.hx) if swap else (cav.hx, cav.hy)
    others = [_aabb(ctx, name) for name in ctx.world.layout.objects
              if name not in (obj, r) and name in ctx.world.bodies and inside_cavity(ctx, name, r)]
    xs = np.arange(cav.x - cx + CAVITY_SIDE_M + hx, cav.x + cx - CAVITY_SIDE_M - hx + 1e-9, SPOT_STEP_M)
    ys = np.arange(cav.y - cy + CAVITY_SIDE_M + hy, cav.y + cy - CAVITY_SIDE_M - hy + 1e-9, SPOT_STEP_M)
    spots = [(float(x), float(y)) for x in xs for y in ys
             if all(x + hx <= a[0] or x - hx >= b[0] or y + hy <= a[1] or y - hy >= b[1] for a, b in others)]
    rx, ry, _ = ctx.robot.pose()
    facing = _facing(ctx, r)
    if facing is None:
        spots.sort(key=lambda s: math.hypot(s[0] - rx, s[1] - ry))
    else:   # depth behind the front face, in SPOT_STEP_M bands; then snug against a side wall or a neighbour
        # (a box put in the middle of a fridge leaves two gaps, neither wide enough for the next box); then
        # nearest the robot
        along = (abs(facing[1]) >= abs(facing[0]))     # the opening's width runs along x
        wall_lo, wall_hi = (cav.x - cx, cav.x + cx) if along else (cav.y - cy, cav.y + cy)

        def side_gap(s: tuple[float, float]) -> float:
            c, h = (s[0], hx) if along else (s[1], hy)
            o, oh = (s[1], hy) if along else (s[0], hx)
            lo_edge, hi_edge = wall_lo, wall_hi
            for a, b in others:
                (alo, ahi), (blo, bhi) = ((a[0], b[0]), (a[1], b[1])) if along else ((a[1], b[1]), (a[0], b[0]))
                if blo < o + oh and bhi > o - oh:      # beside the spot, in its depth band
                    if ahi <= c - h + 1e-9:
                        lo_edge = max(lo_edge, ahi)
                    elif alo >= c + h - 1e-9:
                        hi_edge = min(hi_edge, alo)
            return min(c - h - lo_edge, hi_edge - c - h)

        spots.sort(key=lambda s: (round(-((s[0] - cav.x) * facing[0] + (s[1] - cav.y) * facing[1]) / SPOT_STEP_M),
                                  math.floor(max(0.0, side_gap(s) - CAVITY_SIDE_M) / SPOT_STEP_M),
                                  math.hypot(s[0] - rx, s[1] - ry)))
    if near is not None:
        ref = _aabb(ctx, near)
        gaps = {s: footprint_gap(((s[0] - hx, s[1] - hy, 0.0), (s[0] + hx, s[1] + hy, 0.0)), ref) for s in spots}
        spots = sorted((s for s in spots if gaps[s] <= NEXT_TO_M), key=lambda s: math.ceil(gaps[s] / SPOT_STEP_M))
    return spots


def _heat_if_on(ctx: ExecutionContext, obj: str, support: str) -> None:
    """The domain's conditional effect of every place action: a powered-on heating device heats what it gets."""
    states = ctx.world.states.get(support, {})
    if states.get("is_heating_device") is True and states.get("is_powered_on") is True:
        ctx.world.states.setdefault(obj, {})["is_heated"] = True


def _place_inside(ctx: ExecutionContext, obj: str, r: str, near: str | None = None) -> SkillResult:
    """Lower the held `obj` onto a free spot of `r`'s cavity floor, release, withdraw, verify containment.

    First from where the base stands (or a pose just in front of the opening, `_reach_in`).
    When free spots exist but the arm reaches none (the robot stopped far off, beside the
    carcass or behind an open door), the base drives, collision-checked on the occupancy
    grid, into the band in front of the opening within reach of a spot (`_front_band`), as
    placing on a surface does (`_approach_spots`), and tries again.
    """
    where = f"next to {near} in {r}" if near is not None else f"in {r}"
    res = _place_inside_from_here(ctx, obj, r, near, where)
    if isinstance(res, SkillResult):
        return res
    cav = _cavity_now(ctx, r)
    assert cav is not None
    spots: dict[tuple[float, float], None] = dict.fromkeys(cavity_free_spots(ctx, obj, r, near=near))
    for k in (0, 1):
        spots.update(dict.fromkeys(cavity_free_spots(ctx, obj, r, _upright_half(ctx, obj, cav.yaw + k * math.pi / 2),
                                                     near)))
    if not spots:
        return SkillResult(False, res)
    ordered = sorted(spots, key=lambda s: math.hypot(s[0] - ctx.robot.pose()[0], s[1] - ctx.robot.pose()[1]))
    last = res
    for keep, stop in _cavity_approaches(ctx, r):
        if not _approach_spots(ctx, r, ordered, stop, keep):
            last = f"{res}; {ctx.robot.last_reason}"
            continue
        again = _place_inside_from_here(ctx, obj, r, near, where)
        if isinstance(again, SkillResult):
            return again
        last = again
    return SkillResult(False, last)


def _cavity_approaches(ctx: ExecutionContext, r: str) -> list[tuple[Callable[..., np.ndarray] | None, float]]:
    """The (`keep`, stop distance) pairs `_approach_spots` tries for reaching into `r`, in turn.

    A piece with an open front: the bands in front of the opening (FRONT_BANDS) within
    FRONT_REACH_M of a spot; an open-topped container: anywhere within APPROACH_STOPS.
    """
    bands = [(_front_band(ctx, r, far), FRONT_REACH_M) for far in FRONT_BANDS]
    if all(keep is not None for keep, _ in bands):
        return bands
    return [(None, stop) for stop in APPROACH_STOPS]


def _place_inside_from_here(ctx: ExecutionContext, obj: str, r: str, near: str | None,
                            where: str) -> SkillResult | str:
    """`_place_inside` from the base's pose (or one in front of the opening): the result once released, else why not.

    A str means no free spot was reached (the base is back where it was, the arm stowed).
    """
    robot, world = ctx.robot, ctx.world
    cav = _cavity_now(ctx, r)
    assert cav is not None
    floor = cav.z - cav.hz
    start = robot.pose()
    # squared to the cavity's walls first: a skewed or tilted object wastes the little room there is
    upright = _place_upright(ctx, obj, floor, lambda half: cavity_free_spots(ctx, obj, r, half, near),
                             lambda pos, orn: _reach_in(ctx, r, pos, orn), axis_yaw=cav.yaw)
    if not upright:
        upright_failure = f" (upright: {robot.last_reason})" if upright is False else ""
        spots = cavity_free_spots(ctx, obj, r, near=near)
        if not spots:
            return f"no free spot {where} for {obj} as it hangs{upright_failure}"
        lo, hi = _aabb(ctx, obj)
        ee = robot.ee_position()
        off_x, off_y = ee[0] - (lo[0] + hi[0]) / 2, ee[1] - (lo[1] + hi[1]) / 2
        drop = ee[2] - lo[2]
        last = ""
        for x, y in spots[:8]:
            if _reach_in(ctx, r, (x + off_x, y + off_y, floor + drop + PLACE_DROP_M)):
                break
            last = robot.last_reason
        else:
            robot.stow()
            _line_clear_move(ctx, *start)
            return f"no free spot {where} within reach of the arm ({len(spots)} free): {last}"
    robot.release()
    body = world.bodies[obj]
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=world.client)
    steps = _settle(ctx, body)
    if not _withdraw(ctx, r, robot.ee_position()[2]):
        robot.stow()
    steps += _settle(ctx, body)
    if not inside_cavity(ctx, obj, r):
        (px, py, pz), _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
        return SkillResult(False, f"{obj} did not come to rest in {r} (it is at ({px:.2f}, {py:.2f}, {pz:.2f}))",
                           steps * TIME_STEP, steps)
    _heat_if_on(ctx, obj, r)
    return SkillResult(True, "", steps * TIME_STEP, steps)


def place_in_receptacle(ctx: ExecutionContext, agent: str, obj: str, r: str) -> SkillResult:
    """Put the held `obj` into the open `r`: on its cavity floor, front spots first, released and settled.

    `r` must be open as for pick_from_receptacle; the hand goes in top-down from the base
    pose or from a collision-checked pose in front of the opening, and withdraws the same way.
    Success means the extractor's containment test holds for `obj` in `r` afterwards.
    """
    if ctx.robot.held != obj:
        return SkillResult(False, f"not holding {obj} (holding {ctx.robot.held})")
    fail = _in_reach(ctx, r) or _receptacle_ready(ctx, r)
    if fail is not None:
        return fail
    return _clear_of_container_first(ctx, r, lambda: _place_inside(ctx, obj, r), obj)


def place_next_to_inside(ctx: ExecutionContext, agent: str, obj: str, ref: str, r: str) -> SkillResult:
    """Put the held `obj` into `r` on a free spot within NEXT_TO_M of `ref`, which must be in `r` already.

    On success `(obj, ref, r)` is recorded in `World.next_to` (the extractor keeps it while
    both stay in `r` close together); an object that rolled away from `ref` fails.
    """
    world = ctx.world
    if ctx.robot.held != obj:
        return SkillResult(False, f"not holding {obj} (holding {ctx.robot.held})")
    fail = _in_reach(ctx, r) or _receptacle_ready(ctx, r)
    if fail is not None:
        return fail
    if not any(lk.parent == r and lk.child == ref and lk.kind == "in" for lk in extract_scene_graph(world).links):
        return SkillResult(False, f"{ref} is not in {r}")
    res = _clear_of_container_first(ctx, r, lambda: _place_inside(ctx, obj, r, near=ref), obj)
    if not res.ok:
        return res
    gap = footprint_gap(_aabb(ctx, obj), _aabb(ctx, ref))
    if gap > NEXT_TO_M:
        return SkillResult(False, f"{obj} came to rest {gap:.2f} m from {ref} (next to needs <= {NEXT_TO_M} m)",
                           res.sim_time_s, res.steps)
    world.next_to.add((obj, ref, r))
    return res


# ---------------------------------------------------------------------- open and close
def _drive_door(ctx: ExecutionContext, name: str, target: float) -> SkillResult:
    """Drive the door joint with a position motor until it is within DOOR_TOL_RAD of `target`.

    The world's hinge-friction motor (zero-velocity) is restored afterwards so the door
    stays where it was driven; a door blocked by the robot or anything else fails.
    """
    world = ctx.world
    door = world.doors[name]
    cid = world.client
    p.setJointMotorControl2(door.body, door.joint, p.POSITION_CONTROL, targetPosition=target, force=DOOR_FORCE,
                            maxVelocity=1.5, physicsClientId=cid)
    max_steps = round(DOOR_MAX_S / TIME_STEP)
    steps = 0
    try:
        while steps < max_steps:
            world.step()
            steps += 1
            if abs(world.door_angle(name) - target) < DOOR_TOL_RAD:
                break
    finally:
        p.setJointMotorControl2(door.body, door.joint, p.VELOCITY_CONTROL, targetVelocity=0.0,
                                force=DOOR_HOLD_TORQUE, physicsClientId=cid)
    angle = world.door_angle(name)
    if abs(angle - target) >= DOOR_TOL_RAD:
        return SkillResult(False, f"door of {name} blocked at {math.degrees(angle):.0f} deg "
                                  f"(target {math.degrees(target):.0f} deg)", steps * TIME_STEP, steps)
    return SkillResult(True, "", steps * TIME_STEP, steps)


def _clear_door_swing(ctx: ExecutionContext, name: str) -> SkillResult:
    """Back the base out of the floor `name`'s door sweeps, if it stands there (a collision-checked drive).

    A robot that stopped in front of an opening to reach in stands where the door swings
    when it is closed (and any stop pose may lie there for an opening): the panel would
    hit the base. It drives to a stop pose outside the swing, within reach of `name`
    (`navigation.navigate` keeps a door's swing out of the goal cells); a failure says why.
    """
    world, robot = ctx.world, ctx.robot
    door = world.doors[name].plan
    x, y, _ = robot.pose()
    keep = navigation.swing_keepout(door)
    if float(navigation.door_swing_distance(door, x, y)) >= keep:
        return SkillResult(True, "")
    res = None
    for stop in (ARM_STANDOFF, MANIP_RANGE):
        res = navigation.navigate(world, robot, name, stop_within=stop)
        if res.ok or res.poses:
            break
    assert res is not None
    if not res.ok:
        return SkillResult(False, f"base at ({x:.2f}, {y:.2f}) is in the swing of {name}'s door and cannot back out: "
                                  f"{res.reason}", res.sim_time_s, res.steps)
    return SkillResult(True, "", res.sim_time_s, res.steps)


def _open_close(ctx: ExecutionContext, agent: str, name: str, opening: bool) -> SkillResult:
    if ctx.robot.held is not None:
        return SkillResult(False, f"hand is not empty: holding {ctx.robot.held}")
    fail = _in_reach(ctx, name)
    if fail is not None:
        return fail
    world = ctx.world
    if name in world.doors:
        plan = world.doors[name].plan
        backed = _clear_door_swing(ctx, name)
        if not backed.ok:
            return backed
        res = _drive_door(ctx, name, plan.open_angle if opening else 0.0)
        return SkillResult(res.ok, res.reason, backed.sim_time_s + res.sim_time_s, backed.steps + res.steps)
    states = world.states.get(name, {})
    if states.get("can_be_opened") is True:
        states["is_open"] = opening
        return SkillResult(True, "")
    return SkillResult(False, f"{name} cannot be opened")


def open_(ctx: ExecutionContext, agent: str, name: str) -> SkillResult:
    """Open `name`: swing its door to the open angle, or (no door) set the store's is_open."""
    return _open_close(ctx, agent, name, True)


def close(ctx: ExecutionContext, agent: str, name: str) -> SkillResult:
    """Close `name`: swing its door to 0, or (no door) clear the store's is_open."""
    return _open_close(ctx, agent, name, False)


# ---------------------------------------------------------------------- power
def _powerable(ctx: ExecutionContext, name: str) -> SkillResult | dict[str, bool]:
    fail = _in_reach(ctx, name)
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


# ---------------------------------------------------------------------- dispatch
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

__all__ = ["ARM_STANDOFF", "MANIP_RANGE", "SKILLS", "close", "distance_to", "free_spots", "in_contact",
           "navigate", "open_", "pick_from_surface", "place_in_receptacle", "place_next_to_inside",
           "place_next_to_surface", "place_on_surface", "power_off",
           "power_on", "surface_top"]
