"""A fast forward simulator for the household domain, with the file's exact PDDL/ADL semantics.

The verifier replays every sub-plan on the full symbolic state and the reward workers
replay thousands of policy outputs, so going through unified-planning (an expression tree
walk per condition, plus a second of import time) is far too slow. Instead every action
schema is compiled once into plain Python closures over a list of slot values:

* each parameter, quantified variable and constant of a schema gets a fixed slot, so a
  condition such as `(holding ?a ?o)` becomes `("holding", env[0], env[1]) in atoms`;
* a quantifier iterates over the objects of its variables' types, or, when the body
  requires some positive atom over those variables, over the state's atoms of that
  predicate, whichever is cheaper in the state at hand (this is what keeps
  `pick_from_surface`'s `forall (?y ?z)` linear instead of quadratic);
* effects are normalised once, as Fast Downward does, into flat conditional literals
  (quantified variables, conditions, one add or delete); conditions that do not mention
  the quantified variables are hoisted out of the loop.

Semantics, matching Fast Downward and unified-planning: closed world; a variable of type
T ranges over the objects whose type is T or a subtype of T; `=` compares names; every
effect condition is evaluated in the state before the action; deletes are applied before
adds, so an atom that an action both adds and deletes ends up true (unified-planning's
sequential simulator resolves such a Boolean conflict the same way, "add after delete").
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from itertools import product

from planner.atoms import Atom, GroundAction, SymbolicState
from planner.domain import ActionSchema, Domain, load_domain
from planner.sexpr import SExpr, typed_list


class ActionNotApplicable(ValueError):
    """Raised by `Simulator.apply` with the reason the action cannot be applied."""


@dataclass(frozen=True)
class StepError:
    """Why a plan stopped: the failing step's position, its text and the reason."""

    index: int
    action: str
    reason: str


# ---------------------------------------------------------------------------- runtime context


class _ObjectIndex:
    """The objects of one state grouped by every type they belong to (including supertypes).

    Built once per objects mapping: the states along a plan share their mapping, so the
    simulator caches it by identity.
    """

    __slots__ = ("members", "ordered", "types")

    def __init__(self, objects: Mapping[str, str], domain_types: Sequence[str],
                 is_subtype: Callable[[str, str], bool]) -> None:
        self.types: dict[str, str] = dict(objects)
        ordered: dict[str, list[str]] = {t: [] for t in domain_types}
        for name in sorted(objects):
            typ = objects[name]
            for t in domain_types:
                if is_subtype(typ, t):
                    ordered[t].append(name)
        self.ordered: dict[str, tuple[str, ...]] = {t: tuple(v) for t, v in ordered.items()}
        self.members: dict[str, frozenset[str]] = {t: frozenset(v) for t, v in ordered.items()}


class _Ctx:
    """What a compiled closure may need besides the slots: objects by type, atoms by predicate."""

    __slots__ = ("_by_pred", "_complete", "atoms", "objects")

    def __init__(self, atoms: frozenset[Atom], objects: _ObjectIndex) -> None:
        self.atoms = atoms
        self.objects = objects
        self._by_pred: dict[str, list[Atom]] = {}
        self._complete = False

    def index_all(self) -> None:
        """Group all atoms by predicate in one pass (worth it when many predicates will be asked for)."""
        by_pred: dict[str, list[Atom]] = {}
        for atom in self.atoms:
            lst = by_pred.get(atom[0])
            if lst is None:
                by_pred[atom[0]] = [atom]
            else:
                lst.append(atom)
        self._by_pred = by_pred
        self._complete = True

    def atoms_of(self, pred: str) -> list[Atom]:
        """The state's atoms of one predicate, collected on first use."""
        lst = self._by_pred.get(pred)
        if lst is None:
            lst = [] if self._complete else [a for a in self.atoms if a[0] == pred]
            self._by_pred[pred] = lst
        return lst


