"""The state-transition check: did the world change the way the domain says the action changes it?

Why compare whole atom sets: an action can go wrong by missing its effect (the cup is not
held) and also by a side effect (the reading glasses fell off the shelf). The expected
successor is the planner's own simulator applied to the observed state *before* the
action, so the check judges the skill, not the earlier plan steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planner.atoms import GroundAction, SymbolicState, format_atom
from planner.domain import load_domain
from planner.simulator import ActionNotApplicable, Simulator
from planner.state import state_from_scene
from scenes.extract import extract_next_to, extract_scene_graph
from skills.base import ExecutionContext


@dataclass
class TransitionCheck:
    """`missing`: expected atoms not observed; `unexpected`: observed atoms not expected (PDDL text, sorted).

    `error` is set when no expectation exists (the action is not applicable in `before`).
    """

    ok: bool
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    error: str = ""


def check_transition(before: SymbolicState, action: GroundAction, after: SymbolicState,
                     simulator: Simulator) -> TransitionCheck:
    """Compare `simulator`'s successor of `before` under `action` with the observed `after`."""
    try:
        expected = simulator.apply(before, action)
    except ActionNotApplicable as err:
        return TransitionCheck(False, error=f"{action} is not applicable before it ran: {err}")
    missing = sorted(format_atom(a) for a in expected.atoms - after.atoms)
    unexpected = sorted(format_atom(a) for a in after.atoms - expected.atoms)
    return TransitionCheck(not missing and not unexpected, missing, unexpected)


def observe(ctx: ExecutionContext) -> SymbolicState:
    """The symbolic state the physics world shows now, with the agent record from the context.

    The extractor takes actors from `World.agents` and leaves out the support links of any
    object an actor holds, so a held object yields `(holding agent obj)` and no `on`/`in`
    atom; syncing the record from the robot first keeps that true to the hand. The
    `(next_to o ref s)` atoms are the world's recorded relations that still hold
    (`scenes.extract.extract_next_to`).
    """
    ctx.sync(None)
    graph = extract_scene_graph(ctx.world)
    state = state_from_scene(graph, load_domain())
    next_to = {("next_to", o, ref, s) for o, ref, s in extract_next_to(ctx.world, graph)}
    return state.with_atoms(state.atoms | next_to) if next_to else state


__all__ = ["TransitionCheck", "check_transition", "observe"]
