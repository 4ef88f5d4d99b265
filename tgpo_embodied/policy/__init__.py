"""The subgoal policy: its interface and every implementation, with what a learned one needs to decode.

- `interface`: the request, the `SubgoalPolicy` protocol and `Proposal` (re-exported here);
- `reference`: the oracle that reads the goal specification; `random_policy`: the lower bound;
- `goal_reader`: the default policy, which scores the goals a house offers (`goal_candidates`) against the
  instruction with a MiniLM + LoRA scorer (`goal_scorer`) and lets the reference decomposition write the steps;
- `learned`: a causal-LM checkpoint (the decoder) as a policy; `prompt` (and `mentions`) the text it reads; `models` its
  tiers, tokenizer and safetensors checkpoints; `generation` decoding, with `format_constraint` (the output
  layout) and `name_constraint` (scene names only) as token masks, `relevance` the encoder's opinion of the types;
  `repeated_subgoals` its answer without looping subgoals; `candidate_choice` its answer chosen among sampled
  ones; `teacher_forcing` where its next-token predictions fail;
- `llm_policy`: a chat model behind an OpenAI-compatible endpoint (`tgpo_embodied.llm.client`);
- `choice`: which policy a command's `--policy` names.

Only the interface is imported here, so that `import tgpo_embodied.policy` stays cheap (no torch).
"""

from tgpo_embodied.policy.interface import PolicyError, PolicyRequest, Proposal, SubgoalPolicy, propose_detailed

__all__ = ["PolicyError", "PolicyRequest", "Proposal", "SubgoalPolicy", "propose_detailed"]
