"""Independent plan validation with unified-planning's sequential plan validator.

The verifier trusts its own forward simulator; this module is the second opinion used by
the tests and the compatibility checks, so that a bug in the simulator cannot hide.
unified-planning is imported lazily: its import alone costs about a second.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass

from planner.atoms import GroundAction
from planner.problem import PlanningProblem


@dataclass(frozen=True)
class ValidationOutcome:
    valid: bool
    reason: str = ""


def parse_up_problem(domain_text: str, problem: PlanningProblem | str):  # type: ignore[no-untyped-def]
    """Parse PDDL texts into a unified-planning Problem."""
    from unified_planning.io import PDDLReader

    problem_text = problem if isinstance(problem, str) else problem.to_pddl()
    with tempfile.TemporaryDirectory(prefix="tgpo-upval-") as tmp:
        dom, prob = os.path.join(tmp, "domain.pddl"), os.path.join(tmp, "problem.pddl")
        with open(dom, "w") as f:
            f.write(domain_text)
        with open(prob, "w") as f:
            f.write(problem_text)
        return PDDLReader().parse_problem(dom, prob)


def validate_plan(domain_text: str, problem: PlanningProblem | str,
                  plan: Sequence[GroundAction | str]) -> ValidationOutcome:
    """Does `plan` reach the goal of `problem` from its initial state, per unified-planning?"""
    from unified_planning.engines import ValidationResultStatus
    from unified_planning.plans import ActionInstance, SequentialPlan
    from unified_planning.shortcuts import PlanValidator, get_environment

    get_environment().credits_stream = None
    up_problem = parse_up_problem(domain_text, problem)
    actions = []
    for step in plan:
        ground = step if isinstance(step, GroundAction) else GroundAction.parse(step)
        try:
            action = up_problem.action(ground.name)
            params = [up_problem.object(arg) for arg in ground.args]
        except Exception as e:  # unknown action/object: invalid by definition
            return ValidationOutcome(False, f"{ground}: {e}")
        actions.append(ActionInstance(action, params))
    with PlanValidator(name="sequential_plan_validator") as validator:
        result = validator.validate(up_problem, SequentialPlan(actions))
    if result.status == ValidationResultStatus.VALID:
        return ValidationOutcome(True)
    return ValidationOutcome(False, str(getattr(result, "reason", "")) or str(result.log_messages))
