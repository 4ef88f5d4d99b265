"""BEHAVIOR goal formulas -> our goal specification (GoalSpec of literals, any-of/all-of groups).

The formula is expanded over the task's declared objects: `forall` becomes an all-of,
`exists` an any-of, `(forn (n) (?x - t) φ)` an any-of over the n-element subsets of the
t instances, `(forpairs (?a - A) (?b - B) φ)` an any-of over the one-to-one pairings
of the A instances with B instances (`fornpairs` likewise for n pairs). A quantifier
ranges over every declared instance whose synset is the variable's synset or below it
in bddl's hierarchy. Negations are pushed down to the atoms first (De Morgan, and the
duals of the quantifiers), so every literal carries its own sign.

Each atom is then mapped to a literal of the household domain (see `map_atom`), or
declared unsupported with its original text and a reason. Unsupported atoms are
"unknown" when simplifying: dropped from an all-of (the rest must still hold), dropped
from an any-of (another member must hold); a group left empty by that is unknown too.
Nothing is dropped silently: every unsupported atom is listed once, by its original
text, in `GoalTranslation.unsupported`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from math import comb, perm

from planner.atoms import Literal
from planner.goals import AllOf, AnyOf, Condition, GoalSpec
from tgpo_embodied.behavior.bddl import BehaviorImportError, SExpr, render
from tgpo_embodied.behavior.synsets import is_a, is_dirt, is_liquid, lemma

#: Most alternatives one quantifier may expand into before it is declared unsupported.
MAX_ALTERNATIVES = 5000

#: BDDL predicates that map one to one onto a unary predicate of the domain.
UNARY_MAP = {"open": "is_open", "toggled_on": "is_powered_on", "cooked": "is_heated", "on_fire": "is_light_on"}
BINARY_MAP = {"ontop": "item_on_surface", "inside": "item_in_receptacle"}


@dataclass(frozen=True)
class UnsupportedAtom:
    """An atom with no counterpart in our domain, as written in the bddl file."""

    section: str  # "init" or "goal"
    text: str
    reason: str
    source: str = ""  # the activity it came from (set for recombined tasks)

    def __str__(self) -> str:
        origin = f"{self.source}: " if self.source else ""
        return f"{origin}{self.section} {self.text}: {self.reason}"


@dataclass
class GoalContext:
    """What the goal translation needs to know about the imported scene.

    `names` maps bddl instances that became entities to their names; `objects` maps every
    declared instance (entities, substances, future objects) to its synset; `category`
    gives "furniture"/"object"/... of an entity; `support` the initial parent of an
    object; `contents` the substances an entity initially holds (`filled`/`contains`).
    """

    names: Mapping[str, str]
    objects: Mapping[str, str]
    category: Callable[[str], str | None]
    support: Mapping[str, str]
    contents: Mapping[str, frozenset[str]] = field(default_factory=dict)
    future: frozenset[str] = frozenset()


@dataclass
class GoalTranslation:
    spec: GoalSpec
    unsupported: list[UnsupportedAtom]
    notes: list[str]


class _Unknown:
    """An atom we cannot check, or a group that only held such atoms."""


UNKNOWN = _Unknown()
_Node = Condition | bool | _Unknown


class _TooLarge(Exception):
    pass


def translate_goal(goal: SExpr, ctx: GoalContext) -> GoalTranslation:
    """The goal specification of a bddl goal formula over the context's objects."""
    tr = _Translator(ctx)
    node = tr.expand(goal, {}, True, goal)
    conditions: tuple[Condition, ...]
    if node is True or isinstance(node, _Unknown):
        conditions = ()
    elif node is False:
        tr.unsupported_atom(render(goal), "the goal cannot be met over the declared objects")
        conditions = ()
    elif isinstance(node, AllOf):
        conditions = node.members
    else:
        conditions = (node,)  # type: ignore[assignment]
    return GoalTranslation(GoalSpec(conditions), list(tr.unsupported.values()), list(dict.fromkeys(tr.notes)))


