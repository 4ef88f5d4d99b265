"""The layout step: a scene graph in, a `HouseLayout` (pure geometry, no physics) out.

How the house is laid out, and why:

* **Rooms** are rectangles in rows. Every room keeps a *door column* (the first
  `DOOR_COLUMN` metres at its west end) free over its full depth, and a *first aisle*
  (`AISLE` deep) just north of its south band of furniture, at the same height for every
  room of a row. Neighbours in a row share a doorway in the first aisle; the first rooms
  of consecutive rows (all at x = 0) share a doorway in their door columns. So the
  house is connected by construction, and a doorway never meets furniture. Hub rooms
  (corridors, hallways, entryways, stairs) start the rows, so they link the rows.
* **Furniture** stands in bands: wall types along the south and north walls (their backs
  to the wall, fronts to an aisle), free types in rows in between, every row and band
  separated by an aisle at least `AISLE` wide, so a 0.6 m robot base reaches every piece
  from its front. Yaw is always 0: `w` runs along x, `d` along y. A room with a doored
  piece widens all its aisles (they are what every band faces) to the door's width plus
  `DOOR_AISLE`: the open panel stands across the aisle, and a robot base (radius 0.35 m
  plus margin) must still pass beyond its end (reported); no aisle is below `MIN_AISLE`.
* **Doors** are at most `MAX_DOOR_W` wide. A doored piece's cavity, the opening behind
  the door, is at most that wide less its side panels and grows deeper rather than wider
  (a door only grows past the limit to let in a thing wider than it, reported); a body
  wider than that (its catalog width, or a top stretched for what stands on it) keeps
  solid carcass either side of the centred opening. One door per piece keeps `is_open`
  one joint's angle (scenes/world.py, scenes/extract.py, the open/close skills).
* **Floors** (`TypeSpec.floor`, BEHAVIOR's per-room `floor` furniture) are free-standing
  slabs `catalog.FLOOR_H` high (not at ground level: the arm on its base does not reach
  that low, see there), `FLOOR_SPARE_W` wider and `FLOOR_SPARE_D` deeper than what they
  carry (reserve included), so there is free floor to put things down on.
* **Objects** are packed on their support's top (shelf packing with `GAP` between
  things) or on their container's cavity floor. On furniture the packing starts at the
  edges the robot comes from and goes inward (`_edge_layout`), shallowest things first, so
  that the arm (about 0.85 m from a shoulder that stands beside the piece) reaches them: a
  wall piece's top is reached from its front, a free piece's from its front and its back
  (rows alternate between the two, what is left over stays in the middle), a cavity through
  its opening. Every object's centre stays within `REACH_M` of such an edge where the
  piece's size allows; a free strip of up to `PLACE_MARGIN` is kept by the edge so a skill
  can put something down within reach. An object's own top or inside stays centred. A
  support too small for what it must hold
  is enlarged (furniture and objects alike) and the report says so; a single object on a
  smaller object (a plant on a vase) just rests centred on it, and a child more than
  twice its object support's size is shrunk (reported). Anything that carries children
  is a box (a packing on a round top would overhang the rim).
* **Cavities.** A piece with an interior (catalog `interior`, or `in` children) is a
  hollow carcass: `body` is its envelope, `cavity` the inside, open at the front (south
  band and free rows face +y, the north band faces -y). A piece gets a revolute door on
  that front when its type has one or when it `can_be_opened` and has a cavity; the door
  panel lies just outside the front face. The interior floor of a furniture cavity sits
  at `PLINTH_Z` (0.30 m) on a solid plinth (the carcass's bottom panel), where the arm on
  its 0.4 m base reaches it; a piece whose cavity would be lower than `MIN_CAVITY_H` is
  made taller (reported as a stretch). An object with `in` children is an open-topped
  container (`ObjectPlan.cavity`). `body_parts` gives the solid panels of a hollow body.
* **Unassigned furniture** (no room in the graph) goes into an extra room
  `UNASSIGNED_ROOM` that is not in the graph; the extractor must give such furniture no
  room link. Held objects are not placed (the robot model holds them).
"""

from __future__ import annotations

import math
import random
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from scenes.catalog import TypeSpec, lookup
from scenes.geometry import (
    UNASSIGNED_ROOM,
    Box,
    DoorPlan,
    Doorway,
    FurniturePlan,
    HouseLayout,
    ObjectPlan,
    RoomPlan,
)
from scenes.graph import SceneGraph

#: Name of the extra room that holds furniture the graph puts in no room.

WALL_T = 0.1            # wall thickness (centred on the room edge)
WALL_H = 2.6
EDGE = WALL_T / 2 + 0.05  # furniture keeps this far from a room edge: half a wall plus a margin
FURN_GAP = 0.1          # between neighbouring furniture pieces (the spec asks for >= 0.05)
GAP = 0.02              # between objects on a surface, and to its edges
AISLE = 1.2             # minimum free aisle in front of furniture (robot base 0.6 m + margin)
DOOR_COLUMN = 1.4       # free strip at each room's west end, for doorways and passage
DOORWAY_W = 1.0
MIN_ROOM = 3.0
CARCASS_T = 0.03        # wall thickness of hollow furniture
PLINTH_Z = 0.30         # a floor-standing cavity's interior floor height (a solid plinth below it)
MIN_CAVITY_H = 0.4      # a furniture cavity is at least this tall (room for a top-down hand; the body grows)
CONTAINER_T = 0.01      # wall thickness of an object container
DOOR_T = 0.02           # door panel thickness
MAX_FURN_W = 4.0        # furniture grows along x up to this before it grows in depth
MAX_OBJ_W = 1.0
MAX_CAVITY_W = 2.0      # a cavity grows wider up to this, then deeper (its door spans the front)
MAX_DOOR_W = 0.8        # no door is wider: a doored piece's cavity (the opening) is at most this minus its sides
DOOR_AISLE = 0.9        # in front of a door: a free aisle of the door's width (its swing) plus this (a robot base
                        # 0.7 m across its inflation, plus a 0.1 m grid cell and the panel's thickness)
