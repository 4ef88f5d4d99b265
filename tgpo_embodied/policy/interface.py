"""The subgoal policy interface: instruction + scene graph in, policy output text out.

Every policy (the reference oracle now, the learned language model later) answers the
same request with text in the paper's format (DESIGN.md §3), so that the verifier, the
episode runner and the evaluation treat them alike. The goal specification travels in
the request only because the oracle needs it; a learned policy must not read it, which
`SubgoalPolicy.is_oracle` makes visible in every report.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from planner.goals import GoalSpec
from scenes.graph import SceneGraph


class PolicyError(ValueError):
    """A policy cannot answer this request at all (e.g. the oracle without a goal specification)."""


@dataclass(frozen=True)
class PolicyRequest:
    """What a policy is asked: the instruction and the scene graph it sees (extracted from the world)."""

    instruction: str
    scene: SceneGraph
    goal: GoalSpec | None = None
    #: For sampling policies: the same (request, seed) gives the same output.
    seed: int = 0


@runtime_checkable
class SubgoalPolicy(Protocol):
    """Writes the decomposition trace and grounded subgoals for a request."""

    #: Shown in reports and results ("reference (oracle)", a checkpoint path, ...).
    name: str
    #: True when the policy reads the goal specification: an upper bound, not a learned result.
    is_oracle: bool

    def propose(self, request: PolicyRequest) -> str:
        """The policy output text (paper format); may be malformed for a learned policy, never raises for it."""
        ...


@dataclass(frozen=True)
class Proposal:
    """What a policy answers for one request, with what its decoding rules changed."""

    #: The policy output: for a learned policy, the decoded text less its repeated subgoals when it drops them.
    text: str
    #: The text as decoded.
    raw: str
    #: 1-based entry numbers (in `raw`) of the subgoals dropped as repeats of earlier ones.
    dropped: tuple[int, ...] = ()
    #: Where the answer was chosen among sampled ones (`candidate_choice.Choice.to_dict`), else None.
    choice: dict[str, Any] | None = None


def propose_detailed(policy: SubgoalPolicy, request: PolicyRequest) -> Proposal:
    """The policy's answer with what its decoding rules changed, for the reports that show it (eval records,
    `tgpo plan`, episodes); a policy without such rules (the oracle, the random baseline) changes nothing."""
    detailed = getattr(policy, "propose_detailed", None)
    if detailed is not None:
        return detailed(request)
    text = policy.propose(request)
    return Proposal(text, text)


__all__ = ["PolicyError", "PolicyRequest", "Proposal", "SubgoalPolicy", "propose_detailed"]
