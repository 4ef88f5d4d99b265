"""Reading BEHAVIOR-1K activity definitions (BDDL problem files) into plain data.

The `bddl` package ships the activity definitions as
`bddl/activity_definitions/<activity>/problem0.bddl`. Its own parser
(`bddl.parsing.parse_problem`) works standalone, but it raises bare `Exception`s, prints
unknown sections instead of rejecting them, lowercases activity names and drops the
`and` structure of the goal. We only need the three sections `:objects`, `:init` and
`:goal`, so a small, total reader lives here instead: every malformed input gives a
`BehaviorImportError` naming the file and the problem.

The package directory is found without importing `bddl` (its `__init__` pulls in
`future`), so reading an activity costs only file I/O.
"""

from __future__ import annotations

import importlib.util
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

SExpr = str | list["SExpr"]

_TOKEN = re.compile(r"[()]|[^\s()]+")


class BehaviorImportError(ValueError):
    """A BEHAVIOR activity that cannot be imported: unknown name, unreadable or malformed file."""


@dataclass(frozen=True)
class BddlProblem:
    """The three sections of one activity definition, as read.

    `objects` maps every declared instance (`apple.n.01_1`) to its synset (`apple.n.01`),
    in declaration order; wildcard instances (`table.n.02_*`, "any number of further
    tables" in BEHAVIOR) are kept apart in `wildcards`. `init` is the list of init atoms
    (each an s-expression list, `not` kept) and `goal` the goal formula.
    """

    activity: str
    objects: dict[str, str]
    wildcards: dict[str, str]
    init: list[SExpr]
    goal: SExpr
    source: str = ""
    notes: tuple[str, ...] = ()


def parse_sexpr(text: str, where: str = "BDDL text") -> SExpr:
    """One s-expression from `text` (`;` comments removed); raises `BehaviorImportError` if malformed."""
    text = re.sub(r";.*$", "", text, flags=re.MULTILINE)
    stack: list[list[SExpr]] = []
    current: list[SExpr] = []
    for token in _TOKEN.findall(text):
        if token == "(":
            stack.append(current)
            current = []
        elif token == ")":
            if not stack:
                raise BehaviorImportError(f"{where}: unbalanced ')'")
            done = current
            current = stack.pop()
            current.append(done)
        else:
            current.append(token)
    if stack:
        raise BehaviorImportError(f"{where}: {len(stack)} unclosed '('")
    if len(current) != 1:
        raise BehaviorImportError(f"{where}: expected one top-level expression, found {len(current)}")
    return current[0]


def parse_problem(text: str, activity: str = "", where: str | None = None) -> BddlProblem:
    """The `:objects`, `:init` and `:goal` sections of a BDDL problem text."""
    where = where or (f"activity {activity}" if activity else "BDDL problem")
    tree = parse_sexpr(text.lower(), where)  # BDDL is case-insensitive (bddl lowercases too)
    if not (isinstance(tree, list) and tree and tree[0] == "define"):
        raise BehaviorImportError(f"{where}: expected (define (problem ...) ...)")
    sections: dict[str, list[SExpr]] = {}
    notes: list[str] = []
    for group in tree[1:]:
        if isinstance(group, str) and not group.isalnum():
            # e.g. wash_a_baseball_cap has a stray `\` after its :init section
            notes.append(f"stray token {group!r} between sections ignored")
            continue
        if not (isinstance(group, list) and group and isinstance(group[0], str)):
            raise BehaviorImportError(f"{where}: unexpected element {render(group)[:60]} in define")
        head = group[0].lower()
        if head in sections:
            raise BehaviorImportError(f"{where}: section {head} appears twice")
        sections[head] = group[1:]
    for needed in (":objects", ":init", ":goal"):
        if needed not in sections:
            raise BehaviorImportError(f"{where}: no {needed} section")
    objects, wildcards = _read_objects(sections[":objects"], where, notes)
    init = sections[":init"]
    for atom in init:
        if not _is_atom_or_negation(atom):
            raise BehaviorImportError(f"{where}: init entry {render(atom)[:80]} is not an atom or (not atom)")
    goal_body = sections[":goal"]
    if not goal_body or not all(isinstance(g, list) for g in goal_body):
        raise BehaviorImportError(f"{where}: the :goal section must hold a formula")
    goal = goal_body[0]
    if len(goal_body) > 1:
        # e.g. loading_the_car: `(:goal (and ...) (not (open car)))`; bddl's parser keeps only the first
        goal = ["and", *goal_body]
        notes.append(f"the :goal section holds {len(goal_body)} formulas; they are read as their conjunction")
    return BddlProblem(activity, objects, wildcards, init, goal, text, tuple(notes))


