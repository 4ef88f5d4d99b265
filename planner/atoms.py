"""Ground atoms, literals, actions and symbolic states: the planner's plain data.

An atom is a tuple `(predicate, arg, ...)`, e.g. `("item_on_surface", "cup_1", "table_2")`;
tuples hash fast and compare by value, which the caches and the simulator rely on.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

Atom = tuple[str, ...]


def format_atom(atom: Atom) -> str:
    """`("holding", "agent_0", "cup_1")` -> `(holding agent_0 cup_1)`."""
    return "(" + " ".join(atom) + ")"


@dataclass(frozen=True, order=True)
class Literal:
    """An atom or its negation, as it appears in a goal."""

    atom: Atom
    positive: bool = True

    def __str__(self) -> str:
        return format_atom(self.atom) if self.positive else f"(not {format_atom(self.atom)})"

    def holds(self, atoms: frozenset[Atom] | set[Atom]) -> bool:
        return (self.atom in atoms) == self.positive


@dataclass(frozen=True)
class GroundAction:
    """An action with its arguments, e.g. `(navigate agent_0 kitchen_1 sink_3)`."""

    name: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"

    @staticmethod
    def parse(text: str) -> GroundAction:
        """Read `(name a b)` or `name(a, b)`; raises ValueError on anything else."""
        s = text.strip()
        if s.startswith("(") and s.endswith(")"):
            parts = s[1:-1].split()
        elif "(" in s and s.endswith(")"):
            head, rest = s[:-1].split("(", 1)
            parts = [head.strip(), *[p.strip() for p in rest.split(",") if p.strip()]]
        else:
            raise ValueError(f"not a ground action: {text!r}")
        if not parts or not all(parts):
            raise ValueError(f"not a ground action: {text!r}")
        return GroundAction(parts[0].lower(), tuple(p.lower() for p in parts[1:]))


@dataclass(frozen=True)
class SymbolicState:
    """Typed objects and the atoms true in a state (closed world: anything absent is false)."""

    objects: Mapping[str, str]
    atoms: frozenset[Atom] = field(default_factory=frozenset)

    def with_atoms(self, atoms: Iterable[Atom]) -> SymbolicState:
        return SymbolicState(self.objects, frozenset(atoms))

    def holds(self, atom: Atom) -> bool:
        return atom in self.atoms