class _Translator:
    def __init__(self, ctx: GoalContext):
        self.ctx = ctx
        self.unsupported: dict[str, UnsupportedAtom] = {}
        self.notes: list[str] = []

    def unsupported_atom(self, text: str, reason: str) -> _Unknown:
        self.unsupported.setdefault(text, UnsupportedAtom("goal", text, reason))
        return UNKNOWN

    # ------------------------------------------------------------------ expansion
    def expand(self, expr: SExpr, env: Mapping[str, str], positive: bool, top: SExpr) -> _Node:
        if not isinstance(expr, list) or not expr or not isinstance(expr[0], str):
            raise BehaviorImportError(f"goal: malformed formula {render(expr)[:80]}")
        head = expr[0]
        if head == "not":
            if len(expr) != 2:
                raise BehaviorImportError(f"goal: (not ...) takes one formula, got {render(expr)[:80]}")
            return self.expand(expr[1], env, not positive, top)
        if head in ("and", "or"):
            members = [self.expand(x, env, positive, top) for x in expr[1:]]
            conjunctive = (head == "and") == positive
            return _combine(members, conjunctive)
        if head in ("forall", "exists", "forn", "forpairs", "fornpairs"):
            try:
                return self.quantifier(expr, env, positive, top)
            except _TooLarge as exc:
                return self.unsupported_atom(render(expr), f"expands into {exc} alternatives, "
                                                           f"more than {MAX_ALTERNATIVES}")
        if head in ("imply",):
            if len(expr) != 3:
                raise BehaviorImportError(f"goal: (imply a b) takes two formulas, got {render(expr)[:80]}")
            return self.expand(["or", ["not", expr[1]], expr[2]], env, positive, top)
        if not all(isinstance(x, str) for x in expr):
            raise BehaviorImportError(f"goal: unknown connective {head!r} in {render(expr)[:80]}")
        return self.atom(expr, env, positive)  # type: ignore[arg-type]

    def _domain(self, decl: SExpr) -> tuple[str, list[str]]:
        if not (isinstance(decl, list) and len(decl) == 3 and decl[1] == "-"
                and isinstance(decl[0], str) and isinstance(decl[2], str) and decl[0].startswith("?")):
            raise BehaviorImportError(f"goal: malformed quantified variable {render(decl)[:60]}; expected (?x - type)")
        synset = decl[2]
        members = [inst for inst, syn in self.ctx.objects.items() if syn == synset or is_a(syn, synset)]
        return decl[0], members

    def quantifier(self, expr: list[SExpr], env: Mapping[str, str], positive: bool, top: SExpr) -> _Node:
        head = expr[0]
        count: int | None = None
        rest = expr[1:]
        if head in ("forn", "fornpairs"):
            if not rest or not (isinstance(rest[0], list) and len(rest[0]) == 1 and str(rest[0][0]).isdigit()):
                raise BehaviorImportError(f"goal: ({head} (n) ...) needs a count, got {render(expr)[:80]}")
            count = int(rest[0][0])  # type: ignore[arg-type]
            rest = rest[1:]
        pairs = head in ("forpairs", "fornpairs")
        if len(rest) != (3 if pairs else 2):
            raise BehaviorImportError(f"goal: malformed {head} {render(expr)[:80]}")
        body = rest[-1]
        if not pairs:
            var, members = self._domain(rest[0])
            if head in ("forall", "exists"):
                conj = (head == "forall") == positive
                if len(members) > MAX_ALTERNATIVES:
                    raise _TooLarge(len(members))
                return _combine([self.expand(body, {**env, var: m}, positive, top) for m in members], conj)
            assert count is not None
            total = comb(len(members), count) if count <= len(members) else 0
            if total > MAX_ALTERNATIVES:
                raise _TooLarge(total)
            groups = [[self.expand(body, {**env, var: m}, positive, top) for m in subset]
                      for subset in itertools.combinations(members, count)]
            # at least n true: some n-subset all true; negated: every n-subset has a false member
            return _combine([_combine(g, positive) for g in groups], not positive)
        var_a, members_a = self._domain(rest[0])
        var_b, members_b = self._domain(rest[1])
        n = len(members_a) if count is None else count
        matchings = list(_matchings(members_a, members_b, n))
        groups = [[self.expand(body, {**env, var_a: a, var_b: b}, positive, top) for a, b in matching]
                  for matching in matchings]
        return _combine([_combine(g, positive) for g in groups], not positive)

    # ------------------------------------------------------------------ atoms
    def atom(self, expr: list[str], env: Mapping[str, str], positive: bool) -> _Node:
        original = render(expr)
        pred, raw_args = expr[0], expr[1:]
        args = []
        for arg in raw_args:
            if arg in env:
                args.append(env[arg])
            elif arg.startswith("?") and arg[1:] in self.ctx.objects:
                args.append(arg[1:])
            elif arg in self.ctx.objects:
                args.append(arg)
            else:
                raise BehaviorImportError(f"goal atom {original}: {arg} is neither a declared object "
                                          "nor a bound variable")
        lost: list[str] = []
        result = map_atom(pred, args, positive, self.ctx, self.notes, lost)
        if isinstance(result, str):
            return self.unsupported_atom(original, result)
        for reason in lost:
            self.unsupported_atom(original, f"partly mapped: {reason}")
        return result


