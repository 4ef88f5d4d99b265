"""The household vocabulary: room types, the furniture each room type has, the objects each
furniture type carries, and the states every type starts with.

Written from everyday household knowledge (what stands in a kitchen, what lies on a
nightstand), not copied from any data set; `tests/scenes/test_procedural.py` measures how
much of the TGPO demo scenes' vocabulary it covers. The procedural generator
(`scenes.procedural`) draws from it and the augmenter (`scenes.augment`) uses it to put
injected things where they belong.

Compact item lists. Room furniture and object pools are written as whitespace-separated
tokens `type[*weight][/max][!]`:

* `weight` (default 1) is the relative chance of drawing the type;
* `max` (room furniture only, default 2) caps how many a room gets;
* a trailing `!` marks furniture a room of that type always has (one of it).

Traits. Each furniture and object type has a string of one-letter traits that become its
boolean states (`STATE_TRAITS`); every type also gets `is_clean` (drawn per instance).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache

# ---------------------------------------------------------------------- traits
#: trait letter -> (state keys set to True, state keys whose value is drawn per instance).
STATE_TRAITS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "o": (("can_be_opened",), ("is_open",)),           # openable: a door, a lid
    "p": (("is_powerable",), ("is_powered_on",)),      # powerable device
    "x": (("has_faucet",), ()),                        # running water here
    "d": (("can_dispense",), ()),                      # fills a container (coffee machine, water dispenser)
    "h": (("is_heating_device",), ()),                 # heats what is on/in it when on (stove, microwave)
    "H": (("is_heater",), ()),                         # heats itself (kettle, fireplace, iron)
    "l": ((), ("is_light_on",)),                       # can be lit without power (candle, fireplace)
    "t": (("is_cleaning_tool",), ()),                  # sponge, cloth, brush
    "f": (("is_cleaning_tool", "is_floor_cleaner"), ()),  # mop, vacuum, broom
    "w": (("requires_water_to_clean",), ()),           # washed at a faucet (dishes, fruit)
    "F": ((), ("is_filled",)),                         # holds liquid
    "1": (("can_only_place_one_object",), ()),         # a coaster, a plant stand
    "m": (("can_be_moved",), ()),                      # furniture that can be carried to another room
    "r": (("is_receptacle",), ()),                     # has an inside that holds things
}

#: Chance that a drawn state is true, per state key.
STATE_PROBABILITY = {"is_open": 0.15, "is_powered_on": 0.3, "is_light_on": 0.1, "is_filled": 0.15, "is_clean": 0.7}


@dataclass(frozen=True)
class Item:
    """One entry of a weighted list: a type, its weight, a cap (room furniture) and whether required."""

    type: str
    weight: float = 1.0
    max: int = 2
    required: bool = False


_TOKEN = re.compile(r"^([a-z0-9_]+)(?:\*([0-9.]+))?(?:/([0-9]+))?(!?)$")


def parse_items(spec: str) -> tuple[Item, ...]:
    """`"fridge*3/1! counter/3"` -> items; raises ValueError on a malformed token."""
    out = []
    for token in spec.split():
        m = _TOKEN.match(token)
        if m is None:
            raise ValueError(f"malformed vocabulary token {token!r}")
        out.append(Item(m.group(1), float(m.group(2) or 1.0), int(m.group(3) or 2), m.group(4) == "!"))
    return tuple(out)


# ---------------------------------------------------------------------- rooms
@dataclass(frozen=True)
class RoomType:
    """A room type: how often extra rooms of it appear (`weight`, at most `max_count` per house),
    how much of the furniture budget it takes (`share`), and its furniture."""

    name: str
    weight: float
    max_count: int
    share: float
    furniture: tuple[Item, ...]


def _room(name: str, weight: float, max_count: int, share: float, furniture: str) -> RoomType:
    return RoomType(name, weight, max_count, share, parse_items(furniture))


_ROOM_LIST = [
    _room("kitchen", 0.4, 1, 1.5,
          "refrigerator*3/1! sink/1! counter*3/3! stove*2/1 oven*1.5/1 microwave*1.5/1 dishwasher/1 "
          "kitchen_cabinet*2/3 cabinet/2 kitchen_island*0.7/1 trashcan/1 pantry_shelf*0.5/1 water_dispenser*0.4/1 "
          "table*0.5/1 stool*0.6/3 chair*0.5/2 ceiling_lamp*0.6/1 freezer*0.2/1 shelf*0.4/1"),
    _room("living_room", 0.6, 2, 1.4,
          "couch*3/1! coffee_table*3/1 sofa*1.5/1 armchair*1.5/2 tv_stand*1.5/1 television*1/1 floor_lamp*1.5/2 "
          "bookshelf/1 side_table/2 end_table*0.5/2 vase*1.2/2 potted_plant*0.8/2 rug*0.6/1 ceiling_lamp/1 "
          "wall_lamp*0.6/2 fireplace*0.4/1 recliner*0.4/1 ottoman*0.4/1 piano*0.2/1 chair*0.6/2 console_table*0.3/1 "
          "space_heater*0.2/1 cabinet*0.4/1"),
    _room("bedroom", 5.0, 6, 1.0,
          "bed*3/1! nightstand*3/2 wardrobe*2/1 chest_of_drawers*1.5/1 dresser*1.2/1 desk*0.6/1 chair/1 "
          "floor_lamp*0.6/1 ceiling_lamp*0.8/1 wall_lamp*0.5/2 mirror*0.6/1 bookshelf*0.5/1 vase*0.3/1 rug*0.3/1 "
          "armchair*0.3/1 bench*0.3/1 tv_stand*0.2/1"),
    _room("bathroom", 4.0, 5, 0.8,
          "toilet*3/1! sink*3/1! shower*1.5/1 bathtub/1 mirror/1 towel_rack/1 cabinet*0.6/1 medicine_cabinet*0.4/1 "
          "vanity*0.5/1 trashcan*0.5/1 wall_lamp*0.4/1 shelf*0.3/1"),
    _room("dining_room", 2.5, 2, 1.2,
          "dining_table*3/1! chair*3/6 dining_chair*1/4 cabinet*0.6/1 sideboard*0.6/1 ceiling_lamp*0.8/1 "
          "chandelier*0.4/1 vase*0.6/2 potted_plant*0.4/1 bench*0.2/1 wall_lamp*0.3/2"),
    _room("corridor", 3.0, 4, 0.4, "coat_rack*1.5/1 wall_lamp/2 ceiling_lamp/1 vase*0.8/1 runner_rug*0.6/1 "
          "console_table*0.5/1 bench*0.4/1 potted_plant*0.4/1 shoe_rack*0.4/1"),
    _room("hallway", 2.0, 3, 0.4, "coat_rack/1 wall_lamp/2 ceiling_lamp/1 vase*0.7/1 runner_rug*0.6/1 "
          "console_table*0.5/1 bench*0.5/1 shoe_rack*0.5/1 mirror*0.3/1"),
    _room("closet", 2.5, 5, 0.4, "wardrobe*1.5/1 hanging_rod*1.5/1 closet_organizer/1 shelf/2 shoe_rack*0.6/1 "
          "shelves*0.6/1 ceiling_lamp*0.3/1"),
    _room("staircase", 1.5, 2, 0.3, "runner_rug/1 wall_lamp/2 vase*0.5/1 potted_plant*0.4/1"),
    _room("home_office", 1.5, 1, 0.9, "desk*3/1! office_chair*2/1 bookshelf*1.5/1 cabinet*0.6/1 floor_lamp*0.6/1 "
          "shelf*0.6/1 armchair*0.3/1 trashcan*0.4/1 ceiling_lamp*0.5/1 potted_plant*0.3/1"),
    _room("office", 0.5, 1, 0.9, "desk*3/1! office_chair*2/1 bookshelf/1 cabinet*0.5/1 floor_lamp*0.5/1"),
    _room("laundry_room", 1.5, 1, 0.6, "washing_machine*2/1! dryer*1.2/1 washer_dryer*0.6/1 sink*0.5/1 "
          "shelving_unit/1 cabinet*0.6/1 ironing_board*0.6/1 utility_cabinet*0.6/1 trashcan*0.3/1"),
    _room("utility_room", 1.0, 1, 0.5, "utility_cabinet*1.5/1 shelving_unit/1 washer*0.6/1 sink*0.6/1 "
          "water_heater*0.4/1 cabinet*0.5/1"),
    _room("garage", 1.0, 1, 0.7, "workbench*2/1 shelving_unit*2/2 tool_rack/1 cabinet*0.6/1 freezer*0.3/1 "
          "trashcan*0.5/1"),
    _room("entryway", 1.2, 1, 0.4, "coat_rack*1.5/1 shoe_rack*1.5/1 bench/1 console_table/1 mirror*0.4/1 "
          "wall_lamp*0.4/1 vase*0.3/1"),
    _room("lobby", 0.3, 1, 0.4, "bench/2 console_table/1 vase/1 coat_rack*0.5/1 potted_plant*0.5/1"),
    _room("balcony", 0.8, 2, 0.4, "patio_table*1.5/1 patio_chair*1.5/2 potted_plant/2 bench*0.3/1 pathway_light*0.3/1"),
    _room("terrace", 0.6, 1, 0.5, "patio_table*1.5/1 patio_chair*1.5/4 potted_plant/2 grill*0.5/1 bench*0.4/1 "
          "pathway_light*0.5/2"),
    _room("porch", 0.5, 1, 0.4, "porch_chair*1.5/2 bench/1 patio_table*0.6/1 potted_plant*0.6/2 pathway_light*0.5/2"),
    _room("patio", 0.4, 1, 0.5, "patio_table*1.5/1 patio_chair*1.5/4 grill*0.6/1 potted_plant/2 pathway_light*0.4/2"),
    _room("outdoor", 0.6, 1, 0.5, "patio_table/1 patio_chair/2 bench/1 pathway_light/2 grill*0.4/1 potted_plant*0.6/2"),
    _room("garden", 0.3, 1, 0.4, "bench/1 potted_plant/3 pathway_light/2 patio_table*0.5/1"),
    _room("pantry", 0.6, 1, 0.4, "pantry_shelf*2/2 shelf/1 freezer*0.3/1"),
    _room("storage_room", 0.6, 1, 0.4, "shelving_unit*2/2 shelf/1 cabinet*0.6/1 storage_bench*0.3/1"),
    _room("childs_room", 1.0, 2, 0.9, "bed*3/1! toy_chest*1.5/1 desk*0.8/1 chair*0.8/1 bookshelf/1 nightstand/1 "
          "wardrobe*0.8/1 dresser*0.5/1 crib*0.3/1 rug*0.4/1"),
    _room("playroom", 0.4, 1, 0.7, "toy_chest*2/1 table/1 chair/2 bookshelf/1 rug*0.5/1"),
    _room("tv_room", 0.7, 1, 0.8, "couch*2/1! tv_stand*2/1 television/1 coffee_table/1 armchair*0.6/2 "
          "floor_lamp*0.5/1 side_table*0.4/1"),
    _room("television_room", 0.3, 1, 0.8, "couch*2/1! tv_stand*2/1 television/1 coffee_table/1 armchair*0.5/1"),
    _room("family_room", 0.5, 1, 1.0, "couch*2/1! coffee_table/1 armchair/2 tv_stand/1 bookshelf*0.5/1 "
          "floor_lamp*0.5/1 side_table*0.5/1"),
    _room("lounge", 0.3, 1, 0.8, "sofa*2/1! armchair/2 coffee_table/1 side_table*0.6/1 floor_lamp*0.5/1"),
    _room("exercise_room", 0.4, 1, 0.5, "treadmill*1.5/1 exercise_bike/1 bench/1 shelf*0.6/1 mirror*0.4/1"),
    _room("game_room", 0.3, 1, 0.8, "couch/1 tv_stand/1 table/1 chair/3 shelf*0.6/1"),
    _room("basement", 0.4, 1, 0.6, "shelving_unit/2 couch*0.5/1 water_heater*0.5/1 freezer*0.4/1 washer*0.3/1"),
    _room("attic", 0.3, 1, 0.4, "shelving_unit/2 storage_bench/1"),
    _room("toilet_room", 0.7, 2, 0.4, "toilet*3/1! sink*2/1 towel_rack*0.5/1 mirror*0.4/1"),
    _room("study", 0.3, 1, 0.8, "desk*2/1! office_chair/1 bookshelf*1.5/2 armchair*0.5/1 floor_lamp*0.5/1"),
    _room("library", 0.2, 1, 0.8, "bookshelf*3/3! armchair/2 side_table/1 floor_lamp/1 desk*0.4/1"),
    _room("guest_room", 0.5, 1, 0.9, "bed*3/1! nightstand/2 wardrobe/1 chest_of_drawers*0.6/1 chair*0.5/1"),
    _room("driveway", 0.2, 1, 0.2, "pathway_light/2 trashcan*0.5/1"),
    _room("toolshed", 0.2, 1, 0.4, "workbench/1 tool_rack/1 shelving_unit/1"),
    _room("empty_room", 0.5, 2, 0.2, "chair*0.5/1 shelf*0.3/1 trashcan*0.2/1"),
    _room("other_room", 0.3, 1, 0.3, "shelf/1 cabinet/1 chair/1 table*0.5/1"),
]

ROOM_TYPES: dict[str, RoomType] = {r.name: r for r in _ROOM_LIST}

#: Room types every house has, in this order (the first rooms generated).
CORE_ROOMS = ("kitchen", "living_room", "bedroom", "bathroom")
#: The rooms that come next, in this order, once a house has space for them.
SECOND_TIER = ("dining_room", "corridor", "bedroom", "closet", "bathroom", "hallway", "home_office",
               "laundry_room", "staircase", "entryway", "bedroom", "garage")

#: Other spellings of room types found in real scene graphs.
ROOM_ALIASES = {
    "laundryroom": "laundry_room", "laundry": "laundry_room", "utilityroom": "utility_room",
    "familyroom": "family_room", "livingroom": "living_room", "diningroom": "dining_room", "bed_room": "bedroom",
    "master_bedroom": "bedroom", "kids_room": "childs_room", "nursery": "childs_room", "children_room": "childs_room",
    "stairs": "staircase", "stairway": "staircase", "hall": "hallway", "foyer": "entryway", "entrance": "entryway",
    "storage": "storage_room", "gym": "exercise_room", "rec_game": "game_room", "recreation_room": "game_room",
    "den": "family_room", "powder_room": "toilet_room", "wc": "toilet_room", "restroom": "toilet_room",
    "washroom": "bathroom", "shed": "toolshed", "deck": "terrace", "yard": "garden", "backyard": "garden",
    "walk_in_closet": "closet", "study_room": "study", "workroom": "office", "mudroom": "entryway",
}


# ---------------------------------------------------------------------- furniture
@dataclass(frozen=True)
class FurnitureType:
    """A furniture type: traits (states), how many objects it carries at most (`capacity`),
    the chance an object goes `in` rather than `on` it (`inside`), and its object pool."""

    name: str
    traits: str
    capacity: int
    inside: float
    objects: tuple[Item, ...]


# Object pools, shared by furniture types that carry the same kinds of things.
POOLS: dict[str, str] = {
    "dining": "plate*3 cake bottle bowl*2 cup*1.5 mug*1.5 coffee_mug wine_glass drinking_glass napkin*2 tablecloth*1.5 "
              "placemat candle*1.5 centerpiece fruit_bowl*1.5 salt_shaker pepper_mill coaster_set vase "
              "potted_plant*1.5 "
              "serving_tray sugar_bowl water_bottle wine_bottle table_runner napkin_holder teapot tea_cup fork knife "
              "spoon candle_set scented_candle flower_vase water_pitcher bread_basket",
    "counter": "cutting_board*2 coffee_maker*1.5 toaster blender kettle*1.2 electric_kettle fruit_basket*1.5 knife_set "
               "dish_rack paper_towel_roll spice_rack kitchen_towel oven_mitt bread cookie_jar mixing_bowl "
               "utensil_holder cookbook olive_oil_bottle kitchen_timer mug cup plate bowl apple banana coffee_machine "
               "espresso_machine water_filter fruit_bowl serving_tray salt_shaker tupperware",
    "kitchen_storage": "plate*2 bowl*2 mug*1.5 cup drinking_glass*1.5 pot pan frying_pan saucepan baking_sheet "
                       "spice_jar*2 spices salt pepper cereal_box*1.5 pasta_box tea_bag coffee_beans_jar "
                       "sugar_container flour_bag snack_bag measuring_cup dish_soap dishwasher_detergent trash_bags "
                       "tupperware*1.5 canned_soup honey_jar peanut_butter_jar cookbook spoon fork knife ladle spatula "
                       "serving_spoon mixing_bowl teacup wine_glass",
    "fridge": "milk_carton*3 egg_carton*2 eggs juice_box butter cheese yogurt apple*1.5 orange carrots tomatoes "
              "lettuce "
              "bell_peppers water_bottle*1.5 soda_can leftovers_container ketchup_bottle mustard_bottle jam_jar grapes "
              "strawberries wine_bottle milk_jug ice_cream_container",
    "freezer": "ice_cream_container*2 frozen_pizza frozen_vegetables ice_tray frozen_peas",
    "stove": "pot*2 cooking_pot frying_pan*2 saucepan kettle*2 tea_kettle spatula oven_mitt",
    "oven": "baking_sheet*2 baking_dish casserole_dish pizza_tray roasting_pan muffin_tin",
    "microwave": "microwave_dish*2 bowl popcorn_bag mug",
    "dishwasher": "plate*2 bowl cup mug drinking_glass fork spoon knife",
    "kitchen_sink": "dish_sponge*3 dish_soap*2 dish_towel dish_rack dishcloth kitchen_towel mug plate bowl "
                    "drinking_glass "
                    "sponge scrub_brush",
    "bath_sink": "soap_dispenser*3 toothbrush_holder*2.5 toothbrush*1.5 toothpaste hand_towel*2 hand_soap soap_bar "
                 "razor shaving_cream mouthwash_bottle drinking_glass hair_dryer hairbrush comb facial_cleanser "
                 "lotion_bottle perfume_bottle tissue_box shampoo_bottle",
    "toilet": "toilet_paper_roll*3 toilet_paper toilet_brush*1.5 plunger*1.5 air_freshener tissue_box magazine",
    "shower": "shampoo_bottle*3 conditioner_bottle body_wash bath_sponge loofah bath_towel bath_mat soap_bar "
              "razor shower_curtain",
    "bathtub": "rubber_duck bath_towel bath_mat bath_salts bath_sponge shampoo_bottle candle bath_pillow "
               "shower_curtain bath_soap",
    "towels": "bath_towel*2 hand_towel*2 towel face_towel bathrobe",
    "medicine": "first_aid_kit*2 pill_bottle medication_box band_aid_box thermometer toothpaste razor cotton_swabs "
                "vitamins",
    "vanity": "soap_dispenser toothbrush_holder hand_towel makeup_bag lotion_bottle perfume_bottle hairbrush "
              "hair_dryer razor toothpaste tissue_box",
    "bed": "pillow*4 bed_pillow throw_pillow*1.5 blanket*2 duvet comforter bedspread bed_sheet stuffed_animal "
           "teddy_bear "
           "book*1.5 laptop phone slippers pajamas throw_blanket decorative_pillow",
    "nightstand": "alarm_clock*3 table_lamp*2 reading_lamp*1.5 bedside_lamp book*3 reading_glasses glasses phone "
                  "phone_charger smartphone eyeglasses glass_of_water photo_frame journal tissue_box night_light "
                  "candle",
    "dresser": "jewelry_box*2 perfume_bottle photo_frame folded_clothes socks t_shirt sweater hairbrush makeup_brush "
               "makeup_bag watch wallet hand_mirror table_lamp",
    "wardrobe": "clothes*2 coat*1.5 jacket shirt pants dress sweater jeans scarf hat shoes*2 shoe_box clothes_hanger*2 "
                "suit winter_coat handbag belt tie backpack storage_box",
    "closet_shelf": "clothes_hanger hanger coat_hanger hat shoe_box*1.5 storage_box*1.5 storage_bin sweater towel "
                    "laundry_basket shoes folded_clothes",
    "hanging_rod": "coat*2 jacket*1.5 shirt dress clothes_hanger*2 coat_hanger garment_hanger scarf suit_hanger hat",
    "coat_rack": "coat*2 jacket umbrella*2.5 sunglasses hat*1.5 scarf*1.5 backpack handbag keys gloves dog_leash "
                 "tote_bag",
    "shoe_rack": "shoes*3 sneakers*1.5 boots sandals slippers",
    "couch": "remote_control*3 throw_pillow*2.5 cushion*2 throw_blanket*1.5 magazine*1.5 newspaper book laptop tablet "
             "game_controller phone headphones toy_car",
    "coffee_table": "magazine*3 sketchbook remote_control*1.5 coaster*2.5 coaster_set*2 board_game book candle vase "
                    "potted_plant "
                    "bowl mug newspaper decorative_tray fruit_bowl photo_frame puzzle tv_remote",
    "tv_stand": "tv*1.5 game_console dvd_player soundbar streaming_device game_controller remote_control speaker "
                "photo_frame",
    "bookshelf": "book*4 books plant picture photo_frame potted_plant vase picture_frame clock sculpture board_game "
                 "storage_basket "
                 "bookends magazine cookbook",
    "desk": "laptop*2 monitor*1.5 keyboard mouse notebook*3 notepad pencil_case pen*1.5 pen_holder*1.5 "
            "desk_lamp*2.5 stapler printer "
            "paper_stack calculator headphones mug water_bottle desk_organizer mouse_pad sticky_notes scissors",
    "seat": "seat_cushion*2 cushion backpack jacket book handbag",
    "floor_vase": "flower*2 dried_flowers",
    "washer": "laundry_detergent*2 detergent_bottle fabric_softener clothes towel laundry_basket dryer_sheets "
              "stain_remover",
    "laundry_shelf": "laundry_detergent*1.5 iron laundry_basket clothespins lint_roller bleach_bottle spray_bottle "
                     "fabric_softener",
    "cleaning": "mop*1.5 broom*1.5 dustpan vacuum_cleaner*1.5 bucket spray_bottle cleaning_cloth sponge scrub_brush "
                "cleaning_spray_bottle duster rubber_gloves trash_bags",
    "garage": "toolbox*2 hammer screwdriver drill paint_can flashlight extension_cord gardening_gloves watering_can "
              "bicycle_helmet basketball soccer_ball tape_measure storage_box",
    "workbench": "toolbox*2 hammer screwdriver wrench drill tape_measure flashlight",
    "patio_table": "outdoor_lantern*1.5 lantern potted_plant plant_pot candle tablecloth coaster_set drinking_glass "
                   "outdoor_pillow flower_pot citronella_candle",
    "outdoor_seat": "outdoor_pillow*2 cushion gardening_gloves watering_can",
    "entry": "shoes backpack handbag umbrella keys tote_bag welcome_mat",
    "console_table": "key_tray key_bowl keys mail_stack vase table_lamp photo_frame candle wallet",
    "toys": "toy_car building_blocks stuffed_animal teddy_bear picture_book coloring_book crayon_box toy_robot "
            "toy_train doll ball puzzle board_game",
    "exercise": "yoga_mat dumbbells water_bottle gym_towel resistance_band jump_rope",
    "pantry": "cereal_box*2 pasta_box canned_soup rice_bag flour_bag snack_box cookie_jar chips_bag mason_jar "
              "potatoes onions peanut_butter_jar",
    "storage": "storage_box*2 storage_bin basket suitcase holiday_decorations toolbox lamp blanket",
    "mantel": "candle*2 photo_frame clock vase matches",
    "grill": "grill_tongs grill_brush spatula",
    "trash": "trash_bag",
    "piano": "sheet_music metronome photo_frame",
    "crib": "stuffed_animal baby_blanket pacifier",
    "armchair": "throw_blanket cushion book reading_glasses remote_control",
    "side_table": "table_lamp*2 coaster book magazine remote_control photo_frame mug",
    "water_dispenser": "cup drinking_glass",
    "stair": "potted_plant",
    "ironing": "iron",
    "rug": "",
    "none": "",
}


def _fur(name: str, traits: str, capacity: int, inside: float, pools: str) -> FurnitureType:
    return FurnitureType(name, traits, capacity, inside, parse_items(" ".join(POOLS[p] for p in pools.split())))


_FURNITURE_LIST = [
    # kitchen
    _fur("refrigerator", "opr", 8, 0.95, "fridge"), _fur("fridge", "opr", 8, 0.95, "fridge"),
    _fur("freezer", "opr", 4, 1.0, "freezer"),
    _fur("sink", "x", 5, 0.0, "kitchen_sink"), _fur("kitchen_sink", "x", 5, 0.0, "kitchen_sink"),
    _fur("counter", "", 7, 0.0, "counter"), _fur("kitchen_island", "", 6, 0.0, "counter"),
    _fur("stove", "ph", 3, 0.0, "stove"), _fur("oven", "ophHr", 2, 1.0, "oven"),
    _fur("microwave", "ophr", 1, 1.0, "microwave"), _fur("dishwasher", "opr", 4, 1.0, "dishwasher"),
    _fur("kitchen_cabinet", "or", 6, 0.8, "kitchen_storage"), _fur("cabinet", "or", 5, 0.7, "kitchen_storage"),
    _fur("pantry_shelf", "r", 6, 0.5, "pantry"), _fur("water_dispenser", "pd", 1, 0.0, "water_dispenser"),
    _fur("sideboard", "or", 5, 0.5, "dining"), _fur("trashcan", "mr", 1, 1.0, "trash"),
    # living
    _fur("couch", "", 4, 0.0, "couch"), _fur("sofa", "", 4, 0.0, "couch"), _fur("armchair", "m", 2, 0.0, "armchair"),
    _fur("recliner", "", 2, 0.0, "armchair"), _fur("coffee_table", "", 5, 0.0, "coffee_table"),
    _fur("side_table", "m", 2, 0.0, "side_table"), _fur("end_table", "m", 2, 0.0, "side_table"),
    _fur("tv_stand", "r", 3, 0.2, "tv_stand"), _fur("television", "p", 0, 0.0, "none"),
    _fur("bookshelf", "r", 6, 0.3, "bookshelf"), _fur("fireplace", "hHl", 2, 0.0, "mantel"),
    _fur("ottoman", "m", 1, 0.0, "armchair"), _fur("piano", "", 2, 0.0, "piano"),
    _fur("console_table", "", 3, 0.0, "console_table"), _fur("space_heater", "pHm", 0, 0.0, "none"),
    # lamps and decor furniture (nothing goes on a ceiling lamp)
    _fur("floor_lamp", "pm", 0, 0.0, "none"), _fur("ceiling_lamp", "p", 0, 0.0, "none"),
    _fur("wall_lamp", "p", 0, 0.0, "none"), _fur("chandelier", "p", 0, 0.0, "none"),
    _fur("pathway_light", "p", 0, 0.0, "none"), _fur("vase", "m", 1, 0.0, "floor_vase"),
    _fur("potted_plant", "m", 0, 0.0, "none"), _fur("rug", "", 0, 0.0, "none"), _fur("runner_rug", "", 0, 0.0, "none"),
    _fur("mirror", "", 0, 0.0, "none"),
    # bedroom
    _fur("bed", "", 5, 0.0, "bed"), _fur("nightstand", "or", 3, 0.2, "nightstand"),
    _fur("wardrobe", "or", 6, 0.9, "wardrobe"), _fur("chest_of_drawers", "r", 4, 0.5, "dresser"),
    _fur("dresser", "r", 4, 0.4, "dresser"), _fur("desk", "", 6, 0.0, "desk"), _fur("crib", "", 2, 0.0, "crib"),
    _fur("toy_chest", "or", 4, 0.7, "toys"),
    # seating
    _fur("chair", "m", 1, 0.0, "seat"), _fur("dining_chair", "m", 1, 0.0, "seat"),
    _fur("office_chair", "m", 1, 0.0, "seat"), _fur("stool", "m", 0, 0.0, "none"),
    _fur("bench", "m", 2, 0.0, "entry"),
    # bathroom
    _fur("toilet", "ow", 3, 0.0, "toilet"), _fur("shower", "x", 3, 0.0, "shower"),
    _fur("bathtub", "x", 3, 0.0, "bathtub"), _fur("towel_rack", "", 2, 0.0, "towels"),
    _fur("medicine_cabinet", "or", 3, 1.0, "medicine"), _fur("vanity", "xr", 4, 0.2, "vanity"),
    # closets and storage
    _fur("hanging_rod", "", 4, 0.0, "hanging_rod"), _fur("closet_organizer", "r", 5, 0.6, "closet_shelf"),
    _fur("shelf", "r", 4, 0.3, "closet_shelf storage"), _fur("shelves", "r", 4, 0.0, "closet_shelf storage"),
    _fur("shelving_unit", "r", 5, 0.3, "storage cleaning"), _fur("shoe_rack", "r", 3, 0.3, "shoe_rack"),
    _fur("coat_rack", "", 3, 0.0, "coat_rack"), _fur("storage_bench", "r", 3, 0.6, "storage"),
    _fur("utility_cabinet", "or", 5, 0.9, "cleaning"),
    # dining
    _fur("dining_table", "", 7, 0.0, "dining"), _fur("table", "", 5, 0.0, "dining desk"),
    # laundry, utility, garage
    _fur("washing_machine", "opr", 2, 0.6, "washer"), _fur("washer", "opr", 2, 0.6, "washer"),
    _fur("dryer", "opr", 2, 0.5, "washer"), _fur("washer_dryer", "opr", 2, 0.5, "washer"),
    _fur("ironing_board", "", 1, 0.0, "ironing"), _fur("water_heater", "pH", 0, 0.0, "none"),
    _fur("workbench", "", 5, 0.0, "workbench"), _fur("tool_rack", "", 3, 0.0, "garage"),
    # outdoor and exercise
    _fur("patio_table", "", 4, 0.0, "patio_table"), _fur("patio_chair", "m", 1, 0.0, "outdoor_seat"),
    _fur("porch_chair", "m", 1, 0.0, "outdoor_seat"), _fur("grill", "ph", 2, 0.0, "grill"),
    _fur("treadmill", "p", 1, 0.0, "exercise"), _fur("exercise_bike", "p", 1, 0.0, "exercise"),
]

FURNITURE_TYPES: dict[str, FurnitureType] = {f.name: f for f in _FURNITURE_LIST}

#: Pools used for furniture in particular rooms, overriding the furniture type's own pool.
ROOM_POOLS: dict[tuple[str, str], str] = {
    ("bathroom", "sink"): "bath_sink", ("toilet_room", "sink"): "bath_sink", ("bathroom", "cabinet"): "medicine towels",
    ("bathroom", "shelf"): "towels bath_sink", ("laundry_room", "sink"): "kitchen_sink",
    ("utility_room", "sink"): "kitchen_sink", ("laundry_room", "shelving_unit"): "laundry_shelf cleaning",
    ("laundry_room", "cabinet"): "laundry_shelf cleaning", ("utility_room", "cabinet"): "cleaning",
    ("garage", "shelving_unit"): "garage", ("garage", "cabinet"): "garage", ("toolshed", "shelving_unit"): "garage",
    ("closet", "shelf"): "closet_shelf cleaning", ("pantry", "shelf"): "pantry",
    ("living_room", "cabinet"): "bookshelf", ("dining_room", "cabinet"): "kitchen_storage",
    ("home_office", "cabinet"): "desk", ("office", "cabinet"): "desk", ("home_office", "shelf"): "bookshelf",
    ("childs_room", "desk"): "toys desk", ("childs_room", "bed"): "bed toys", ("childs_room", "bookshelf"): "toys "
                                                                                                            "bookshelf",
    ("playroom", "table"): "toys", ("playroom", "bookshelf"): "toys", ("game_room", "table"): "toys",
    ("game_room", "shelf"): "toys", ("exercise_room", "bench"): "exercise", ("exercise_room", "shelf"): "exercise",
    ("terrace", "bench"): "outdoor_seat", ("porch", "bench"): "outdoor_seat", ("garden", "bench"): "outdoor_seat",
    ("outdoor", "bench"): "outdoor_seat", ("balcony", "bench"): "outdoor_seat", ("bedroom", "bench"): "bed",
    ("kitchen", "table"): "dining", ("kitchen", "shelf"): "kitchen_storage", ("basement", "shelving_unit"): "storage",
}


@cache
def pool_for(room_type: str | None, furniture_type: str) -> tuple[Item, ...]:
    """The objects that furniture of `furniture_type` carries in a room of `room_type`."""
    spec = ROOM_POOLS.get((room_type or "", furniture_type))
    if spec is not None:
        return parse_items(" ".join(POOLS[p] for p in spec.split()))
    return FURNITURE_TYPES[furniture_type].objects


# ---------------------------------------------------------------------- objects
# Object traits by group; an object type's traits are the union over the groups it is in.
_OBJECT_TRAITS: dict[str, str] = {
    # dishes, drinkware and cookware: washed at a faucet; drinkware holds liquid
    "w": "plate bowl fork knife spoon serving_spoon ladle spatula cutting_board baking_sheet baking_dish "
         "casserole_dish pizza_tray roasting_pan muffin_tin microwave_dish mixing_bowl measuring_cup serving_tray "
         "frying_pan pan saucepan sugar_bowl teacup tea_cup salt_shaker apple banana orange carrots tomatoes lettuce "
         "bell_peppers grapes strawberries potatoes onions fruit_bowl dish_rack grill_tongs knife_set "
         "water_pitcher",
    "wF": "cup mug coffee_mug wine_glass drinking_glass glass_of_water pot cooking_pot teapot tea_kettle "
          "water_bottle bucket watering_can milk_jug mason_jar flower_vase vase",
    "pHwF": "kettle electric_kettle",
    # containers with lids
    "o": "jewelry_box storage_box shoe_box lunch_box toolbox first_aid_kit cookie_jar jam_jar honey_jar "
         "peanut_butter_jar spice_jar coffee_beans_jar sugar_container tupperware leftovers_container "
         "ice_cream_container medication_box band_aid_box pill_bottle suitcase backpack milk_carton egg_carton "
         "juice_box cereal_box pasta_box snack_box rice_bag flour_bag canned_soup paint_can makeup_bag handbag "
         "tote_bag storage_bin toy_chest_box crayon_box board_game puzzle sewing_kit wine_bottle soda_can "
         "ketchup_bottle mustard_bottle olive_oil_bottle shampoo_bottle conditioner_bottle lotion_bottle "
         "perfume_bottle mouthwash_bottle detergent_bottle bleach_bottle laundry_detergent fabric_softener "
         "dish_soap body_wash jar",
    # devices
    "p": "coffee_maker coffee_machine espresso_machine toaster blender laptop monitor tv phone tablet radio speaker "
         "hair_dryer alarm_clock game_console dvd_player soundbar streaming_device printer desk_lamp table_lamp "
         "reading_lamp bedside_lamp night_light lamp outdoor_lantern lantern flashlight drill calculator "
         "phone_charger kitchen_timer headphones",
    "d": "coffee_maker coffee_machine espresso_machine soap_dispenser water_filter hand_soap",
    "pH": "iron",
    "h": "toaster",
    "hl": "candle scented_candle candle_set citronella_candle",
    # cleaning tools and floor cleaners
    "t": "dish_sponge sponge scrub_brush dishcloth cleaning_cloth toilet_brush duster bath_sponge loofah "
         "kitchen_towel paper_towel_roll lint_roller grill_brush spray_bottle cleaning_spray_bottle",
    "f": "mop broom",
    "pf": "vacuum_cleaner",
    "1": "coaster",
    "r": "basket fruit_basket bread_basket laundry_basket storage_basket decorative_tray tray key_bowl key_tray "
         "utensil_holder pen_holder toothbrush_holder napkin_holder desk_organizer dish_rack",
}

#: What an object that holds things (`r` objects, lidded boxes) may have inside; absent: it holds nothing.
OBJECT_CONTENTS: dict[str, str] = {
    "fruit_bowl": "apple*2 banana orange grapes", "fruit_basket": "apple*2 banana orange",
    "bread_basket": "bread", "basket": "towel apple book toy_car", "storage_basket": "book toy_car magazine",
    "laundry_basket": "clothes*2 towel socks t_shirt", "decorative_tray": "candle coaster remote_control",
    "serving_tray": "mug cup teapot", "tray": "mug cup", "key_bowl": "keys", "key_tray": "keys wallet",
    "utensil_holder": "spatula ladle spoon", "pen_holder": "pen", "toothbrush_holder": "toothbrush",
    "napkin_holder": "napkin", "desk_organizer": "pen sticky_notes", "dish_rack": "plate cup mug",
    "jewelry_box": "watch", "storage_box": "book toy_car holiday_decorations", "shoe_box": "sneakers",
    "lunch_box": "sandwich apple", "toolbox": "hammer screwdriver wrench tape_measure",
    "first_aid_kit": "band_aid_box", "cookie_jar": "cookies", "tupperware": "leftovers", "bucket": "sponge",
    "backpack": "notebook book", "suitcase": "clothes", "storage_bin": "toy_car clothes", "bowl": "apple",
    "mixing_bowl": "whisk",
}


def _object_types() -> dict[str, str]:
    traits: dict[str, str] = {}
    for letters, names in _OBJECT_TRAITS.items():
        for name in names.split():
            traits[name] = "".join(sorted(set(traits.get(name, "") + letters)))
    pools = [*POOLS.values(), *OBJECT_CONTENTS.values()]
    for spec in pools:
        for item in parse_items(spec):
            traits.setdefault(item.type, "")
    for name in OBJECT_CONTENTS:
        if "o" not in traits.get(name, "") and "r" not in traits.get(name, ""):
            traits[name] = traits.get(name, "") + "r"
    return traits


#: Every object type with its trait letters.
OBJECT_TYPES: dict[str, str] = _object_types()

#: Room-placement hints for object types the augmenter injects: the furniture types that take them.
OBJECT_HOMES: dict[str, tuple[str, ...]] = {}
for _f in _FURNITURE_LIST:
    for _it in _f.objects:
        OBJECT_HOMES.setdefault(_it.type, ())
        if _f.name not in OBJECT_HOMES[_it.type]:
            OBJECT_HOMES[_it.type] = (*OBJECT_HOMES[_it.type], _f.name)
for (_room_name, _fname), _spec in ROOM_POOLS.items():
    for _pool in _spec.split():
        for _it in parse_items(POOLS[_pool]):
            if _fname not in OBJECT_HOMES.setdefault(_it.type, ()):
                OBJECT_HOMES[_it.type] = (*OBJECT_HOMES[_it.type], _fname)


# ---------------------------------------------------------------------- type matching
_FURNITURE_ALIASES = {
    "kitchen_cabinet_set": "kitchen_cabinet", "kitchen_cabinets": "kitchen_cabinet", "cabinet_set": "cabinet",
    "cabinets": "cabinet", "vanity_with_sink": "vanity", "vanity_sink": "vanity", "chairs": "chair",
    "chairs_set": "chair", "dining_chairs_set": "dining_chair", "patio_chairs_set": "patio_chair",
    "outdoor_chairs_set": "patio_chair", "dining_table_set": "dining_table", "shelf_unit": "shelving_unit",
    "runner_carpet": "runner_rug", "carpet": "rug", "tv": "television", "stove_oven": "oven",
    "double_bed": "bed", "twin_bed": "bed", "queen_bed": "bed", "king_bed": "bed", "bunk_bed": "bed",
    "loveseat": "couch", "trash_can": "trashcan", "bookcase": "bookshelf", "cupboard": "cabinet",
    "closet": "wardrobe", "lamp": "floor_lamp", "pendant_lamp": "ceiling_lamp",
}


def _stem(name: str) -> str:
    return re.sub(r"_?\d+$", "", name.strip().lower())


def room_type_of(name: str, type_name: str | None = None) -> str | None:
    """The vocabulary room type of a room named `name` (with an optional `type`), or None."""
    for candidate in (type_name, name):
        if not candidate:
            continue
        stem = _stem(candidate)
        stem = ROOM_ALIASES.get(stem, stem)
        if stem in ROOM_TYPES:
            return stem
        words = stem.split("_")
        for i in range(len(words)):  # "master_bedroom" -> "bedroom", "guest_bathroom" -> "bathroom"
            tail = "_".join(words[i:])
            tail = ROOM_ALIASES.get(tail, tail)
            if tail in ROOM_TYPES:
                return tail
    return None


def furniture_type_of(type_name: str | None) -> str | None:
    """The vocabulary furniture type that `type_name` is (exact, alias, or head noun), or None."""
    if not type_name:
        return None
    name = _stem(type_name) if re.search(r"_\d+$", type_name) else type_name.strip().lower()
    name = _FURNITURE_ALIASES.get(name, name)
    if name in FURNITURE_TYPES:
        return name
    words = name.split("_")
    for i in range(1, len(words)):
        tail = "_".join(words[i:])
        tail = _FURNITURE_ALIASES.get(tail, tail)
        if tail in FURNITURE_TYPES:
            return tail
    if name.endswith("s") and name[:-1] in FURNITURE_TYPES:
        return name[:-1]
    return None


def states_for(traits: str, draw: dict[str, bool] | None = None) -> dict[str, bool]:
    """The states of a type with `traits`; drawn values come from `draw` (default: all False, clean)."""
    draw = draw or {}
    states: dict[str, bool] = {"is_clean": draw.get("is_clean", True)}
    for letter in traits:
        fixed, drawn = STATE_TRAITS[letter]
        for key in fixed:
            states[key] = True
        for key in drawn:
            states[key] = draw.get(key, False)
    return states


def vocabulary_size() -> dict[str, int]:
    """Numbers of room, furniture and object types."""
    return {"rooms": len(ROOM_TYPES), "furniture": len(FURNITURE_TYPES), "objects": len(OBJECT_TYPES)}


def known_room_types() -> set[str]:
    """Room type names the vocabulary recognises, canonical and alias spellings."""
    return set(ROOM_TYPES) | set(ROOM_ALIASES)


def known_furniture_types() -> set[str]:
    """Furniture type names the vocabulary recognises, canonical and alias spellings."""
    return set(FURNITURE_TYPES) | set(_FURNITURE_ALIASES)


__all__ = ["CORE_ROOMS", "FURNITURE_TYPES", "OBJECT_CONTENTS", "OBJECT_HOMES", "OBJECT_TYPES", "POOLS",
           "ROOM_ALIASES", "ROOM_POOLS", "ROOM_TYPES", "SECOND_TIER", "STATE_PROBABILITY", "STATE_TRAITS",
           "FurnitureType", "Item", "RoomType", "furniture_type_of", "known_furniture_types", "known_room_types",
           "parse_items", "pool_for", "room_type_of", "states_for", "vocabulary_size"]
