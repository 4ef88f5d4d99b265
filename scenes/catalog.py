"""The type catalog: a nominal shape and size for each furniture and object type.

Scene graphs name types freely (`coffee_table`, `dining_chairs_set`, `vanity_with_sink`),
so a lookup goes from exact to vague and says how it matched:

1. exact type in the table of its own kind (furniture or object), then in the other
   kind's table (a `vase` listed as furniture is still a vase);
2. the head noun, the last `_` word (`coffee_table` -> `table`), singularised
   (`chairs` -> `chair`, `shelves` -> `shelf`), own kind first;
3. any word of the type that is a catalog key (`kitchen_cabinet_set` -> `cabinet`),
   the last such word winning, own kind first;
4. a default by kind, flagged `default=True` so the build report can say so.

Sizes are (w, d, h) in metres: w along the wall (x), d away from it (y), h up.

Doors. A piece of furniture gets a revolute door when its catalog entry says so
(refrigerator, fridge, cabinet*, wardrobe, microwave, oven, washer, washing_machine,
dryer, dishwasher, ...) or when the graph says it `can_be_opened` and it has an
interior (catalog `interior` or `in` children): a door exists exactly when there is
something to open *and* an inside for it to close. A `can_be_opened` thing without an
interior (a toilet lid) gets no door; its `is_open` lives in the world's state store.
Objects are never articulated: an articulated type used as an object is a plain box.

Floors. BEHAVIOR scenes give each room a furniture `floor` that carries what lies on the
floor. It is a free-standing slab (`TypeSpec.floor`), `FLOOR_H` high (see there why not
thinner), that the layout sizes generously around its children.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, replace
from typing import Literal

Placement = Literal["wall", "free", "surface"]
CatalogShape = Literal["box", "cylinder", "articulated"]
Kind = Literal["furniture", "object"]
MatchKind = Literal["exact", "head", "keyword", "default"]


@dataclass(frozen=True)
class TypeSpec:
    """Nominal geometry of a type: shape, (w, d, h) size, where it goes, door and interior."""

    shape: CatalogShape
    size: tuple[float, float, float]
    placement: Placement
    has_door: bool = False
    interior: bool = False
    floor: bool = False     # a room's floor region (see FLOOR_H): a low free-standing slab, sized generously


@dataclass(frozen=True)
class Lookup:
    """A catalog answer: the spec, how it was found (`match`), and the catalog key it came from."""

    spec: TypeSpec
    match: MatchKind
    key: str | None

    @property
    def default(self) -> bool:
        """True when the type is not in the catalog and a default by kind was used."""
        return self.match == "default"


def _wall(w: float, d: float, h: float, *, door: bool = False, interior: bool = False,
          shape: CatalogShape = "box") -> TypeSpec:
    return TypeSpec("articulated" if door else shape, (w, d, h), "wall", door, interior or door)


def _free(w: float, d: float, h: float, *, shape: CatalogShape = "box", interior: bool = False) -> TypeSpec:
    return TypeSpec(shape, (w, d, h), "free", False, interior)


def _obj(w: float, d: float, h: float, *, cyl: bool = False, interior: bool = False) -> TypeSpec:
    return TypeSpec("cylinder" if cyl else "box", (w, d, h), "surface", False, interior)


#: Height of a `floor` (BEHAVIOR's per-room furniture holding what lies on the floor). A floor
#: should be a thin slab at ground level, but the Panda on its 0.4 m base cannot reach that:
#: measured top-down from the base (hand target = object top + 0.01 m, and 0.1 m higher for the
#: lift), nothing below 0.12 m is reachable, and only from 0.28 m up is a reach from 0.55 m to
#: 0.95 m of the base centre reliable. So a floor is modelled as a low slab whose top is at the
#: cavity floor height the skills rely on (scenes.layout.PLINTH_Z): a documented limitation.
FLOOR_H = 0.30

#: Furniture and devices, standing on the floor.
FURNITURE: dict[str, TypeSpec] = {
    # seating and beds
    "bed": _wall(1.6, 2.0, 0.5), "double_bed": _wall(1.4, 2.0, 0.5), "queen_bed": _wall(1.6, 2.0, 0.5),
    "king_bed": _wall(1.9, 2.1, 0.5), "twin_bed": _wall(1.0, 1.9, 0.5), "bunk_bed": _wall(1.0, 2.0, 1.6),
    "crib": _wall(0.7, 1.3, 0.9),
    "couch": _wall(2.0, 0.9, 0.45), "sofa": _wall(2.0, 0.9, 0.45), "loveseat": _wall(1.5, 0.9, 0.45),
    "armchair": _free(0.8, 0.8, 0.45), "recliner": _free(0.9, 0.9, 0.45),
    "chair": _free(0.5, 0.5, 0.45), "stool": _free(0.4, 0.4, 0.6, shape="cylinder"),
    "bench": _free(1.2, 0.4, 0.45), "ottoman": _free(0.6, 0.6, 0.4),
    # tables and work surfaces
    "table": _free(1.2, 0.8, 0.75), "dining_table": _free(1.6, 0.9, 0.75), "coffee_table": _free(1.1, 0.6, 0.45),
    "side_table": _free(0.5, 0.5, 0.55), "end_table": _free(0.5, 0.5, 0.55), "console_table": _wall(1.2, 0.4, 0.8),
    "bistro_table": _free(0.7, 0.7, 0.75, shape="cylinder"), "patio_table": _free(1.2, 0.8, 0.72),
    "desk": _wall(1.2, 0.6, 0.75), "counter": _wall(1.8, 0.6, 0.9), "kitchen_island": _free(1.8, 0.9, 0.9),
    "vanity": _wall(1.0, 0.5, 0.85, interior=True), "vanity_sink": _wall(1.0, 0.5, 0.85, interior=True),
    "tv_stand": _wall(1.4, 0.45, 0.5, interior=True), "stand": _free(0.5, 0.4, 0.8),
    # storage (doors)
    "cabinet": _wall(0.9, 0.5, 0.9, door=True), "kitchen_cabinet": _wall(1.0, 0.6, 0.9, door=True),
    "medicine_cabinet": _wall(0.6, 0.2, 0.7, door=True), "wardrobe": _wall(1.0, 0.6, 2.0, door=True),
    "closet": _wall(1.0, 0.6, 2.0, door=True), "cupboard": _wall(0.9, 0.5, 1.8, door=True),
    "refrigerator": _wall(0.8, 0.7, 1.8, door=True), "fridge": _wall(0.8, 0.7, 1.8, door=True),
    "freezer": _wall(0.7, 0.7, 1.6, door=True),
    "oven": _wall(0.6, 0.6, 0.9, door=True), "microwave": _wall(0.5, 0.4, 0.3, door=True),
    "dishwasher": _wall(0.6, 0.6, 0.85, door=True), "washer": _wall(0.6, 0.6, 0.85, door=True),
    "washing_machine": _wall(0.6, 0.6, 0.85, door=True), "dryer": _wall(0.6, 0.6, 0.85, door=True),
    "washer_dryer": _wall(0.6, 0.6, 0.85, door=True),
    # storage (no door: drawers and shelves are open boxes or plain tops)
    "dresser": _wall(1.2, 0.5, 0.9, interior=True), "chest_of_drawers": _wall(0.9, 0.5, 1.1, interior=True),
    "nightstand": _wall(0.5, 0.4, 0.55, interior=True), "bookshelf": _wall(0.9, 0.35, 1.8, interior=True),
    "bookcase": _wall(0.9, 0.35, 1.8, interior=True), "shelf": _wall(0.9, 0.35, 1.5, interior=True),
    "shelving_unit": _wall(1.0, 0.4, 1.8, interior=True), "closet_organizer": _wall(1.0, 0.5, 1.8, interior=True),
    "shoe_rack": _wall(0.8, 0.3, 0.5, interior=True), "storage_bench": _wall(1.0, 0.4, 0.45, interior=True),
    "trashcan": _free(0.35, 0.35, 0.6, shape="cylinder", interior=True),
    "trash_can": _free(0.35, 0.35, 0.6, shape="cylinder", interior=True),
    # kitchen and bathroom fixtures
    "stove": _wall(0.6, 0.6, 0.9), "stove_oven": _wall(0.6, 0.6, 0.9, door=True), "sink": _wall(0.6, 0.5, 0.9),
    "kitchen_sink": _wall(0.8, 0.6, 0.9), "toilet": _wall(0.4, 0.7, 0.45), "bathtub": _wall(1.7, 0.75, 0.55),
    # a shower is modelled by its shelf (what the graphs put "on" it: bottles, sponges), not its stall walls
    "shower": _wall(0.9, 0.9, 1.0), "grill": _free(0.9, 0.6, 0.9), "fireplace": _wall(1.2, 0.5, 1.0, interior=True),
    "towel_rack": _wall(0.6, 0.2, 1.0), "mirror": _wall(0.6, 0.1, 1.6), "coat_rack": _free(0.5, 0.5, 1.7),
    "hanging_rod": _wall(1.2, 0.4, 1.7), "treadmill": _free(0.8, 1.8, 1.3),
    # lamps and electronics
    "lamp": _free(0.4, 0.4, 1.6, shape="cylinder"), "floor_lamp": _free(0.4, 0.4, 1.6, shape="cylinder"),
    "wall_lamp": _wall(0.3, 0.2, 1.6), "ceiling_lamp": _free(0.4, 0.4, 1.6, shape="cylinder"),
    "chandelier": _free(0.6, 0.6, 1.6, shape="cylinder"), "pendant_lamp": _free(0.4, 0.4, 1.6, shape="cylinder"),
    "pathway_light": _free(0.2, 0.2, 0.6, shape="cylinder"), "television": _wall(1.2, 0.3, 1.1),
    "tv": _wall(1.2, 0.3, 1.1), "piano": _wall(1.5, 0.6, 1.2),
    # floor things
    "rug": _free(2.0, 1.4, 0.02), "carpet": _free(2.0, 1.4, 0.02), "runner_rug": _free(2.0, 0.8, 0.02),
    "door": _wall(0.9, 0.05, 2.0), "vase": _free(0.3, 0.3, 0.6, shape="cylinder"),
    "potted_plant": _free(0.4, 0.4, 0.8, shape="cylinder"),
    "floor": TypeSpec("box", (1.2, 0.8, FLOOR_H), "free", floor=True),
    # added for the procedural households (scenes.vocabulary)
    "sideboard": _wall(1.6, 0.5, 0.85, door=True), "toy_chest": _wall(0.9, 0.5, 0.55, door=True),
    "utility_cabinet": _wall(0.8, 0.5, 1.8, door=True), "pantry_shelf": _wall(1.0, 0.4, 1.8, interior=True),
    "workbench": _wall(1.6, 0.7, 0.9), "tool_rack": _wall(1.2, 0.3, 1.5), "ironing_board": _free(1.2, 0.35, 0.9),
    "water_heater": _wall(0.6, 0.6, 1.5, shape="cylinder"), "space_heater": _free(0.4, 0.25, 0.6),
    "water_dispenser": _wall(0.35, 0.35, 1.1), "exercise_bike": _free(0.6, 1.2, 1.1),
}

#: Objects, resting on or in furniture or other objects (never articulated).
OBJECTS: dict[str, TypeSpec] = {
    # tableware and kitchen
    "cup": _obj(0.08, 0.08, 0.1, cyl=True), "mug": _obj(0.09, 0.09, 0.1, cyl=True),
    "glass": _obj(0.07, 0.07, 0.12, cyl=True), "wine_glass": _obj(0.08, 0.08, 0.2, cyl=True),
    "tupperware": _obj(0.2, 0.15, 0.1, interior=True), "container": _obj(0.25, 0.2, 0.15, interior=True),
    "sack": _obj(0.4, 0.3, 0.45, interior=True), "crate": _obj(0.45, 0.35, 0.3, interior=True),
    "cooler": _obj(0.5, 0.35, 0.4, interior=True), "lunch_box": _obj(0.25, 0.18, 0.12, interior=True),
    "bucket": _obj(0.3, 0.3, 0.32, cyl=True, interior=True),
    "plate": _obj(0.25, 0.25, 0.02, cyl=True), "bowl": _obj(0.18, 0.18, 0.08, cyl=True, interior=True),
    "bottle": _obj(0.08, 0.08, 0.28, cyl=True), "jar": _obj(0.1, 0.1, 0.14, cyl=True, interior=True),
    "can": _obj(0.07, 0.07, 0.12, cyl=True), "pot": _obj(0.25, 0.25, 0.16, cyl=True, interior=True),
    "pan": _obj(0.28, 0.28, 0.06, cyl=True, interior=True), "kettle": _obj(0.18, 0.18, 0.22, cyl=True),
    "teapot": _obj(0.18, 0.15, 0.16), "spoon": _obj(0.04, 0.18, 0.02), "knife": _obj(0.03, 0.25, 0.02),
    "fork": _obj(0.03, 0.19, 0.02), "spatula": _obj(0.08, 0.3, 0.02), "ladle": _obj(0.08, 0.3, 0.03),
    "cutting_board": _obj(0.4, 0.28, 0.02), "tray": _obj(0.45, 0.32, 0.03, interior=True),
    "carton": _obj(0.1, 0.07, 0.2), "milk_carton": _obj(0.1, 0.07, 0.2), "egg_carton": _obj(0.3, 0.11, 0.07),
    "box": _obj(0.3, 0.25, 0.2, interior=True), "apple": _obj(0.08, 0.08, 0.08, cyl=True),
    "banana": _obj(0.2, 0.06, 0.05), "fruit_bowl": _obj(0.28, 0.28, 0.1, cyl=True, interior=True),
    "fruit_basket": _obj(0.3, 0.3, 0.15, interior=True), "basket": _obj(0.35, 0.28, 0.2, interior=True),
    "cake": _obj(0.25, 0.25, 0.1, cyl=True), "bread": _obj(0.25, 0.12, 0.1),
    "coffee_maker": _obj(0.25, 0.22, 0.35), "blender": _obj(0.18, 0.18, 0.4, cyl=True),
    "toaster": _obj(0.3, 0.2, 0.2), "spice_jar": _obj(0.05, 0.05, 0.1, cyl=True),
    "spice_rack": _obj(0.35, 0.12, 0.25), "napkin": _obj(0.2, 0.2, 0.01), "coaster": _obj(0.1, 0.1, 0.01, cyl=True),
    "coaster_set": _obj(0.11, 0.11, 0.05), "tablecloth": _obj(0.4, 0.3, 0.03), "placemat": _obj(0.45, 0.3, 0.01),
    "towel": _obj(0.3, 0.2, 0.05), "hand_towel": _obj(0.3, 0.2, 0.04), "bath_towel": _obj(0.4, 0.3, 0.08),
    "kitchen_towel": _obj(0.3, 0.2, 0.03), "dish_rack": _obj(0.45, 0.35, 0.15), "sponge": _obj(0.1, 0.07, 0.03),
    "dish_sponge": _obj(0.1, 0.07, 0.03), "soap_dispenser": _obj(0.08, 0.08, 0.18, cyl=True),
    "dispenser": _obj(0.08, 0.08, 0.18, cyl=True), "soap": _obj(0.09, 0.06, 0.03),
    # reading, electronics, office
    "book": _obj(0.16, 0.24, 0.04), "cookbook": _obj(0.2, 0.26, 0.03), "magazine": _obj(0.21, 0.28, 0.01),
    "notebook": _obj(0.18, 0.25, 0.02), "newspaper": _obj(0.3, 0.4, 0.01), "notepad": _obj(0.15, 0.2, 0.01),
    "laptop": _obj(0.34, 0.24, 0.03), "remote": _obj(0.05, 0.18, 0.03), "remote_control": _obj(0.05, 0.18, 0.03),
    "phone": _obj(0.08, 0.16, 0.01), "smartphone": _obj(0.08, 0.16, 0.01), "tablet": _obj(0.18, 0.25, 0.01),
    "keyboard": _obj(0.44, 0.14, 0.03), "mouse": _obj(0.07, 0.11, 0.04), "monitor": _obj(0.55, 0.2, 0.4),
    "tv": _obj(0.9, 0.2, 0.55), "television": _obj(0.9, 0.2, 0.55), "speaker": _obj(0.15, 0.15, 0.25),
    "headphones": _obj(0.18, 0.18, 0.08), "game_controller": _obj(0.16, 0.1, 0.06),
    "charger": _obj(0.06, 0.06, 0.03), "pen": _obj(0.15, 0.02, 0.02), "pen_holder": _obj(0.08, 0.08, 0.11, cyl=True),
    "clock": _obj(0.2, 0.08, 0.2), "alarm_clock": _obj(0.12, 0.07, 0.1), "photo_frame": _obj(0.15, 0.03, 0.2),
    "picture_frame": _obj(0.15, 0.03, 0.2), "picture": _obj(0.3, 0.03, 0.4), "board_game": _obj(0.4, 0.27, 0.07),
    "puzzle": _obj(0.3, 0.22, 0.06), "toy": _obj(0.15, 0.1, 0.1), "toy_car": _obj(0.15, 0.07, 0.06),
    "ball": _obj(0.22, 0.22, 0.22), "sports_ball": _obj(0.22, 0.22, 0.22), "tennis_ball": _obj(0.07, 0.07, 0.07),
    # lamps and decor
    "lamp": _obj(0.25, 0.25, 0.45, cyl=True), "desk_lamp": _obj(0.2, 0.2, 0.4, cyl=True),
    "table_lamp": _obj(0.25, 0.25, 0.45, cyl=True), "reading_lamp": _obj(0.2, 0.2, 0.4, cyl=True),
    "candle": _obj(0.07, 0.07, 0.12, cyl=True), "vase": _obj(0.12, 0.12, 0.25, cyl=True),
    "potted_plant": _obj(0.25, 0.25, 0.4, cyl=True), "plant": _obj(0.25, 0.25, 0.4, cyl=True),
    "flower": _obj(0.1, 0.1, 0.3, cyl=True), "centerpiece": _obj(0.3, 0.3, 0.2, cyl=True),
    "mirror": _obj(0.4, 0.03, 0.5), "sculpture": _obj(0.2, 0.2, 0.3), "wall_art": _obj(0.5, 0.03, 0.4),
    "curtain": _obj(0.4, 0.2, 0.08), "rug": _obj(0.8, 0.5, 0.02), "carpet": _obj(0.8, 0.5, 0.02),
    "mat": _obj(0.6, 0.4, 0.01),
    # textiles, clothing
    "pillow": _obj(0.5, 0.35, 0.12), "throw_pillow": _obj(0.4, 0.4, 0.12), "cushion": _obj(0.4, 0.4, 0.1),
    "blanket": _obj(0.5, 0.4, 0.08), "throw_blanket": _obj(0.45, 0.35, 0.07), "duvet": _obj(0.6, 0.5, 0.1),
    "comforter": _obj(0.6, 0.5, 0.1), "sheet": _obj(0.4, 0.3, 0.06), "coat": _obj(0.5, 0.3, 0.1),
    "jacket": _obj(0.45, 0.3, 0.08), "clothes": _obj(0.4, 0.3, 0.1), "clothing": _obj(0.4, 0.3, 0.08),
    "shirt": _obj(0.35, 0.25, 0.03), "hat": _obj(0.3, 0.3, 0.15, cyl=True), "scarf": _obj(0.3, 0.15, 0.04),
    "gloves": _obj(0.2, 0.12, 0.04), "tie": _obj(0.1, 0.3, 0.02), "shoes": _obj(0.3, 0.3, 0.12),
    "shoe": _obj(0.12, 0.3, 0.12), "sneaker": _obj(0.12, 0.3, 0.12), "slippers": _obj(0.25, 0.28, 0.08),
    "hanger": _obj(0.42, 0.03, 0.2), "umbrella": _obj(0.08, 0.08, 0.9, cyl=True),
    "backpack": _obj(0.32, 0.2, 0.45, interior=True), "bag": _obj(0.35, 0.2, 0.3, interior=True),
    "handbag": _obj(0.3, 0.12, 0.22),
    "suitcase": _obj(0.45, 0.25, 0.65), "keys": _obj(0.08, 0.05, 0.02), "key": _obj(0.06, 0.03, 0.01),
    "glasses": _obj(0.15, 0.06, 0.04), "sunglasses": _obj(0.15, 0.06, 0.04), "jewelry_box": _obj(0.2, 0.14, 0.08),
    "laundry_basket": _obj(0.5, 0.35, 0.4, interior=True), "hamper": _obj(0.45, 0.35, 0.55, interior=True),
    "bin": _obj(0.35, 0.28, 0.25, interior=True), "storage_box": _obj(0.4, 0.3, 0.25, interior=True),
    # bathroom
    "toothbrush": _obj(0.02, 0.19, 0.02), "toothbrush_holder": _obj(0.08, 0.08, 0.11, cyl=True),
    "toothpaste": _obj(0.05, 0.19, 0.04), "shampoo_bottle": _obj(0.07, 0.07, 0.22, cyl=True),
    "toilet_paper": _obj(0.11, 0.11, 0.1, cyl=True), "toilet_paper_roll": _obj(0.11, 0.11, 0.1, cyl=True),
    "toilet_brush": _obj(0.1, 0.1, 0.4, cyl=True), "plunger": _obj(0.14, 0.14, 0.45, cyl=True),
    "razor": _obj(0.04, 0.15, 0.03), "hair_dryer": _obj(0.25, 0.1, 0.22), "detergent": _obj(0.2, 0.12, 0.28),
    "bath_mat": _obj(0.6, 0.4, 0.01), "water_bottle": _obj(0.07, 0.07, 0.24, cyl=True),
    # bigger things people put anywhere
    "bicycle": _obj(1.7, 0.5, 1.0), "car": _obj(4.2, 1.8, 1.45), "stuffed_animal": _obj(0.25, 0.2, 0.3),
    "teddy_bear": _obj(0.25, 0.2, 0.3), "toolbox": _obj(0.45, 0.22, 0.22, interior=True),
    "first_aid_kit": _obj(0.25, 0.1, 0.18),
    "flashlight": _obj(0.05, 0.2, 0.05), "lantern": _obj(0.15, 0.15, 0.3, cyl=True),
    "microwave": _obj(0.5, 0.4, 0.3),
    # added for the procedural households (scenes.vocabulary)
    "vacuum_cleaner": _obj(0.3, 0.3, 0.35), "orange": _obj(0.08, 0.08, 0.08, cyl=True),
    "saucepan": _obj(0.2, 0.2, 0.1, cyl=True), "coffee_machine": _obj(0.25, 0.22, 0.35),
    "cleaning_cloth": _obj(0.25, 0.25, 0.01), "scrub_brush": _obj(0.15, 0.07, 0.05),
}

#: Defaults by kind for a type the catalog does not know.
DEFAULT_FURNITURE = _free(0.6, 0.6, 0.8)
DEFAULT_OBJECT = _obj(0.12, 0.12, 0.12)

_IRREGULAR_PLURALS = {"shelves": "shelf", "knives": "knife", "glasses": "glasses", "dishes": "dish",
                      "boxes": "box", "benches": "bench", "couches": "couch", "clothes": "clothes"}


def _singular(word: str) -> str:
    """`chairs` -> `chair`; `shelves` -> `shelf`; words already singular stay."""
    if word in _IRREGULAR_PLURALS:
        return _IRREGULAR_PLURALS[word]
    if len(word) > 3 and word.endswith("s") and not word.endswith("ss"):
        return word[:-1]
    return word


def _words(type_name: str) -> list[str]:
    """Lower-case `_`-words of a type, with non-word characters (`t‑shirt`) as separators."""
    return [w for w in re.split(r"[^a-z0-9]+", type_name.lower()) if w]


def _coerce(spec: TypeSpec, kind: Kind) -> TypeSpec:
    """A spec from the other kind's table, made usable for `kind` (objects are never articulated)."""
    if kind == "object":
        shape = "box" if spec.shape == "articulated" else spec.shape
        return replace(spec, shape=shape, placement="surface", has_door=False)
    if spec.placement == "surface":
        return replace(spec, placement="free")
    return spec


