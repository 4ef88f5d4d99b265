"""Navigation: an occupancy grid rasterised from the physics world, A* on it, and a base that follows the path.

Why a grid from the *world* (not the layout): the world is the truth after skills ran —
an opened fridge door sweeps into the aisle, a test or skill may add a blocking body —
so the grid is rebuilt from the static bodies' current AABBs, base and each link apart (a
door counts at its current angle, and an open door does not block the floor in front of
the opening, as the union box of carcass and door would). Objects are ignored: they are
small and sit on furniture.

The planner is 8-connected A* (diagonal cost sqrt 2, no cutting a corner past an occupied
cell). Its goal is any free cell within `stop_within` (1.5 m, as in the paper) of the
target's footprint, restricted to the target's room so the robot never "arrives" on the
far side of a wall. The robot then moves cell by cell with a collision-checked
`Robot.set_base` at every step; it never teleports to the goal, and a blocked step or a
missing path is reported with a reason.

Two things widen what the robot must keep clear of. A piece with a door is approached to
a stop pose outside the door's swept floor (`door_swing_distance`), so that opening or
closing it does not drive the panel into the base. A held object sticks out of the base's
circle: the grid is then inflated by the radius that covers the base and the held object
(after lifting it over the base, `Robot.carry`, which usually keeps it within the base's
own radius).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scenes.geometry import Box, DoorPlan, RoomPlan
from scenes.world import box_contains
from skills.robot import BASE_HEIGHT, Robot, body_aabb, link_aabbs, static_bodies

if TYPE_CHECKING:
    from scenes.world import World

XY = tuple[float, float]

STOP_WITHIN = 1.5
#: Nominal base speed, used to turn a path length into simulated time (the base is kinematic).
BASE_SPEED = 0.5
#: Static bodies entirely above this are no obstacle to the robot (it is about 1.3 m tall stowed).
ROBOT_TOP = BASE_HEIGHT + 1.0
#: How far from an occupied start cell the planner looks for a free cell to start from.
START_SEARCH_M = 0.5
#: The grid's default inflation: base radius 0.3 m plus slack for the stowed arm and cell discretisation.
ROBOT_RADIUS = 0.35
#: Slack added to a held object's footprint radius when it sets the grid's inflation.
HELD_MARGIN = 0.05
#: Clearance a stop pose keeps from a door's swept floor, on top of the grid's inflation and the panel's
#: half thickness (the stowed arm's links stick out of the base's circle by a few centimetres).
SWING_MARGIN = 0.05
#: `navigate(..., beside=True)`: the stop cell's nearest footprint point keeps this far from a corner.
SIDE_INSET = 0.25
_SQRT2 = math.sqrt(2.0)
_MOVES = ((1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0),
          (1, 1, _SQRT2), (1, -1, _SQRT2), (-1, 1, _SQRT2), (-1, -1, _SQRT2))


@dataclass
class OccupancyGrid:
    """`occupied[i, j]` is the cell whose centre is (x0 + (i + 0.5) * resolution, y0 + (j + 0.5) * resolution)."""

    occupied: np.ndarray
    x0: float
    y0: float
    resolution: float
    robot_radius: float = 0.35

    @classmethod
    def from_world(cls, world: World, resolution: float = 0.1, robot_radius: float = ROBOT_RADIUS) -> OccupancyGrid:
        """Rasterise the static bodies (walls, furniture with doors at their angle) inflated by `robot_radius`."""
        rooms = world.layout.rooms
        pad = 0.5
        x0 = min(r.x0 for r in rooms) - pad
        y0 = min(r.y0 for r in rooms) - pad
        nx = math.ceil((max(r.x1 for r in rooms) + pad - x0) / resolution)
        ny = math.ceil((max(r.y1 for r in rooms) + pad - y0) / resolution)
        grid = cls(np.zeros((nx, ny), dtype=bool), x0, y0, resolution, robot_radius)
        for body in static_bodies(world):
            # Base and links one by one: the union of a carcass and its open door would
            # cover the very floor in front of the opening that the robot must stand on.
            for lo, hi in link_aabbs(world.client, body):
                if lo[2] > ROBOT_TOP or hi[2] <= 0.01:      # overhead, or flat on the floor
                    continue
                grid.mark_rect(lo[0] - robot_radius, lo[1] - robot_radius, hi[0] + robot_radius,
                               hi[1] + robot_radius)
        return grid

    @classmethod
    def empty(cls, nx: int, ny: int, resolution: float = 1.0, x0: float = 0.0, y0: float = 0.0) -> OccupancyGrid:
        """An all-free grid (for hand-made maps and tests)."""
        return cls(np.zeros((nx, ny), dtype=bool), x0, y0, resolution, 0.0)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    def mark_rect(self, xa: float, ya: float, xb: float, yb: float) -> None:
        """Occupy every cell whose centre lies in the rectangle [xa, xb] x [ya, yb]."""
        r = self.resolution
        i0 = max(math.ceil((xa - self.x0) / r - 0.5), 0)
        i1 = min(math.floor((xb - self.x0) / r - 0.5), self.shape[0] - 1)
        j0 = max(math.ceil((ya - self.y0) / r - 0.5), 0)
        j1 = min(math.floor((yb - self.y0) / r - 0.5), self.shape[1] - 1)
        if i0 <= i1 and j0 <= j1:
            self.occupied[i0:i1 + 1, j0:j1 + 1] = True

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return math.floor((x - self.x0) / self.resolution), math.floor((y - self.y0) / self.resolution)

    def centre(self, i: int, j: int) -> XY:
        return self.x0 + (i + 0.5) * self.resolution, self.y0 + (j + 0.5) * self.resolution

    def inside(self, i: int, j: int) -> bool:
        return 0 <= i < self.shape[0] and 0 <= j < self.shape[1]

    def is_free(self, i: int, j: int) -> bool:
        return self.inside(i, j) and not bool(self.occupied[i, j])

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates, as two arrays of the grid's shape."""
        nx, ny = self.shape
        xs = self.x0 + (np.arange(nx) + 0.5) * self.resolution
        ys = self.y0 + (np.arange(ny) + 0.5) * self.resolution
        return np.meshgrid(xs, ys, indexing="ij")


