"""Instruction wording: templates per intent, paraphrase machinery and the train/test split of both.

Templates are small grammars: `[a|b|c]` picks one alternative (alternatives may be empty,
`[, please|]`), `{slot}` is filled from the mentions of the task's objects. Every template
has an id `<intent>.<split>.<k>`; the train and test splits use disjoint template lists
(and disjoint politeness wrappers and connectives), so that a test instruction never
comes from a template family seen in training. `check_disjoint()` proves it on the texts.

Template forms: an *imperative clause* ("bring {obj} to {me}") can be wrapped in a
politeness form ("Could you ...?") and joined with others into a complex instruction;
a *sentence* (prefix `!`) is used as it stands ("I'm in the {proom}, can you bring me
{obj}?"). A `1` prefix marks templates that speak in the first person about the person
who receives things (only used when the persona speaks for themself).
"""

from __future__ import annotations

import random
import re
from collections.abc import Mapping
from dataclasses import dataclass

SPLITS = ("train", "test")

# ------------------------------------------------------------------ humanising names

#: Type words as people say them (the rest: underscores become spaces).
_TYPE_WORDS = {
    "tv": "TV", "tv_stand": "TV stand", "tv_remote": "TV remote", "tv_room": "TV room", "refrigerator": "fridge",
    "washer_dryer": "washer-dryer", "rec_game": "games room", "laundryroom": "laundry room",
    "utilityroom": "utility room", "familyroom": "family room", "staricase": "staircase",
    "childs_room": "child's room", "empty_room": "spare room", "other_room": "spare room",
}
#: Other nouns for a type (paraphrase sets); only used when no other object type of the scene shares the word.
SYNONYMS = {
    "mug": ("cup",), "coffee_mug": ("mug", "coffee cup"), "cup": ("mug",), "tea_cup": ("teacup", "cup"),
    "couch": ("sofa",), "sofa": ("couch",), "refrigerator": ("fridge",), "fridge": ("refrigerator",),
    "remote_control": ("remote", "TV remote"), "tv_remote": ("remote",), "bath_towel": ("towel",),
    "hand_towel": ("towel", "small towel"), "throw_blanket": ("blanket", "throw"), "blanket": ("throw",),
    "laptop": ("computer", "notebook computer"), "water_bottle": ("bottle",), "drinking_glass": ("glass",),
    "wine_glass": ("glass",), "book": ("novel",), "magazine": ("magazine",), "pillow": ("cushion",),
    "throw_pillow": ("cushion", "pillow"), "cushion": ("pillow",), "nightstand": ("bedside table",),
    "chest_of_drawers": ("dresser",), "wardrobe": ("closet",), "trashcan": ("bin", "trash can"),
    "dining_table": ("table",), "coffee_table": ("low table",), "counter": ("worktop",), "sink": ("basin",),
    "dish_sponge": ("sponge",), "kitchen_towel": ("tea towel", "dish towel"), "reading_glasses": ("glasses",),
    "eyeglasses": ("glasses",), "cell_phone": ("phone",), "smartphone": ("phone",), "desk_lamp": ("lamp",),
    "table_lamp": ("lamp",), "floor_lamp": ("lamp", "standing lamp"), "bedside_lamp": ("lamp", "night lamp"),
    "reading_lamp": ("lamp",), "alarm_clock": ("alarm",), "coffee_maker": ("coffee machine",),
    "kettle": ("electric kettle",), "stove": ("cooker", "hob"), "shelves": ("shelf",), "bowl": ("dish",),
}
#: Types that belong to someone ("my mug"), for possessive mentions.
PERSONAL = frozenset({"mug", "coffee_mug", "cup", "water_bottle", "book", "reading_glasses", "eyeglasses", "laptop",
                      "phone", "smartphone", "slippers", "pair_of_slippers", "coat", "scarf", "hat", "keys",
                      "backpack", "handbag", "notebook", "headphones", "toothbrush", "pillow", "blanket",
                      "sunglasses", "umbrella", "tea_cup", "gloves", "sketchbook", "tablet"})


def type_of(name: str, type_name: str | None = None) -> str:
    """The type of an entity: its `type`, else its name without the trailing number (`living_room_15`)."""
    return type_name or re.sub(r"_\d+$", "", name)


def humanise(type_name: str) -> str:
    """`coffee_table` → "coffee table", `tv` → "TV"."""
    base = re.sub(r"_\d+$", "", type_name)
    return _TYPE_WORDS.get(base, base.replace("_", " "))