Env = list  # slot values of one action call: parameters, then constants and quantified variables
CondFn = Callable[[frozenset, Env, _Ctx], bool]


@dataclass(frozen=True)
class _Cond:
    """A compiled condition and the slots it reads (to decide what can be hoisted out of loops)."""

    fn: CondFn
    slots: frozenset[int]


@dataclass(frozen=True)
class _AtomRef:
    """An atom pattern: predicate and the slot of each argument."""

    pred: str
    slots: tuple[int, ...]


@dataclass(frozen=True)
class _Quant:
    """Quantified variables (slot, type) and an optional atom that every satisfying binding makes true."""

    vars: tuple[tuple[int, str], ...]
    binder: _AtomRef | None


def _atom_test(ref: _AtomRef, positive: bool) -> CondFn:
    """`atom in state` (or `not in`) specialised by arity: the hot path of every check."""
    p, sl = ref.pred, ref.slots
    if len(sl) == 0:
        atom = (p,)
        return (lambda s, e, c: atom in s) if positive else (lambda s, e, c: atom not in s)
    if len(sl) == 1:
        (i,) = sl
        return (lambda s, e, c: (p, e[i]) in s) if positive else (lambda s, e, c: (p, e[i]) not in s)
    if len(sl) == 2:
        i, j = sl
        return ((lambda s, e, c: (p, e[i], e[j]) in s) if positive
                else (lambda s, e, c: (p, e[i], e[j]) not in s))
    if len(sl) == 3:
        i, j, k = sl
        return ((lambda s, e, c: (p, e[i], e[j], e[k]) in s) if positive
                else (lambda s, e, c: (p, e[i], e[j], e[k]) not in s))
    if positive:
        return lambda s, e, c: (p, *[e[i] for i in sl]) in s
    return lambda s, e, c: (p, *[e[i] for i in sl]) not in s


def _atom_builder(ref: _AtomRef) -> Callable[[Env], Atom]:
    """Build the ground atom of a pattern from the slots (for effects)."""
    p, sl = ref.pred, ref.slots
    if len(sl) == 0:
        atom = (p,)
        return lambda e: atom
    if len(sl) == 1:
        (i,) = sl
        return lambda e: (p, e[i])
    if len(sl) == 2:
        i, j = sl
        return lambda e: (p, e[i], e[j])
    if len(sl) == 3:
        i, j, k = sl
        return lambda e: (p, e[i], e[j], e[k])
    return lambda e: (p, *[e[i] for i in sl])


def _bindings(q: _Quant, s: frozenset, e: Env, c: _Ctx) -> Iterator[None]:
    """Assign every binding of `q`'s variables to their slots in turn (yields after each).

    With a binder atom, and when the state has fewer atoms than the variables have
    combinations, only bindings that make the binder true are produced: the caller's
    condition requires that atom, so the others could not satisfy it anyway.
    """
    ordered = c.objects.ordered
    if _scan_atoms(q, s, c):
        yield from _bindings_from_atoms(q, s, e, c)
        return
    slots = [slot for slot, _ in q.vars]
    for values in product(*[ordered.get(t, ()) for _, t in q.vars]):
        for slot, v in zip(slots, values, strict=True):
            e[slot] = v
        yield


def _scan_atoms(q: _Quant, s: frozenset, c: _Ctx) -> bool:
    """Whether to bind `q` from its binder's atoms: when the variables have more combinations than
    the state has atoms (a test of an object combination costs about what scanning an atom does)."""
    if q.binder is None:
        return False
    ordered = c.objects.ordered
    combos = 1
    for _, t in q.vars:
        combos *= len(ordered.get(t, ()))
        if combos > len(s):
            return True
    return False


