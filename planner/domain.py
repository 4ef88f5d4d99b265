"""The household PDDL domain: where the file lives and what it declares.

Everything that needs predicate arities, argument types or action schemas (the policy
output parser, the symbolic state, Construct, the forward simulator) reads them from
here, so the domain file stays the single source of truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib import resources
from pathlib import Path

from planner.sexpr import SExpr, SExprError, parse, typed_list

DOMAIN_FILE = "household.pddl"


@dataclass(frozen=True)
class ActionSchema:
    """One lifted action: its parameters (variable, type), precondition and effect as s-expressions."""

    name: str
    parameters: tuple[tuple[str, str], ...]
    precondition: SExpr
    effect: SExpr


@dataclass(frozen=True)
class Domain:
    """Types, predicate signatures and action schemas of a PDDL domain."""

    name: str
    text: str
    type_parents: dict[str, str]
    predicates: dict[str, tuple[str, ...]]
    actions: dict[str, ActionSchema]

    def arity(self, predicate: str) -> int:
        return len(self.predicates[predicate])

    def is_subtype(self, child: str, ancestor: str) -> bool:
        """True when `child` equals `ancestor` or descends from it (every type descends from `object`)."""
        seen = set()
        while child not in seen:
            if child == ancestor:
                return True
            seen.add(child)
            if child not in self.type_parents:
                return ancestor == "object"
            child = self.type_parents[child]
        return False

    @cached_property
    def achievable(self) -> dict[str, tuple[frozenset[str], ...]]:
        """`achievable_argument_types` of this domain, computed once."""
        return achievable_argument_types(self)

    def ancestors(self, type_name: str) -> list[str]:
        """`type_name` and all its supertypes, nearest first, ending at `object`."""
        chain = [type_name]
        while chain[-1] in self.type_parents and self.type_parents[chain[-1]] not in chain:
            chain.append(self.type_parents[chain[-1]])
        if chain[-1] != "object":
            chain.append("object")
        return chain


def domain_path() -> Path:
    """Path of the shipped domain file (inside the installed `planner` package)."""
    return Path(str(resources.files("planner").joinpath(DOMAIN_FILE)))


def parse_domain(text: str) -> Domain:
    """Read a PDDL domain's declarations; raises SExprError on text that is not a domain."""
    expr = parse(text)
    if not (isinstance(expr, list) and len(expr) >= 2 and expr[0] == "define"):
        raise SExprError("not a PDDL (define ...) form")
    name = ""
    type_parents: dict[str, str] = {}
    predicates: dict[str, tuple[str, ...]] = {}
    actions: dict[str, ActionSchema] = {}
    for section in expr[1:]:
        if not isinstance(section, list) or not section:
            continue
        head = section[0]
        if head == "domain":
            name = str(section[1])
        elif head == ":types":
            for child, parent in typed_list(section[1:]):
                if child != parent:
                    type_parents[child] = parent
        elif head == ":predicates":
            for pred in section[1:]:
                if not isinstance(pred, list) or not pred or not isinstance(pred[0], str):
                    raise SExprError(f"bad predicate declaration {pred!r}")
                predicates[pred[0]] = tuple(t for _, t in typed_list(pred[1:]))
        elif head == ":action":
            fields = dict(zip(section[2::2], section[3::2], strict=False))
            params = fields.get(":parameters", [])
            if not isinstance(params, list):
                raise SExprError(f"bad parameters of action {section[1]}")
            actions[str(section[1])] = ActionSchema(
                name=str(section[1]),
                parameters=tuple(typed_list(params)),
                precondition=fields.get(":precondition", ["and"]),
                effect=fields.get(":effect", ["and"]),
            )
    return Domain(name=name, text=text, type_parents=type_parents, predicates=predicates, actions=actions)


def achievable_argument_types(domain: Domain) -> dict[str, tuple[frozenset[str], ...]]:
    """Per predicate, per argument, the types an action can make it true for: the declared types of the
    variables in the actions' positive effects (inside `and`, `when` and `forall` too). `(holding ?a - agent
    ?o - physobj)` is declared over any physical object, but only `pick_*` adds it, for an `item`: a goal
    `(holding agent_0 refrigerator_41)` can never be reached. A predicate no action adds is absent."""
    found: dict[str, list[set[str]]] = {}

    def walk(effect: SExpr, types: dict[str, str]) -> None:
        if not isinstance(effect, list) or not effect:
            return
        head = effect[0]
        if head == "and":
            for part in effect[1:]:
                walk(part, types)
        elif head == "when" and len(effect) == 3:
            walk(effect[2], types)
        elif head == "forall" and len(effect) == 3 and isinstance(effect[1], list):
            walk(effect[2], {**types, **dict(typed_list(effect[1]))})
        elif head != "not" and isinstance(head, str) and head in domain.predicates:
            slots = found.setdefault(head, [set() for _ in domain.predicates[head]])
            for slot, arg in zip(slots, effect[1:], strict=False):
                slot.add(types.get(arg, "object") if isinstance(arg, str) and arg.startswith("?") else "object")

    for action in domain.actions.values():
        walk(action.effect, dict(action.parameters))
    return {p: tuple(frozenset(s) for s in slots) for p, slots in found.items()}


@lru_cache(maxsize=1)
def load_domain() -> Domain:
    """The shipped household domain, parsed once per process."""
    return parse_domain(domain_path().read_text())