def article(noun: str) -> str:
    return ("an " if noun[:1].lower() in "aeiou" else "a ") + noun


# ------------------------------------------------------------------ template grammar

_ALT = re.compile(r"\[([^\[\]]*)\]")


def expand(template: str, rng: random.Random, slots: Mapping[str, str] | None = None) -> str:
    """Choose one alternative of every `[a|b]` group, fill `{slot}`s and tidy spaces."""
    text = template
    while True:
        m = _ALT.search(text)
        if m is None:
            break
        text = text[:m.start()] + rng.choice(m.group(1).split("|")) + text[m.end():]
    if slots:
        text = re.sub(r"\{(\w+)\}", lambda m: slots.get(m.group(1), m.group(0)), text)
    text = re.sub(r"\s+", " ", text).strip()
    return re.sub(r"\s+([,.?!;])", r"\1", text)


@dataclass(frozen=True)
class Template:
    id: str
    text: str
    sentence: bool = False      # a whole sentence, not an imperative clause
    first_person: bool = False  # speaks as the person who receives things

    def slots(self) -> set[str]:
        return set(re.findall(r"\{(\w+)\}", self.text))


def _templates(intent: str, split: str, texts: list[str]) -> list[Template]:
    out = []
    for k, raw in enumerate(texts):
        flags, text = re.match(r"^([!1]*)(.*)$", raw).groups()  # type: ignore[union-attr]
        out.append(Template(f"{intent}.{split}.{k:02d}", text, "!" in flags, "1" in flags))
    return out


