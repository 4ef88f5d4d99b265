"""Moving the base closer for manipulation: to within the arm's reach of free spots, or in front of an opening.

A place whose free spots all lie beyond the arm's reach from where the base stopped (the
far side of a large table, the wrong end of a sofa) drives the base, collision-checked
on the occupancy grid, to within reach of one (`approach_spots`), and the base edges a
few centimetres closer than the grid's inflation, every pose collision-checked. Placing
into (or picking from) a cavity the arm cannot reach drives the base the same way into
the band straight in front of the opening (`_front_band`, `cavity_approaches`), then
reaches in. `line_clear_move` drives the base straight (or along an L) to a nearby pose
and back, collision-checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from skills import navigation
from skills.base import ExecutionContext
from skills.geometry_helpers import MANIP_RANGE, aabb, cavity_now, opening_direction

#: A place with no free spot in the arm's reach moves the base to within these distances of a
#: free spot (tried in turn), so the spot lies about 0.6-0.8 m from the shoulder.
APPROACH_STOPS = (0.6, 0.75, 0.9)
#: How many free spots (nearest the robot first) are goals of that move.
ARM_SPOTS_GOAL = 40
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


def approach_spots(ctx: ExecutionContext, surface: str, spots: list[tuple[float, float]], stop: float,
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
    radius = navigation.carrying_radius(robot, navigation.ROBOT_RADIUS)
    if radius is None:
        return False
    grid = navigation.OccupancyGrid.from_world(world, robot_radius=radius)
    plan = world.layout.furniture.get(surface)
    region = navigation.room_named(world, plan.room) if plan is not None else None
    box = navigation.aabb_box(*aabb(ctx, surface))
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
    plus FRONT_SIDE_M a side (`approach_spots`' `keep`): from there the hand goes in
    through the opening, not through a side panel. None for an open-topped container.
    """
    facing = opening_direction(ctx, r)
    plan = ctx.world.layout.furniture.get(r)
    cav = cavity_now(ctx, r)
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


def cavity_approaches(ctx: ExecutionContext, r: str) -> list[tuple[Callable[..., np.ndarray] | None, float]]:
    """The (`keep`, stop distance) pairs `approach_spots` tries for reaching into `r`, in turn.

    A piece with an open front: the bands in front of the opening (FRONT_BANDS) within
    FRONT_REACH_M of a spot; an open-topped container: anywhere within APPROACH_STOPS.
    """
    bands = [(_front_band(ctx, r, far), FRONT_REACH_M) for far in FRONT_BANDS]
    if all(keep is not None for keep, _ in bands):
        return bands
    return [(None, stop) for stop in APPROACH_STOPS]


def line_clear_move(ctx: ExecutionContext, x: float, y: float, yaw: float) -> bool:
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

__all__ = ["APPROACH_STOPS", "ARM_SPOTS_GOAL", "FRONT_BANDS", "FRONT_REACH_M", "FRONT_SIDE_M", "NUDGE_KEEP_M",
           "NUDGE_MAX_M", "NUDGE_STEP_M", "approach_spots", "cavity_approaches", "line_clear_move"]
