"""Repeated subgoals in a policy output: a small model's greedy decoding loops, and a loop is never a decision.

A small policy often writes a block of steps twice: "pick up the plunger, hand it over, pick up the plunger,
hand it over" (the shipped tiny model, greedy: 13 of 146 Easy test outputs and 73 of 94 Complex ones repeat a
subgoal). The grounding of the second copy asks for a goal the output has already asked for, and after a
hand-over that goal cannot be reached again (the person keeps what they were given), so the verifier rejects
the whole output, and every later subgoal with it.

Each subgoal is solved by the planner from the state the earlier ones left, so a subgoal whose goal equals an
earlier subgoal's adds nothing the output has not already asked for. This module drops such entries (the
trace step with its grounding entry) and renumbers the rest. It is a policy-side rule on the policy's own
text, not a change to scoring: the verifier still scores exactly the text it is given, `tgpo eval
--keep-repeats` measures without the rule, and the policy reports what it dropped (`Proposal.dropped`).

The rule keeps the first occurrence and every later subgoal that differs; it compares goals as sets of
literals (the same atoms in another order are the same goal), and ignores the implicitly related objects
(they help the planner, they are not the goal). A text that is not a well-formed policy output is returned
unchanged: the verifier reports its errors.
"""

from __future__ import annotations

import dataclasses

from planner.policy_output import PolicyOutput, parse_policy_output
from tgpo_embodied.policy.interface import Proposal


def repeated_subgoals(output: PolicyOutput) -> tuple[int, ...]:
    """1-based numbers of the entries whose goal (as a set of literals) equals an earlier entry's."""
    seen: set[frozenset[str]] = set()
    repeats = []
    for number, subgoal in enumerate(output.subgoals, 1):
        key = frozenset(str(literal) for literal in subgoal.goal)
        if key in seen:
            repeats.append(number)
        seen.add(key)
    return tuple(repeats)


def without_entries(output: PolicyOutput, numbers: tuple[int, ...]) -> PolicyOutput:
    """`output` without the entries `numbers` (1-based; the trace step and its grounding), renumbered from 1."""
    drop = set(numbers)
    kept = [(step, sub) for number, (step, sub) in enumerate(zip(output.trace, output.subgoals, strict=True), 1)
            if number not in drop]
    return PolicyOutput(trace=tuple(step for step, _ in kept),
                        subgoals=tuple(dataclasses.replace(sub, index=i) for i, (_, sub) in enumerate(kept, 1)))


def drop_repeated_subgoals(raw: str) -> Proposal:
    """`raw` without the subgoals that repeat an earlier one (`text`: the canonical text of the kept entries,
    `dropped`: the numbers in `raw` of the others); unchanged when none repeat or when it does not parse (a parsed
    output has one subgoal per trace step)."""
    output = parse_policy_output(raw).output
    numbers = repeated_subgoals(output) if output is not None else ()
    if output is None or not numbers:
        return Proposal(raw, raw)
    return Proposal(without_entries(output, numbers).to_text(), raw, numbers)


__all__ = ["drop_repeated_subgoals", "repeated_subgoals", "without_entries"]