# Unit intents (easy tasks and the parts of complex ones): imperative clauses, unless `!`.
_UNIT_TEXTS: dict[str, dict[str, list[str]]] = {
    "bring": {
        "train": [
            "bring {obj} to {me}", "[fetch|grab|get] {obj} [for|and bring it to] {me}", "1hand me {obj}",
            "take {obj} to {me}", "[go and |]get {obj} [from the {src}|] and give it to {me}",
            "1!I'm in the {proom}, can you bring me {obj}?", "1![I need|I'd like] {obj}[, please|].",
            "1!Could I have {obj}[, please|]?", "deliver {obj} to {me}", "1pass me {obj}",
        ],
        "test": [
            "carry {obj} over to {me}", "1![Any chance|Is there any chance] you could get me {obj}?",
            "1!I'd love {obj} right now.", "pick up {obj} and hand it to {me}",
            "1!Mind fetching {obj} for me?", "go [find|look for] {obj} and [give|pass] it to {me}",
        ],
    },
    "bring_any": {
        "train": [
            "bring {me} {anyobj}", "1!I'm in the {proom}, can you bring me {anyobj}?", "[find|get] {anyobj} for {me}",
            "1!I [need|could use] {anyobj}[, please|].", "1hand me {anyobj}",
        ],
        "test": ["1!Would you find me {anyobj}?", "track down {anyobj} and give it to {me}",
                 "1!Could you get hold of {anyobj} for me?"],
    },
    "put_on": {
        "train": [
            "put {obj} on the {surface}", "place {obj} on the {surface}", "move {obj} [over |]to the {surface}",
            "take {obj} [from the {src} |]to the {surface}", "set {obj} down on the {surface}",
            "[leave|put] {obj} on the {surface} in the {sroom}", "1!I want {obj} on the {surface}.",
        ],
        "test": ["relocate {obj} onto the {surface}", "get {obj} onto the {surface}",
                 "!{Obj} belongs on the {surface}, [please put it there|can you move it]?",
                 "shift {obj} across to the {surface}"],
    },
    "put_in": {
        "train": [
            "put {obj} in the {rec}", "put {obj} away in the {rec}", "store {obj} in the {rec}",
            "place {obj} inside the {rec}", "[tidy|clear] {obj} away into the {rec}",
            "1!I'd like {obj} kept in the {rec}.",
        ],
        "test": ["stow {obj} in the {rec}", "tuck {obj} into the {rec}", "!{Obj} goes in the {rec}, please.",
                 "get {obj} into the {rec}"],
    },
    "next_to": {
        "train": [
            "put {obj} next to {ref} on the {surface}", "place {obj} beside {ref} on the {surface}",
            "set {obj} on the {surface}, next to {ref}",
        ],
        "test": ["line {obj} up alongside {ref} on the {surface}", "position {obj} by {ref} on the {surface}"],
    },
    "turn_on": {
        "train": [
            "turn on the {dev}", "switch on the {dev}[ in the {droom}|]", "power up the {dev}",
            "turn the {dev} on", "1!Can you switch the {dev} on for me?", "get the {dev} running",
        ],
        "test": ["fire up the {dev}", "start the {dev}[ in the {droom}|]", "!The {dev} should be on, please."],
    },
    "light": {
        "train": [
            "turn on the {dev}[ in the {droom}|]", "switch the {dev} on[ in the {droom}|]", "light the {dev}",
            "put the {dev} on", "1!It's dark in here, turn on the {dev}[, please|].",
            "give {me} some light with the {dev}",
        ],
        "test": ["get the {dev} [lit|glowing]", "!Some light from the {dev} would be nice.",
                 "brighten the {droom} with the {dev}"],
    },
    "open": {
        "train": ["open the {dev}", "[leave|keep] the {dev} open", "open up the {dev}[ in the {droom}|]"],
        "test": ["prop the {dev} open", "get the {dev} opened"],
    },
    "fill_bring": {
        "train": [
            "fill {obj} with water and bring it to {me}", "1!Could you fill {obj} and give it to me[, please|]?",
            "get {obj}, fill it [at the {faucet}|with water], and hand it to {me}",
            "1!I'm thirsty, [bring|get] me {obj} full of water.", "bring {me} {obj} filled with water",
        ],
        "test": ["top up {obj} and pass it to {me}", "1!Refill {obj} for me, would you?",
                 "take {obj} to the {faucet}, fill it up and deliver it to {me}"],
    },
    "fill": {
        "train": ["fill {obj}[ with water|]", "fill up {obj}[ at the {faucet}|]", "put water in {obj}"],
        "test": ["top up {obj}", "refill {obj}"],
    },
    "clean_item": {
        "train": ["clean {obj}", "wash {obj}[ at the {faucet}|]", "give {obj} a [clean|wipe]",
                  "1!{Obj} is dirty, can you clean it?"],
        "test": ["scrub {obj}", "!{Obj} needs a good clean.", "freshen up {obj}"],
    },
    "clean_furniture": {
        "train": ["wipe down the {furn}[ with {tool}|]", "clean the {furn}[ using {tool}|]",
                  "use {tool} to clean the {furn}", "give the {furn} a wipe[ with {tool}|]"],
        "test": ["scrub the {furn} with {tool}", "!The {furn} is grubby; {tool} should do for cleaning it.",
                 "polish the {furn}"],
    },
    "clean_room": {
        "train": ["clean the floor of the {room}", "sweep the {room}", "clean up the {room} floor[ with {tool}|]"],
        "test": ["mop the {room}", "tidy the {room} floor"],
    },
    "heat": {
        "train": ["heat {obj}[ on the {heater}|]", "warm up {obj}[ using the {heater}|]",
                  "1!Can you warm {obj} for me?"],
        "test": ["reheat {obj}", "get {obj} hot[ with the {heater}|]"],
    },
    "put_back_tool": {
        "train": ["put {tool} on the {home} afterwards", "leave {tool} on the {home} when done",
                  "[drop|set] {tool} on the {home} after that"],
        "test": ["park {tool} on the {home} once finished"],
    },
    "return_tool_in": {
        "train": ["put {tool} back in the {home}", "return {tool} to the {home}"],
        "test": ["stash {tool} back in the {home}"],
    },
}

# Constraints that complex instructions add ("close the fridge afterwards").
_CONSTRAINT_TEXTS: dict[str, dict[str, list[str]]] = {
    "close_after": {
        "train": ["!Close the {dev} afterwards.", "!Don't leave the {dev} open.",
                  "!Make sure the {dev} ends up closed.", "!Shut the {dev} when you're done."],
        "test": ["!The {dev} must be closed at the end.", "!Remember to shut the {dev} again."],
    },
    "off_after": {
        "train": ["!Don't leave the {dev} on.", "!Switch the {dev} off when you finish.",
                  "!Make sure the {dev} is off at the end."],
        "test": ["!Turn the {dev} back off afterwards.", "!The {dev} shouldn't stay on."],
    },
    "lights_off": {
        "train": ["!Don't leave the lights on in the {room}.", "!Keep the {dev} in the {room} off."],
        "test": ["!No lights left on in the {room}, please."],
    },
}