def _read_objects(items: list[SExpr], where: str, notes: list[str]) -> tuple[dict[str, str], dict[str, str]]:
    objects: dict[str, str] = {}
    wildcards: dict[str, str] = {}
    pending: list[str] = []
    i = 0
    while i < len(items):
        item = items[i]
        if not isinstance(item, str):
            raise BehaviorImportError(f"{where}: :objects holds a list {render(item)[:60]}; expected names")
        if item == "-":
            if i + 1 >= len(items) or not isinstance(items[i + 1], str) or not pending:
                raise BehaviorImportError(f"{where}: ':objects' has a '-' without names before it or a type after it")
            synset = items[i + 1]
            for name in pending:
                if (objects.get(name) or wildcards.get(name)) == synset:
                    notes.append(f"object {name} is declared twice with the same type; read once")
                    continue
                if name in objects or name in wildcards:
                    raise BehaviorImportError(f"{where}: object {name} is declared twice, with different types")
                (wildcards if name.endswith("_*") else objects)[name] = synset  # type: ignore[index]
            pending = []
            i += 2
            continue
        pending.append(item)
        i += 1
    if pending:
        raise BehaviorImportError(f"{where}: objects {' '.join(pending)} have no type")
    return objects, wildcards


def _is_atom_or_negation(expr: SExpr) -> bool:
    if not isinstance(expr, list) or not expr or not isinstance(expr[0], str):
        return False
    if expr[0] == "not":
        return len(expr) == 2 and _is_atom_or_negation(expr[1]) and expr[1][0] != "not"
    return all(isinstance(x, str) for x in expr)


def render(expr: SExpr) -> str:
    """An s-expression as BDDL text: `(ontop apple.n.01_1 table.n.02_1)`."""
    if isinstance(expr, str):
        return expr
    return "(" + " ".join(render(x) for x in expr) + ")"


# ---------------------------------------------------------------------- the bddl package
@lru_cache(maxsize=1)
def definitions_dir() -> Path:
    """`bddl/activity_definitions` of the installed `bddl` package."""
    spec = importlib.util.find_spec("bddl")
    if spec is None or not spec.submodule_search_locations:
        raise BehaviorImportError("the bddl package is not installed (pip install bddl==3.6.0)")
    return Path(next(iter(spec.submodule_search_locations)))


def activity_definitions_dir() -> Path:
    return definitions_dir() / "activity_definitions"


@lru_cache(maxsize=1)
def activity_names() -> tuple[str, ...]:
    """Every activity that ships a `problem0.bddl`, sorted."""
    root = activity_definitions_dir()
    if not root.is_dir():
        raise BehaviorImportError(f"bddl has no activity definitions at {root}")
    return tuple(sorted(p.name for p in root.iterdir() if (p / "problem0.bddl").is_file()))


def read_activity(name: str, instance: int = 0) -> BddlProblem:
    """Read `<name>/problem<instance>.bddl` from the bddl package."""
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise BehaviorImportError(f"invalid activity name {name!r}")
    path = activity_definitions_dir() / name / f"problem{instance}.bddl"
    if not path.is_file():
        close = [n for n in activity_names() if n.lower() == name.lower()]
        hint = f"; did you mean {close[0]}?" if close else ""
        raise BehaviorImportError(f"unknown BEHAVIOR activity {name!r} (no {path.name} in bddl){hint}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BehaviorImportError(f"cannot read {path}: {exc}") from None
    return parse_problem(text, name, where=f"activity {name} ({path.name})")