def _single_domain(q: _Quant, s: frozenset, c: _Ctx) -> tuple[int, tuple[str, ...]] | None:
    """(slot, objects) for a one-variable quantifier that is best looped over directly, else None.

    The common case (`forall (?o - item)`, `exists (?c - container)`) then runs as a plain
    loop, without the generator machinery of `_bindings`.
    """
    if len(q.vars) != 1 or _scan_atoms(q, s, c):
        return None
    slot, typ = q.vars[0]
    return slot, c.objects.ordered.get(typ, ())


def _bindings_from_atoms(q: _Quant, s: frozenset, e: Env, c: _Ctx) -> Iterator[None]:
    binder = q.binder
    assert binder is not None
    qtypes = dict(q.vars)
    members = c.objects.members
    empty: frozenset[str] = frozenset()
    width = len(binder.slots) + 1
    rest = [(slot, t) for slot, t in q.vars if slot not in binder.slots]
    rest_slots = [slot for slot, _ in rest]
    rest_domains = [c.objects.ordered.get(t, ()) for _, t in rest]
    for atom in c.atoms_of(binder.pred):
        if len(atom) != width:
            continue
        assigned: dict[int, str] = {}
        ok = True
        for pos, slot in enumerate(binder.slots, start=1):
            v = atom[pos]
            if slot in qtypes:
                prev = assigned.get(slot)
                if prev is None:
                    if v not in members.get(qtypes[slot], empty):
                        ok = False
                        break
                    assigned[slot] = v
                elif prev != v:
                    ok = False
                    break
            elif e[slot] != v:
                ok = False
                break
        if not ok:
            continue
        for slot, v in assigned.items():
            e[slot] = v
        if not rest:
            yield
            continue
        for values in product(*rest_domains):
            for slot, v in zip(rest_slots, values, strict=True):
                e[slot] = v
            yield


# ---------------------------------------------------------------------------- compiler


@dataclass(frozen=True)
class _CondEffect:
    """One literal of a normalised effect, under its quantified variables and conditions."""

    quant: _Quant | None
    guard: CondFn | None  # the conditions free of the quantified variables: checked once
    inner: CondFn | None  # the other conditions, checked for each binding
    build: Callable[[Env], Atom]
    add: bool


@dataclass(frozen=True)
class _Conjunct:
    """A top-level precondition conjunct and its PDDL text with `{i}` holes for the parameters."""

    fn: CondFn
    template: str
    atom: _AtomRef | None  # set when the conjunct is a positive atom (used to generate groundings)


