"""Any LLM behind an OpenAI-compatible endpoint as the subgoal policy (`--policy openai:MODEL --llm-url URL`).

It sends the chat messages the project's own checkpoints are trained on (`prompt.build_messages`: the system turn
that states the output format, the scene graph, the instruction; `--llm-prompt instructions` adds the domain's
goal predicates and one worked example, for a general model that was never trained on the format) and returns
the reply as it comes: the output layout and the scene names cannot be imposed through a plain chat API, so the
verifier scores the text as is (a malformed reply scores 0 with the parser's reasons). A server that cannot
answer is an `LLMError` with the endpoint named, never a silent 0.
"""

from __future__ import annotations

from dataclasses import dataclass

from tgpo_embodied.llm.client import ChatClient
from tgpo_embodied.policy.interface import PolicyRequest, Proposal
from tgpo_embodied.policy.prompt import SYSTEM_PROMPT, build_messages

PROMPTS = ("trained", "instructions")

#: The domain's goal predicates with their arguments, and one answer, for a model that does not know the format.
INSTRUCTIONS = SYSTEM_PROMPT + """

Goal atoms use only these predicates (arguments are scene names; the robot is agent_0, the person person_0):
(holding agent_0 ITEM) (p_holding person_0 ITEM) (item_on_surface ITEM SURFACE) (item_in_receptacle ITEM CONTAINER)
(next_to ITEM OTHER SURFACE) (is_open OBJ) (is_clean OBJ) (is_filled OBJ) (is_powered_on DEVICE) (is_light_on OBJ)
(is_heated OBJ), and (not (PREDICATE ...)) for a state to undo. Each subgoal is solved by a planner from the state
the earlier ones left, so order them as the robot must do them. Answer with the two sections only.

Example, for "Bring me the mug and switch on the lamp" in a house with mug_12 on kitchen_counter_4 and
table_lamp_15:
### Task Decomposition ###
1. Pick_up_mug_12_from_kitchen_counter_4
2. Hand_over_mug_12_to_person_0
3. Turn_on_table_lamp_15

### Subgoal Grounding ###
1. Pick_up_mug_12_from_kitchen_counter_4
   Subtask goal: ['(holding agent_0 mug_12)']
   Implicitly related object: []
2. Hand_over_mug_12_to_person_0
   Subtask goal: ['(p_holding person_0 mug_12)']
   Implicitly related object: []
3. Turn_on_table_lamp_15
   Subtask goal: ['(is_powered_on table_lamp_15)']
   Implicitly related object: []"""


@dataclass
class LLMPolicy:
    """A chat model as a policy; `temperature` 0 is greedy (evaluation), otherwise seeded by `request.seed`."""

    client: ChatClient
    prompt: str = "trained"
    temperature: float = 0.0
    max_tokens: int = 1024
    is_oracle: bool = False

    def __post_init__(self) -> None:
        if self.prompt not in PROMPTS:
            raise ValueError(f"unknown LLM prompt {self.prompt!r}; known: {', '.join(PROMPTS)}")

    @property
    def name(self) -> str:
        return f"openai:{self.client.model}"

    def messages(self, request: PolicyRequest) -> list[dict[str, str]]:
        system = SYSTEM_PROMPT if self.prompt == "trained" else INSTRUCTIONS
        return build_messages(request.instruction, request.scene, system=system)

    def propose_detailed(self, request: PolicyRequest) -> Proposal:
        reply = self.client.chat(self.messages(request), temperature=self.temperature, max_tokens=self.max_tokens,
                                 seed=request.seed)
        return Proposal(reply.text, reply.text)

    def propose(self, request: PolicyRequest) -> str:
        return self.propose_detailed(request).text


__all__ = ["INSTRUCTIONS", "PROMPTS", "LLMPolicy"]
