"""A minimal s-expression reader for PDDL text.

The project reads its own domain file for metadata (types, predicate signatures, action
schemas) without importing unified-planning, whose import alone costs about a second:
the CLI and reward workers should not pay that on start-up.
"""

from __future__ import annotations

SExpr = str | list["SExpr"]


class SExprError(ValueError):
    """Raised when PDDL text is not a well-formed s-expression."""


def tokenize(text: str) -> list[str]:
    """Split PDDL text into parentheses and atoms, dropping `;` comments."""
    tokens: list[str] = []
    for line in text.splitlines():
        line = line.split(";", 1)[0]
        tokens.extend(line.replace("(", " ( ").replace(")", " ) ").split())
    return tokens


def parse(text: str) -> SExpr:
    """Parse exactly one s-expression; atoms are lower-cased as PDDL is case-insensitive."""
    tokens = tokenize(text)
    if not tokens:
        raise SExprError("empty input")
    expr, pos = _read(tokens, 0)
    if pos != len(tokens):
        raise SExprError(f"unexpected text after the expression: {' '.join(tokens[pos:pos + 5])}")
    return expr


def _read(tokens: list[str], pos: int) -> tuple[SExpr, int]:
    if pos >= len(tokens):
        raise SExprError("unexpected end of input")
    tok = tokens[pos]
    if tok == ")":
        raise SExprError("unexpected ')'")
    if tok != "(":
        return tok.lower(), pos + 1
    items: list[SExpr] = []
    pos += 1
    while True:
        if pos >= len(tokens):
            raise SExprError("missing ')'")
        if tokens[pos] == ")":
            return items, pos + 1
        item, pos = _read(tokens, pos)
        items.append(item)


def typed_list(items: list[SExpr]) -> list[tuple[str, str]]:
    """Read a PDDL typed list (`?a ?b - t ?c - u`) into (name, type) pairs; untyped means `object`."""
    out: list[tuple[str, str]] = []
    pending: list[str] = []
    i = 0
    while i < len(items):
        item = items[i]
        if not isinstance(item, str):
            raise SExprError(f"expected a name in a typed list, got {item!r}")
        if item == "-":
            if i + 1 >= len(items) or not isinstance(items[i + 1], str):
                raise SExprError("'-' without a type name")
            out.extend((name, items[i + 1]) for name in pending)  # type: ignore[misc]
            pending = []
            i += 2
            continue
        pending.append(item)
        i += 1
    out.extend((name, "object") for name in pending)
    return out


def render(expr: SExpr) -> str:
    """Write an s-expression back as PDDL text (one line; comments are not kept)."""
    if isinstance(expr, str):
        return expr
    return "(" + " ".join(render(e) for e in expr) + ")"
