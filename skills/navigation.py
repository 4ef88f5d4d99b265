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
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scenes.geometry import Box, RoomPlan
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
    def from_world(cls, world: World, resolution: float = 0.1, robot_radius: float = 0.35) -> OccupancyGrid:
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


def plan_path(grid: OccupancyGrid, start_xy: XY, target: Box | Sequence[XY], stop_within: float = STOP_WITHIN,
              region: RoomPlan | None = None) -> list[XY] | None:
    """A* from `start_xy` to any free cell within `stop_within` of `target`; cell centres, or None.

    `target` is a footprint `Box` or candidate goal points; `region` (a room) restricts
    the goal cells to those whose centre lies in it. The path starts at the start cell
    (the nearest free one if the start is in inflated space) and ends at a goal cell.
    """
    dist = _goal_field(grid, target)
    goal = (dist <= stop_within + 1e-9) & ~grid.occupied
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


def _room(world: World, name: str) -> RoomPlan | None:
    return next((r for r in world.layout.rooms if r.name == name), None)


def _room_at(world: World, x: float, y: float) -> RoomPlan | None:
    return next((r for r in world.layout.rooms if r.contains(x, y)), None)


def _aabb_box(lo: Sequence[float], hi: Sequence[float]) -> Box:
    return Box((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2,
               (hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, (hi[2] - lo[2]) / 2)


def resolve_target(world: World, name: str) -> tuple[Box, float | None, RoomPlan | None]:
    """The footprint to approach, a stop distance override (None: the caller's) and the room to end in.

    Rooms: anywhere inside (distance 0). Furniture and objects: their current AABB, in the
    room they stand in. A person without a body: their spawn point. KeyError if unknown.
    """
    room = _room(world, name)
    if room is not None:
        return _aabb_box((room.x0, room.y0, 0.0), (room.x1, room.y1, 0.0)), 0.0, room
    if name in world.bodies:
        box = _aabb_box(*body_aabb(world.client, world.bodies[name]))
        plan = world.layout.furniture.get(name)
        region = _room(world, plan.room) if plan is not None else _room_at(world, box.x, box.y)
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


def front_region(world: World, name: str, far: float = FRONT_FAR[-1]) -> tuple[Box, XY] | None:
    """For an object inside a furniture cavity: the floor band in front of the opening, and the object's (x, y).

    None for anything else. A robot that stops anywhere within 0.8 m of an object in a
    fridge may stand beside the carcass, where the arm would have to reach through a side
    panel; this band lies straight in front of the opening, centred on the object laterally
    (the door's swing is left to the occupancy grid). Layout yaws are 0 or pi.
    """
    plan = world.layout.objects.get(name)
    while plan is not None and plan.parent in world.layout.objects:
        plan = world.layout.objects[plan.parent]
    if plan is None or plan.relation != "in" or name not in world.bodies:
        return None
    furn = world.layout.furniture.get(plan.parent)
    if furn is None or furn.cavity is None:
        return None
    b, cav = furn.body, furn.cavity
    back = 1.0 if cav.y < b.y else -1.0     # +1: the opening faces -y (the cavity is shifted off the front panel)
    lo, hi = body_aabb(world.client, world.bodies[name])
    ox, oy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    xa, xb = max(ox - FRONT_SIDE, cav.x - cav.hx), min(ox + FRONT_SIDE, cav.x + cav.hx)
    front = b.y - back * b.hy
    ya, yb = sorted((front - back * FRONT_NEAR, front - back * far))
    return Box((xa + xb) / 2, (ya + yb) / 2, 0.0, (xb - xa) / 2, (yb - ya) / 2, 0.0), (ox, oy)


def navigate(world: World, robot: Robot, target_name: str, *, stop_within: float = STOP_WITHIN,
             grid: OccupancyGrid | None = None) -> NavResult:
    """Drive the robot to within `stop_within` of `target_name` (a room, furniture, object or person).

    The arm is stowed first (a stretched arm would sweep outside the planned clearance);
    a held object comes along. The result is honest: on any failure the robot stays
    where it got to (the start, when there is no path) and `reason` says why.
    """
    x, y, yaw = robot.pose()
    try:
        box, stop_override, region = resolve_target(world, target_name)
    except KeyError as err:
        return NavResult(False, f"unknown target {target_name}: {err}")
    stop = stop_within if stop_override is None else stop_override
    if grid is None:
        grid = OccupancyGrid.from_world(world)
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
        path = plan_path(grid, (x, y), box, stop, region)
    if path is None:
        where = f"in {region.name}" if region is not None else "anywhere"
        return NavResult(False, f"no path from ({x:.2f}, {y:.2f}) to {target_name}: no free cell {where} within "
                                f"{stop:.1f} m of it is reachable")
    if not robot.stow():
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


__all__ = ["BASE_SPEED", "STOP_WITHIN", "NavResult", "OccupancyGrid", "footprint_distance", "front_region", "navigate",
           "path_length", "plan_path", "resolve_target"]
