"""A grounded PDDL problem as plain data, and its PDDL text."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import cached_property

from planner.atoms import Atom, Literal, format_atom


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
            by_type.setdefault(typ, []).append(obj)
        objects = "\n    ".join(f"{' '.join(names)} - {typ}" for typ, names in sorted(by_type.items()))
        init = "\n    ".join(format_atom(a) for a in self.init)
        goal = " ".join(str(lit) for lit in self.goal)
        return (
            f"(define (problem {name})\n  (:domain {self.domain_name})\n"
            f"  (:objects\n    {objects})\n  (:init\n    {init})\n  (:goal (and {goal})))\n"
        )

    @cached_property
    def key(self) -> str:
        """Content hash: identical subproblems share one cache entry (computed once per problem)."""
        return hashlib.sha1(self.to_pddl().encode()).hexdigest()