MAX_DOOR_CAVITY_D = 0.7   # a doored cavity grows deeper (its width capped) only to this: the arm reaches no further in
MIN_AISLE = 0.8         # no aisle between facing pieces is narrower (AISLE is the default, above it)
FLOOR_SPARE_W = 0.6     # a floor slab is this much wider than its packing (free floor at both ends)
FLOOR_SPARE_D = 0.5     # and this much deeper (free strips by its two edges)
SHRINK_RATIO = 2.0      # a child may be this many times its object support's size before it is shrunk
MIN_SHRINK = 0.25
STEP = 0.05
ROBOT_RADIUS = 0.35     # clearance radius used for spawn points
REACH_M = 0.5           # furniture packing keeps an object's centre this near an accessible edge where it can
PLACE_MARGIN = 0.25     # at most this free strip is left between an accessible edge and the first row
COMPACT_MAX_D = 0.75    # an object grown for a reserve stays this shallow if a width up to MAX_CAVITY_W allows:
                        # from a table's edge the arm reaches over a box's rim about half that far in
RESERVE_PAD = 0.08      # a reserved footprint's slack: the place skills' clearance, spot grid and wall margin
RESERVE_PREFIX = "\0reserve:"   # packing key of a reserved object's free space (never an entity name)

#: What a goal will put where: support or receptacle name -> [(object, "on" | "in"), ...].
Reserve = Mapping[str, Sequence[tuple[str, str]]]

HUB_WORDS = frozenset({"corridor", "hallway", "hall", "entryway", "entrance", "foyer", "staircase",
                       "stairs", "stairway", "landing", "lobby", "passage"})


# ---------------------------------------------------------------------- sizing
@dataclass
class _Node:
    """A furniture piece or object while it is being sized (mutable working state)."""

    name: str
    type: str
    kind: str                      # "furniture" or "object"
    spec: TypeSpec
    w: float
    d: float
    h: float
    shape: str
    on: list[str] = field(default_factory=list)
    inn: list[str] = field(default_factory=list)
    hollow: bool = False
    door: bool = False
    env_w: float = 0.0             # footprint of the node with whatever overhangs it
    env_d: float = 0.0
    env_h: float = 0.0             # height of the node with its on-stack
    on_pack: list[tuple[str, float, float]] = field(default_factory=list)   # name, centre offset x, y
    in_pack: list[tuple[str, float, float]] = field(default_factory=list)
    cavity_cap: float = math.inf   # a doored piece's cavity is at most this wide (its door at most MAX_DOOR_W)

    def cavity_dims(self) -> tuple[float, float, float]:
        if self.kind == "furniture":
            cw = min(self.w - 2 * CARCASS_T, self.cavity_cap) if self.door else self.w - 2 * CARCASS_T
            return cw, self.d - CARCASS_T, self.h - PLINTH_Z - CARCASS_T
        return self.w - 2 * CONTAINER_T, self.d - 2 * CONTAINER_T, self.h - CONTAINER_T

    def door_width(self) -> float:
        """The width of the piece's door (0 without one): its cavity's opening plus the carcass sides."""
        return self.cavity_dims()[0] + 2 * CARCASS_T if self.door and self.kind == "furniture" else 0.0


def _shelf(items: list[tuple[str, float, float]], width: float) -> tuple[list[tuple[str, float, float]], float, float]:
    """Next-fit shelf packing of (name, w, d) items into a strip `width` wide.

    Returns centre positions relative to the strip's min corner, the depth used and the
    width used (both including the edge gaps). Items must be sorted by the caller.
    """
    out: list[tuple[str, float, float]] = []
    x, y, row_d, used_w = GAP, GAP, 0.0, GAP
    for name, w, d in items:
        if x > GAP and x + w + GAP > width + 1e-9:
            y += row_d + GAP
            x, row_d = GAP, 0.0
        out.append((name, x + w / 2, y + d / 2))
        x += w + GAP
        used_w = max(used_w, x)
        row_d = max(row_d, d)
    return out, y + row_d + GAP, used_w


def _shelf_rows(packed: list[tuple[str, float, float]],
                sizes: dict[str, tuple[float, float]]) -> list[list[tuple[str, float, float]]]:
    """`_shelf`'s output split into its rows (items of a row share the row's min y), in packing order."""
    rows: list[list[tuple[str, float, float]]] = []
    y_prev = None
    for name, cx, cy in packed:
        y0 = cy - sizes[name][1] / 2
        if y_prev is None or abs(y0 - y_prev) > 1e-9:
            rows.append([])
            y_prev = y0
        rows[-1].append((name, cx, cy))
    return rows


def _edge_layout(packed: list[tuple[str, float, float]], sizes: dict[str, tuple[float, float]],
                 w: float, used_w: float, depth: float, need_d: float,
                 edges: int) -> list[tuple[str, float, float]]:
    """The shelf rows of `packed` laid out from the accessible edges inward (offsets from the area's centre).

    Local frame: +y is the front. With `edges` 1 the rows stack from the front edge
    backwards (a wall piece's top, a cavity behind its opening); with 2 they alternate
    between the front and the back edge (a free-standing piece, reached from both aisles),
    so what is left over is in the middle, away from both. Inside a row an item touches the
    row's edge side, so a shallow item lies as near the edge as the row allows. Each stack
    keeps a margin of up to `PLACE_MARGIN` between the edge and its first row (a free strip
    within the arm's reach, where a skill can put something down; the couch of plan 0 needs
    it), but never so much that an item's centre moves past `REACH_M` from the edge.
    """
    rows = _shelf_rows(packed, sizes)
    stacks: list[list[list[tuple[str, float, float]]]] = [[] for _ in range(edges)]
    for i, row in enumerate(rows):
        stacks[i % edges].append(row)
    spare = max(0.0, depth - need_d)
    used = [s for s in stacks if s]
    dx = (w - used_w) / 2 - w / 2
    out: list[tuple[str, float, float]] = []
    for k, stack in enumerate(stacks):
        sign = 1.0 if k == 0 else -1.0   # front (+y) stack, then the back stack
        # each item's distance from the edge (no margin yet): the row starts after the rows before it
        start, dist = GAP, []
        for row in stack:
            row_d = max(sizes[n][1] for n, _, _ in row)
            dist.append([(n, cx, start + sizes[n][1] / 2) for n, cx, _ in row])
            start += row_d + GAP
        if not stack:
            continue
        deepest = max(e for row in dist for _, _, e in row)
        margin = max(0.0, min(PLACE_MARGIN, spare / (len(used) + 1), REACH_M - deepest))
        for row in dist:
            out += [(n, cx + dx, sign * (depth / 2 - margin - e)) for n, cx, e in row]
    return out


