"""Partial evaluation of the domain for one problem: static predicates that are false throughout.

A static predicate (no action changes it) with no true atom in a problem's initial state
is false in every state of that problem, so replacing its atoms by `false` and
simplifying gives an equivalent domain for that problem. This matters for speed, not
semantics: `place_on_surface` guards one-object surfaces with
`(or (not (can_only_place_one_object ?s)) (not (exists (?x) (item_on_surface ?x ?s))))`,
and Fast Downward compiles the negated existential into axioms on which lama-first's
heuristics blow up (a 12-object subproblem times out instead of solving in milliseconds).
Most subproblems contain no such surface; for them the guard, and its axioms, disappear.
The verifier still replays every plan on the full state with the full domain.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable

from planner.domain import Domain
from planner.problem import PlanningProblem
from planner.sexpr import SExpr, parse, render

TRUE: SExpr = ["and"]
FALSE: SExpr = ["or"]


def static_predicates(domain: Domain) -> frozenset[str]:
    """Predicates that no action's effect mentions."""
    changed: set[str] = set()

    def visit(expr: SExpr) -> None:
        if isinstance(expr, list) and expr:
            head = expr[0]
            if head in ("and", "not"):
                for e in expr[1:]:
                    visit(e)
            elif head == "forall" or head == "when":
                visit(expr[2])
            elif isinstance(head, str):
                changed.add(head)

    for action in domain.actions.values():
        visit(action.effect)
    return frozenset(domain.predicates) - changed


def _condition(expr: SExpr, false: frozenset[str]) -> SExpr:
    """Substitute `false` for atoms of `false` predicates and fold constants."""
    if not isinstance(expr, list) or not expr:
        return expr
    head = expr[0]
    if head == "not":
        inner = _condition(expr[1], false)
        if inner == TRUE:
            return FALSE
        if inner == FALSE:
            return TRUE
        return ["not", inner]
    if head in ("and", "or"):
        unit, zero = (TRUE, FALSE) if head == "and" else (FALSE, TRUE)
        parts: list[SExpr] = []
        for e in expr[1:]:
            c = _condition(e, false)
            if c == zero:
                return zero
            if c != unit:
                parts.append(c)
        if not parts:
            return unit
        return parts[0] if len(parts) == 1 else [head, *parts]
    if head == "imply":
        return _condition(["or", ["not", expr[1]], expr[2]], false)
    if head in ("exists", "forall"):
        body = _condition(expr[2], false)
        # exists-false and forall-true are constant whatever the objects; the other two
        # depend on whether the type is empty, so they keep their quantifier.
        if (head == "exists" and body == FALSE) or (head == "forall" and body == TRUE):
            return body
        return [head, expr[1], body]
    if isinstance(head, str) and head in false:
        return FALSE
    return expr


def _effect(expr: SExpr, false: frozenset[str]) -> SExpr | None:
    """Drop conditional effects whose condition became false; None when nothing is left."""
    if not isinstance(expr, list) or not expr:
        return expr
    head = expr[0]
    if head == "and":
        parts = [p for p in (_effect(e, false) for e in expr[1:]) if p is not None]
        return ["and", *parts] if parts else None
    if head == "when":
        cond = _condition(expr[1], false)
        if cond == FALSE:
            return None
        inner = _effect(expr[2], false)
        if inner is None:
            return None
        return inner if cond == TRUE else ["when", cond, inner]
    if head == "forall":
        inner = _effect(expr[2], false)
        return None if inner is None else ["forall", expr[1], inner]
    return expr


def specialise_text(domain: Domain, false: Iterable[str]) -> str:
    """The domain's PDDL text with the given static predicates fixed to false."""
    false = frozenset(false)
    expr = parse(domain.text)
    assert isinstance(expr, list)
    out: list[SExpr] = []
    for section in expr:
        if isinstance(section, list) and section and section[0] == ":action":
            fields = dict(zip(section[2::2], section[3::2], strict=False))
            pre = _condition(fields.get(":precondition", TRUE), false)
            if pre == FALSE:
                continue  # the action can never apply in this problem
            eff = _effect(fields.get(":effect", TRUE), false)
            section = [":action", section[1], ":parameters", fields.get(":parameters", []),
                       ":precondition", pre, ":effect", eff if eff is not None else TRUE]
        out.append(section)
    head, *rest = out
    return "(" + str(head) + "\n  " + "\n  ".join(render(s) for s in rest) + ")\n"


class DomainSpecialiser:
    """Chooses (and caches) the specialised domain text for each problem; thread-safe."""

    def __init__(self, domain: Domain):
        self.domain = domain
        self.static = static_predicates(domain)
        self._texts: dict[frozenset[str], str] = {}
        self._lock = threading.Lock()

    def false_predicates(self, problem: PlanningProblem) -> frozenset[str]:
        present = {atom[0] for atom in problem.init}
        return frozenset(self.static - present)

    def text_for(self, problem: PlanningProblem) -> str:
        key = self.false_predicates(problem)
        with self._lock:
            text = self._texts.get(key)
            if text is None:
                text = self._texts[key] = specialise_text(self.domain, key)
            return text