class _SchemaCompiler:
    """Turns one action schema into closures; slots are allocated as variables come into scope."""

    def __init__(self, domain: Domain, schema: ActionSchema) -> None:
        self.domain = domain
        self.schema = schema
        self.n_slots = 0
        self.const_slots: dict[str, int] = {}
        self.slot_types: dict[int, str] = {}

    def new_slot(self, typ: str | None = None) -> int:
        slot = self.n_slots
        self.n_slots += 1
        if typ is not None:
            self.slot_types[slot] = typ
        return slot

    def term(self, t: SExpr, scope: Mapping[str, int]) -> int:
        if not isinstance(t, str):
            raise ValueError(f"action {self.schema.name}: a term must be a name, got {t!r}")
        if t.startswith("?"):
            if t not in scope:
                raise ValueError(f"action {self.schema.name}: unbound variable {t}")
            return scope[t]
        if t not in self.const_slots:
            self.const_slots[t] = self.new_slot()
        return self.const_slots[t]

    def atom_ref(self, expr: list, scope: Mapping[str, int]) -> _AtomRef:
        pred = expr[0]
        if not isinstance(pred, str) or pred not in self.domain.predicates:
            raise ValueError(f"action {self.schema.name}: unknown predicate {pred!r}")
        if len(expr) - 1 != self.domain.arity(pred):
            raise ValueError(f"action {self.schema.name}: ({pred} ...) takes {self.domain.arity(pred)} "
                             f"arguments, got {len(expr) - 1}")
        return _AtomRef(pred, tuple(self.term(t, scope) for t in expr[1:]))

    def quantified(self, decl: SExpr,
                   scope: Mapping[str, int]) -> tuple[dict[str, int], list[tuple[int, str]]]:
        if not isinstance(decl, list):
            raise ValueError(f"action {self.schema.name}: bad quantifier variables {decl!r}")
        inner = dict(scope)
        qvars: list[tuple[int, str]] = []
        for var, typ in typed_list(decl):
            slot = self.new_slot(typ)
            inner[var] = slot
            qvars.append((slot, typ))
        return inner, qvars

    # -- conditions

    def required_atoms(self, expr: SExpr, scope: Mapping[str, int], negated: bool) -> list[_AtomRef]:
        """Positive atoms that must be true whenever `expr` (or its negation) is true."""
        if not isinstance(expr, list) or not expr:
            return []
        head = expr[0]
        if head == "not":
            return self.required_atoms(expr[1], scope, not negated)
        if (head == "and" and not negated) or (head == "or" and negated):
            return [a for sub in expr[1:] for a in self.required_atoms(sub, scope, negated)]
        if head == "imply" and negated:
            return self.required_atoms(expr[1], scope, False) + self.required_atoms(expr[2], scope, True)
        if head in ("and", "or", "imply", "exists", "forall", "="):
            return []
        return [] if negated else [self.atom_ref(expr, scope)]

    def quant_for(self, qvars: list[tuple[int, str]], candidates: list[_AtomRef]) -> _Quant:
        """Pick as binder the required atom that covers most quantified variables."""
        qslots = {slot for slot, _ in qvars}
        best: _AtomRef | None = None
        best_cover = 0
        for ref in candidates:
            cover = len(qslots & set(ref.slots))
            if cover > best_cover:
                best, best_cover = ref, cover
        return _Quant(tuple(qvars), best)

    def cond(self, expr: SExpr, scope: Mapping[str, int]) -> _Cond:
        if not isinstance(expr, list):
            raise ValueError(f"action {self.schema.name}: bad condition {expr!r}")
        if not expr:
            return _Cond(lambda s, e, c: True, frozenset())
        head = expr[0]
        if head == "and":
            parts = [self.cond(sub, scope) for sub in expr[1:]]
            return _Cond(_all([p.fn for p in parts]), frozenset().union(*[p.slots for p in parts]))
        if head == "or":
            parts = [self.cond(sub, scope) for sub in expr[1:]]
            return _Cond(_any([p.fn for p in parts]), frozenset().union(*[p.slots for p in parts]))
        if head == "not":
            sub = expr[1]
            if isinstance(sub, list) and sub and sub[0] not in _CONNECTIVES:
                ref = self.atom_ref(sub, scope)
                return _Cond(_atom_test(ref, False), frozenset(ref.slots))
            inner = self.cond(sub, scope)
            f = inner.fn
            return _Cond(lambda s, e, c: not f(s, e, c), inner.slots)
        if head == "imply":
            a, b = self.cond(expr[1], scope), self.cond(expr[2], scope)
            fa, fb = a.fn, b.fn
            return _Cond(lambda s, e, c: not fa(s, e, c) or fb(s, e, c), a.slots | b.slots)
        if head == "=":
            i, j = self.term(expr[1], scope), self.term(expr[2], scope)
            return _Cond(lambda s, e, c: e[i] == e[j], frozenset((i, j)))
        if head in ("exists", "forall"):
            inner_scope, qvars = self.quantified(expr[1], scope)
            body = self.cond(expr[2], inner_scope)
            bf = body.fn
            quant = self.quant_for(qvars, self.required_atoms(expr[2], inner_scope, head == "forall"))
            free = body.slots - {slot for slot, _ in qvars}
            want = head == "exists"  # exists: stop at the first true body; forall: at the first false one

            def quantifier(s: frozenset, e: Env, c: _Ctx) -> bool:
                single = _single_domain(quant, s, c)
                if single is not None:
                    slot, values = single
                    for v in values:
                        e[slot] = v
                        if bf(s, e, c) == want:
                            return want
                    return not want
                for _ in _bindings(quant, s, e, c):
                    if bf(s, e, c) == want:
                        return want
                return not want
            return _Cond(quantifier, free)
        ref = self.atom_ref(expr, scope)
        return _Cond(_atom_test(ref, True), frozenset(ref.slots))

    def conjuncts(self, expr: SExpr, scope: Mapping[str, int]) -> list[_Conjunct]:
        if isinstance(expr, list) and expr and expr[0] == "and":
            return [c for sub in expr[1:] for c in self.conjuncts(sub, scope)]
        if isinstance(expr, list) and not expr:
            return []
        compiled = self.cond(expr, scope)
        atom = None
        if isinstance(expr, list) and expr and expr[0] not in _CONNECTIVES:
            atom = self.atom_ref(expr, scope)
        return [_Conjunct(compiled.fn, _template(expr, scope), atom)]

    # -- effects

    def effects(self, expr: SExpr, scope: Mapping[str, int], qvars: list[tuple[int, str]],
                conds: list[tuple[_Cond, list[_AtomRef]]], out: list[_CondEffect]) -> None:
        """Flatten `and`/`forall`/`when` nests into conditional literals, appended to `out`."""
        if not isinstance(expr, list):
            raise ValueError(f"action {self.schema.name}: bad effect {expr!r}")
        if not expr:
            return
        head = expr[0]
        if head == "and":
            for sub in expr[1:]:
                self.effects(sub, scope, qvars, conds, out)
            return
        if head == "forall":
            inner_scope, new_vars = self.quantified(expr[1], scope)
            self.effects(expr[2], inner_scope, qvars + new_vars, conds, out)
            return
        if head == "when":
            # Each conjunct separately, so that those free of the quantified variables can be hoisted.
            parts = _flatten_and(expr[1])
            new_conds = [(self.cond(p, scope), self.required_atoms(p, scope, False)) for p in parts]
            self.effects(expr[2], scope, qvars, conds + new_conds, out)
            return
        add = True
        if head == "not":
            add, expr = False, expr[1]
            if not isinstance(expr, list) or not expr or expr[0] in _CONNECTIVES:
                raise ValueError(f"action {self.schema.name}: only atoms can be deleted, got {expr!r}")
        elif head in _CONNECTIVES or head in ("increase", "decrease", "assign", "scale-up", "scale-down"):
            raise ValueError(f"action {self.schema.name}: unsupported effect {head!r}")
        build = _atom_builder(self.atom_ref(expr, scope))
        qslots = {slot for slot, _ in qvars}
        guards = [c.fn for c, _ in conds if not (c.slots & qslots)]
        inner = [c.fn for c, _ in conds if c.slots & qslots]
        quant = None
        if qvars:
            candidates = [ref for c, refs in conds if c.slots & qslots for ref in refs]
            quant = self.quant_for(qvars, candidates)
        out.append(_CondEffect(quant, _all(guards) if guards else None, _all(inner) if inner else None,
                               build, add))