def _fit(items: list[tuple[str, float, float]], width: float, depth: float, cap: float, edges: int = 0,
         heights: dict[str, float] | None = None,
         compact: bool = False) -> tuple[float, float, list[tuple[str, float, float]]]:
    """The smallest (width, depth), grown from the given one, whose shelf packing holds `items`.

    Width grows first (in STEP up to `cap`), then depth; the packing comes back as offsets
    from the area's centre. With `edges` 0 (an object's top or inside) the items are
    packed deepest first and the packing is centred on the area; with 1 or 2 (furniture)
    they are packed shallowest first (then lowest, from `heights`), and the rows are laid
    out from the accessible edges inward (`_edge_layout`), so that the shallow, small
    things lie nearest where the arm comes from. With `compact` (an object grown for a
    reserve) the width up to `cap` whose packing has the shortest longer side is taken
    instead, so the object stays about square (and within reach, and small in the hand),
    but no deeper than `COMPACT_MAX_D` where a wider one is not (else as shallow as the
    widths allow): the arm reaches over the rim of an open box from its front or its back,
    not into the middle of a deep one.
    """
    if edges:
        hs = heights or {}
        items = sorted(items, key=lambda it: (it[2], hs.get(it[0], 0.0), it[1], it[0]))
    else:
        items = sorted(items, key=lambda it: (-it[2], -it[1], it[0]))
    width = max(width, max(w for _, w, _ in items) + 2 * GAP)
    w = width
    best: tuple[tuple[float, float], float] | None = None
    while True:
        packed, need_d, used_w = _shelf(items, w)
        if compact:
            deep = max(depth, need_d)
            key = (round(max(0.0, deep - COMPACT_MAX_D), 9), round(max(w, deep), 9), round(w * deep, 9))
            best = (key, w) if best is None or key < best[0] else best
        if need_d <= depth + 1e-9 or w >= max(cap, width) - 1e-9:
            break
        w = min(w + STEP, max(cap, width))
    if best is not None and best[1] != w:
        w = best[1]
        packed, need_d, used_w = _shelf(items, w)
    depth = max(depth, need_d)
    if edges:
        sizes = {n: (iw, idp) for n, iw, idp in items}
        return w, depth, _edge_layout(packed, sizes, w, used_w, depth, need_d, edges)
    dx, dy = (w - used_w) / 2 - w / 2, (depth - need_d) / 2 - depth / 2
    return w, depth, [(n, cx + dx, cy + dy) for n, cx, cy in packed]


def _fmt(w: float, d: float, h: float) -> str:
    return f"{w:.2f}x{d:.2f}x{h:.2f} m"