# Politeness wrappers for imperative clauses ({x}: the clause, lower-case start).
_WRAP_TEXTS = {
    "train": ["{X}.", "Please {x}.", "{X}, please.", "Could you {x}?", "Can you {x}?", "Would you {x}?",
              "Would you mind taking a moment to {x}?", "I need you to {x}.", "{X} for me, please."],
    "test": ["Kindly {x}.", "If you have a moment, {x}.", "I'd appreciate it if you could {x}.",
             "Do me a favour and {x}.", "When you get a chance, {x}."],
}
# Joining clauses of complex tasks: {a}, {b}: ordered clause lists.
_JOIN_TEXTS = {
    "train": ["First {a}, then {b}.", "{A}, and then {b}.", "Please {a}; after that, {b}.", "{A}. Next, {b}.",
              "Could you {a}, and finally {b}?"],
    "test": ["Start by {a_ing}; once that's done, {b}.", "To begin, {a}. Afterwards {b}.",
             "Step one: {a}. Then {b}."],
}
# Context clauses from the persona's situation ({ctx}: first or third person; {x}: the request).
_CONTEXT_TEXTS = {
    "train": ["{Ctx}, so {x}", "{Ctx}. {X}", "Since {ctx}, {x}"],
    "test": ["Because {ctx}, {x}", "{Ctx} — {x}"],
}

# Abstract needs: whole sentences of about six words; {room} names a room, {a}/{b} need adjectives.
_ABSTRACT_TEXTS: dict[str, dict[str, list[str]]] = {
    "guests": {
        "train": ["Prepare the home for guests tonight.", "Get the [house|place] ready for [visitors|company].",
                  "[Friends|Guests|My parents] are coming over [tonight|this evening|soon].",
                  "Make the living room welcoming for guests.", "We're having people over [tonight|later]."],
        "test": ["Company arrives [soon|in an hour]; get ready.", "Ready the house for [our|some] visitors."],
    },
    "cold": {
        "train": ["I'm [cold|freezing|chilly][.| and tired.]", "It's [so|really] cold in here.",
                  "I [can't|just can't] get warm [today|tonight].", "Help me warm up[, please|]."],
        "test": ["[Brr|Ugh], I'm shivering [over here|right now].", "Make me [feel|get] warmer, please."],
    },
    "thirsty": {
        "train": ["I'm [really|so|very] thirsty [right now|].", "I could use a drink [of water|].",
                  "Get me something to drink[, please|].", "My throat is [so|really] dry."],
        "test": ["I'm parched[.|, honestly.]", "Something to drink would be [lovely|great]."],
    },
    "coffee": {
        "train": ["I'm [kind of|] in the mood for coffee.", "I [need|could use] a coffee [now|right now|].",
                  "Make me a [quick|hot|] coffee[, please|]."],
        "test": ["Coffee would really hit the spot.", "I'm [craving|dying for] a coffee."],
    },
    "tea": {
        "train": ["Give me some tea[, please|].", "I'd [love|like] a cup of tea.", "Make me [some|a nice] tea."],
        "test": ["A [hot|warm] tea would be [lovely|perfect].", "I fancy a [cuppa|cup of tea]."],
    },
    "warm_drink": {
        "train": ["I'd like something warm to drink.", "Make me a hot drink[, please|]."],
        "test": ["A warm drink would help [right now|a lot]."],
    },
    "presentable": {
        "train": ["Make the {room} presentable[.| again.]", "Tidy up the {room} a bit.", "The {room} is a mess.",
                  "Get the {room} looking [nice|neat|decent]."],
        "test": ["Smarten up the {room}, please.", "The {room} needs some [attention|love]."],
    },
    "movie": {
        "train": ["Get ready for a cozy movie [night|marathon].", "Set up for a film [tonight|later].",
                  "Let's watch [a movie|something] tonight."],
        "test": ["Movie night — make it [cozy|comfy].", "Prepare the couch for a film."],
    },
    "reading": {
        "train": ["I want to read for a [while|bit].", "Set me up for some reading.", "Time for a [good|quiet] book."],
        "test": ["I feel like [reading|a quiet read] now.", "Help me settle in to read."],
    },
    "work": {
        "train": ["Set me up to work from home.", "I need to work [now|for a while|this afternoon].",
                  "Get my [desk|workspace] ready for work."],
        "test": ["Prepare a spot for [working|my work].", "Time to get some work done."],
    },
    "breakfast": {
        "train": ["Prepare a comforting breakfast and serve it.", "Prepare breakfast[, please|].",
                  "Set up [a|my] breakfast [for me|]."],
        "test": ["Breakfast time — [sort it out|get it ready].", "Get a morning meal ready."],
    },
    "bedtime": {
        "train": ["Get the bedroom ready for [bed|the night].", "I'm going to bed [soon|now].",
                  "Help me [wind down|settle] for the night."],
        "test": ["Bedtime soon; prepare my room.", "Make the bedroom [cozy|restful] for sleep."],
    },
    "dark": {
        "train": ["It's too dark in the {room}.", "The {room} [needs|could use] more light.",
                  "I can't see in the {room}."],
        "test": ["The {room} is [gloomy|dim] — fix it.", "Brighten up the {room}[, please|]."],
    },
    "combo": {
        "train": ["I'm {a} and {b}.", "I'm feeling {a} and {b}[ today| tonight|].", "[Honestly|Ugh], I'm {a} and {b}."],
        "test": ["Feeling [so |a bit |]{a}, also {b}.", "I'm {a}; [also|plus] {b}."],
    },
}
#: Light framings of abstract sentences (a word or two: keeps them short but varied); {x} is the sentence.
_FRAME_TEXTS = {
    "train": ["{x}", "{x}", "{x}", "Hey, {x_low}", "Okay, {x_low}", "Hmm, {x_low}", "So, {x_low}", "Robot, {x_low}",
              "{x} Thanks!", "{x} Please.", "Um, {x_low}", "{x} Cheers."],
    "test": ["{x}", "Right, {x_low}", "Listen, {x_low}", "{x} Ta!", "Well, {x_low}", "{x} Thank you.",
             "Look, {x_low}", "Alright, {x_low}", "{x} Much appreciated.", "Oh, {x_low}", "{x} If you can."],
}
FRAME_TEMPLATES = {s: _templates("frame", s, t) for s, t in _FRAME_TEXTS.items()}


