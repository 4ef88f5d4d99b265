"""Text for the recording: the instruction/plan markdown document and the one-line action log entries.

Inputs are duck-typed so the runner can pass what it has: a trace as a list of strings
(or one string), subgoals as `planner.policy_output.Subgoal`s (`description`, `goal`,
`related_objects`), dicts with those keys, or plain strings, and a plan as
`GroundAction`s or strings (anything with a `str()`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any


def _items(value: str | Iterable[Any] | None) -> list[Any]:
    if value is None:
        return []
    if isinstance(value, str):
        return [line for line in value.splitlines() if line.strip()]
    return list(value)


def _get(item: Any, key: str, default: Any = None) -> Any:
    if isinstance(item, dict):
        return item.get(key, default)
    return getattr(item, key, default)


def subgoal_markdown(item: Any, number: int) -> str:
    """One subgoal as a markdown list item: description, goal atoms, implicitly related objects."""
    if isinstance(item, str):
        return f"{number}. {item}"
    desc = _get(item, "description", "") or ""
    goal = [str(a) for a in (_get(item, "goal", ()) or ())]
    related = [str(o) for o in (_get(item, "related_objects", ()) or ())]
    lines = [f"{number}. **{desc}**" if desc else f"{number}."]
    lines.append("   - goal: " + (", ".join(f"`{a}`" for a in goal) if goal else "(none)"))
    lines.append("   - related objects: " + (", ".join(related) if related else "(none)"))
    return "\n".join(lines)


def plan_markdown(instruction: str, trace: str | Iterable[Any] | None = None,
                  subgoals: Iterable[Any] | None = None, plan: Iterable[Any] | None = None,
                  title: str | None = None) -> str:
    """The instruction, the decomposition trace, the subgoals and the PDDL plan (numbered from 1, like the
    `action` timeline) as one markdown document."""
    out = [f"# {title or 'Episode'}", "", "## Instruction", "", f"> {instruction.strip() or '(none)'}", ""]
    steps = _items(trace)
    out += ["## Decomposition trace", ""]
    out += [f"{i}. {s}" for i, s in enumerate(steps, 1)] or ["(none)"]
    out.append("")
    goals = _items(subgoals)
    out += ["## Subgoals", ""]
    out += [subgoal_markdown(g, i) for i, g in enumerate(goals, 1)] or ["(none)"]
    out.append("")
    actions = [str(a) for a in _items(plan)]
    out += [f"## PDDL plan ({len(actions)} actions)", ""]
    if actions:
        out += ["```", *(f"{i:3d}  {a}" for i, a in enumerate(actions, 1)), "```"]
    else:
        out.append("(no plan)")
    return "\n".join(out) + "\n"


def action_level(ok: bool, check_ok: bool) -> str:
    """INFO when the skill and its transition check passed, WARN when only the check failed, ERROR otherwise."""
    if not ok:
        return "ERROR"
    return "INFO" if check_ok else "WARN"


def action_line(index: int, action: Any, ok: bool, reason: str = "", check_ok: bool = True,
                missing: Sequence[Any] = (), unexpected: Sequence[Any] = (), sim_time: float | None = None) -> str:
    """One log line: index, action, outcome, and what the check missed or did not expect."""
    if not ok:
        outcome = f"FAILED: {reason or 'no reason given'}"
    elif check_ok:
        outcome = "ok"
    else:
        outcome = "check failed"
    parts = [f"[{index}] {action} -> {outcome}"]
    if missing:
        parts.append("missing: " + ", ".join(str(m) for m in missing))
    if unexpected:
        parts.append("unexpected: " + ", ".join(str(u) for u in unexpected))
    if sim_time is not None:
        parts.append(f"t={sim_time:.2f}s")
    return "; ".join(parts)


__all__ = ["action_level", "action_line", "plan_markdown", "subgoal_markdown"]