def lookup(type_name: str | None, kind: Kind) -> Lookup:
    """The catalog spec for `type_name` used as a `kind` (see the module docstring for the order)."""
    own, other = (FURNITURE, OBJECTS) if kind == "furniture" else (OBJECTS, FURNITURE)
    name = (type_name or "").strip().lower()
    if name in own:
        return Lookup(own[name], "exact", name)
    if name in other:
        return Lookup(_coerce(other[name], kind), "exact", name)
    words = [_singular(w) for w in _words(name)]
    if words:
        joined = "_".join(words)
        for table in (own, other):
            if joined in table:
                return Lookup(_coerce(table[joined], kind), "exact", joined)
        head = words[-1]
        for table in (own, other):
            if head in table:
                return Lookup(_coerce(table[head], kind), "head", head)
        # Two-word keys first (`kitchen_cabinet` in `kitchen_cabinet_set`), then single words, last wins.
        pairs = [f"{a}_{b}" for a, b in itertools.pairwise(words)]
        for table in (own, other):
            for key in reversed(pairs):
                if key in table:
                    return Lookup(_coerce(table[key], kind), "keyword", key)
            for key in reversed(words):
                if key in table:
                    return Lookup(_coerce(table[key], kind), "keyword", key)
    return Lookup(DEFAULT_FURNITURE if kind == "furniture" else DEFAULT_OBJECT, "default", None)


def catalog_size() -> int:
    """Number of distinct catalog keys over both kinds."""
    return len(set(FURNITURE) | set(OBJECTS))


__all__ = ["DEFAULT_FURNITURE", "DEFAULT_OBJECT", "FLOOR_H", "FURNITURE", "OBJECTS", "Lookup", "TypeSpec",
           "catalog_size", "lookup"]