def frame(sentence: str, rng: random.Random, split: str) -> tuple[str, str]:
    t = rng.choice(FRAME_TEMPLATES[split])
    return t.text.replace("{x_low}", _low(sentence)).replace("{x}", sentence), t.id


ABSTRACT_TEMPLATES = {n: {s: _templates(f"abstract.{n}", s, t) for s, t in by.items()}
                      for n, by in _ABSTRACT_TEXTS.items()}

UNIT_TEMPLATES = {intent: {s: _templates(intent, s, t) for s, t in by.items()} for intent, by in _UNIT_TEXTS.items()}
CONSTRAINT_TEMPLATES = {c: {s: _templates(c, s, t) for s, t in by.items()} for c, by in _CONSTRAINT_TEXTS.items()}
WRAP_TEMPLATES = {s: _templates("wrap", s, t) for s, t in _WRAP_TEXTS.items()}
JOIN_TEMPLATES = {s: _templates("join", s, t) for s, t in _JOIN_TEXTS.items()}
CONTEXT_TEMPLATES = {s: _templates("context", s, t) for s, t in _CONTEXT_TEXTS.items()}


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _low(text: str) -> str:
    return text if text[:2].isupper() or text.startswith(("I ", "I'", "TV")) else text[:1].lower() + text[1:]


def fill_slots(slots: Mapping[str, str]) -> dict[str, str]:
    """Slots plus their capitalised forms (`{Obj}`)."""
    out = dict(slots)
    out.update({_cap(k): _cap(v) for k, v in slots.items()})
    return out


def render_clause(template: Template, rng: random.Random, slots: Mapping[str, str]) -> str:
    return expand(template.text, rng, fill_slots(slots))


def wrap(clause: str, rng: random.Random, split: str) -> tuple[str, str]:
    """A politeness form around an imperative clause: (sentence, wrapper template id)."""
    t = rng.choice(WRAP_TEMPLATES[split])
    text = t.text.replace("{X}", _cap(clause)).replace("{x}", _low(clause))
    return text, t.id


