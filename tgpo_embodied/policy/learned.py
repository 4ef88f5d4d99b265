"""The learned subgoal policy: a causal LM checkpoint behind the `SubgoalPolicy` interface.

It sees only the instruction and the scene graph (never the goal specification), writes
the paper's text format by decoding, and returns whatever it wrote: a malformed output
is the verifier's to score (0), not an error here.

A robot lives in one house: the policy keeps the model's cache of the scene part of its last few houses'
prompts (`generation.PrefixCache`, `PREFIX_CACHE_HOUSES`), so a later instruction in the same house only
reads its own few tokens before decoding. Entries are keyed by the exact prefix tokens, their prior vectors
and the weights' version, so a cached house gives the same output as a cold one.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tgpo_embodied.policy.generation import Completion, PrefixCache, generate
from tgpo_embodied.policy.interface import PolicyRequest, Proposal
from tgpo_embodied.policy.language_prior import has_prior
from tgpo_embodied.policy.models import load_model
from tgpo_embodied.policy.name_constraint import SceneNames
from tgpo_embodied.policy.prompt import SCENE_FORMATS, build_prompt, card_mentions, card_scene_format
from tgpo_embodied.policy.repeated_subgoals import drop_repeated_subgoals

#: A sampled answer may run to this many times the greedy answer's tokens, plus the slack (`samples`); a longer one
#: is cut there, does not parse and is not chosen.
SAMPLE_LENGTH_FACTOR = 2
SAMPLE_LENGTH_SLACK = 64
#: Houses whose scene prefix a policy keeps (an entry of SmolLM2-135M is ~46 MB per 1,000 prefix tokens).
PREFIX_CACHE_HOUSES = 2


class LearnedPolicy:
    """A checkpoint (directory, or a spec `load_model` resolves, e.g. `smollm2-135m`) as a subgoal policy.

    `greedy=True` (evaluation) decodes deterministically; otherwise it samples with
    `temperature`/`top_p`, seeded by `request.seed`, so the same request gives the same text.
    `ground_names=True` limits the object names it writes (goal atom arguments, implicitly related objects,
    and the instance number after a type in a trace step) to the names of the request's scene
    (`name_constraint`): the policy still chooses which object, but cannot name one that is not there.
    `follow_format=True` writes the output's layout for it (`format_constraint`): step numbers, headers, labels
    and each grounding entry's restated step are fixed, the steps, atoms and objects are the model's.
    `drop_repeats=True` drops from its answer (`propose`) each subgoal whose goal repeats an earlier one's
    (`repeated_subgoals`: greedy decoding of a small model loops); `complete` always returns what was decoded.
    `relevance_weight > 0` fuses the MiniLM encoder's relevance of each scene type to the instruction into the
    types it writes (`relevance`; the commands use `choice.DEFAULT_RELEVANCE_WEIGHT`).
    `samples > 0` (with `greedy=True` and a `verifier`) also samples that many answers at `sample_temperature`
    and answers with the one `candidate_choice.choose` picks among them and the greedy one: feasible by the
    verifier (which never sees a goal), most agreed on, closest to the instruction by the encoder.
    """

    is_oracle = False

    def __init__(self, checkpoint_path: str | Path, *, greedy: bool = True, temperature: float = 1.0,
                 top_p: float = 1.0, max_new_tokens: int = 1024, device: str | None = None,
                 name: str | None = None, ground_names: bool = True, follow_format: bool = True,
                 drop_repeats: bool = True, relevance_weight: float = 0.0, samples: int = 0,
                 sample_temperature: float = 1.0, verifier: Any = None) -> None:
        checkpoint = load_model(checkpoint_path, device=device)
        self._init(checkpoint.model, checkpoint.tokenizer, name or Path(str(checkpoint_path)).name, greedy=greedy,
                   temperature=temperature, top_p=top_p, max_new_tokens=max_new_tokens,
                   ground_names=ground_names, follow_format=follow_format, drop_repeats=drop_repeats,
                   relevance_weight=relevance_weight)
        self.set_candidates(samples, sample_temperature, verifier)
        self.card = checkpoint.card
        self.mentions = card_mentions(self.card)
        #: The scene format of its prompts: the one it was trained on (`prompt.card_scene_format`).
        self.scene_format = card_scene_format(self.card)
        #: The checkpoint directory (None for a policy over an in-memory model or a hub id).
        self.path: Path | None = Path(checkpoint_path) if Path(str(checkpoint_path)).is_dir() else None

    @classmethod
    def from_model(cls, model: Any, tokenizer: Any, name: str, *, greedy: bool = True, temperature: float = 1.0,
                   top_p: float = 1.0, max_new_tokens: int = 1024, ground_names: bool = True,
                   follow_format: bool = True, drop_repeats: bool = True, mentions: bool = False,
                   scene_format: str = "tree", relevance_weight: float = 0.0) -> LearnedPolicy:
        """A policy over an in-memory model (e.g. evaluation during training), without a checkpoint on disk;
        `mentions`: the model was trained with the prompt's mentions line (`prompt.card_mentions`), `scene_format`
        in that scene format (`prompt.SCENE_FORMATS`, `prompt.card_scene_format`)."""
        if scene_format not in SCENE_FORMATS:
            raise ValueError(f"unknown scene format {scene_format!r}; known: {', '.join(SCENE_FORMATS)}")
        policy = cls.__new__(cls)
        policy._init(model, tokenizer, name, greedy=greedy, temperature=temperature, top_p=top_p,
                     max_new_tokens=max_new_tokens, ground_names=ground_names, follow_format=follow_format,
                     drop_repeats=drop_repeats, relevance_weight=relevance_weight)
        policy.card, policy.path, policy.mentions, policy.scene_format = {}, None, mentions, scene_format
        return policy

    def _init(self, model: Any, tokenizer: Any, name: str, *, greedy: bool, temperature: float, top_p: float,
              max_new_tokens: int, ground_names: bool, follow_format: bool, drop_repeats: bool,
              relevance_weight: float) -> None:
        if relevance_weight < 0:
            raise ValueError(f"relevance_weight must be >= 0, got {relevance_weight}")
        self.model, self.tokenizer, self.name = model, tokenizer, name
        self.greedy, self.temperature, self.top_p, self.max_new_tokens = greedy, temperature, top_p, max_new_tokens
        self.ground_names, self.follow_format, self.drop_repeats = ground_names, follow_format, drop_repeats
        #: How strongly the encoder's relevance of each scene type to the instruction steers the types written
        #: (`relevance.fuse_relevance`; 0: the model alone).
        self.relevance_weight = relevance_weight
        #: The model reads the MiniLM language prior (`language_prior`): its prompts get the encoder's vectors.
        self.language_prior = has_prior(model)
        #: The scene prefixes of the last houses (see the module docstring); `hits` / `misses` count its use.
        self.prefix_cache = PrefixCache(max_entries=PREFIX_CACHE_HOUSES)
        self.set_candidates(0, 1.0, None)

    def set_candidates(self, samples: int, temperature: float = 1.0, verifier: Any = None) -> None:
        """Answer with the best of the greedy answer and `samples` sampled ones (`candidate_choice`; 0: the greedy
        answer alone). The choice needs a `verifier` (`planner.verifier.Verifier`) for the answers' feasibility."""
        if samples < 0:
            raise ValueError(f"samples must be >= 0, got {samples}")
        if samples and verifier is None:
            raise ValueError("choosing among sampled answers needs a verifier for their feasibility")
        if temperature <= 0:
            raise ValueError(f"sample temperature must be > 0, got {temperature}")
        #: Sampled answers decoded beside the greedy one per request (`candidate_choice`).
        self.samples, self.sample_temperature, self.verifier = samples, temperature, verifier

    def prompt(self, request: PolicyRequest) -> str:
        """The model's input for a request: instruction and scene only."""
        return build_prompt(request.instruction, request.scene, self.tokenizer, mentions=self.mentions,
                            scene_format=self.scene_format)

    def complete(self, requests: Sequence[PolicyRequest], *, forced_prefixes: Sequence[str | None] | None = None,
                 num_samples: int = 1, greedy: bool | None = None, temperature: float | None = None,
                 max_new_tokens: int | None = None) -> list[Completion]:
        """Completions (with token ids) for several requests; sampling is seeded by the first request's seed.
        `greedy` / `temperature` / `max_new_tokens` override the policy's own for this call."""
        if not requests:
            return []
        prompts = [self.prompt(r) for r in requests]
        extra: dict[str, Any] = {}
        if self.language_prior:  # the prior's vectors are added to the prompt's token embeddings
            from tgpo_embodied.policy.language_prior import prompt_embeddings

            extra["prompt_embeds"] = prompt_embeddings(self.model, self.tokenizer, prompts)
        if self.relevance_weight > 0:
            from tgpo_embodied.policy.relevance import relevance_table

            extra["relevance"] = [relevance_table(r.instruction, r.scene.names(), self.tokenizer,
                                                  self.relevance_weight)
                                  for r in requests]
        return generate(self.model, self.tokenizer, prompts, **extra,
                        forced_prefixes=forced_prefixes, greedy=self.greedy if greedy is None else greedy,
                        temperature=self.temperature if temperature is None else temperature,
                        top_p=self.top_p, num_samples=num_samples,
                        max_new_tokens=self.max_new_tokens if max_new_tokens is None else max_new_tokens,
                        seed=requests[0].seed,
                        scene_names=[SceneNames.of_scene(r.scene) for r in requests] if self.ground_names else None,
                        follow_format=self.follow_format, prefix_cache=self.prefix_cache)

    def answer(self, text: str) -> Proposal:
        """The policy's answer for a decoded text: the text, less its repeated subgoals when `drop_repeats`."""
        return drop_repeated_subgoals(text) if self.drop_repeats else Proposal(text, text)

    def propose_detailed(self, request: PolicyRequest) -> Proposal:
        """`propose` with the decoded text, the subgoals dropped from it and, with `samples`, the choice made."""
        greedy = self.complete([request])[0]
        first = self.answer(greedy.text)
        if not self.samples or not self.greedy:
            return first
        # a sample far longer than the greedy answer is a loop that would hold the whole batch to the token limit
        budget = min(self.max_new_tokens, SAMPLE_LENGTH_FACTOR * len(greedy.generated_ids) + SAMPLE_LENGTH_SLACK)
        sampled = self.complete([request], num_samples=self.samples, greedy=False,
                                temperature=self.sample_temperature, max_new_tokens=budget)
        proposals = [first, *(self.answer(c.text) for c in sampled)]
        return choose_proposal(proposals, request, self.verifier)

    def propose(self, request: PolicyRequest) -> str:
        """The policy output text for one request (possibly malformed)."""
        return self.propose_detailed(request).text

    def propose_many(self, requests: Sequence[PolicyRequest]) -> list[str]:
        """`propose` for several requests in batches (greedy: the same texts as one by one, up to float noise)."""
        if self.greedy and not self.samples:
            return [self.answer(c.text).text for c in self.complete(requests)]
        return [self.propose(r) for r in requests]