class _Sizer:
    """Sizes every furniture piece and object of a graph: catalog, shrink, stretch, packing."""

    def __init__(self, graph: SceneGraph, report: list[str], reserve: Reserve | None = None):
        self.graph = graph
        self.report = report
        self.nodes: dict[str, _Node] = {}
        self._sized: set[str] = set()      # done, or being sized (a reserve may size another tree first)
        held = {h for a in (*graph.agents, *graph.persons) for h in a.held}
        frontier = list(held)
        while frontier:   # whatever sits on or in a held thing travels with it
            for link in graph.children(frontier.pop()):
                if link.child not in held:
                    held.add(link.child)
                    frontier.append(link.child)
        for kind, entities in (("furniture", graph.furnitures), ("object", graph.objects)):
            for ent in entities:
                if ent.name in held:
                    continue
                found = lookup(ent.type, kind)  # type: ignore[arg-type]
                if found.default:
                    shape = "box" if kind == "furniture" else "object box"
                    report.append(f"type {ent.type!r} not in catalog: default {kind} {shape.split()[-1]} "
                                  f"{_fmt(*found.spec.size)} for {ent.name}")
                w, d, h = found.spec.size
                self.nodes[ent.name] = _Node(ent.name, ent.type or "", kind, found.spec, w, d, h, found.spec.shape)
        for link in graph.links:
            if link.parent in self.nodes and link.child in self.nodes:
                (self.nodes[link.parent].on if link.kind == "on" else self.nodes[link.parent].inn).append(link.child)
        for name in sorted(held):
            report.append(f"{name} is held (or carried by something held): not placed")
        self.reserve = self._read_reserve(reserve or {})

    def _read_reserve(self, reserve: Reserve) -> dict[str, list[tuple[str, str]]]:
        """The usable part of `reserve`: placed supports, known objects, not already there (the rest is reported)."""
        known = {o.name for o in self.graph.objects}
        out: dict[str, list[tuple[str, str]]] = {}
        for support, items in reserve.items():
            for obj, rel in items:
                if rel not in ("on", "in"):
                    raise ValueError(f"reserve for {support}: relation of {obj} must be 'on' or 'in', not {rel!r}")
                if support not in self.nodes:
                    self.report.append(f"reserve: {support} is not placed (held, unknown or a room): "
                                       f"no room kept for {obj} {rel} it")
                    continue
                if obj not in known or obj == support:
                    self.report.append(f"reserve: {obj} is not an object of the graph: no room kept {rel} {support}")
                    continue
                link = self.graph.parent(obj)
                if link is not None and link.parent == support and link.kind == rel:
                    continue   # already there: packed as a child
                if (obj, rel) not in out.setdefault(support, []):
                    out[support].append((obj, rel))
        return {s: items for s, items in out.items() if items}

    def _reserved_size(self, obj: str) -> tuple[float, float, float]:
        """The footprint and height (w, d, h) that a reserved object needs: its sized body, else its catalog size."""
        if obj in self.nodes and obj not in self._sized:
            self._size(obj)
        node = self.nodes.get(obj)
        if node is not None and node.env_w > 0.0:
            return node.w, node.d, node.h
        if node is not None:    # being sized (the support is on or in it): its catalog size
            return node.spec.size
        return lookup(self.graph.entity(obj).type, "object").spec.size  # type: ignore[arg-type]

    def _phantoms(self, name: str, rel: str) -> list[tuple[str, float, float, float]]:
        """Free-space stand-ins (key, w, d, h) for the objects reserved `rel` `name`, padded for the place skills."""
        out = []
        for obj, r in self.reserve.get(name, []):
            if r == rel:
                w, d, h = self._reserved_size(obj)
                out.append((f"{RESERVE_PREFIX}{obj}", w + RESERVE_PAD, d + RESERVE_PAD, h))
        return out

    def run(self, roots: list[str]) -> None:
        for root in roots:
            self._shrink(root)
        for root in roots:
            self._size(root)

    def _shrink(self, name: str) -> None:
        """Top-down: children of objects that dwarf their support are scaled down (reported)."""
        node = self.nodes[name]
        for child_name in node.on + node.inn:
            child = self.nodes[child_name]
            if node.kind == "object":
                ratio = max(child.w / (SHRINK_RATIO * node.w), child.d / (SHRINK_RATIO * node.d))
                if ratio > 1.0:
                    s = max(1.0 / ratio, MIN_SHRINK)
                    self.report.append(f"shrunk {child.name} ({child.type}) by {s:.2f} to fit on {node.name} "
                                       f"({node.type}): {_fmt(child.w, child.d, child.h)} -> "
                                       f"{_fmt(child.w * s, child.d * s, child.h * s)}")
                    child.w, child.d, child.h = child.w * s, child.d * s, child.h * s
            self._shrink(child_name)

    def _size(self, name: str) -> None:
        """Bottom-up: size children first, then stretch this node until they all fit."""
        if name in self._sized:
            return
        self._sized.add(name)
        node = self.nodes[name]
        for child in node.on + node.inn:
            self._size(child)
        on_res, in_res = self._phantoms(name, "on"), self._phantoms(name, "in")
        w0, d0, h0 = node.w, node.d, node.h
        if node.on or node.inn or on_res or in_res:
            node.shape = "box"   # a packing needs a flat rectangular top / floor
        # exactly the receptacles of planner/state.py: `in` children, a catalog interior or the is_receptacle state
        declared = getattr(self.graph.entity(name), "states", {}).get("is_receptacle") is True
        node.hollow = bool(node.inn) or node.spec.interior or declared
        if in_res and not node.hollow:
            node.hollow = True
            self.report.append(f"reserve: {node.name} ({node.type}) made hollow to hold "
                               f"{', '.join(k[len(RESERVE_PREFIX):] for k, *_ in in_res)} in it")
        if node.hollow and node.kind == "furniture" and not node.spec.interior:
            self.report.append(f"{node.name} ({node.type}) has no interior in the catalog: "
                               f"made hollow to hold {len(node.inn) + len(in_res)} thing(s) in it")
        if node.kind == "furniture":
            can_open = bool(getattr(self.graph.entity(name), "states", {}).get("can_be_opened", False))
            node.door = node.spec.has_door or (node.hollow and can_open)
        if node.door:
            # no door wider than MAX_DOOR_W (open, a wider one would stick out over the aisle): the cavity
            # behind it, the opening, is at most that wide and grows deeper instead; a wider body (its
            # catalog width, or a top stretched for what is on it) keeps solid carcass beside the opening
            node.cavity_cap = MAX_DOOR_W - 2 * CARCASS_T
            widest = max([self.nodes[c].env_w for c in node.inn] + [w for _, w, _, _ in in_res], default=0.0)
            if widest + 2 * GAP > node.cavity_cap + 1e-9:
                node.cavity_cap = widest + 2 * GAP
                self.report.append(f"door of {node.name} ({node.type}) is {node.cavity_cap + 2 * CARCASS_T:.2f} m "
                                   f"wide (over {MAX_DOOR_W:.2f} m) to let a {widest:.2f} m wide thing in")
        plinth_h = 0.0
        if node.hollow and node.kind == "furniture":
            plinth_h = max(0.0, MIN_CAVITY_H - node.cavity_dims()[2])
            node.h += plinth_h
        env_w, env_d = node.w, node.d
        on_items = [(c, self.nodes[c].env_w, self.nodes[c].env_d) for c in node.on]
        in_items = [(c, self.nodes[c].env_w, self.nodes[c].env_d) for c in node.inn]
        heights = {c: self.nodes[c].env_h for c in node.on + node.inn}
        # reserved objects are packed with the children, as free space (their packed spots are dropped below)
        on_items += [(k, w, d) for k, w, d, _ in on_res]
        in_items += [(k, w, d) for k, w, d, _ in in_res]
        heights.update({k: h for k, _, _, h in on_res + in_res})
        # accessible edges (see `_edge_layout`): a wall piece is reached from its front only, a free one
        # from its front and back aisles, a cavity through its front; an object's packing stays centred
        furniture = node.kind == "furniture"
        on_edges = (1 if node.spec.placement == "wall" else 2) if furniture else 0
        in_edges = 1 if furniture else 0
        compact = not furniture and bool(on_res or in_res)
        cap = MAX_FURN_W if node.kind == "furniture" else MAX_OBJ_W
        if compact:
            cap = MAX_CAVITY_W   # a compact object may be wider than MAX_OBJ_W if that keeps it about square
        for _ in range(6):
            changed = False
            if on_items:
                if node.kind == "object" and len(on_items) == 1 and not on_res:
                    _, cw, cd = on_items[0]
                    node.on_pack = [(on_items[0][0], 0.0, 0.0)]
                    env_w, env_d = max(node.w, cw), max(node.d, cd)
                else:
                    w, d, packed = _fit(on_items, node.w, node.d, cap, on_edges, heights, compact)
                    changed |= w > node.w + 1e-9 or d > node.d + 1e-9
                    node.w, node.d, node.on_pack = max(node.w, w), max(node.d, d), packed
            if in_items:
                cw, cd, ch = node.cavity_dims()
                w, d, packed = _fit(in_items, cw, cd, min(cap, MAX_CAVITY_W, node.cavity_cap), in_edges, heights,
                                    compact)
                if node.door and d > max(cd, MAX_DOOR_CAVITY_D) + 1e-9 and node.cavity_cap < MAX_CAVITY_W:
                    # deeper than the arm reaches in: grow wider after all, the door with it (reported)
                    w, d, packed = _fit(in_items, cw, max(cd, MAX_DOOR_CAVITY_D), min(cap, MAX_CAVITY_W), in_edges,
                                        heights, compact)
                    if w > node.cavity_cap + 1e-9:
                        node.cavity_cap = w
                        self.report.append(f"door of {node.name} ({node.type}) is {w + 2 * CARCASS_T:.2f} m wide "
                                           f"(over {MAX_DOOR_W:.2f} m): a cavity {MAX_DOOR_CAVITY_D:.2f} m deep "
                                           f"behind a narrower one would not hold what goes in")
                need_h = max(heights[c] for c, _, _ in in_items) + GAP
                dw, dd, dh = max(0.0, min(w, node.cavity_cap) - cw), max(0.0, d - cd), max(0.0, need_h - ch)
                changed |= dw > 1e-9 or dd > 1e-9 or dh > 1e-9
                node.w, node.d, node.h = node.w + dw, node.d + dd, node.h + dh
                node.in_pack = packed
            if not changed:
                break
        if furniture and node.spec.floor and on_items:
            # a floor is a slab of free floor, not a table top packed full: generous room around its children
            node.w, node.d, node.on_pack = _fit(on_items, node.w + FLOOR_SPARE_W, node.d + FLOOR_SPARE_D, cap,
                                                on_edges, heights)
        node.on_pack = [it for it in node.on_pack if not it[0].startswith(RESERVE_PREFIX)]
        node.in_pack = [it for it in node.in_pack if not it[0].startswith(RESERVE_PREFIX)]
        if node.kind == "object" and len(node.on) == 1 and not on_res:
            env_w, env_d = max(node.w, env_w), max(node.d, env_d)
        else:
            env_w, env_d = node.w, node.d
        if node.shape == "cylinder":
            node.w = node.d = max(node.w, node.d)
            env_w, env_d = max(env_w, node.w), max(env_d, node.d)
        node.env_w, node.env_d = env_w, env_d
        node.env_h = node.h + max([self.nodes[c].env_h for c in node.on] + [h for *_, h in on_res], default=0.0)
        if (node.w, node.d, node.h) != (w0, d0, h0):
            what = []
            if node.on:
                what.append(f"{len(node.on)} on it")
            if node.inn:
                what.append(f"{len(node.inn)} in it")
            if plinth_h > 1e-9:
                what.append(f"a {MIN_CAVITY_H:.2f} m cavity over its {PLINTH_Z:.2f} m plinth")
            for rel, res in (("on", on_res), ("in", in_res)):
                if res:
                    what.append(f"room reserved {rel} it for {', '.join(k[len(RESERVE_PREFIX):] for k, *_ in res)}")
            self.report.append(f"stretched {node.name} ({node.type}) from {_fmt(w0, d0, h0)} to "
                               f"{_fmt(node.w, node.d, node.h)} to hold {' and '.join(what)}")
        elif on_res or in_res:
            names = ", ".join(k[len(RESERVE_PREFIX):] for k, *_ in on_res + in_res)
            self.report.append(f"reserve: {node.name} ({node.type}) already has room for {names}")