def gerund(clause: str) -> str:
    """"bring the mug to me" → "bringing the mug to me" (for 'Start by ...')."""
    verb, _, rest = clause.partition(" ")
    irregular = {"put": "putting", "get": "getting", "set": "setting", "take": "taking", "make": "making",
                 "give": "giving", "leave": "leaving", "use": "using", "shut": "shutting", "stow": "stowing",
                 "tuck": "tucking", "prop": "propping", "scrub": "scrubbing", "line": "lining", "fire": "firing",
                 "relocate": "relocating", "position": "positioning", "freshen": "freshening", "shift": "shifting",
                 "top": "topping", "refill": "refilling", "reheat": "reheating", "mop": "mopping", "tidy": "tidying",
                 "polish": "polishing", "brighten": "brightening", "stash": "stashing", "carry": "carrying",
                 "go": "going", "pick": "picking", "start": "starting", "track": "tracking", "place": "placing",
                 "move": "moving", "store": "storing", "wipe": "wiping", "clean": "cleaning"}
    if verb in irregular:
        return f"{irregular[verb]} {rest}".strip()
    if verb.endswith("e") and not verb.endswith("ee"):
        return f"{verb[:-1]}ing {rest}".strip()
    return f"{verb}ing {rest}".strip()


def join_clauses(clauses: list[str], rng: random.Random, split: str) -> tuple[str, str]:
    """Ordered imperative clauses as one instruction: (text, join template id)."""
    t = rng.choice(JOIN_TEMPLATES[split])
    cut = max(1, len(clauses) // 2) if len(clauses) > 2 else 1
    if "{a_ing}" in t.text and any(c.startswith(("go ", "1")) or " and " in c for c in clauses[:cut]):
        t = rng.choice([x for x in JOIN_TEMPLATES[split] if "{a_ing}" not in x.text])
    cut = max(1, len(clauses) // 2) if len(clauses) > 2 else 1
    first, rest = clauses[:cut], clauses[cut:]
    a = _list(first, rng)
    b = _list(rest, rng)
    text = (t.text.replace("{A}", _cap(a)).replace("{a_ing}", _list([gerund(c) for c in first], rng))
            .replace("{a}", _low(a)).replace("{b}", _low(b)))
    return text, t.id


def _list(items: list[str], rng: random.Random) -> str:
    if len(items) == 1:
        return items[0]
    conj = rng.choice(("and", "and then", "then"))
    return ", ".join(items[:-1]) + f", {conj} " + items[-1]


def situation_clause(situation: str, *, first_person: bool, name: str) -> str:
    """"is recovering from a knee injury" → "I'm recovering from a knee injury" / "Maya is recovering ..."."""
    if not situation:
        return ""
    if not first_person:
        return f"{name} {situation.replace('their ', 'their ')}"
    s = situation.replace("their ", "my ")
    verb, _, rest = s.partition(" ")
    first = {"is": "I'm", "has": "I have", "works": "I work", "uses": "I use", "just": "I just"}.get(verb)
    return f"{first} {rest}" if first else f"I {s}"


def with_context(request: str, ctx: str, rng: random.Random, split: str) -> tuple[str, str]:
    """Prefix a persona context clause to a request sentence: (text, context template id)."""
    t = rng.choice(CONTEXT_TEMPLATES[split])
    body = request
    text = t.text.replace("{Ctx}", _cap(ctx)).replace("{ctx}", ctx)
    text = text.replace("{X}", _cap(body)).replace("{x}", _low(body))
    return text, t.id


def all_template_ids(split: str) -> set[str]:
    ids = {t.id for by in UNIT_TEMPLATES.values() for t in by.get(split, [])}
    ids |= {t.id for by in CONSTRAINT_TEMPLATES.values() for t in by.get(split, [])}
    ids |= {t.id for t in WRAP_TEMPLATES[split] + JOIN_TEMPLATES[split] + CONTEXT_TEMPLATES[split]
            + FRAME_TEMPLATES[split]}
    ids |= {t.id for by in ABSTRACT_TEMPLATES.values() for t in by.get(split, [])}
    return ids


def template_groups() -> list[dict[str, list[Template]]]:
    """Every template family, each as split → templates (units, constraints, abstract needs, wrappers, joins,
    contexts and frames)."""
    return [*UNIT_TEMPLATES.values(), *CONSTRAINT_TEMPLATES.values(), *ABSTRACT_TEMPLATES.values(),
            WRAP_TEMPLATES, JOIN_TEMPLATES, CONTEXT_TEMPLATES, FRAME_TEMPLATES]


def template_texts(split: str) -> list[str]:
    """The texts of every template of one split."""
    return [t.text for by in template_groups() for t in by.get(split, [])]


def check_disjoint() -> list[str]:
    """Template texts that occur in both splits (empty when the split is clean)."""
    texts = {s: set(template_texts(s)) for s in SPLITS}
    return sorted((texts["train"] & texts["test"]) - {"{x}"})   # the identity framing is no wording