def _flatten_and(expr: SExpr) -> list[SExpr]:
    if isinstance(expr, list) and expr and expr[0] == "and":
        return [part for sub in expr[1:] for part in _flatten_and(sub)]
    return [expr]


_CONNECTIVES = frozenset(("and", "or", "not", "imply", "exists", "forall", "=", "when"))


def _all(fns: list[CondFn]) -> CondFn:
    if len(fns) == 1:
        return fns[0]
    if len(fns) == 2:
        a, b = fns
        return lambda s, e, c: a(s, e, c) and b(s, e, c)

    def conj(s: frozenset, e: Env, c: _Ctx) -> bool:
        # A plain loop: all() over a generator costs more than the membership tests it runs.
        for f in fns:  # noqa: SIM110
            if not f(s, e, c):
                return False
        return True
    return conj


def _any(fns: list[CondFn]) -> CondFn:
    if len(fns) == 1:
        return fns[0]
    if len(fns) == 2:
        a, b = fns
        return lambda s, e, c: a(s, e, c) or b(s, e, c)

    def disj(s: frozenset, e: Env, c: _Ctx) -> bool:
        for f in fns:  # noqa: SIM110
            if f(s, e, c):
                return True
        return False
    return disj


def _template(expr: SExpr, scope: Mapping[str, int]) -> str:
    """PDDL text of a condition with `{i}` holes for parameters, so reasons cost nothing until needed."""
    if isinstance(expr, list):
        return "(" + " ".join(_template(sub, scope) for sub in expr) + ")"
    if expr in scope:
        return "{" + str(scope[expr]) + "}"
    return expr


