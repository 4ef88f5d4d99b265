"""Synthetic user personas (paper, appendix `nips_app:synthetic_dataset`: 1,677 personas).

A persona conditions task synthesis: its situation becomes a context clause of the
instruction ("I'm recovering from a knee injury, ..."), and its preferences steer which
realisation an abstract need gets (a persona who dislikes coffee is served tea).
Personas are combinations of name, age, occupation, preferences and situation lists,
drawn without repeating a (name, age, occupation, situation) combination.
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, field
from typing import Any

FIRST_NAMES = (
    "Aaliyah", "Aarav", "Abdul", "Ada", "Adrian", "Aiko", "Alejandro", "Alice", "Amara", "Amir", "Ana", "Anders",
    "Andrea", "Ankit", "Anna", "Arjun", "Astrid", "Ayesha", "Beatriz", "Ben", "Bianca", "Bilal", "Bo", "Bruno",
    "Camila", "Carlos", "Carmen", "Chen", "Chiara", "Chloe", "Chidi", "Daniel", "Dara", "David", "Diego", "Dmitri",
    "Elena", "Elif", "Eliza", "Emeka", "Emma", "Erik", "Esther", "Farah", "Fatima", "Felix", "Finn", "Freya",
    "Gabriel", "Grace", "Greta", "Hana", "Hannah", "Hassan", "Helga", "Hiro", "Ibrahim", "Ines", "Ingrid", "Isaac",
    "Isabel", "Ivan", "Jack", "Jamal", "James", "Jana", "Javier", "Jin", "Joao", "Jonas", "Jose", "Julia", "Kai",
    "Kamala", "Karim", "Kate", "Kenji", "Kofi", "Lars", "Layla", "Lea", "Leila", "Leo", "Li", "Lina", "Lucas",
    "Lucia", "Luis", "Maya", "Mateo", "Mei", "Mia", "Miguel", "Mina", "Mohammed", "Nadia", "Naomi", "Nikhil",
    "Nina", "Noah", "Nora", "Olga", "Oliver", "Omar", "Oscar", "Paolo", "Priya", "Rafael", "Rahul", "Rania",
    "Ravi", "Rosa", "Ruth", "Sakura", "Samuel", "Sara", "Sean", "Sofia", "Sunita", "Tariq", "Thomas", "Tomas",
    "Uma", "Valentina", "Victor", "Wei", "Yara", "Yusuf", "Zainab", "Zara", "Zoe",
)

OCCUPATIONS = (
    "nurse", "software engineer", "teacher", "retired teacher", "chef", "graphic designer", "accountant",
    "electrician", "student", "graduate student", "lawyer", "pharmacist", "architect", "journalist", "musician",
    "firefighter", "police officer", "truck driver", "bus driver", "farmer", "librarian", "dentist", "surgeon",
    "physiotherapist", "photographer", "carpenter", "plumber", "barista", "baker", "data analyst", "researcher",
    "professor", "social worker", "sales manager", "shop owner", "real-estate agent", "flight attendant", "pilot",
    "mechanic", "painter", "writer", "translator", "veterinarian", "gardener", "yoga instructor", "personal trainer",
    "hairdresser", "tailor", "retired engineer", "retired nurse", "homemaker", "stay-at-home parent",
    "security guard", "call-centre agent", "project manager", "consultant", "film editor", "game developer",
    "lab technician", "paramedic", "radio host", "museum curator",
)

#: Preferences; some carry a tag that the task generators read (see PREFERENCE_TAGS).
PREFERENCES = (
    "dislikes coffee", "loves coffee", "drinks tea every afternoon", "prefers herbal tea", "avoids caffeine",
    "likes a tidy home", "hates clutter", "likes dim lighting", "likes bright rooms", "reads before bed",
    "loves reading", "enjoys cooking", "enjoys baking", "likes warm drinks", "drinks lots of water",
    "is always cold", "likes a cool bedroom", "keeps plants", "loves gardening", "watches films at night",
    "plays video games", "listens to music while working", "works from home", "likes a clean kitchen",
    "is particular about clean dishes", "likes fresh towels", "enjoys long baths", "takes morning showers",
    "likes fruit for breakfast", "eats breakfast early", "skips breakfast", "likes hosting dinners",
    "entertains guests often", "prefers quiet evenings", "likes candles", "is allergic to dust",
    "keeps the fridge closed", "saves energy", "turns lights off when leaving", "likes soft blankets",
    "collects books", "does crafts", "paints as a hobby", "knits", "likes board games", "practises yoga",
    "goes running in the morning", "has a dog", "has a cat", "has small children", "likes order in the closet",
    "folds clothes neatly", "likes cushions on the sofa", "likes the TV on in the background", "drinks milk",
    "eats late at night", "likes snacks while working", "uses a laptop a lot", "writes in a notebook",
    "keeps reading glasses nearby", "likes the house warm", "prefers natural light", "likes a set table",
    "is a light sleeper", "takes medication in the evening", "needs things within reach", "likes routines",
    "enjoys wine with dinner", "does not drink alcohol", "keeps an umbrella by the door", "likes fresh flowers",
    "wears slippers at home", "likes tidy shoes", "keeps the bathroom spotless", "likes a made bed",
    "enjoys puzzles", "studies in the evening", "likes music in the kitchen", "prefers showers to baths",
    "likes cold water", "avoids sugar",
)

SITUATIONS = (
    "recovering from a knee injury", "hosting guests tonight", "works night shifts", "just got home from work",
    "is getting ready for bed", "just woke up", "is working from home today", "has a cold", "is feeling tired",
    "is studying for an exam", "has a video call soon", "is expecting a delivery", "is cooking dinner",
    "has friends coming over for a film", "is in a hurry this morning", "has a sprained wrist",
    "is sitting on the couch", "is in the bathroom", "is reading in bed", "is on a break between meetings",
    "has a family dinner this evening", "is babysitting a niece", "is home alone this weekend",
    "just came back from a run", "is feeling cold", "is feeling hot", "is hungry", "is thirsty",
    "is preparing for a trip tomorrow", "just moved in", "is cleaning up after a party", "is celebrating a birthday",
    "has back pain", "is pregnant", "uses a wheelchair", "has a broken arm", "is recovering from surgery",
    "is jet-lagged", "is working late", "has an early flight", "is having a lazy Sunday", "is stressed",
    "is expecting their parents", "is hosting a book club", "is watching the game tonight",
    "is getting the kids ready for school", "has a headache", "is on the phone", "is taking a bath",
    "is folding laundry", "just finished gardening", "is doing yoga", "is painting in the spare room",
    "has a date tonight", "is writing a report", "is feeding the cat", "is waiting for a taxi",
    "is sitting at the dining table", "is lying down", "is preparing a picnic",
)

#: Preference phrases → tags that the generators use to choose realisations.
PREFERENCE_TAGS: dict[str, tuple[str, ...]] = {
    "dislikes coffee": ("no_coffee", "tea"),
    "avoids caffeine": ("no_coffee",),
    "loves coffee": ("coffee",),
    "drinks tea every afternoon": ("tea",),
    "prefers herbal tea": ("tea",),
    "likes warm drinks": ("warm_drink",),
    "drinks lots of water": ("water",),
    "likes cold water": ("water",),
    "is always cold": ("cold",),
    "likes the house warm": ("cold",),
    "likes dim lighting": ("dim",),
    "likes candles": ("dim", "candle"),
    "likes bright rooms": ("bright",),
    "prefers natural light": ("bright",),
    "saves energy": ("energy",),
    "turns lights off when leaving": ("energy",),
    "loves reading": ("reading",),
    "reads before bed": ("reading",),
    "collects books": ("reading",),
    "keeps reading glasses nearby": ("reading",),
    "likes a tidy home": ("tidy",),
    "hates clutter": ("tidy",),
    "likes a clean kitchen": ("clean",),
    "keeps the bathroom spotless": ("clean",),
    "is allergic to dust": ("clean",),
    "keeps the fridge closed": ("close_fridge",),
    "works from home": ("work",),
    "uses a laptop a lot": ("work",),
    "does not drink alcohol": ("no_alcohol",),
    "likes soft blankets": ("blanket",),
    "watches films at night": ("tv",),
    "likes the TV on in the background": ("tv",),
}

AGE_BANDS = ((18, 29, 0.22), (30, 44, 0.28), (45, 64, 0.28), (65, 90, 0.22))


@dataclass(frozen=True)
class Persona:
    """A synthetic user: who asks, and what colours the request."""

    id: str
    name: str
    age: int
    occupation: str
    preferences: list[str] = field(default_factory=list)
    situation: str = ""

    @property
    def tags(self) -> frozenset[str]:
        """Machine-readable tags derived from the preferences (`no_coffee`, `tea`, `energy`, ...)."""
        return frozenset(t for p in self.preferences for t in PREFERENCE_TAGS.get(p, ()))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(data: dict[str, Any]) -> Persona:
        return Persona(id=str(data["id"]), name=str(data["name"]), age=int(data["age"]),
                       occupation=str(data["occupation"]), preferences=[str(p) for p in data.get("preferences", [])],
                       situation=str(data.get("situation", "")))

    def describe(self) -> str:
        prefs = ", ".join(self.preferences)
        return f"{self.name}, {self.age}, {self.occupation}; {prefs}; {self.situation}"


def _age(rng: random.Random) -> int:
    lo, hi, _ = rng.choices(AGE_BANDS, weights=[b[2] for b in AGE_BANDS])[0]
    return rng.randint(lo, hi)


def _preferences(rng: random.Random) -> list[str]:
    prefs: list[str] = []
    for p in rng.sample(PREFERENCES, rng.randint(2, 4)):
        # contradictory pairs (loves and dislikes coffee) are not combined
        if p in ("loves coffee", "dislikes coffee", "avoids caffeine") and any(
                q in ("loves coffee", "dislikes coffee", "avoids caffeine") for q in prefs):
            continue
        prefs.append(p)
    return prefs


def generate_personas(seed: int, n: int) -> list[Persona]:
    """`n` distinct personas, deterministic by `seed` (ids `persona-000000`, ...)."""
    rng = random.Random(f"personas:{seed}")
    out: list[Persona] = []
    seen: set[tuple[str, int, str, str]] = set()
    while len(out) < n:
        name, age = rng.choice(FIRST_NAMES), _age(rng)
        occupation = rng.choice(OCCUPATIONS)
        if age >= 70 and not occupation.startswith("retired") and rng.random() < 0.7:
            occupation = rng.choice(("retired teacher", "retired engineer", "retired nurse", "homemaker", "writer"))
        if age < 23 and rng.random() < 0.6:
            occupation = rng.choice(("student", "barista", "call-centre agent", "shop owner", "musician"))
        situation = rng.choice(SITUATIONS)
        key = (name, age, occupation, situation)
        if key in seen:
            continue
        seen.add(key)
        out.append(Persona(id=f"persona-{len(out):06d}", name=name, age=age, occupation=occupation,
                           preferences=_preferences(rng), situation=situation))
    return out


__all__ = [
    "FIRST_NAMES",
    "OCCUPATIONS",
    "PREFERENCES",
    "PREFERENCE_TAGS",
    "SITUATIONS",
    "Persona",
    "generate_personas",
]
