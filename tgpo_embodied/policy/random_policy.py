"""Lower-bound policies: what SR a policy gets without understanding the instruction.

`RandomPolicy` writes well-formed outputs whose subgoals move random objects of the scene
onto random surfaces (seeded per request), so its SR is the chance level of the metric:
feasible outputs that rarely complete the task. It reads neither the goal nor the words.
"""

from __future__ import annotations

import random

from planner.atoms import Literal
from planner.policy_output import PolicyOutput, Subgoal
from planner.state import receptacles
from tgpo_embodied.policy.interface import PolicyRequest


class RandomPolicy:
    """One to three random "put X on/in Y" subgoals over the scene's objects; the lower bound of evaluation."""

    name = "random (lower bound)"
    is_oracle = False

    def propose(self, request: PolicyRequest) -> str:
        scene = request.scene
        rng = random.Random(f"{request.seed}:{request.instruction}")
        objects = sorted(o.name for o in scene.objects)
        supports = sorted(f.name for f in scene.furnitures)
        if not objects or not supports:
            return PolicyOutput(trace=(), subgoals=()).to_text()
        inside = receptacles(scene)
        subgoals = []
        for i in range(1, rng.randint(1, 3) + 1):
            obj, target = rng.choice(objects), rng.choice(supports)
            pred, verb = ("item_in_receptacle", "in") if target in inside else ("item_on_surface", "on")
            subgoals.append(Subgoal(i, f"Place_{obj}_{verb}_{target}", (Literal((pred, obj, target)),), ()))
        return PolicyOutput(trace=tuple(s.description for s in subgoals), subgoals=tuple(subgoals)).to_text()


__all__ = ["RandomPolicy"]
