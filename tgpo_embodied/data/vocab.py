"""Type vocabularies of the task generators, by head noun (`coffee_mug` → `mug`)."""

from __future__ import annotations

# ------------------------------------------------------------------ type vocabularies (by head noun)

NOT_PORTABLE = {"carpet", "rug", "curtain", "mirror", "picture", "painting", "tv", "television", "monitor", "car",
                 "bicycle", "treadmill", "mat", "plant", "tablecloth", "runner", "fridge", "refrigerator", "door"}
SURFACES = {"table", "counter", "desk", "nightstand", "shelf", "shelves", "bench", "dresser", "stand", "bed",
             "couch", "sofa", "armchair", "cabinet", "island", "sideboard", "console", "vanity", "drawers", "worktop"}
PUT_AWAY = {"cabinet", "wardrobe", "drawers", "nightstand", "shelves", "dresser", "organizer", "set", "cabinets",
             "basket", "box", "bin", "bag", "trashcan", "rack", "closet", "chest", "bench"}
NO_PUT_IN = {"toilet", "oven", "microwave", "washer", "dryer", "dishwasher", "sink", "shower", "stove", "pot",
              "pan", "bowl", "tea_bag", "mitt", "door", "counter"}
LAMPS = {"lamp", "light", "lantern"}
SCREENS = {"tv", "television", "monitor", "laptop", "console", "device", "computer"}
DRINKWARE = {"cup", "mug", "glass", "bottle", "tumbler", "teacup", "wineglass", "flask", "thermos"}
FOOD = {"apple", "banana", "cake", "bread", "sandwich", "cereal", "fruit", "egg", "carton", "cheese", "juice",
         "soup", "pizza", "cookie", "cookies", "snack", "yogurt", "butter", "orange", "lemon", "muffin", "croissant",
         "bagel", "pie", "pastry", "box"}
FRIDGE_OK = {"apple", "banana", "cake", "carton", "cheese", "juice", "yogurt", "butter", "milk", "egg", "fruit"}
SOFT = {"blanket", "throw", "pillow", "cushion", "quilt", "duvet"}
READ = {"book", "magazine", "newspaper", "novel", "cookbook"}
#: Liquids nobody drinks, though they come in bottles.
NOT_DRINKS = ("shampoo", "soap", "oil", "detergent", "lotion", "perfume", "conditioner", "spray", "sauce", "ketchup",
               "vinegar", "cleaner", "bleach", "softener", "mouthwash", "syrup", "spice", "ink", "paint", "vase")
TABLEWARE = {"plate", "bowl", "napkin", "spoon", "fork", "knife", "coaster", "tray", "placemat"}
DECOR = {"candle", "centerpiece", "vase", "flower", "flowers", "bowl", "basket", "coaster", "set", "tray"}
TOOLS = {"sponge", "towel", "cloth", "dishcloth", "brush", "rag", "duster", "wipe", "wipes", "mop", "broom",
          "spray", "napkin"}
LIVING = ("living", "lounge", "family", "tv", "television", "dining", "rec")
SWITCHABLE = {"tv", "television", "monitor", "laptop", "computer", "maker", "kettle", "radio", "speaker", "console",
               "fan", "heater", "washer", "dryer", "dishwasher", "microwave", "oven", "stove", "blender", "toaster",
               "fireplace", "charger", "machine", "soundbar", "bar", "player", "device", "iron", "printer", "purifier"}
BAD_BOXES = {"cereal_box", "snack_box", "juice_box", "crayon_box", "package_box", "snack_bag", "tea_bag", "pizza_box",
              "candy_bag", "jewelry_box", "tissue_box", "facial_tissue_box", "medication_box"}
#: The reference annotator lists every tool / faucet / dispenser of the scene as related objects of a cleaning or
#: filling subgoal, and the pruned problem grows with them (60 objects: ~7 s per Fast Downward call, 24: ~0.5 s).
#: Scenes with more helpers than this get no cleaning / filling goals, to keep annotation within its time budget.
MAX_HELPERS = 12
DRINK_DISPENSERS = {"coffee_maker", "espresso_machine", "kettle", "electric_kettle", "water_dispenser",
                     "water_filter", "teapot"}


def head(type_name: str) -> str:
    return type_name.lower().rsplit("_", 1)[-1]


__all__ = [
    "BAD_BOXES",
    "DECOR",
    "DRINKWARE",
    "DRINK_DISPENSERS",
    "FOOD",
    "FRIDGE_OK",
    "LAMPS",
    "LIVING",
    "MAX_HELPERS",
    "NOT_DRINKS",
    "NOT_PORTABLE",
    "NO_PUT_IN",
    "PUT_AWAY",
    "READ",
    "SCREENS",
    "SOFT",
    "SURFACES",
    "SWITCHABLE",
    "TABLEWARE",
    "TOOLS",
    "head",
]