# ---------------------------------------------------------------------- rooms
@dataclass
class _Room:
    """A room being laid out: its bands of furniture and, once placed, its rectangle."""

    name: str
    south: list[str] = field(default_factory=list)
    north: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    width: float = MIN_ROOM
    aisle: float = AISLE
    x0: float = 0.0
    y0: float = 0.0
    depth: float = MIN_ROOM


def _stem(room_name: str) -> str:
    return re.sub(r"_?\d+$", "", room_name.lower())


def _is_hub(room_name: str) -> bool:
    return any(word in HUB_WORDS for word in re.split(r"[^a-z]+", _stem(room_name)))


def _band_len(names: list[str], nodes: dict[str, _Node]) -> float:
    return sum(nodes[n].w for n in names) + FURN_GAP * max(0, len(names) - 1)


def _band_depth(names: list[str], nodes: dict[str, _Node]) -> float:
    return max((nodes[n].d + (DOOR_T if nodes[n].door else 0.0) for n in names), default=0.0)


def _plan_room(name: str, furniture: list[str], nodes: dict[str, _Node], rng: random.Random) -> _Room:
    """Split a room's furniture into south/north wall bands and free rows; size its width."""
    room = _Room(name)
    furniture = list(furniture)
    rng.shuffle(furniture)
    wall = [n for n in furniture if nodes[n].spec.placement == "wall"]
    free = [n for n in furniture if nodes[n].spec.placement != "wall"]
    for n in sorted(wall, key=lambda n: -nodes[n].w):
        band = room.south if _band_len(room.south, nodes) <= _band_len(room.north, nodes) else room.north
        band.append(n)
    if free:
        target = max(_band_len(room.south, nodes), _band_len(room.north, nodes), 2.5)
        total = _band_len(free, nodes)
        k = max(1, math.ceil(total / target - 1e-9))
        room.rows = [[] for _ in range(k)]
        for n in sorted(free, key=lambda n: -nodes[n].w):
            min(room.rows, key=lambda r: _band_len(r, nodes)).append(n)
        room.rows = [r for r in room.rows if r]
    longest = max([_band_len(b, nodes) for b in (room.south, room.north, *room.rows)], default=0.0)
    room.width = max(MIN_ROOM, DOOR_COLUMN + longest + EDGE)
    # every aisle of the room is in front of some piece; in front of a door it keeps the open door's
    # width (the panel stands across it) plus a robot base free beyond the panel's end
    door_w = max((nodes[n].door_width() for n in furniture), default=0.0)
    room.aisle = max(AISLE, MIN_AISLE, door_w + DOOR_AISLE)
    return room


