"""The goal reader: a policy that reads which goals an instruction asks for among what the house offers, and
lets the reference decomposition write the trace and subgoals for them.

Why a second kind of learned policy. The decoder policies write a goal name by name, token by token, and on
real houses they mostly fail by writing a feasible goal of the wrong object or predicate (`docs/learned-
policy.md`). Here the choice is made where a pretrained sentence encoder is strongest, comparing whole
phrases: (1) every furniture piece and object of the house, as "mug on the counter in the kitchen", is
scored against the instruction and the most relevant are kept; (2) every goal literal the domain can reach
over those ("put the mug in the dishwasher", "turn on the floor lamp", "give me the remote control") is
scored; (3) `select_goals` keeps the likely ones that do not contradict each other, one instance per kind of
goal unless the instruction speaks of several; (4) the reference policy's decomposition (`reference.py`)
orders them into the paper's trace and grounded subgoals, and the verifier checks the answer, dropping the
least likely goal while it is unreachable; (5) what the plan opened or switched on only as a means is closed or
switched off at the end (`restoring_literals`). The goal specification of a task is never read: the policy is
not an oracle (`is_oracle` is False); what it shares with the oracle is the rule that turns goals into steps.

Scores come from `goal_scorer.GoalScorer` (MiniLM + LoRA, trained by `tgpo train reader`). The house's phrase
vectors are computed once per house and kept for later instructions in it.
"""

from __future__ import annotations

import hashlib
import itertools
import re
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from planner.atoms import Literal, SymbolicState
from planner.goals import GoalSpec
from planner.state import state_from_scene
from tgpo_embodied.policy.goal_candidates import (
    GoalCandidate,
    SceneEntities,
    literals_for,
    scene_entities,
)
from tgpo_embodied.policy.goal_reranker import SUBFOLDER as RERANKER_FOLDER
from tgpo_embodied.policy.goal_reranker import GoalReranker, has_reranker
from tgpo_embodied.policy.goal_scorer import GoalScorer, phrase_text
from tgpo_embodied.policy.interface import PolicyRequest, Proposal

#: Entities kept after the first stage, and at most this many of one type (four mugs need not crowd out the
#: dishwasher they go into).
TOP_ENTITIES = 10
PER_TYPE = 3
#: A goal is asked for when its probability reaches this (the most likely one always is).
THRESHOLD = 0.5
#: Entities of one type kept when the instruction names the type in the plural (`plural_words`).
PLURAL_PER_TYPE = 6
#: Verifications spent dropping unreachable goals before the best answer so far is returned.
MAX_DROPS = 3
#: Houses whose phrase vectors are kept.
HOUSES_CACHED = 8
#: States a plan may change only as a means (open the nightstand to take the book, switch the coffee maker on
#: to fill the mug) and that the reader then asks to be undone at the end, unless the instruction asked for them.
RESTORED_STATES = ("is_open", "is_powered_on")

#: Entities kept per clause of a longer instruction, and how far below its clause's best goal a goal may be.
PER_SEGMENT = 5
#: With a re-ranker: the goals each segment passes to it (its most likely by the scorer), and how much of a
#: goal's final logit is the re-ranker's (the rest the scorer's).
RERANK_WHOLE = 24
RERANK_PER_SEGMENT = 6
RERANK_WEIGHT = 0.5
#: The re-ranker reads instructions of at most this many segments (`instruction_segments`); longer ones the
#: scorer alone reads, clause by clause.
RERANK_MAX_SEGMENTS = 1
#: Instructions of fewer words are read whole.
SPLIT_FROM_WORDS = 0
SEGMENT_MARGIN = 0.15

_WORD = re.compile(r"[a-z]+")
_CLAUSE_BREAK = re.compile(
    r"[.;:!?]+\s*|\s+[-\u2013\u2014]+\s+|,?\s*\b(?:and then|then|after that|afterwards|once that's done|next|finally|"
    r"also|plus)\b,?\s*|,\s*(?:and\s+)?|\s+and\s+", re.IGNORECASE)


def instruction_segments(instruction: str, min_words: int = 0) -> list[str]:
    """The instruction, then its clauses (split at sentence ends, commas, "and", "then", ...; pieces of one word
    dropped), then each pair of neighbouring clauses ("fill it with water" + "hand it to me": a pronoun's
    object is in the clause before). One vector for a sentence of five requests blurs which object goes where;
    a clause read alone does not."""
    if len(instruction.split()) < min_words:
        return [instruction.strip()]
    pieces = [p.strip(" ,") for p in _CLAUSE_BREAK.split(instruction) if p and len(p.split()) >= 2]
    pairs = [f"{a} and {b}" for a, b in itertools.pairwise(pieces)]
    return list(dict.fromkeys([instruction.strip(), *pieces, *pairs])) if len(pieces) > 1 else [instruction.strip()]