def choose_proposal(proposals: Sequence[Proposal], request: PolicyRequest, verifier: Any) -> Proposal:
    """The proposal `candidate_choice.choose` picks: each answer checked by the verifier without a goal (the
    policy never reads one), the encoder asked only where the vote ties."""
    from tgpo_embodied.policy.candidate_choice import Candidate, answer_reading, choose, needs_similarity

    checked: dict[str, Candidate] = {}   # samples often repeat an answer: each text is verified once
    for proposal in proposals:
        if proposal.text not in checked:
            result = verifier.verify(request.scene, proposal.text, None)
            goals = tuple(atom for sub in result.subgoals for atom in sub.goal) if result.parsed else ()
            checked[proposal.text] = Candidate(result.feasible, goals)
    candidates = [checked[p.text] for p in proposals]
    tied = needs_similarity(candidates)
    similarities: dict[int, float] = {}
    if tied:
        from tgpo_embodied.policy.language_prior import shared_encoder

        vectors = shared_encoder().encode([request.instruction,
                                           *(answer_reading(candidates[i].goals) for i in tied)])
        similarities = {i: float(v @ vectors[0]) for i, v in zip(tied, vectors[1:], strict=True)}
    choice = choose(candidates, similarities)
    chosen = proposals[choice.index]
    return Proposal(chosen.text, chosen.raw, chosen.dropped, choice=choice.to_dict())


__all__ = ["LearnedPolicy", "choose_proposal"]