def _matchings(a: list[str], b: list[str], n: int) -> Iterator[list[tuple[str, str]]]:
    if n > len(a) or n > len(b):
        return
    total = comb(len(a), n) * perm(len(b), n)
    if total > MAX_ALTERNATIVES:
        raise _TooLarge(total)
    for chosen in itertools.combinations(a, n):
        for image in itertools.permutations(b, n):
            yield list(zip(chosen, image, strict=True))


def _combine(members: list[_Node], conjunctive: bool) -> _Node:
    """All-of (conjunctive) or any-of of `members`, simplified; unknown members are left out."""
    kept: list[Condition] = []
    unknown = False
    for m in members:
        if isinstance(m, _Unknown):
            unknown = True
        elif m is True or m is False:
            if m is not conjunctive:  # False in an all-of, True in an any-of decides it
                return m
        else:
            group = AllOf if conjunctive else AnyOf
            for sub in (m.members if isinstance(m, group) else (m,)):
                if sub not in kept:
                    kept.append(sub)
    if not kept:
        return UNKNOWN if unknown else conjunctive
    if len(kept) == 1:
        return kept[0]
    return AllOf(tuple(kept)) if conjunctive else AnyOf(tuple(kept))


def map_atom(pred: str, args: list[str], positive: bool, ctx: GoalContext, notes: list[str],
             lost: list[str] | None = None) -> _Node | str:
    """A BEHAVIOR atom (over bddl instances) as a domain condition, or the reason it has none.

    ontop -> item_on_surface, inside -> item_in_receptacle, nextto -> next_to over the
    initial supports of the two objects (either order), open -> is_open, toggled_on ->
    is_powered_on, cooked -> is_heated, on_fire -> is_light_on, filled/contains with a
    liquid -> is_filled, covered with dirt -> not is_clean; contains/filled with a
    processed substance (`cooked__popcorn`, `cooked__diced__chili`) see
    `_processed_contents`. `lost` collects the parts of a partly mapped atom.
    """
    names = ctx.names

    def lit(*atom: str, sign: bool = positive) -> Literal:
        return Literal(tuple(atom), sign)

    if pred in ("real", "future"):
        return "objects that BEHAVIOR transitions create or destroy have no counterpart in our domain"
    if pred in ("filled", "contains") and len(args) == 2 and args[0] in names:
        processed = _processed_contents(args, positive, ctx, notes, lost)
        if processed is not None:
            return processed
    for arg in args:
        if arg in ctx.future:
            return f"mentions {arg}, which only a BEHAVIOR transition creates"
    if pred in UNARY_MAP and len(args) == 1:
        if args[0] not in names:
            return f"{args[0]} is not a thing in the scene"
        if pred == "on_fire":
            notes.append("on_fire is read as is_light_on (a lit fire, candle or fireplace)")
        return lit(UNARY_MAP[pred], names[args[0]])
    if pred in BINARY_MAP and len(args) == 2:
        if not all(a in names for a in args):
            missing = next(a for a in args if a not in names)
            return f"{missing} is not a thing in the scene (a substance or an unknown object)"
        return lit(BINARY_MAP[pred], names[args[0]], names[args[1]])
    if pred == "nextto" and len(args) == 2:
        return _next_to(args, positive, ctx, notes)
    if pred in ("filled", "contains") and len(args) == 2 and args[0] in names:
        what = ctx.objects.get(args[1], "")
        if is_liquid(what):
            return lit("is_filled", names[args[0]])
        return f"{args[1]} is not a liquid; only liquids map to is_filled"
    if pred == "covered" and len(args) == 2 and args[0] in names:
        if is_dirt(ctx.objects.get(args[1], "")):
            return lit("is_clean", names[args[0]], sign=not positive)
        return f"being covered with {lemma(ctx.objects.get(args[1], args[1]))} has no counterpart (only dirt does)"
    return f"predicate {pred}/{len(args)} has no counterpart in the household domain"