def footprint_distance(box: Box, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """Horizontal distance from points to a box's footprint (0 inside), honouring its yaw."""
    dx, dy = np.asarray(x) - box.x, np.asarray(y) - box.y
    c, s = math.cos(-box.yaw), math.sin(-box.yaw)
    lx, ly = c * dx - s * dy, s * dx + c * dy
    ex = np.maximum(np.abs(lx) - box.hx, 0.0)
    ey = np.maximum(np.abs(ly) - box.hy, 0.0)
    return np.hypot(ex, ey)


def _goal_field(grid: OccupancyGrid, target: Box | Sequence[XY]) -> np.ndarray:
    """Distance (m) from every cell centre to the target: a footprint, or the nearest of some points."""
    gx, gy = grid.centres()
    if isinstance(target, Box):
        return footprint_distance(target, gx, gy)
    pts = list(target)
    if not pts:
        return np.full(grid.shape, np.inf)
    return np.min([np.hypot(gx - px, gy - py) for px, py in pts], axis=0)


def _free_start(grid: OccupancyGrid, x: float, y: float) -> tuple[int, int] | None:
    """The start cell, or the nearest free cell within START_SEARCH_M when it is inflated-occupied."""
    i, j = grid.cell(x, y)
    if grid.is_free(i, j):
        return i, j
    k = math.ceil(START_SEARCH_M / grid.resolution)
    best: tuple[float, tuple[int, int]] | None = None
    for di in range(-k, k + 1):
        for dj in range(-k, k + 1):
            if grid.is_free(i + di, j + dj):
                cx, cy = grid.centre(i + di, j + dj)
                d = math.hypot(cx - x, cy - y)
                if d <= START_SEARCH_M and (best is None or d < best[0]):
                    best = (d, (i + di, j + dj))
    return None if best is None else best[1]


def door_swing_distance(door: DoorPlan, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """Horizontal distance from points to the floor a door's panel sweeps from closed to open (0 inside).

    The swept area is the sector of radius `door.width` around the hinge between the
    closed yaw and the closed yaw plus the open angle (a quarter disc for 90 degrees).
    """
    dx, dy = np.asarray(x, dtype=float) - door.hinge_x, np.asarray(y, dtype=float) - door.hinge_y
    span = abs(door.open_angle)
    rel = np.arctan2(dy, dx) - door.closed_yaw
    if door.open_angle < 0:
        rel = -rel
    rel = np.mod(rel, 2 * math.pi)
    inside = rel <= span + 1e-12
    d_in = np.maximum(np.hypot(dx, dy) - door.width, 0.0)
    d_edge = np.full(np.shape(dx), np.inf)
    for a in (door.closed_yaw, door.closed_yaw + door.open_angle):   # the closed and the open panel
        ux, uy = math.cos(a), math.sin(a)
        t = np.clip(dx * ux + dy * uy, 0.0, door.width)
        d_edge = np.minimum(d_edge, np.hypot(dx - t * ux, dy - t * uy))
    return np.where(inside, d_in, d_edge)


def swing_keepout(door: DoorPlan, robot_radius: float = ROBOT_RADIUS) -> float:
    """How far a base centre must stay from a door's swept floor for the panel to swing past the robot."""
    return robot_radius + door.thickness / 2 + SWING_MARGIN


def plan_path(grid: OccupancyGrid, start_xy: XY, target: Box | Sequence[XY], stop_within: float = STOP_WITHIN,
              region: RoomPlan | None = None, avoid: np.ndarray | None = None) -> list[XY] | None:
    """A* from `start_xy` to any free cell within `stop_within` of `target`; cell centres, or None.

    `target` is a footprint `Box` or candidate goal points; `region` (a room) restricts
    the goal cells to those whose centre lies in it, and `avoid` (a mask of the grid's
    shape) takes cells out of the goal (they may still be driven through). The path
    starts at the start cell (the nearest free one if the start is in inflated space) and
    ends at a goal cell.
    """
    dist = _goal_field(grid, target)
    goal = (dist <= stop_within + 1e-9) & ~grid.occupied
    if avoid is not None:
        goal &= ~avoid
    if region is not None:
        gx, gy = grid.centres()
        goal &= (gx >= region.x0) & (gx <= region.x1) & (gy >= region.y0) & (gy <= region.y1)
    start = _free_start(grid, *start_xy)
    if start is None or not goal.any():
        return None
    # Admissible: any goal lies within stop_within of the target, so the remaining path is
    # at least (distance to target - stop_within); in cell units.
    h = (np.maximum(dist - stop_within, 0.0) / grid.resolution).ravel().tolist()
    cells = _astar(grid.occupied, start, goal.ravel().tolist(), h)
    return None if cells is None else [grid.centre(i, j) for i, j in cells]


def _astar(occupied: np.ndarray, start: tuple[int, int], goal: list[bool],
           h: list[float]) -> list[tuple[int, int]] | None:
    """8-connected A* over a flat grid; a diagonal needs both orthogonal neighbours free (no corner cutting)."""
    nx, ny = occupied.shape
    occ = occupied.ravel().tolist()
    s = start[0] * ny + start[1]
    g = {s: 0.0}
    parent = {s: -1}
    closed = bytearray(nx * ny)
    heap = [(h[s], 0.0, s)]
    while heap:
        _, gc, c = heapq.heappop(heap)
        if closed[c]:
            continue
        closed[c] = 1
        if goal[c]:
            out = []
            while c != -1:
                out.append(divmod(c, ny))
                c = parent[c]
            return out[::-1]
        ci, cj = divmod(c, ny)
        for di, dj, cost in _MOVES:
            ni, nj = ci + di, cj + dj
            if not (0 <= ni < nx and 0 <= nj < ny):
                continue
            n = ni * ny + nj
            if occ[n] or closed[n]:
                continue
            if di and dj and (occ[ci * ny + nj] or occ[ni * ny + cj]):
                continue
            ng = gc + cost
            if ng < g.get(n, math.inf):
                g[n] = ng
                parent[n] = c
                heapq.heappush(heap, (ng + h[n], ng, n))
    return None


def path_length(path: Sequence[XY]) -> float:
    """Length in metres of a polyline."""
    return sum(math.dist(a, b) for a, b in itertools.pairwise(path))


@dataclass
class NavResult:
    """What a navigate call did: success, why not, the planned path and how far the base really moved."""

    ok: bool
    reason: str
    path: list[XY] = field(default_factory=list)
    length_m: float = 0.0
    steps: int = 0
    sim_time_s: float = 0.0
    poses: list[tuple[float, float, float]] = field(default_factory=list)   # every base pose taken


def room_named(world: World, name: str) -> RoomPlan | None:
    return next((r for r in world.layout.rooms if r.name == name), None)


def _room_at(world: World, x: float, y: float) -> RoomPlan | None:
    return next((r for r in world.layout.rooms if r.contains(x, y)), None)


def aabb_box(lo: Sequence[float], hi: Sequence[float]) -> Box:
    return Box((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2,
               (hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, (hi[2] - lo[2]) / 2)


def resolve_target(world: World, name: str) -> tuple[Box, float | None, RoomPlan | None]:
    """The footprint to approach, a stop distance override (None: the caller's) and the room to end in.

    Rooms: anywhere inside (distance 0). Furniture and objects: their current AABB, in the
    room they stand in. A person without a body: their spawn point. KeyError if unknown.
    """
    room = room_named(world, name)
    if room is not None:
        return aabb_box((room.x0, room.y0, 0.0), (room.x1, room.y1, 0.0)), 0.0, room
    if name in world.bodies:
        box = aabb_box(*body_aabb(world.client, world.bodies[name]))
        plan = world.layout.furniture.get(name)
        region = room_named(world, plan.room) if plan is not None else _room_at(world, box.x, box.y)
        return box, None, region
    if any(a.name == name for a in (*world.persons, *world.agents)):
        from scenes.layout import spawn_point

        x, y = spawn_point(world.layout, world.graph, name)
        return Box(x, y, 0.0, 0.0, 0.0, 0.0), None, _room_at(world, x, y)
    raise KeyError(f"{name} is not a room, body or person of this world")


#: The band in front of a cavity's opening that `front_region` offers: from just clear of the
#: (closed) door, inflated by the robot's radius, out to where the arm still reaches in.
FRONT_NEAR = 0.38
FRONT_FAR = (0.5, 0.65)     # the nearer band first: A* stops at the first goal cell, the band's far edge
#: How far to either side of the object the front band reaches (clipped to the cavity's width).
FRONT_SIDE = 0.45
#: An object counts as inside a cavity (for `front_region`) when its AABB centre lies within this of it.
FRONT_CAVITY_MARGIN = 0.02


def front_region(world: World, name: str, far: float = FRONT_FAR[-1]) -> tuple[Box, XY] | None:
    """For an object inside a furniture cavity: the floor band in front of the opening, and the object's (x, y).

    The object's current pose decides (its AABB centre inside a furniture cavity), not
    the layout's initial placement: a cabbage taken out of the fridge and put on the stove
    gets no band in front of the fridge. None for anything else. A robot that stops
    anywhere within 0.8 m of an object in a fridge may stand beside the carcass, where the
    arm would have to reach through a side panel; this band lies straight in front of the
    opening, centred on the object laterally (the door's swing is left to the occupancy
    grid). Layout yaws are 0 or pi.
    """
    if name not in world.layout.objects or name not in world.bodies:
        return None
    # where the object is *now* (a skill may have taken it out of the fridge it started in): the furniture
    # cavity that holds its AABB centre, not the layout's initial parent
    lo, hi = body_aabb(world.client, world.bodies[name])
    ox, oy, oz = ((a + b) / 2 for a, b in zip(lo, hi, strict=True))
    furn = next((f for f in world.layout.furniture.values()
                 if f.cavity is not None and box_contains(f.cavity, ox, oy, oz, FRONT_CAVITY_MARGIN)), None)
    if furn is None or furn.cavity is None:
        return None
    b, cav = furn.body, furn.cavity
    back = 1.0 if cav.y < b.y else -1.0     # +1: the opening faces -y (the cavity is shifted off the front panel)
    xa, xb = max(ox - FRONT_SIDE, cav.x - cav.hx), min(ox + FRONT_SIDE, cav.x + cav.hx)
    front = b.y - back * b.hy
    ya, yb = sorted((front - back * FRONT_NEAR, front - back * far))
    return Box((xa + xb) / 2, (ya + yb) / 2, 0.0, (xb - xa) / 2, (yb - ya) / 2, 0.0), (ox, oy)


def carrying_radius(robot: Robot, base_radius: float) -> float | None:
    """Put the arm in its driving pose and return the radius the grid must be inflated by; None if it cannot.

    Empty hand: the stowed arm, `base_radius`. Holding an object: stowed if the object
    then stays within `base_radius`; else lifted over the base (`Robot.carry`) when that
    footprint is smaller; else stowed with the grid inflated to cover the object. On
    None, `robot.last_reason` says why.
    """
    stowed = robot.stow()
    if robot.held is None:
        return base_radius if stowed else None
    reach = robot.held_footprint_radius() if stowed else math.inf
    if reach + HELD_MARGIN <= base_radius:
        return base_radius
    reason = robot.last_reason
    if robot.carry() and robot.held_footprint_radius() < reach:
        return max(base_radius, robot.held_footprint_radius() + HELD_MARGIN)
    if not stowed:
        robot.last_reason = f"{reason}; cannot lift {robot.held} over the base either: {robot.last_reason}"
        return None
    if not robot.stow():      # carry() tried and gave nothing better: back to the stowed pose
        return None
    return max(base_radius, reach + HELD_MARGIN)


def corner_zone(box: Box, x: np.ndarray | float, y: np.ndarray | float, inset: float = SIDE_INSET) -> np.ndarray:
    """Points off a footprint's corners: their nearest footprint point lies within `inset` of a corner.

    The complement (outside the footprint) faces a side straight on, where an arm reaches
    along the side's normal into the top instead of across a corner.
    """
    dx, dy = np.asarray(x, dtype=float) - box.x, np.asarray(y, dtype=float) - box.y
    c, s = math.cos(-box.yaw), math.sin(-box.yaw)
    lx, ly = np.abs(c * dx - s * dy), np.abs(s * dx + c * dy)
    return (lx > box.hx - min(inset, box.hx)) & (ly > box.hy - min(inset, box.hy))


def navigate(world: World, robot: Robot, target_name: str, *, stop_within: float = STOP_WITHIN,
             grid: OccupancyGrid | None = None, beside: bool = False) -> NavResult:
    """Drive the robot to within `stop_within` of `target_name` (a room, furniture, object or person).

    The arm is stowed first (a stretched arm would sweep outside the planned clearance);
    a held object comes along, lifted over the base when it would stick out, and the grid
    is inflated to cover it. A piece with a door is approached to a stop pose outside the
    door's swept floor. With `beside`, a furniture or object target is approached straight
    on to one of its sides, not diagonally off a corner (`corner_zone`). The result is
    honest: on any failure the robot stays where it got to (the start, when there is no
    path) and `reason` says why.
    """
    x, y, yaw = robot.pose()
    try:
        box, stop_override, region = resolve_target(world, target_name)
    except KeyError as err:
        return NavResult(False, f"unknown target {target_name}: {err}")
    stop = stop_within if stop_override is None else stop_override
    radius = grid.robot_radius if grid is not None else ROBOT_RADIUS
    if robot.held is not None:      # the driving pose decides the footprint, so it comes before planning
        need = carrying_radius(robot, radius)
        if need is None:
            return NavResult(False, robot.last_reason)
        if need > radius + 1e-9:
            grid = None
            radius = need
    if grid is None:
        grid = OccupancyGrid.from_world(world, robot_radius=radius)
    avoid = None
    if target_name in world.doors:
        door = world.doors[target_name].plan
        gx, gy = grid.centres()
        avoid = door_swing_distance(door, gx, gy) < swing_keepout(door, grid.robot_radius)
    if beside and stop_override is None:
        gx, gy = grid.centres()
        corners = corner_zone(box, gx, gy)
        avoid = corners if avoid is None else avoid | corners
    face_xy = (box.x, box.y)
    path = None
    for far in FRONT_FAR:    # an object in a cavity: in front of the opening if that is reachable
        front = front_region(world, target_name, far)
        if front is None:
            break
        path = plan_path(grid, (x, y), front[0], 0.0, region)
        if path is not None:
            box, stop, face_xy = front[0], 0.0, front[1]
            break
    if path is None:
        path = plan_path(grid, (x, y), box, stop, region, avoid)
    if path is None:
        where = f"in {region.name}" if region is not None else "anywhere"
        swing = " outside its door's swing" if target_name in world.doors else ""
        swing += " facing a side" if beside and stop_override is None else ""
        held = f" (inflated {grid.robot_radius:.2f} m for the held {robot.held})" if robot.held is not None else ""
        return NavResult(False, f"no path from ({x:.2f}, {y:.2f}) to {target_name}: no free cell {where} within "
                                f"{stop:.1f} m of it{swing} is reachable{held}")
    if robot.held is None and not robot.stow():
        return NavResult(False, robot.last_reason, path)
    poses: list[tuple[float, float, float]] = []
    moved = 0.0
    cx, cy, cyaw = x, y, yaw
    for k, (wx, wy) in enumerate(path):
        if math.hypot(wx - cx, wy - cy) < 1e-9:
            continue
        step_yaw = math.atan2(wy - cy, wx - cx)
        if not robot.set_base(wx, wy, step_yaw):
            return NavResult(False, f"step {k} of the path to {target_name} blocked: {robot.last_reason}", path,
                             moved, len(poses), moved / BASE_SPEED, poses)
        moved += math.hypot(wx - cx, wy - cy)
        cx, cy, cyaw = wx, wy, step_yaw
        poses.append((cx, cy, cyaw))
    fx, fy = face_xy
    face = math.atan2(fy - cy, fx - cx) if math.hypot(fx - cx, fy - cy) > 1e-6 else cyaw
    if robot.set_base(cx, cy, face):       # turning in place; keep the travel heading if even that is blocked
        poses.append((cx, cy, face))
    final = float(footprint_distance(box, cx, cy))
    if final > stop + 1e-6:
        return NavResult(False, f"ended {final:.2f} m from {target_name} (needs <= {stop:.2f} m)", path, moved,
                         len(poses), moved / BASE_SPEED, poses)
    return NavResult(True, "", path, moved, len(poses), moved / BASE_SPEED, poses)


__all__ = ["BASE_SPEED", "ROBOT_RADIUS", "STOP_WITHIN", "NavResult", "OccupancyGrid", "aabb_box", "carrying_radius",
           "corner_zone", "door_swing_distance", "footprint_distance", "front_region", "navigate", "path_length",
           "plan_path", "resolve_target", "room_named", "swing_keepout"]