def _room_depth(room: _Room, south_depth: float, nodes: dict[str, _Node]) -> float:
    rows = sum(_band_depth(r, nodes) + room.aisle for r in room.rows)
    north = _band_depth(room.north, nodes)
    return max(MIN_ROOM, EDGE + south_depth + room.aisle + rows + north + EDGE)


# ---------------------------------------------------------------------- walls
def _union(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1] + 1e-9:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _subtract(intervals: list[tuple[float, float]], cuts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    for c0, c1 in cuts:
        nxt: list[tuple[float, float]] = []
        for a, b in intervals:
            if c1 <= a or c0 >= b:
                nxt.append((a, b))
                continue
            if c0 > a:
                nxt.append((a, c0))
            if c1 < b:
                nxt.append((c1, b))
        intervals = nxt
    return [(a, b) for a, b in intervals if b - a > 1e-6]


def _walls(rooms: list[RoomPlan], doorways: list[Doorway]) -> list[Box]:
    """Thin wall boxes on every room edge, merged where rooms share an edge, gapped at doorways.

    Horizontal walls run through the corners; vertical walls stop at them, so no two
    wall boxes overlap.
    """
    t, hz = WALL_T / 2, WALL_H / 2
    hlines: dict[float, list[tuple[float, float]]] = {}
    vlines: dict[float, list[tuple[float, float]]] = {}
    for r in rooms:
        for y in (r.y0, r.y1):
            hlines.setdefault(round(y, 9), []).append((r.x0, r.x1))
        for x in (r.x0, r.x1):
            vlines.setdefault(round(x, 9), []).append((r.y0, r.y1))
    walls: list[Box] = []
    hboxes: list[tuple[float, float, float]] = []
    for y, ivs in sorted(hlines.items()):
        cuts = [(d.x - d.width / 2, d.x + d.width / 2) for d in doorways if d.axis == "x" and abs(d.y - y) < 1e-6]
        for a, b in _subtract([(a - t, b + t) for a, b in _union(ivs)], cuts):
            hboxes.append((y, a, b))
            walls.append(Box((a + b) / 2, y, hz, (b - a) / 2, t, hz))
    for x, ivs in sorted(vlines.items()):
        cuts = [(d.y - d.width / 2, d.y + d.width / 2) for d in doorways if d.axis == "y" and abs(d.x - x) < 1e-6]
        cuts += [(y - t, y + t) for y, a, b in hboxes if a < x + t - 1e-9 and b > x - t + 1e-9]
        for a, b in _subtract(_union(ivs), cuts):
            walls.append(Box(x, (a + b) / 2, hz, t, (b - a) / 2, hz))
    return walls


# ---------------------------------------------------------------------- geometry helpers
def door_box(door: DoorPlan, bottom: float = 0.0) -> Box:
    """The closed door panel as an axis-aligned box (doors are at yaw 0 or pi here)."""
    cx = door.hinge_x + math.cos(door.closed_yaw) * door.width / 2
    cy = door.hinge_y + math.sin(door.closed_yaw) * door.width / 2
    along_x = abs(math.cos(door.closed_yaw)) > 0.5
    hx, hy = (door.width / 2, door.thickness / 2) if along_x else (door.thickness / 2, door.width / 2)
    return Box(cx, cy, bottom + door.height / 2, hx, hy, door.height / 2)


def body_parts(body: Box, cavity: Box | None) -> list[Box]:
    """The solid panels of a body: the body itself, or a hollow carcass around `cavity`.

    A face where the cavity reaches the body's boundary is open (the front of a shelf, the
    top of a basket). Panels do not overlap each other; yaw must be 0.
    """
    if cavity is None:
        return [body]
    bx0, bx1, by0, by1, bz0, bz1 = body.x - body.hx, body.x + body.hx, body.y - body.hy, body.y + body.hy, \
        body.bottom, body.top
    cx0, cx1, cy0, cy1, cz0, cz1 = cavity.x - cavity.hx, cavity.x + cavity.hx, cavity.y - cavity.hy, \
        cavity.y + cavity.hy, cavity.bottom, cavity.top
    parts: list[tuple[float, float, float, float, float, float]] = [
        (bx0, bx1, by0, by1, bz0, cz0), (bx0, bx1, by0, by1, cz1, bz1),      # bottom, top
        (bx0, cx0, by0, by1, cz0, cz1), (cx1, bx1, by0, by1, cz0, cz1),      # sides (-x, +x)
        (cx0, cx1, by0, cy0, cz0, cz1), (cx0, cx1, cy1, by1, cz0, cz1),      # back/front (-y, +y)
    ]
    return [Box((a + b) / 2, (c + d) / 2, (e + f) / 2, (b - a) / 2, (d - c) / 2, (f - e) / 2)
            for a, b, c, d, e, f in parts if b - a > 1e-9 and d - c > 1e-9 and f - e > 1e-9]


def solid_boxes(layout: HouseLayout) -> list[tuple[str, Box]]:
    """Every solid box of the layout, named by its owner: walls, carcass panels, doors, objects."""
    out: list[tuple[str, Box]] = [(f"wall[{i}]", w) for i, w in enumerate(layout.walls)]
    for f in layout.furniture.values():
        out += [(f.name, b) for b in body_parts(f.body, f.cavity)]
        if f.door is not None:
            out.append((f.name, door_box(f.door, f.body.bottom)))
    for o in layout.objects.values():
        out += [(o.name, b) for b in body_parts(o.body, o.cavity)]
    return out


# ---------------------------------------------------------------------- the layout
def _place_children(node: _Node, body: Box, nodes: dict[str, _Node], objects: dict[str, ObjectPlan],
                    cavity: Box | None, facing: int = 1) -> None:
    """Put `node`'s on-children on its top and in-children on its cavity floor, recursively.

    Packings are made with the front at +y; a piece that faces -y (the north band) gets
    them mirrored, so that what was packed by the front edge lies by its front.
    """
    for rel, pack, base in (("on", node.on_pack, None), ("in", node.in_pack, cavity)):
        for child_name, ox, oy in pack:
            oy = facing * oy
            child = nodes[child_name]
            ref = body if base is None else base
            z0 = body.top if base is None else base.bottom
            cbody = Box(ref.x + ox, ref.y + oy, z0 + child.h / 2, child.w / 2, child.d / 2, child.h / 2)
            ccav = _object_cavity(child, cbody) if child.hollow else None
            shape = "cylinder" if child.shape == "cylinder" else "box"
            objects[child.name] = ObjectPlan(child.name, child.type, node.name, rel, shape, cbody, ccav)
            _place_children(child, cbody, nodes, objects, ccav)


def _object_cavity(node: _Node, body: Box) -> Box:
    cw, cd, ch = node.cavity_dims()
    return Box(body.x, body.y, body.bottom + CONTAINER_T + ch / 2, cw / 2, cd / 2, ch / 2)


def _furniture_plan(node: _Node, room: str, x0: float, y_back: float, facing: int,
                    against_wall: bool) -> FurniturePlan:
    """The plan of a piece whose west edge is at x0 and whose back is at y_back, front towards `facing` (+1/-1)."""
    cx = x0 + node.w / 2
    cy = y_back + facing * node.d / 2
    body = Box(cx, cy, node.h / 2, node.w / 2, node.d / 2, node.h / 2)
    cavity = door = None
    if node.hollow:
        cw, cd, ch = node.cavity_dims()
        cavity = Box(cx, cy + facing * CARCASS_T / 2, PLINTH_Z + ch / 2, cw / 2, cd / 2, ch / 2)
    if node.door:
        # the door covers the opening (the cavity, centred, plus its side panels), at most MAX_DOOR_W wide
        front, dw = cy + facing * node.d / 2, node.door_width()
        if facing > 0:
            door = DoorPlan(cx - dw / 2, front + DOOR_T / 2, dw, node.h, DOOR_T, 0.0, math.pi / 2)
        else:
            door = DoorPlan(cx + dw / 2, front - DOOR_T / 2, dw, node.h, DOOR_T, math.pi, math.pi / 2)
    shape = "articulated" if door is not None else ("cylinder" if node.shape == "cylinder" else "box")
    return FurniturePlan(node.name, node.type, room, shape, body, body.top, cavity, door,  # type: ignore[arg-type]
                         against_wall)


def plan_layout(graph: SceneGraph, *, seed: int = 0, reserve: Reserve | None = None) -> HouseLayout:
    """Turn a (valid) scene graph into house geometry; the same graph, seed and reserve give the same layout.

    `reserve` (optional) names what a task will put on or in a support or receptacle
    (`{"tupperware_1": [("apple_pie_1", "in")]}`): those are sized as if the reserved
    objects were already packed there too, as free space (nothing is placed), and the
    report says what was stretched for them. Without it the layout is the graph's alone.
    """
    rng = random.Random(seed)
    report: list[str] = []
    sizer = _Sizer(graph, report, reserve)
    nodes = sizer.nodes
    furniture_names = [f.name for f in graph.furnitures if f.name in nodes]
    sizer.run(furniture_names)

    # which room each piece stands in
    room_names = [r.name for r in graph.rooms]
    by_room: dict[str, list[str]] = {r: [] for r in room_names}
    unassigned: list[str] = []
    for name in furniture_names:
        link = graph.parent(name)
        if link is not None and link.parent in by_room:
            by_room[link.parent].append(name)
        else:
            unassigned.append(name)
            report.append(f"furniture {name} ({nodes[name].type}) is in no room: placed in {UNASSIGNED_ROOM} "
                          "(no room link when extracted)")
    if unassigned:
        room_names.append(UNASSIGNED_ROOM)
        by_room[UNASSIGNED_ROOM] = unassigned
    if not room_names:
        return HouseLayout([], [], [], {}, {}, report, WALL_H, WALL_T)

    rooms = {name: _plan_room(name, by_room[name], nodes, rng) for name in room_names}
    for name in room_names:
        if rooms[name].aisle > AISLE + 1e-9:
            doored = max((n for n in by_room[name] if nodes[n].door), key=lambda n: nodes[n].door_width())
            report.append(f"aisles of {name} widened from {AISLE:.2f} m to {rooms[name].aisle:.2f} m: the open door "
                          f"of {doored} ({nodes[doored].door_width():.2f} m) plus {DOOR_AISLE:.2f} m for the robot")

    # the row count that gives the most compact (squarest) house
    best = min(range(1, len(room_names) + 1),
               key=lambda k: (_extent(_rows(room_names, rooms, k), rooms, nodes), k))
    rows = _rows(room_names, rooms, best)
    for row in rows:
        tail = row[1:]
        rng.shuffle(tail)
        row[1:] = tail

    furniture: dict[str, FurniturePlan] = {}
    facings: dict[str, int] = {}
    doorways: list[Doorway] = []
    plans: dict[str, RoomPlan] = {}
    y = 0.0
    prev_first: RoomPlan | None = None
    for row in rows:
        south_depth = max(_band_depth(rooms[n].south, nodes) for n in row)
        depth = max(_room_depth(rooms[n], south_depth, nodes) for n in row)
        x = 0.0
        prev: RoomPlan | None = None
        for name in row:
            room = rooms[name]
            plan = RoomPlan(name, x, y, x + room.width, y + depth)
            plans[name] = plan
            _place_room(room, plan, south_depth, nodes, furniture, facings)
            if prev is not None:
                doorways.append(Doorway(prev.name, name, x, y + EDGE + south_depth + AISLE / 2, DOORWAY_W, "y"))
            prev = plan
            x += room.width
        first = plans[row[0]]
        if prev_first is not None:
            doorways.append(Doorway(prev_first.name, first.name, DOOR_COLUMN / 2, y, DOORWAY_W, "x"))
        prev_first = first
        y += depth

    room_list = [plans[n] for n in room_names]
    objects: dict[str, ObjectPlan] = {}
    for name in furniture_names:
        fp = furniture[name]
        _place_children(nodes[name], fp.body, nodes, objects, fp.cavity, facings[name])
    ordered_objects = {o.name: objects[o.name] for o in graph.objects if o.name in objects}
    ordered_furniture = {n: furniture[n] for n in furniture_names}
    return HouseLayout(room_list, doorways, _walls(room_list, doorways), ordered_furniture, ordered_objects,
                       report, WALL_H, WALL_T)


def _rows(room_names: list[str], rooms: dict[str, _Room], n_rows: int) -> list[list[str]]:
    """Rooms in `n_rows` rows: hubs start the rows, the rest go to the narrowest row, widest first."""
    hubs = [n for n in room_names if _is_hub(n)][:n_rows]
    rows: list[list[str]] = [[h] for h in hubs] + [[] for _ in range(n_rows - len(hubs))]
    rest = sorted((n for n in room_names if n not in hubs), key=lambda n: (-rooms[n].width, room_names.index(n)))
    for name in rest:
        min(rows, key=lambda r: (bool(r), sum(rooms[n].width for n in r))).append(name)
    return [r for r in rows if r]


def _extent(rows: list[list[str]], rooms: dict[str, _Room], nodes: dict[str, _Node]) -> float:
    """The longer side of the house these rows make."""
    width = max(sum(rooms[n].width for n in row) for row in rows)
    depth = 0.0
    for row in rows:
        south = max(_band_depth(rooms[n].south, nodes) for n in row)
        depth += max(_room_depth(rooms[n], south, nodes) for n in row)
    return max(width, depth)


def _place_room(room: _Room, plan: RoomPlan, south_depth: float, nodes: dict[str, _Node],
                out: dict[str, FurniturePlan], facings: dict[str, int]) -> None:
    """Place a room's bands: south wall (front +y), free rows (front +y), north wall (front -y)."""
    def run(names: list[str], y_back: float, facing: int, against: bool) -> None:
        x = plan.x0 + DOOR_COLUMN
        for n in names:
            out[n] = _furniture_plan(nodes[n], plan.name, x, y_back, facing, against)
            facings[n] = facing
            x += nodes[n].w + FURN_GAP

    run(room.south, plan.y0 + EDGE, +1, True)
    y = plan.y0 + EDGE + south_depth + room.aisle
    for row in room.rows:
        run(row, y, +1, False)
        y += _band_depth(row, nodes) + room.aisle
    run(room.north, plan.y1 - EDGE, -1, True)


# ---------------------------------------------------------------------- spawn points
def _clear(layout: HouseLayout, x: float, y: float, radius: float) -> bool:
    """True when a disc of `radius` at (x, y) touches no wall, furniture body or closed door."""
    boxes = list(layout.walls)
    for f in layout.furniture.values():
        boxes += [f.body] + ([door_box(f.door)] if f.door else [])
    return all(abs(x - b.x) >= b.hx + radius or abs(y - b.y) >= b.hy + radius for b in boxes)


def _target_furniture(graph: SceneGraph, layout: HouseLayout, name: str) -> str | None:
    """The furniture that (transitively) carries `name`, or `name` itself if it is furniture."""
    seen = set()
    while name not in layout.furniture:
        if name in seen or name in {r.name for r in layout.rooms}:
            return None
        seen.add(name)
        link = graph.parent(name)
        if link is None:
            return None
        name = link.parent
    return name


def _candidates(layout: HouseLayout, graph: SceneGraph, target: str) -> tuple[RoomPlan, list[tuple[float, float]]]:
    rooms = {r.name: r for r in layout.rooms}
    if target in rooms:
        r = rooms[target]
        cx, cy = (r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2
        pts = [(r.x0 + 0.25 * i, r.y0 + 0.25 * j) for i in range(1, int((r.x1 - r.x0) / 0.25))
               for j in range(1, int((r.y1 - r.y0) / 0.25))]
        pts.sort(key=lambda p: (abs(p[0] - cx) + abs(p[1] - cy), p))
        return r, pts
    furn = _target_furniture(graph, layout, target)
    if furn is None:
        raise KeyError(f"{target} is not placed in the layout")
    f = layout.furniture[furn]
    b = f.body
    off = ROBOT_RADIUS + 0.3
    pts = []
    for s in (0.0, -0.5, 0.5, -1.0, 1.0):   # along the front/back first, then the sides
        pts += [(b.x + s * b.hx, b.y + b.hy + off), (b.x + s * b.hx, b.y - b.hy - off)]
    for s in (0.0, -0.5, 0.5):
        pts += [(b.x + b.hx + off, b.y + s * b.hy), (b.x - b.hx - off, b.y + s * b.hy)]
    return rooms[f.room], pts


def spawn_points(layout: HouseLayout, graph: SceneGraph) -> dict[str, tuple[float, float]]:
    """A collision-free floor point for every actor, near its location, actors kept 0.8 m apart."""
    out: dict[str, tuple[float, float]] = {}
    for actor in (*graph.agents, *graph.persons):
        room, pts = _candidates(layout, graph, actor.location)
        for x, y in pts:
            inside = room.x0 + ROBOT_RADIUS <= x <= room.x1 - ROBOT_RADIUS and \
                room.y0 + ROBOT_RADIUS <= y <= room.y1 - ROBOT_RADIUS
            apart = all(math.hypot(x - px, y - py) >= 2 * ROBOT_RADIUS + 0.1 for px, py in out.values())
            if inside and apart and _clear(layout, x, y, ROBOT_RADIUS):
                out[actor.name] = (x, y)
                break
        else:
            raise ValueError(f"no free spot near {actor.location} for {actor.name}")
    return out


def spawn_point(layout: HouseLayout, graph: SceneGraph, actor_name: str) -> tuple[float, float]:
    """A collision-free floor point in the actor's room within 1.5 m of its location (room, furniture or object)."""
    points = spawn_points(layout, graph)
    if actor_name not in points:
        raise KeyError(actor_name)
    return points[actor_name]


__all__ = ["UNASSIGNED_ROOM", "Reserve", "body_parts", "door_box", "plan_layout", "solid_boxes", "spawn_point",
           "spawn_points"]
