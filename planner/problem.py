"""A grounded PDDL problem as plain data, and its PDDL text.

Scene names are not always PDDL names: real data has `t‑shirt_57` (a Unicode hyphen)
and mixed case, while Fast Downward accepts ASCII only and lower-cases what it prints.
`pddl_name` writes such a name as a reversible ASCII token, and `decode` maps a plan's
arguments back to the scene's names, so that the rest of the system never sees the token.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from functools import cached_property

from planner.atoms import Atom, GroundAction, Literal

_PDDL_SAFE = re.compile(r"[a-z][a-z0-9_\-]*\Z")
_ENCODED_PREFIX = "u_"


def pddl_name(name: str) -> str:
    """`name` itself when it is a lower-case ASCII PDDL name, else `u_` and its UTF-8 bytes in hex."""
    if _PDDL_SAFE.match(name) and not name.startswith(_ENCODED_PREFIX):
        return name
    return _ENCODED_PREFIX + name.encode("utf-8").hex()


def _atom_text(atom: Atom) -> str:
    return "(" + " ".join((atom[0], *(pddl_name(a) for a in atom[1:]))) + ")"


def _literal_text(lit: Literal) -> str:
    return _atom_text(lit.atom) if lit.positive else f"(not {_atom_text(lit.atom)})"


@dataclass(frozen=True)
class PlanningProblem:
    """Objects with their types, the initial atoms and the goal literals.

    Objects, init and goal are kept sorted, so two problems with the same content have
    the same PDDL text and the same `key`, which is what the solution cache uses.
    """

    objects: tuple[tuple[str, str], ...]
    init: tuple[Atom, ...]
    goal: tuple[Literal, ...]
    domain_name: str = "household"

    @staticmethod
    def build(objects: dict[str, str], init: set[Atom] | frozenset[Atom], goal: list[Literal],
              domain_name: str = "household") -> PlanningProblem:
        return PlanningProblem(
            objects=tuple(sorted(objects.items())),
            init=tuple(sorted(init)),
            goal=tuple(sorted(set(goal))),
            domain_name=domain_name,
        )

    def to_pddl(self, name: str = "subgoal") -> str:
        by_type: dict[str, list[str]] = {}
        for obj, typ in self.objects:
            by_type.setdefault(typ, []).append(pddl_name(obj))
        objects = "\n    ".join(f"{' '.join(names)} - {typ}" for typ, names in sorted(by_type.items()))
        init = "\n    ".join(_atom_text(a) for a in self.init)
        goal = " ".join(_literal_text(lit) for lit in self.goal)
        return (
            f"(define (problem {name})\n  (:domain {self.domain_name})\n"
            f"  (:objects\n    {objects})\n  (:init\n    {init})\n  (:goal (and {goal})))\n"
        )

    @cached_property
    def _names(self) -> dict[str, str]:
        """PDDL token (as a planner prints it, lower case) -> scene name, for the names that need one."""
        return {pddl_name(obj).lower(): obj for obj, _ in self.objects if pddl_name(obj) != obj}

    def decode(self, plan: tuple[GroundAction, ...]) -> tuple[GroundAction, ...]:
        """A planner's plan with the scene's names back in place of the PDDL tokens."""
        if not self._names:
            return plan
        return tuple(GroundAction(a.name, tuple(self._names.get(x.lower(), x) for x in a.args)) for a in plan)

    @cached_property
    def key(self) -> str:
        """Content hash: identical subproblems share one cache entry (computed once per problem)."""
        return hashlib.sha1(self.to_pddl().encode()).hexdigest()
