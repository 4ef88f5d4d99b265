"""TGPO's trace correction operator C by an LLM: the paper's Trace Improver over any OpenAI-compatible endpoint.

The paper corrects a failed rollout's decomposition trace with a large model given the instruction, the scene,
the reviewer's feedback and the original trace. This corrector sends exactly that through the project's one
client (`llm.client.ChatClient`: time-outs, retries, a response cache) and reads the numbered steps of the
reply. Like the programmatic corrector (`trace_correction.ProgrammaticCorrector`) it edits only the trace: the
second rollout is forced to write the corrected steps and writes the subgoals itself. The feedback is the
verifier's, as training has it: which subgoal failed and why, and which goal conditions are unmet (training
knows the goal specification; the policy never sees it).

A reply without numbered steps, or one that repeats the failed trace, corrects nothing (None: the rollout keeps
only its free samples); an endpoint that cannot answer is an `LLMError` naming it, which stops training with a
clear message (it resumes from its last checkpoint).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from planner.goals import condition_to_json
from tgpo_embodied.llm.client import ChatClient
from tgpo_embodied.policy.prompt import serialize_scene
from tgpo_embodied.training.trace_correction import (
    CorrectedTrace,
    CorrectionRequest,
    TraceEdit,
    forced_prefix,
    read_trace,
)

TRACE_IMPROVER = (
    "You are a Trace Improver for a household robot (agent_0) that serves a person (person_0). A policy wrote a "
    "decomposition trace for an instruction: numbered steps such as Pick_up_mug_12_from_kitchen_counter_4, "
    "Hand_over_mug_12_to_person_0, Open_refrigerator_41, Turn_on_table_lamp_15, "
    "Put_book_16_on_coffee_table_9. A planner then tried to reach each step's goal, and a reviewer says what went "
    "wrong. Write a corrected trace that does what the instruction asks: keep the steps that were right, fix or "
    "replace the wrong ones, add the missing ones, put them in an order the robot can carry out (open a container "
    "before taking from it, pick an object up before handing it over or placing it), and use only object names "
    "from the scene. Answer with the corrected trace only:\n### Task Decomposition ###\n1. ...\n2. ..."
)

_NUMBERED = re.compile(r"^\s*(\d+)[.)]\s*(\S+)\s*$")


def numbered_steps(text: str) -> list[str]:
    """The steps of a reply: the trace section as the output parser reads it, else any run of numbered lines
    with one step each (models often drop the header)."""
    steps = read_trace(text)
    if steps:
        return steps
    found = [m.group(2).rstrip(".,;") for m in map(_NUMBERED.match, text.splitlines()) if m]
    return [s for s in found if s]


def feedback_text(request: CorrectionRequest) -> str:
    """The reviewer's feedback in words: the failing subgoal and why, and the goal conditions still unmet."""
    fb = request.feedback
    lines = []
    if not fb.parsed:
        lines.append("The output could not be read: " + "; ".join(fb.errors[:3]))
    elif fb.failed_subgoal is not None:
        lines.append(f"Subgoal {fb.failed_subgoal} ({fb.failed_step}) cannot be reached: {fb.failure}. The steps "
                     "after it were not tried.")
    unmet = [request.goal.conditions[i] for i in fb.unmet]
    if unmet:
        lines.append("Goal conditions still unmet: " + "; ".join(_condition(c) for c in unmet))
    return "\n".join(lines) or "The plan ran but the task is not done."


def _condition(condition: object) -> str:
    value = condition_to_json(condition)  # type: ignore[arg-type]
    return value if isinstance(value, str) else str(value)


@dataclass
class LLMTraceCorrector:
    """The Trace Improver over `client`; greedy (temperature 0) by default, so a cached reply is the same reply."""

    client: ChatClient
    temperature: float = 0.0
    max_tokens: int = 512
    name: str = "llm"

    def messages(self, request: CorrectionRequest) -> list[dict[str, str]]:
        trace = read_trace(request.output)
        original = "\n".join(f"{i}. {s}" for i, s in enumerate(trace, 1)) or "(no readable trace)"
        user = (f"Instruction: {request.instruction.strip()}\n\nScene graph:\n"
                f"{serialize_scene(request.scene, 'compact')}\n\nReviewer feedback:\n{feedback_text(request)}\n\n"
                f"Original trace:\n{original}")
        return [{"role": "system", "content": TRACE_IMPROVER}, {"role": "user", "content": user}]

    def correct(self, request: CorrectionRequest) -> CorrectedTrace | None:
        if request.feedback.reward >= 1.0:
            return None
        reply = self.client.chat(self.messages(request), temperature=self.temperature, max_tokens=self.max_tokens)
        steps = numbered_steps(reply.text)
        before = read_trace(request.output)
        if not steps or steps == before:
            return None
        edit = TraceEdit("rewrite", 1, " | ".join(before), " | ".join(steps), "LLM Trace Improver")
        return CorrectedTrace(steps, forced_prefix(steps), [edit])


__all__ = ["TRACE_IMPROVER", "LLMTraceCorrector", "feedback_text", "numbered_steps"]