def _article(word: str) -> str:
    return ("an " if word[:1] in "aeiou" else "a ") + word


@dataclass(frozen=True)
class _CompiledAction:
    """Everything `Simulator` needs about one schema, computed once."""

    name: str
    params: tuple[tuple[str, str], ...]
    n_slots: int
    env_tail: tuple[str | None, ...]  # initial values of the slots after the parameters
    conjuncts: tuple[_Conjunct, ...]
    precondition: CondFn  # all conjuncts at once (the fast path)
    static_adds: tuple[Callable[[Env], Atom], ...]
    static_dels: tuple[Callable[[Env], Atom], ...]
    cond_effects: tuple[_CondEffect, ...]
    binders: tuple[tuple[_AtomRef, frozenset[int]], ...]  # (atom, slots bound before it) for grounding
    free_params: tuple[tuple[int, str], ...]  # parameters no binder binds: they range over their type


def _compile(domain: Domain, schema: ActionSchema) -> _CompiledAction:
    comp = _SchemaCompiler(domain, schema)
    scope: dict[str, int] = {}
    for var, typ in schema.parameters:
        scope[var] = comp.new_slot(typ)
    n_params = len(schema.parameters)
    conjuncts = comp.conjuncts(schema.precondition, scope)
    effects: list[_CondEffect] = []
    comp.effects(schema.effect, scope, [], [], effects)
    unconditional = [ce for ce in effects if ce.quant is None and ce.guard is None]
    static_adds = tuple(ce.build for ce in unconditional if ce.add)
    static_dels = tuple(ce.build for ce in unconditional if not ce.add)
    cond_effects = tuple(ce for ce in effects if ce.quant is not None or ce.guard is not None)
    env_tail: list[str | None] = [None] * (comp.n_slots - n_params)
    for const, slot in comp.const_slots.items():
        env_tail[slot - n_params] = const
    bound = frozenset(comp.const_slots.values())
    binders: list[tuple[_AtomRef, frozenset[int]]] = []
    for conj in conjuncts:
        if conj.atom is not None and not set(conj.atom.slots) <= bound:
            binders.append((conj.atom, bound))
            bound = bound | set(conj.atom.slots)
    return _CompiledAction(
        name=schema.name,
        params=schema.parameters,
        n_slots=comp.n_slots,
        env_tail=tuple(env_tail),
        conjuncts=tuple(conjuncts),
        precondition=_all([c.fn for c in conjuncts]) if conjuncts else (lambda s, e, c: True),
        static_adds=static_adds,
        static_dels=static_dels,
        cond_effects=cond_effects,
        binders=tuple(binders),
        free_params=tuple((slot, typ) for slot, (_, typ) in enumerate(schema.parameters)
                          if slot not in bound),
    )


# ---------------------------------------------------------------------------- simulator


