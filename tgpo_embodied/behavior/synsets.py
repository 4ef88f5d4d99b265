"""BEHAVIOR synsets: names, categories and capabilities, from the bddl package's own table.

`bddl/generated_data/synsets.csv` lists about 3000 synsets with their hypernyms, their
physical kind (`objectType`: rigidBody, cloth, liquid, ... substances) and their
abilities (openable, toggleable, heatSource, particleRemover, ...). That table is the
source of truth here, so no synset list of our own has to be kept in step with bddl.

Decisions (documented in the import notes of every task that they affect):

* an instance's name is its synset's lemma, lower-case, `_`-joined, plus its instance
  number: `popcorn__bag.n.01_1` -> `popcorn_bag_1` of type `popcorn_bag`;
* substances (liquids, physical and visual substances such as water, dust, stain,
  cooked__popcorn) are particle systems in BEHAVIOR, not things: they never become
  entities; atoms about them become states (`filled`/`contains` a liquid -> is_filled,
  `covered` with dirt -> not is_clean) or are listed as unsupported;
* abilities become the domain's capability states: openable -> can_be_opened,
  toggleable -> is_powerable, heatSource -> is_heating_device, particleRemover ->
  is_cleaning_tool, sinks -> has_faucet.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from functools import lru_cache

from tgpo_embodied.behavior.bddl import definitions_dir

SUBSTANCE_KINDS = frozenset({"liquid", "macroPhysicalSubstance", "microPhysicalSubstance", "visualSubstance"})

#: Substances whose `covered` means "dirty": (not (covered x dust)) is (is_clean x).
DIRT_LEMMAS = frozenset({
    "dust", "stain", "dirt", "mud", "sand", "adhesive_material", "breadcrumb", "crumb", "mildew",
    "mold", "lint", "debris", "tarnish", "grime", "soot", "rust", "ash", "cobweb", "spilled_wine",
    "bird_feces", "grease", "scum", "limescale", "algae", "moss", "bunchgrass", "stain_remover_residue",
})

#: Synsets that are furniture even when a file does not put them in a room with `inroom`.
FURNITURE_LEMMAS = frozenset({
    "countertop", "cabinet", "electric_refrigerator", "refrigerator", "fridge", "microwave", "sink",
    "table", "breakfast_table", "coffee_table", "dining_table", "desk", "shelf", "bookcase", "bed",
    "sofa", "oven", "stove", "dishwasher", "washer", "clothes_dryer", "dryer", "floor", "wardrobe",
    "armchair", "chair", "toilet", "bathtub", "fireplace", "wood_fireplace", "car", "door", "lawn",
    "driveway", "hallstand", "swivel_chair", "tabletop", "tree", "wall_nail", "shower", "chest_of_drawers",
})

_ABILITY_STATES = (("openable", "can_be_opened"), ("toggleable", "is_powerable"), ("fillable", "is_receptacle"),
                   ("heatSource", "is_heating_device"), ("particleRemover", "is_cleaning_tool"))


@dataclass(frozen=True)
class SynsetInfo:
    synset: str
    hypernyms: tuple[str, ...]
    abilities: frozenset[str]
    kind: str
    scene_object: bool


def lemma(synset: str) -> str:
    """`popcorn__bag.n.01` -> `popcorn_bag`; `t-shirt.n.01` -> `t_shirt` (lower-case, `_`-joined)."""
    word = synset.split(".", 1)[0].lower()
    word = re.sub(r"[^a-z0-9]+", "_", word).strip("_")
    return word or "thing"


def split_instance(instance: str) -> tuple[str, str]:
    """`apple.n.01_1` -> (`apple.n.01`, `1`); a name without a number suffix gives (name, "")."""
    match = re.fullmatch(r"(.+\.n\.\d+)_(\w+)", instance)
    if match:
        return match.group(1), match.group(2)
    return instance, ""


@lru_cache(maxsize=1)
def _table() -> dict[str, SynsetInfo]:
    path = definitions_dir() / "generated_data" / "synsets.csv"
    table: dict[str, SynsetInfo] = {}
    try:
        with open(path, encoding="utf-8", newline="") as f:
            for row in csv.DictReader(f):
                name = (row.get("synset") or "").strip().lower()
                if not name:
                    continue
                abilities = frozenset(k for k, v in row.items() if k and v == "1")
                table[name] = SynsetInfo(
                    synset=name,
                    hypernyms=tuple(h.strip().lower() for h in (row.get("hypernyms") or "").split(",") if h.strip()),
                    abilities=abilities,
                    kind=(row.get("objectType") or "").strip(),
                    scene_object=row.get("sceneObject") == "1",
                )
    except OSError:
        return {}
    return table


def info(synset: str) -> SynsetInfo | None:
    """What bddl knows about `synset`; None for synsets missing from its table."""
    return _table().get(synset.lower())


def is_substance(synset: str) -> bool:
    """True for particle systems (liquids and substances); `cooked__x` substances included."""
    known = info(synset)
    if known is not None:
        return known.kind in SUBSTANCE_KINDS
    return False


def is_liquid(synset: str) -> bool:
    known = info(synset)
    return known is not None and known.kind == "liquid"


def is_dirt(synset: str) -> bool:
    return lemma(synset) in DIRT_LEMMAS


def is_furniture_like(synset: str) -> bool:
    """Furniture by our list or bddl's `sceneObject` flag (things built into a scene)."""
    known = info(synset)
    return lemma(synset) in FURNITURE_LEMMAS or (known is not None and known.scene_object)


@lru_cache(maxsize=4096)
def ancestors(synset: str) -> frozenset[str]:
    """`synset` and every hypernym above it in bddl's table."""
    seen: set[str] = set()
    todo = [synset.lower()]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        known = info(current)
        if known is not None:
            todo.extend(known.hypernyms)
    return frozenset(seen)


def is_a(synset: str, category: str) -> bool:
    """True when `synset` is `category` or below it (`apple.n.01` is a `fruit.n.01`)."""
    return category.lower() in ancestors(synset)


def capability_states(synset: str) -> dict[str, bool]:
    """The domain's capability states that the synset's abilities imply (all true)."""
    known = info(synset)
    states: dict[str, bool] = {}
    if known is not None:
        for ability, state in _ABILITY_STATES:
            if ability in known.abilities:
                states[state] = True
    if lemma(synset).endswith("sink") or is_a(synset, "sink.n.01"):
        states["has_faucet"] = True
    return states
