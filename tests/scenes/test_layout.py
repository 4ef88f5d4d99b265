"""The layout step: every entity placed, nothing overlapping, floating or outside its room, rooms connected.

All checks are exact geometry on axis-aligned boxes (the layout keeps yaw at 0), with
`TOL` for faces that touch.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest

from scenes.catalog import lookup
from scenes.geometry import UNASSIGNED_ROOM, Box, HouseLayout
from scenes.graph import Actor, Entity, Link, SceneGraph
from scenes.layout import plan_layout, solid_boxes, spawn_point
from scenes.reader import load_scene

TOL = 1e-6
REPO = Path(__file__).resolve().parents[2]
COFFEE = REPO / "examples" / "coffee_scene.json"


def _graphs(tgpo_demo_dir: Path) -> list[tuple[str, SceneGraph]]:
    paths = [*sorted((tgpo_demo_dir / "scenes").glob("*.json")), COFFEE]
    return [(p.name, load_scene(p)) for p in paths]


@pytest.fixture(scope="module")
def layouts(tgpo_demo_dir: Path) -> list[tuple[str, SceneGraph, HouseLayout]]:
    return [(name, g, plan_layout(g)) for name, g in _graphs(tgpo_demo_dir)]


def _held(graph: SceneGraph) -> set[str]:
    held = {h for a in (*graph.agents, *graph.persons) for h in a.held}
    todo = list(held)
    while todo:
        for link in graph.children(todo.pop()):
            held.add(link.child)
            todo.append(link.child)
    return held


def _inside(inner: Box, outer: Box) -> bool:
    return (abs(inner.x - outer.x) + inner.hx <= outer.hx + TOL and abs(inner.y - outer.y) + inner.hy <= outer.hy + TOL
            and inner.bottom >= outer.bottom - TOL and inner.top <= outer.top + TOL)


def test_every_entity_has_a_plan(layouts):
    for name, g, lay in layouts:
        assert {r.name for r in g.rooms} <= {r.name for r in lay.rooms}, name
        assert {f.name for f in g.furnitures} == set(lay.furniture), name
        assert {o.name for o in g.objects} - _held(g) == set(lay.objects), name


def test_no_two_bodies_overlap(layouts):
    for name, _, lay in layouts:
        parts = solid_boxes(lay)
        owners = np.array([hash(owner) for owner, _ in parts])
        b = np.array([[p.x, p.y, p.z, p.hx, p.hy, p.hz] for _, p in parts])
        assert np.all(np.array([p.yaw for _, p in parts]) == 0.0)
        lo, hi = b[:, :3] - b[:, 3:], b[:, :3] + b[:, 3:]
        overlap = np.all((lo[:, None, :] < hi[None, :, :] - TOL) & (lo[None, :, :] < hi[:, None, :] - TOL), axis=2)
        overlap &= owners[:, None] != owners[None, :]
        i, j = np.nonzero(np.triu(overlap, 1))
        bad = [(parts[a][0], parts[c][0]) for a, c in zip(i[:5], j[:5], strict=True)]
        assert not bad, f"{name}: overlapping bodies {bad}"


def test_objects_rest_on_or_in_their_parent(layouts):
    for name, _, lay in layouts:
        for o in lay.objects.values():
            if o.parent in lay.furniture:
                fp = lay.furniture[o.parent]
                top, support, cavity = fp.support_z, fp.body, fp.cavity
            else:
                pp = lay.objects[o.parent]
                top, support, cavity = pp.body.top, pp.body, pp.cavity
            if o.relation == "on":
                assert abs(o.body.bottom - top) < 1e-9, (name, o.name)
                assert abs(o.body.x - support.x) <= support.hx + TOL, (name, o.name)
                assert abs(o.body.y - support.y) <= support.hy + TOL, (name, o.name)
            else:
                assert cavity is not None, (name, o.name)
                assert abs(o.body.bottom - cavity.bottom) < 1e-9, (name, o.name)
                assert _inside(o.body, cavity), (name, o.name)


def test_furniture_stands_on_the_floor_inside_its_room(layouts):
    for name, g, lay in layouts:
        rooms = {r.name: r for r in lay.rooms}
        for f in lay.furniture.values():
            r = rooms[f.room]
            b = f.body
            assert abs(b.bottom) < 1e-9, (name, f.name)
            assert r.x0 + lay.wall_thickness / 2 < b.x - b.hx and b.x + b.hx < r.x1 - lay.wall_thickness / 2
            assert r.y0 + lay.wall_thickness / 2 < b.y - b.hy and b.y + b.hy < r.y1 - lay.wall_thickness / 2
            link = g.parent(f.name)
            assert f.room == (link.parent if link else UNASSIGNED_ROOM), (name, f.name)
            if f.cavity is not None:
                assert _inside(f.cavity, f.body)


def _shared(c: float, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """True when coordinate `c` is where interval `a` ends and `b` starts, or the other way round."""
    return (abs(c - a[1]) < 1e-9 and abs(c - b[0]) < 1e-9) or (abs(c - a[0]) < 1e-9 and abs(c - b[1]) < 1e-9)


def test_rooms_connected_through_doorways_on_shared_walls(layouts):
    for name, _, lay in layouts:
        rooms = {r.name: r for r in lay.rooms}
        adj: dict[str, set[str]] = {n: set() for n in rooms}
        for d in lay.doorways:
            a, b = rooms[d.room_a], rooms[d.room_b]
            assert d.width >= 0.9
            if d.axis == "y":   # a wall along y at x = d.x
                assert _shared(d.x, (a.x0, a.x1), (b.x0, b.x1)), (name, d)
                lo, hi = max(a.y0, b.y0), min(a.y1, b.y1)
                assert lo + lay.wall_thickness <= d.y - d.width / 2 and d.y + d.width / 2 <= hi - lay.wall_thickness
            else:
                assert _shared(d.y, (a.y0, a.y1), (b.y0, b.y1)), (name, d)
                lo, hi = max(a.x0, b.x0), min(a.x1, b.x1)
                assert lo + lay.wall_thickness <= d.x - d.width / 2 and d.x + d.width / 2 <= hi - lay.wall_thickness
            adj[d.room_a].add(d.room_b)
            adj[d.room_b].add(d.room_a)
        start = next(iter(rooms))
        seen, todo = {start}, deque([start])
        while todo:
            for n in adj[todo.popleft()] - seen:
                seen.add(n)
                todo.append(n)
        assert seen == set(rooms), f"{name}: unreachable rooms {set(rooms) - seen}"


def test_doorways_are_clear_and_gapped_in_walls(layouts):
    for name, _, lay in layouts:
        for d in lay.doorways:
            # a 1 m deep probe through the doorway touches no wall or furniture
            hx, hy = (d.width / 2 - TOL, 0.5) if d.axis == "x" else (0.5, d.width / 2 - TOL)
            for owner, b in solid_boxes(lay):
                if b.bottom > 0.1:
                    continue
                assert not (abs(b.x - d.x) < b.hx + hx and abs(b.y - d.y) < b.hy + hy), (name, d, owner)


def test_rooms_do_not_overlap(layouts):
    for name, _, lay in layouts:
        rs = lay.rooms
        for i, a in enumerate(rs):
            for b in rs[i + 1:]:
                assert a.x1 <= b.x0 + TOL or b.x1 <= a.x0 + TOL or a.y1 <= b.y0 + TOL or b.y1 <= a.y0 + TOL, name


def test_spawn_points_free_and_near_location(layouts):
    for name, g, lay in layouts:
        rooms = {r.name: r for r in lay.rooms}
        for actor in (*g.agents, *g.persons):
            x, y = spawn_point(lay, g, actor.name)
            target = actor.location
            while target not in rooms and target not in lay.furniture:
                target = g.parent(target).parent
            room = rooms[target] if target in rooms else rooms[lay.furniture[target].room]
            assert room.contains(x, y), (name, actor.name)
            if target in lay.furniture:
                b = lay.furniture[target].body
                dx, dy = max(0.0, abs(x - b.x) - b.hx), max(0.0, abs(y - b.y) - b.hy)
                assert (dx * dx + dy * dy) ** 0.5 <= 1.5, (name, actor.name)
            for owner, b in solid_boxes(lay):
                if b.bottom < 1.0:
                    assert abs(x - b.x) >= b.hx + 0.3 or abs(y - b.y) >= b.hy + 0.3, (name, actor.name, owner)


def test_deterministic_for_a_seed(tgpo_demo_dir: Path):
    for _, g in _graphs(tgpo_demo_dir)[:5]:
        assert plan_layout(g, seed=3) == plan_layout(g, seed=3)
        assert plan_layout(g) == plan_layout(g, seed=0)


def _toy_graph() -> SceneGraph:
    return SceneGraph(
        rooms=[Entity("kitchen_1"), Entity("hallway_2")],
        furnitures=[Entity("machine_3", "flux_capacitor"), Entity("couch_4", "couch"),
                    Entity("fridge_5", "refrigerator", {"can_be_opened": True, "is_open": False}),
                    Entity("crate_6", "crate")],
        objects=[Entity(f"pillow_{i}", "throw_pillow") for i in range(10, 25)]
        + [Entity("vase_30", "vase"), Entity("plant_31", "potted_plant"), Entity("milk_32", "milk_carton"),
           Entity("bowl_33", "bowl"), Entity("apple_34", "apple"), Entity("cup_35", "cup")],
        agents=[Actor("agent_0", "couch_4", ("cup_35",))],
        links=[Link("kitchen_1", "machine_3", "in"), Link("kitchen_1", "fridge_5", "in"),
               Link("hallway_2", "couch_4", "in")]
        + [Link("couch_4", f"pillow_{i}", "on") for i in range(10, 25)]
        + [Link("machine_3", "vase_30", "on"), Link("vase_30", "plant_31", "on"), Link("fridge_5", "milk_32", "in"),
           Link("fridge_5", "bowl_33", "in"), Link("bowl_33", "apple_34", "in"), Link("crate_6", "cup_35", "on")],
    )


def test_unknown_types_stretch_unassigned_and_held_are_reported():
    g = _toy_graph()
    lay = plan_layout(g)
    text = "\n".join(lay.report)
    assert "'flux_capacitor' not in catalog: default furniture box" in text
    assert "stretched couch_4" in text
    assert f"crate_6 (crate) is in no room: placed in {UNASSIGNED_ROOM}" in text
    assert "cup_35 is held" in text
    assert lay.furniture["crate_6"].room == UNASSIGNED_ROOM
    assert lay.furniture["fridge_5"].door is not None and lay.furniture["fridge_5"].shape == "articulated"
    assert lay.objects["plant_31"].body.bottom == pytest.approx(lay.objects["vase_30"].body.top, abs=1e-12)
    assert lay.objects["bowl_33"].cavity is not None
    assert lay.objects["apple_34"].body.bottom == pytest.approx(lay.objects["bowl_33"].cavity.bottom, abs=1e-12)
    assert "cup_35" not in lay.objects
    x, y = spawn_point(lay, g, "agent_0")
    assert next(r for r in lay.rooms if r.name == "hallway_2").contains(x, y)


def test_catalog_lookup_order():
    assert lookup("coffee_table", "furniture").match == "exact"
    found = lookup("kitchen_cabinet_set", "furniture")
    assert found.match == "keyword" and found.spec.has_door
    assert lookup("patio_chairs_set", "furniture").key == "chair"
    assert lookup("round_table", "furniture").match == "head"
    assert lookup("flux_capacitor", "furniture").default
    assert lookup("microwave", "object").spec.shape == "box"


# ---------------------------------------------------------------------- reach: packing from the accessible edges
def _edges(lay: HouseLayout, name: str) -> list[float]:
    """The y of the sides of `name` that the robot comes from: a wall piece's front, a free one's front and back."""
    f = lay.furniture[name]
    b, room = f.body, next(r for r in lay.rooms if r.name == f.room)
    if not f.against_wall:
        return [b.y - b.hy, b.y + b.hy]
    back_south = (b.y - b.hy) - room.y0 < room.y1 - (b.y + b.hy)
    return [b.y + b.hy] if back_south else [b.y - b.hy]


def _cavity_front(lay: HouseLayout, name: str) -> tuple[float, float]:
    """(y of the cavity's open face, y of its back face) of furniture `name`."""
    f = lay.furniture[name]
    c, b = f.cavity, f.body
    assert c is not None
    return (c.y + c.hy, c.y - c.hy) if abs((c.y + c.hy) - (b.y + b.hy)) < 1e-9 else (c.y - c.hy, c.y + c.hy)


def _reach_graph() -> SceneGraph:
    small = ["book", "mug", "apple", "remote_control", "plate", "cup"]
    objects, links = [], []
    k = 100

    def add(parent: str, types: list[str], kind: str) -> None:
        nonlocal k
        for t in types:
            objects.append(Entity(f"{t}_{k}", t))
            links.append(Link(parent, f"{t}_{k}", kind))
            k += 1

    add("bed_1", small * 3, "on")                  # a south-band bed
    add("bed_2", small * 2 + ["pillow"] * 2, "on")  # a north-band bed
    add("dining_table_3", small * 4, "on")         # free-standing: reached from front and back
    add("kitchen_cabinet_4", ["mug", "cup", "apple", "book", "remote_control", "plate"], "in")
    add("kitchen_cabinet_5", ["pillow", "mug", "cup", "apple", "remote_control"], "in")
    return SceneGraph(
        rooms=[Entity("bedroom_1"), Entity("kitchen_2")],
        furnitures=[Entity("bed_1", "bed"), Entity("bed_2", "bed"), Entity("dining_table_3", "dining_table"),
                    Entity("kitchen_cabinet_4", "kitchen_cabinet", {"can_be_opened": True, "is_open": False}),
                    Entity("kitchen_cabinet_5", "kitchen_cabinet", {"can_be_opened": True, "is_open": False})],
        objects=objects,
        agents=[Actor("agent_0", "bedroom_1")],
        links=[Link("bedroom_1", "bed_1", "in"), Link("bedroom_1", "bed_2", "in"),
               Link("kitchen_2", "dining_table_3", "in"), Link("kitchen_2", "kitchen_cabinet_4", "in"),
               Link("kitchen_2", "kitchen_cabinet_5", "in"), *links],
    )


def test_objects_on_furniture_lie_near_an_accessible_edge():
    lay = plan_layout(_reach_graph())
    fronts = set()
    for name in ("bed_1", "bed_2", "dining_table_3"):
        b, edges = lay.furniture[name].body, _edges(lay, name)
        fronts |= {round(e - b.y, 9) for e in edges}
        on = [o for o in lay.objects.values() if o.parent == name]
        assert len(on) >= 14
        for o in on:
            assert min(abs(o.body.y - e) for e in edges) <= 0.5 + TOL, (name, o.name, o.body.y, edges)
    assert {1.0, -1.0} <= fronts     # both bands are covered: the packing is mirrored for a north-facing piece
    # a free-standing table is packed from both of its edges, the rest in the middle stays free
    ys = [o.body.y - lay.furniture["dining_table_3"].body.y for o in lay.objects.values()
          if o.parent == "dining_table_3"]
    assert min(ys) < 0 < max(ys)


def test_cavity_objects_lie_by_the_opening_shallowest_first():
    lay = plan_layout(_reach_graph())
    for name in ("kitchen_cabinet_4", "kitchen_cabinet_5"):
        front, back = _cavity_front(lay, name)
        inside = {o.name: abs(o.body.y - front) for o in lay.objects.values() if o.parent == name}
        depth = abs(front - back)
        shallow = [n for n in inside if not n.startswith("pillow")]
        # within the arm's reach of the opening (the cavity is at most MAX_DOOR_W wide: two rows here)
        assert all(inside[n] <= min(depth, 0.5) + TOL for n in shallow), (name, inside, depth)
        for deep in set(inside) - set(shallow):   # a deep thing goes behind the shallow ones
            assert all(inside[deep] > inside[n] for n in shallow), (name, inside)


def test_plan_targets_are_packed_within_the_arms_reach(tgpo_demo_dir: Path):
    """The objects the published plans pick lie by an accessible edge (they were in the middle of a bed before)."""
    for scene, obj in (("scene_graph_4", "throw_blanket_12"), ("scene_graph_5", "pencil_case_10"),
                       ("scene_graph_5", "sketchbook_9"), ("scene_graph_5", "headphones_11")):
        lay = plan_layout(load_scene(tgpo_demo_dir / "scenes" / f"{scene}.json"))
        o = lay.objects[obj]
        assert min(abs(o.body.y - e) for e in _edges(lay, o.parent)) <= 0.5, (scene, obj)
    lay = plan_layout(load_scene(tgpo_demo_dir / "scenes" / "scene_graph_3.json"))
    front, back = _cavity_front(lay, "kitchen_cabinet_30")
    assert abs(lay.objects["eggs_25"].body.y - front) <= abs(front - back) / 2


def _reserve_graph() -> SceneGraph:
    return SceneGraph(
        rooms=[Entity("study_1")],
        furnitures=[Entity("shelf_2", "shelf"), Entity("table_3", "table")],
        objects=[Entity("box_4", "box", {"is_receptacle": True}), Entity("book_5", "book"), Entity("book_6", "book"),
                 Entity("board_game_7", "board_game")] + [Entity(f"laptop_{i}", "laptop") for i in (8, 9, 10)],
        agents=[Actor("agent_0", "study_1")],
        links=[Link("study_1", "shelf_2", "in"), Link("study_1", "table_3", "in"), Link("shelf_2", "box_4", "on"),
               Link("shelf_2", "book_5", "on"), Link("shelf_2", "book_6", "on"), Link("table_3", "board_game_7", "on")]
        + [Link("table_3", f"laptop_{i}", "on") for i in (8, 9, 10)],
    )


def _free_spots_for(area: Box, taken: list[Box], sizes: list[tuple[float, float]]) -> bool:
    """Greedy: every (w, d) footprint (either way round) finds a spot in `area` clear of `taken` and of the others."""
    rects = [(b.x - b.hx, b.y - b.hy, b.x + b.hx, b.y + b.hy) for b in taken]
    x0, y0, x1, y1 = area.x - area.hx, area.y - area.hy, area.x + area.hx, area.y + area.hy
    for w, d in sorted(sizes, key=lambda s: -s[0] * s[1]):
        found = None
        for fw, fd in ((w, d), (d, w)):
            for y in np.arange(y0, y1 - fd + 1e-9, 0.01):
                for x in np.arange(x0, x1 - fw + 1e-9, 0.01):
                    r = (x, y, x + fw, y + fd)
                    if all(r[2] <= a[0] + TOL or r[0] >= a[2] - TOL or r[3] <= a[1] + TOL or r[1] >= a[3] - TOL
                           for a in rects):
                        found = r
                        break
                if found:
                    break
            if found:
                break
        if found is None:
            return False
        rects.append(found)
    return True


def test_a_reserve_stretches_supports_and_cavities_for_what_the_goal_puts_there():
    g = _reserve_graph()
    assert plan_layout(g) == plan_layout(g, reserve={})            # no reserve: the graph's layout, unchanged
    plain = plan_layout(g)
    reserve = {"box_4": [("board_game_7", "in")], "shelf_2": [(f"laptop_{i}", "on") for i in (8, 9, 10)]}
    lay = plan_layout(g, reserve=reserve)
    bw, bd, _ = lookup("board_game", "object").spec.size
    lw, ld, _ = lookup("laptop", "object").spec.size
    # the empty box could not take the board game; now its cavity can, with room to spare for the place skill
    assert not _free_spots_for(plain.objects["box_4"].cavity, [], [(bw, bd)])
    cav = lay.objects["box_4"].cavity
    assert _free_spots_for(cav, [], [(bw + 0.05, bd + 0.05)])
    assert cav.top - cav.bottom > lookup("board_game", "object").spec.size[2]
    # the shelf's top holds its own children and, beside them, three laptops
    top = lay.furniture["shelf_2"].body
    on_top = [o.body for o in lay.objects.values() if o.parent == "shelf_2"]
    assert {o.name for o in lay.objects.values() if o.parent == "shelf_2"} == {"box_4", "book_5", "book_6"}
    assert not _free_spots_for(plain.furniture["shelf_2"].body,
                               [o.body for o in plain.objects.values() if o.parent == "shelf_2"], [(lw, ld)] * 3)
    assert _free_spots_for(top, on_top, [(lw + 0.05, ld + 0.05)] * 3)
    # reserved objects stay where the graph puts them; nothing overlaps
    assert {n: o.parent for n, o in lay.objects.items()} == {n: o.parent for n, o in plain.objects.items()}
    parts = solid_boxes(lay)
    for i, (oa, a) in enumerate(parts):
        for ob, b in parts[i + 1:]:
            assert oa == ob or abs(a.x - b.x) >= a.hx + b.hx - TOL or abs(a.y - b.y) >= a.hy + b.hy - TOL \
                or abs(a.z - b.z) >= a.hz + b.hz - TOL, (oa, ob)
    text = "\n".join(lay.report)
    assert "stretched box_4 (box)" in text and "room reserved in it for board_game_7" in text
    assert "stretched shelf_2 (shelf)" in text and "room reserved on it for laptop_8, laptop_9, laptop_10" in text
    # the reserve is reported, not silently dropped, where it cannot apply
    odd = plan_layout(g, reserve={"study_1": [("book_5", "on")], "shelf_2": [("book_5", "on")]})
    assert any("study_1 is not placed" in line for line in odd.report)
    assert odd == plan_layout(g, reserve={"study_1": [("book_5", "on")]})   # already there: nothing changes


# ---------------------------------------------------------------------- aisles, doors, floors
def _door_graph(boxes: int = 4) -> SceneGraph:
    """A kitchen with a fridge, a cabinet stuffed with things (it would be stretched wide), a table and a floor."""
    objects = [Entity(f"box_{i}", "box") for i in range(10, 10 + boxes)]
    objects += [Entity(f"apple_{i}", "apple") for i in (20, 21)]
    links = [Link("kitchen_1", n, "in") for n in ("fridge_1", "cabinet_2", "table_3", "floor_4", "counter_5")]
    links += [Link("cabinet_2", f"box_{i}", "in") for i in range(10, 10 + boxes)]
    links += [Link("floor_4", "apple_20", "on"), Link("floor_4", "apple_21", "on")]
    return SceneGraph(
        rooms=[Entity("kitchen_1")],
        furnitures=[Entity("fridge_1", "fridge"), Entity("cabinet_2", "cabinet"), Entity("table_3", "table"),
                    Entity("floor_4", "floor"), Entity("counter_5", "counter")],
        objects=objects, agents=[Actor("agent_0", "kitchen_1")], links=links)


def _x_overlap(a: Box, b: Box) -> float:
    return min(a.x + a.hx, b.x + b.hx) - max(a.x - a.hx, b.x - b.hx)


def _door_front(lay: HouseLayout, name: str) -> Box:
    """The floor in front of `name`'s door that must stay free: its width, out to door width + DOOR_AISLE."""
    from scenes.layout import DOOR_AISLE, door_box
    f = lay.furniture[name]
    d = door_box(f.door)
    facing = 1.0 if f.door.closed_yaw == 0.0 else -1.0
    depth = f.door.width + DOOR_AISLE
    y0 = d.y + facing * d.hy
    return Box(d.x, y0 + facing * depth / 2, 1.0, d.hx, depth / 2, 1.0)


def test_a_free_aisle_of_door_width_plus_a_base_lies_in_front_of_every_door(tgpo_demo_dir: Path):
    graphs = [("door_graph", _door_graph()), *_graphs(tgpo_demo_dir)]
    for name, g in graphs:
        lay = plan_layout(g)
        for f in lay.furniture.values():
            if f.door is None:
                continue
            keep = _door_front(lay, f.name)
            room = next(r for r in lay.rooms if r.name == f.room)
            assert room.y0 - TOL <= keep.y - keep.hy and keep.y + keep.hy <= room.y1 + TOL, (name, f.name)
            for other in lay.furniture.values():
                if other.name == f.name:
                    continue
                b = other.body
                clear = _x_overlap(keep, b) <= TOL or abs(keep.y - b.y) >= keep.hy + b.hy - TOL
                assert clear, (name, f.name, other.name)
    lay = plan_layout(_door_graph())
    assert any("aisles of kitchen_1 widened" in line for line in lay.report)


def test_facing_pieces_keep_an_aisle_of_at_least_0_8_m(tgpo_demo_dir: Path):
    for name, g in [("door_graph", _door_graph()), *_graphs(tgpo_demo_dir)]:
        lay = plan_layout(g)
        pieces = list(lay.furniture.values())
        for i, a in enumerate(pieces):
            for b in pieces[i + 1:]:
                if a.room != b.room or _x_overlap(a.body, b.body) <= TOL:
                    continue
                gap = abs(a.body.y - b.body.y) - a.body.hy - b.body.hy
                for f in (a, b):   # a closed door stands in front of its body
                    if f.door is not None:
                        gap -= f.door.thickness
                assert gap >= 0.8 - TOL, (name, a.name, b.name, gap)


def test_no_door_is_wider_than_0_8_m_and_it_covers_its_cavity():
    from scenes.layout import MAX_DOOR_W, door_box
    lay = plan_layout(_door_graph())
    cab = lay.furniture["cabinet_2"]
    assert any("stretched cabinet_2" in line for line in lay.report)   # it had to grow: deeper, not wider
    for f in lay.furniture.values():
        if f.door is None:
            continue
        assert f.door.width <= MAX_DOOR_W + TOL, f.name
        d, c = door_box(f.door), f.cavity
        assert c is not None
        assert d.x - d.hx <= c.x - c.hx + TOL and c.x + c.hx <= d.x + d.hx + TOL, f.name   # the door covers it
        assert _inside(c, f.body)
    assert cab.body.hx * 2 == pytest.approx(lookup("cabinet", "furniture").spec.size[0])
    for o in lay.objects.values():
        if o.parent == "cabinet_2":
            assert _inside(o.body, cab.cavity), o.name
    # a wide body (a catalog sideboard) keeps solid carcass beside its one narrower door
    g = SceneGraph(rooms=[Entity("dining_1")], furnitures=[Entity("sideboard_1", "sideboard")], objects=[],
                   agents=[Actor("agent_0", "dining_1")], links=[Link("dining_1", "sideboard_1", "in")])
    sb = plan_layout(g).furniture["sideboard_1"]
    assert sb.body.hx * 2 > MAX_DOOR_W and sb.door.width <= MAX_DOOR_W + TOL
    assert sb.door.hinge_x == pytest.approx(sb.body.x - sb.door.width / 2)   # centred on the front


def test_a_door_grows_past_0_8_m_only_when_a_reachable_cavity_behind_it_could_not_hold_the_contents():
    from scenes.layout import MAX_DOOR_CAVITY_D, MAX_DOOR_W
    lay = plan_layout(_door_graph(boxes=10))
    cab = lay.furniture["cabinet_2"]
    assert cab.door.width > MAX_DOOR_W
    assert cab.cavity.hy * 2 <= MAX_DOOR_CAVITY_D + TOL      # it stays within the arm's reach in depth
    assert any("door of cabinet_2" in line and "wide (over" in line for line in lay.report)


def test_a_floor_is_a_low_free_slab_with_room_to_spare():
    from scenes.catalog import FLOOR_H
    from scenes.layout import FLOOR_SPARE_W
    lay = plan_layout(_door_graph())
    fl = lay.furniture["floor_4"]
    assert fl.shape == "box" and fl.door is None and fl.cavity is None and not fl.against_wall
    assert fl.body.bottom == pytest.approx(0.0) and fl.support_z == pytest.approx(FLOOR_H)
    kids = [o for o in lay.objects.values() if o.parent == "floor_4"]
    assert len(kids) == 2
    for o in kids:
        assert o.body.bottom == pytest.approx(fl.support_z)
        assert _inside(Box(o.body.x, o.body.y, fl.body.z, o.body.hx, o.body.hy, fl.body.hz), fl.body)
    used = sum(4 * o.body.hx * o.body.hy for o in kids)
    assert 4 * fl.body.hx * fl.body.hy > used + FLOOR_SPARE_W * 2 * fl.body.hy - TOL   # generous, not packed full
    assert not any("'floor' not in catalog" in line for line in lay.report)


def test_a_box_grown_for_a_reserve_stays_shallow_enough_to_reach_over_its_rim():
    """Regression (recombined task 4): a toy box grown square (1.04 x 1.10 m) for six toys filled a table's depth,
    and the arm could not reach over its rim into the middle; it now grows wider, at most COMPACT_MAX_D deep."""
    from scenes.layout import COMPACT_MAX_D, CONTAINER_T

    g = _reserve_graph()
    games = [Entity(f"board_game_{i}", "board_game") for i in range(20, 26)]
    g = SceneGraph(rooms=g.rooms, furnitures=g.furnitures, objects=g.objects + games, agents=g.agents,
                   links=g.links + [Link("table_3", e.name, "on") for e in games])
    lay = plan_layout(g, reserve={"box_4": [(e.name, "in") for e in games]})
    cav = lay.objects["box_4"].cavity
    assert 2 * cav.hy <= COMPACT_MAX_D + 0.05 < 2 * cav.hx      # six games need 0.76 m in two rows: no deeper
    assert 2 * lay.objects["box_4"].body.hy <= 2 * cav.hy + 2 * CONTAINER_T + 1e-9
    bw, bd, _ = lookup("board_game", "object").spec.size
    assert _free_spots_for(cav, [], [(bw + 0.05, bd + 0.05)] * 6)


def test_a_tennis_ball_is_tennis_ball_sized():
    """The catalog's `ball` is a 0.22 m football; a tennis ball (6.7 cm) made a toy box 0.25 m deep."""
    assert max(lookup("tennis_ball", "object").spec.size) < 0.1