class Simulator:
    """Checks and applies ground actions of a domain on `SymbolicState`s.

    Compiles the domain on construction (a few milliseconds); after that `apply` costs a
    few microseconds plus the copy of the state's atom set.
    """

    def __init__(self, domain: Domain | None = None) -> None:
        self.domain = domain if domain is not None else load_domain()
        types = {"object", *self.domain.type_parents, *self.domain.type_parents.values()}
        self._actions = {name: _compile(self.domain, schema) for name, schema in self.domain.actions.items()}
        for ca in self._actions.values():
            types.update(t for _, t in ca.params)
        for schema in self.domain.actions.values():
            types.update(_quantified_types(schema.precondition))
            types.update(_quantified_types(schema.effect))
        self._types = tuple(sorted(types))
        self._index_cache: dict[int, tuple[Mapping[str, str], _ObjectIndex]] = {}

    # -- objects

    def _index(self, objects: Mapping[str, str]) -> _ObjectIndex:
        """Objects by type, cached by the mapping's identity (states along a plan share it).

        The cache keeps the mapping alive, so its id cannot be reused while cached. The
        mapping is assumed not to change in place (`SymbolicState` is immutable); a change of
        its size, the likely mistake, is still noticed.
        """
        hit = self._index_cache.get(id(objects))
        if hit is not None and hit[0] is objects and len(hit[1].types) == len(objects):
            return hit[1]
        index = _ObjectIndex(objects, self._types, self.domain.is_subtype)
        if len(self._index_cache) >= 16:
            self._index_cache.pop(next(iter(self._index_cache)))
        self._index_cache[id(objects)] = (objects, index)
        return index

    # -- checking

    def _bind(self, state: SymbolicState, action: GroundAction) -> tuple[_CompiledAction, Env, _Ctx] | str:
        """The compiled schema, slot values and context of a ground action, or why it is malformed."""
        ca = self._actions.get(action.name)
        if ca is None:
            return f"unknown action '{action.name}'"
        if len(action.args) != len(ca.params):
            return (f"wrong number of arguments: {action.name} takes {len(ca.params)}, "
                    f"got {len(action.args)}")
        index = self._index(state.objects)
        members = index.members
        for arg, (var, typ) in zip(action.args, ca.params, strict=True):
            if arg not in members[typ]:
                if arg not in index.types:
                    return f"unknown object '{arg}'"
                return f"argument {arg} is {_article(index.types[arg])}, but {var} must be {_article(typ)}"
        env = [*action.args, *ca.env_tail]
        return ca, env, _Ctx(state.atoms, index)

    def check(self, state: SymbolicState, action: GroundAction) -> str | None:
        """None if `action` is applicable in `state`, else the reason (the first false conjunct)."""
        bound = self._bind(state, action)
        if isinstance(bound, str):
            return bound
        ca, env, ctx = bound
        s = state.atoms
        if ca.precondition(s, env, ctx):
            return None
        return self._failed_conjunct(ca, s, env, ctx)

    @staticmethod
    def _failed_conjunct(ca: _CompiledAction, s: frozenset, env: Env, ctx: _Ctx) -> str:
        for conj in ca.conjuncts:
            if not conj.fn(s, env, ctx):
                return f"precondition {conj.template.format(*env)} is false"
        raise AssertionError("the precondition failed but none of its conjuncts did")

    # -- applying

    def apply(self, state: SymbolicState, action: GroundAction) -> SymbolicState:
        """The successor state; raises ActionNotApplicable(reason) if `action` cannot be applied."""
        bound = self._bind(state, action)
        if isinstance(bound, str):
            raise ActionNotApplicable(bound)
        ca, env, ctx = bound
        s = state.atoms
        if not ca.precondition(s, env, ctx):
            raise ActionNotApplicable(self._failed_conjunct(ca, s, env, ctx))
        return SymbolicState(state.objects, self._successor(ca, s, env, ctx))

    @staticmethod
    def _successor(ca: _CompiledAction, s: frozenset, env: Env, ctx: _Ctx) -> frozenset:
        adds = [b(env) for b in ca.static_adds]
        dels = [b(env) for b in ca.static_dels]
        for ce in ca.cond_effects:
            if ce.guard is not None and not ce.guard(s, env, ctx):
                continue
            target = adds if ce.add else dels
            if ce.quant is None:
                target.append(ce.build(env))
                continue
            inner, build = ce.inner, ce.build
            single = _single_domain(ce.quant, s, ctx)
            if single is not None:
                slot, values = single
                for v in values:
                    env[slot] = v
                    if inner is None or inner(s, env, ctx):
                        target.append(build(env))
                continue
            for _ in _bindings(ce.quant, s, env, ctx):
                if inner is None or inner(s, env, ctx):
                    target.append(build(env))
        if dels:
            s = s.difference(dels)
        return s.union(adds) if adds else s

    def run(self, state: SymbolicState,
            plan: Sequence[GroundAction]) -> tuple[SymbolicState, StepError | None]:
        """Apply `plan` in order; stops at the first inapplicable step and returns the state before it."""
        for i, action in enumerate(plan):
            bound = self._bind(state, action)
            if isinstance(bound, str):
                return state, StepError(i, str(action), bound)
            ca, env, ctx = bound
            s = state.atoms
            if not ca.precondition(s, env, ctx):
                return state, StepError(i, str(action), self._failed_conjunct(ca, s, env, ctx))
            state = SymbolicState(state.objects, self._successor(ca, s, env, ctx))
        return state, None

    # -- enumeration

    def applicable_actions(self, state: SymbolicState) -> list[GroundAction]:
        """Every type-correct grounding over `state.objects` that is applicable, sorted.

        Parameters that occur in a positive atom of the precondition are bound from the
        state's atoms of that predicate; only the others range over their type's objects.
        """
        index = self._index(state.objects)
        ctx = _Ctx(state.atoms, index)
        ctx.index_all()
        out: list[GroundAction] = []
        for name in sorted(self._actions):
            ca = self._actions[name]
            n = len(ca.params)
            env: Env = [None] * n + list(ca.env_tail)
            for _ in self._groundings(ca, 0, env, ctx):
                if ca.precondition(state.atoms, env, ctx):
                    out.append(GroundAction(name, tuple(env[:n])))
        out.sort(key=lambda a: (a.name, a.args))
        return out

    def _groundings(self, ca: _CompiledAction, k: int, env: Env, ctx: _Ctx) -> Iterator[None]:
        if k == len(ca.binders):
            free = ca.free_params
            domains = [ctx.objects.ordered[typ] for _, typ in free]
            for values in product(*domains):
                for (slot, _), v in zip(free, values, strict=True):
                    env[slot] = v
                yield
            return
        ref, before = ca.binders[k]
        members = ctx.objects.members
        param_types = {slot: typ for slot, (_, typ) in enumerate(ca.params)}
        width = len(ref.slots) + 1
        for atom in ctx.atoms_of(ref.pred):
            if len(atom) != width:
                continue
            assigned: dict[int, str] = {}
            ok = True
            for pos, slot in enumerate(ref.slots, start=1):
                v = atom[pos]
                if slot in before:
                    ok = env[slot] == v
                elif slot in assigned:
                    ok = assigned[slot] == v
                else:
                    ok = v in members[param_types[slot]]
                    assigned[slot] = v
                if not ok:
                    break
            if not ok:
                continue
            for slot, v in assigned.items():
                env[slot] = v
            yield from self._groundings(ca, k + 1, env, ctx)


def _quantified_types(expr: SExpr) -> set[str]:
    """Types named in the quantifiers of an s-expression (so the object index covers them)."""
    out: set[str] = set()
    if isinstance(expr, list) and expr:
        if expr[0] in ("forall", "exists") and len(expr) > 1 and isinstance(expr[1], list):
            out.update(t for _, t in typed_list(expr[1]))
        for sub in expr:
            out |= _quantified_types(sub)
    return out