@dataclass(frozen=True)
class ScoredGoal:
    candidate: GoalCandidate
    probability: float


def _group(candidate: GoalCandidate, scene_words: dict[str, str]) -> tuple[str, ...]:
    """A kind of goal: its predicate, sign and its arguments' type words (two mugs handed over: one kind)."""
    lit = candidate.literal
    return (lit.atom[0], str(lit.positive), *(scene_words.get(a, a) for a in lit.atom[1:]))


def _moved(lit: Literal) -> str | None:
    """The object a literal puts somewhere (on, in, next to, into the person's hands), else None."""
    pred = lit.atom[0]
    if not lit.positive:
        return None
    if pred in ("item_on_surface", "item_in_receptacle", "next_to"):
        return lit.atom[1]
    if pred == "p_holding":
        return lit.atom[2]
    return None


def plural_words(instruction: str, type_words: Sequence[str]) -> set[str]:
    """The type words the instruction speaks of in the plural ("the candles", "all the books")."""
    text = " ".join(_WORD.findall(instruction.lower()))
    out = set()
    for words in type_words:
        last = words.split()[-1] if words else ""
        if not last:
            continue
        plural = last + ("es" if last.endswith(("s", "x", "ch", "sh")) else "s")
        said_plural = re.search(rf"\b{re.escape(plural)}\b", text) is not None
        said_all = re.search(r"\b(all|every)\b", text) is not None and re.search(rf"\b{re.escape(last)}", text)
        if said_plural or said_all:
            out.add(words)
    return out


def select_goals(scored: Sequence[ScoredGoal], instruction: str, scene_words: dict[str, str],
                 threshold: float = THRESHOLD) -> list[ScoredGoal]:
    """The goals to ask for, most likely first: every goal at or above `threshold` (the best one always) that
    neither undoes a kept one nor puts a kept goal's object elsewhere, and one per kind of goal unless the
    instruction names that type in the plural. Among equally likely instances of a kind, the one another kept
    goal names wins (the mug that is filled is the mug handed over)."""
    ranked = sorted(scored, key=lambda s: -s.probability)
    plural = plural_words(instruction, list(scene_words.values()))
    kept: list[ScoredGoal] = []
    for goal in ranked:
        if kept and goal.probability < threshold:
            break
        lit = goal.candidate.literal
        if any(k.candidate.literal.atom == lit.atom for k in kept):
            continue
        moved = _moved(lit)
        if moved is not None and any(_moved(k.candidate.literal) == moved for k in kept):
            continue
        group = _group(goal.candidate, scene_words)
        same = [k for k in kept if _group(k.candidate, scene_words) == group]
        if same and not any(scene_words.get(a) in plural for a in lit.atom[1:]):
            continue
        kept.append(goal)
    return _consistent_instances(kept, ranked, scene_words)


def _consistent_instances(kept: list[ScoredGoal], ranked: Sequence[ScoredGoal],
                          scene_words: dict[str, str], margin: float = 0.15) -> list[ScoredGoal]:
    out = list(kept)
    for i, goal in enumerate(out):
        others = {e for j, k in enumerate(out) if j != i for e in k.candidate.entities}
        if set(goal.candidate.entities) & others:
            continue
        group = _group(goal.candidate, scene_words)
        for alt in ranked:
            if alt.probability < goal.probability - margin:
                break
            if _group(alt.candidate, scene_words) == group and set(alt.candidate.entities) & others \
                    and all(alt.candidate.literal.atom != k.candidate.literal.atom for k in out):
                out[i] = alt
                break
    return out


def _diverse_top(ranked: Sequence[tuple[str, float]], words: dict[str, str], count: int,
                 plural: frozenset[str] = frozenset()) -> list[str]:
    """The `count` most likely entities, at most PER_TYPE of one type (PLURAL_PER_TYPE of a type the instruction
    names in the plural: "put the books on the bookshelf" may mean six books)."""
    chosen: list[str] = []
    per_type: dict[str, int] = {}
    for name, _ in ranked:
        if per_type.get(words[name], 0) >= (PLURAL_PER_TYPE if words[name] in plural else PER_TYPE):
            continue
        chosen.append(name)
        per_type[words[name]] = per_type.get(words[name], 0) + 1
        if len(chosen) >= count:
            break
    return chosen


