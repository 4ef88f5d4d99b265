"""The planner interface the verifier and the policy code talk to, and what a call returns.

Callers never see a planner's exceptions or exit codes: every outcome, including a
time-out, a crashed planner or an unparsable problem, comes back as a `SolveResult`, so
the RL reward loop can treat "no verdict" uniformly and keep going.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol, runtime_checkable

from planner.atoms import GroundAction
from planner.problem import PlanningProblem


class SolveStatus(str, Enum):
    """What a planner call established about the problem.

    UNSOLVABLE covers both proven unsolvability and an incomplete search that ran out of
    states (lama-first is incomplete); `SolveResult.reason` says which. Running out of
    memory and planner crashes are ERROR: neither says anything about the problem.
    """

    SOLVED = "solved"
    UNSOLVABLE = "unsolvable"
    TIMEOUT = "timeout"
    ERROR = "error"


@dataclass(frozen=True)
class SolveResult:
    """Verdict of one planner call.

    `plan` is empty unless the status is SOLVED (an empty plan with SOLVED means the goal
    already holds). `time_s` is the wall-clock time the caller spent in `solve`. `reason`
    is a human-readable explanation for anything but SOLVED (planner message, time-out,
    crash); `engine` names the planner that produced the result.
    """

    status: SolveStatus
    plan: tuple[GroundAction, ...]
    time_s: float
    reason: str = ""
    engine: str = ""

    @property
    def solved(self) -> bool:
        return self.status is SolveStatus.SOLVED


@runtime_checkable
class Solver(Protocol):
    """A classical planner for PDDL problems over a given domain text.

    `solve` must not raise for planner trouble (bad PDDL, time-out, crash); it returns a
    result with the matching status. `close` releases processes and files and is safe to
    call more than once.
    """

    name: str

    def solve(self, domain_text: str, problem: PlanningProblem, time_limit_s: float) -> SolveResult: ...

    def close(self) -> None: ...


def make_solver(engine: str = "fast-downward", *, workers: int = 1) -> Solver:
    """The solver for `engine`.

    "fast-downward" gets the persistent-worker Fast Downward solver (lama-first), which
    is what the verifier should use; any other name is handed to unified-planning's
    `OneshotPlanner(name=engine)`, one fresh planner per call (`workers` is ignored there).
    The prefix "up:" forces the unified-planning path, so "up:fast-downward" runs the same
    planner through unified-planning (the naive baseline).
    The implementations are imported here, not at module level, so that importing this
    module stays cheap and unified-planning (about 1.5 s to import) is only loaded when used.
    """
    if engine.startswith("up:"):
        from planner.up_solver import UnifiedPlanningSolver

        return UnifiedPlanningSolver(engine[3:])
    if engine == "fast-downward":
        from planner.fast_downward import FastDownwardSolver

        return FastDownwardSolver(workers=workers)
    from planner.up_solver import UnifiedPlanningSolver

    return UnifiedPlanningSolver(engine)


def available_engines() -> list[str]:
    """Engine names `make_solver` accepts: the fast path, and unified-planning's one-shot planners.

    Used to reject a misspelt `--engine` up front instead of failing every subgoal.
    """
    from unified_planning.engines.mixins.oneshot_planner import OneshotPlannerMixin
    from unified_planning.shortcuts import get_environment

    factory = get_environment().factory
    names = [name for name in factory.engines if issubclass(factory.engine(name), OneshotPlannerMixin)]
    return ["fast-downward", *(f"up:{n}" for n in names), *(n for n in names if n != "fast-downward")]