def _next_to(args: list[str], positive: bool, ctx: GoalContext, notes: list[str]) -> _Node | str:
    x, y = args
    if x not in ctx.names or y not in ctx.names:
        return "nextto needs two things of the scene"
    nx, ny = ctx.names[x], ctx.names[y]
    for name in (nx, ny):
        if ctx.category(name) != "object":
            return (f"{name} is furniture; the domain's next_to names a support that both things are on or in, "
                    "and furniture is on nothing")
    supports = list(dict.fromkeys(s for s in (ctx.support.get(nx), ctx.support.get(ny)) if s))
    if not supports:
        return "neither object has a support"
    notes.append("nextto(x, y) is read as next_to in either order on the initial support of x or of y")
    members = [Literal(atom, positive) for s in supports for atom in (("next_to", nx, ny, s), ("next_to", ny, nx, s))]
    return _combine(members, conjunctive=not positive)  # type: ignore[arg-type]


_PROCESS_PREFIXES = ("cooked", "diced", "sliced", "half", "melted", "chopped")


def _processed_contents(args: list[str], positive: bool, ctx: GoalContext, notes: list[str],
                        lost: list[str] | None) -> _Node | None:
    """`(contains c cooked__popcorn)` / `(contains pan cooked__diced__chili)`: a transition's product in c.

    A product substance is named by its processes and its base (`cooked__diced__chili`).
    When c starts with the base substance (the popcorn bag holds popcorn), the goal is
    read as (is_heated c). When the scene has things of the base type (chili_1), it is
    read as each of them in c, and heated if `cooked` is a process; the other processes
    (dicing, slicing) have no counterpart and are reported through `lost`. None: neither.
    """
    container, product = args
    words = lemma(ctx.objects.get(product, "")).split("_")
    processes = []
    while words and words[0] in _PROCESS_PREFIXES:
        processes.append(words.pop(0))
    if not processes or not words:
        return None
    base = "_".join(words)
    name = ctx.names[container]
    if "cooked" in processes and any(lemma(ctx.objects.get(s, "")) == base for s in ctx.contents.get(container, ())):
        notes.append(f"(contains {container} {product}) is read as is_heated of {name}: "
                     f"it starts with {base}, which heating turns into {' '.join(processes)} {base}")
        return Literal(("is_heated", name), positive)
    things = [ours for inst, ours in ctx.names.items()
              if lemma(ctx.objects.get(inst, "")) == base and ctx.category(ours) == "object"]
    if not things:
        return None
    members: list[_Node] = []
    for thing in things:
        members.append(Literal(("item_in_receptacle", thing, name), positive))
        if "cooked" in processes:
            members.append(Literal(("is_heated", thing), positive))
    other = [p for p in processes if p != "cooked"]
    if other and lost is not None:
        lost.append(f"{'/'.join(other)} {base} has no counterpart; read as the whole {base} in {name}")
    notes.append(f"(contains {container} {product}) is read as {', '.join(things)} in {name}"
                 + (" and heated" if "cooked" in processes else ""))
    return _combine(members, conjunctive=positive)