def restoring_literals(initial: SymbolicState, final: SymbolicState, asked: Sequence[Literal]) -> list[Literal]:
    """"Leave it as you found it": a closing or switching off for every RESTORED_STATES atom that the plan made
    true though it was false at the start, on an entity no asked goal names (what a goal is about, lit or
    opened or put into, is left as that goal needs it). A robot that opens the fridge to fetch the milk shuts it
    again; the paper's own outputs do the same ("Fill_mug_12_at_coffee_maker_13_then_turn_it_off")."""
    named = {arg for lit in asked for arg in lit.atom[1:]}
    made = sorted(a for a in final.atoms - initial.atoms if a[0] in RESTORED_STATES and a[1] not in named)
    return [Literal(atom, False) for atom in made]


class GoalReaderPolicy:
    """The goal reader as a subgoal policy; see the module docstring. `verifier` is shared with the caller."""

    is_oracle = False

    def __init__(self, folder: str | Path, verifier: Any, *, threshold: float = THRESHOLD,
                 top_entities: int = TOP_ENTITIES, reranker: str | Path | bool | None = True) -> None:
        """`reranker`: True uses the folder's `reranker/` when there is one, False none, a path that one."""
        from tgpo_embodied.policy.reference import ReferencePolicy

        self.folder = Path(folder)
        self.scorer = GoalScorer.load(self.folder)
        if reranker is True:
            reranker = self.folder / RERANKER_FOLDER if has_reranker(self.folder) else None
        self.reranker = GoalReranker.load(reranker) if reranker else None
        self.verifier = verifier
        self.reference = ReferencePolicy(verifier)
        self.threshold = threshold
        self.top_entities = top_entities
        self.split_from_words = SPLIT_FROM_WORDS
        self._houses: OrderedDict[str, dict[str, torch.Tensor]] = OrderedDict()

    @property
    def name(self) -> str:
        return self.folder.name

    # ---------------------------------------------------------------- scoring
    def _vectors(self, key: str, texts: Sequence[str]) -> torch.Tensor:
        cache = self._houses.setdefault(key, {})
        self._houses.move_to_end(key)
        while len(self._houses) > HOUSES_CACHED:
            self._houses.popitem(last=False)
        missing = [t for t in dict.fromkeys(texts) if t not in cache]
        if missing:
            with torch.inference_mode():
                for text, vector in zip(missing, self.scorer.embed(missing), strict=True):
                    cache[text] = vector
        return torch.stack([cache[t] for t in texts]) if texts else torch.zeros((0, 384))

    def score(self, instruction: str, scene: SceneEntities) -> list[ScoredGoal]:
        """The goals asked for by some segment of the instruction (`instruction_segments`): per segment, the
        goals over its most relevant entities that reach the threshold and are within SEGMENT_MARGIN of its best
        goal, each with its best probability over the segments; the whole instruction's best goal always."""
        key = hashlib.sha1("\n".join(e.name + "|" + e.phrase for e in scene.entities).encode()).hexdigest()
        segments = instruction_segments(instruction, self.split_from_words)
        words = {e.name: e.words for e in scene.entities}
        with torch.inference_mode():
            queries = self.scorer.embed(segments)
            entity_vectors = self._vectors(key, [phrase_text("entity", e.phrase) for e in scene.entities])
            entity_p = torch.sigmoid(self.scorer.logit_matrix(queries, entity_vectors, "entity"))   # [S, E]
        names = [e.name for e in scene.entities]
        plural = frozenset(plural_words(instruction, sorted(set(words.values()))))
        pooled: dict[str, ScoredGoal] = {}
        passed: dict[str, tuple[GoalCandidate, float]] = {}    # for the re-ranker: candidate, scorer logit
        rerank = self.reranker is not None and len(segments) <= RERANK_MAX_SEGMENTS
        for i in range(len(segments)):
            ranked = sorted(zip(names, entity_p[i].tolist(), strict=True), key=lambda x: -x[1])
            chosen = _diverse_top(ranked, words, self.top_entities if i == 0 else PER_SEGMENT, plural)
            candidates = literals_for(chosen, scene)
            if not candidates:
                continue
            with torch.inference_mode():
                goal_vectors = self._vectors(key, [phrase_text("goal", c.phrase) for c in candidates])
                goal_logits = self.scorer.logits(queries[i], goal_vectors, "goal").tolist()
            if rerank:
                ranked_goals = sorted(zip(candidates, goal_logits, strict=True), key=lambda x: -x[1])
                for candidate, logit in ranked_goals[:RERANK_WHOLE if i == 0 else RERANK_PER_SEGMENT]:
                    if candidate.text not in passed or passed[candidate.text][1] < logit:
                        passed[candidate.text] = (candidate, logit)
                continue
            goal_p = torch.sigmoid(torch.tensor(goal_logits)).tolist()
            best = max(goal_p)
            for candidate, p in zip(candidates, goal_p, strict=True):
                # the whole instruction keeps what reaches the threshold; a clause only its best few
                keep = (p >= self.threshold and (i == 0 or p >= best - SEGMENT_MARGIN)) or (i == 0 and p == best)
                if keep and (candidate.text not in pooled or pooled[candidate.text].probability < p):
                    pooled[candidate.text] = ScoredGoal(candidate, p)
        if rerank:
            return self._reranked(instruction, list(passed.values()))
        return list(pooled.values())

    def _reranked(self, instruction: str, passed: list[tuple[GoalCandidate, float]]) -> list[ScoredGoal]:
        """The goals the segments passed that reach the threshold (the best one always), each scored by the
        re-ranker reading it with the whole instruction (mixed with the scorer's logit by RERANK_WEIGHT)."""
        if not passed:
            return []
        phrases = [phrase_text("goal", c.phrase) for c, _ in passed]
        with torch.inference_mode():
            cross = self.reranker.logits([instruction] * len(phrases), phrases)
        scorer = torch.tensor([logit for _, logit in passed])
        p = torch.sigmoid(RERANK_WEIGHT * cross + (1 - RERANK_WEIGHT) * scorer).tolist()
        best = max(p)
        return [ScoredGoal(c, q) for (c, _), q in zip(passed, p, strict=True) if q >= self.threshold or q == best]

    # ---------------------------------------------------------------- answering
    def propose_detailed(self, request: PolicyRequest) -> Proposal:
        scene = scene_entities(request.scene)
        scored = self.score(request.instruction, scene)
        words = {e.name: e.words for e in scene.entities}
        goals = select_goals(scored, request.instruction, words, 0.0)
        answer, kept = self._first_reachable(goals, request)
        answer, restored = self._restored(answer, kept, request)
        text = answer.output.to_text()
        # not the keys of an answer chosen among sampled ones (`candidate_choice.Choice`): there is one answer
        choice = {"scored_goals": len(scored), "goals_feasible": bool(answer.verification.feasible),
                  "goals": [g.candidate.text for g in kept],
                  "probabilities": [round(g.probability, 3) for g in kept],
                  "restored": [str(lit) for lit in restored]}
        return Proposal(text, text, choice=choice)

    def propose(self, request: PolicyRequest) -> str:
        return self.propose_detailed(request).text

    def _first_reachable(self, goals: list[ScoredGoal], request: PolicyRequest) -> tuple[Any, list[ScoredGoal]]:
        """The reference decomposition of `goals` and the goals it is for, the least likely dropped while the
        planner cannot reach them all (at most MAX_DROPS); when none is reachable, that of all of them."""
        first = None
        for drop in range(min(MAX_DROPS, len(goals) - 1) + 1):
            asked = goals[:len(goals) - drop]
            spec = GoalSpec(tuple(g.candidate.literal for g in asked))
            answer = self.reference.answer(PolicyRequest(request.instruction, request.scene, spec, request.seed))
            if answer.verification.feasible:
                return answer, asked
            first = first or (answer, asked)
        assert first is not None
        return first

    def _restored(self, answer: Any, kept: list[ScoredGoal], request: PolicyRequest) -> tuple[Any, list[Literal]]:
        """The answer with `restoring_literals` added as its last goals, when it is feasible, changes something
        only as a means and stays feasible with them; else the answer as it was (and no restoring)."""
        final = answer.verification.final_state
        if not answer.verification.feasible or final is None:
            return answer, []
        asked = [g.candidate.literal for g in kept]
        restore = restoring_literals(state_from_scene(request.scene, self.verifier.domain), final, asked)
        if not restore:
            return answer, []
        spec = GoalSpec(tuple(asked + restore))
        tidy = self.reference.answer(PolicyRequest(request.instruction, request.scene, spec, request.seed))
        return (tidy, restore) if tidy.verification.feasible else (answer, [])


__all__ = ["GoalReaderPolicy", "ScoredGoal", "instruction_segments", "plural_words", "restoring_literals",
           "select_goals"]
