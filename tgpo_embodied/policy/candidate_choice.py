"""Choosing one answer among several decoded ones: the planner's feasibility, a vote, the encoder's agreement.

A small model's greedy answer is often not its best one: on the real-scene development set one of eight
sampled answers is right for about a third of the tasks whose greedy answer is wrong. What tells them apart
without the goal specification (which a policy never reads):

1. the planner: an answer one of whose subgoals cannot be reached, or that does not parse, is out, whatever
   else it says (a robot could not carry it out);
2. agreement among the feasible answers: each votes for the set of goal atoms it asks for, and the set most
   answers ask for wins (self-consistency: the answer the model reaches by most paths);
3. a tie is broken by the frozen MiniLM encoder: the cosine similarity between the instruction and a plain
   reading of the answer's goals ("give me the soda can", "turn on the table lamp"; `goal_phrase`); a tie there
   goes to the earlier candidate, the greedy one first.

When no candidate is feasible the first (greedy) one is the answer, as without the choice. The functions here
are pure; the policy (`learned.LearnedPolicy`, `samples`) decodes the candidates and asks the verifier.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

#: How each goal predicate reads, with the arguments' type words ({0}, {1}: the atom's first and second
#: object after the agent or person); written for this module, not taken from any task template.
GOAL_PHRASES = {
    "p_holding": "give me the {1}",
    "holding": "pick up the {1}",
    "item_on_surface": "put the {0} on the {1}",
    "item_in_receptacle": "put the {0} in the {1}",
    "next_to": "put the {0} next to the {1}",
    "is_open": "open the {0}",
    "is_clean": "clean the {0}",
    "is_filled": "fill the {0}",
    "is_powered_on": "turn on the {0}",
    "is_light_on": "light the {0}",
    "is_heated": "heat the {0}",
    "agent_at": "go to the {1}",
    "person_at": "take me to the {1}",
}
NEGATED_GOAL_PHRASES = {
    "is_open": "close the {0}",
    "is_powered_on": "turn off the {0}",
    "is_light_on": "put out the {0}",
    "holding": "put down the {1}",
}


@dataclass(frozen=True)
class Candidate:
    """One decoded answer as the choice sees it (its text stays with the caller, in the same order)."""

    #: It parsed and the planner reached every subgoal from the state the earlier ones left.
    feasible: bool
    #: The goal atoms of its subgoals, in order (empty when it did not parse).
    goals: tuple[str, ...] = ()


@dataclass(frozen=True)
class Choice:
    """Which candidate was chosen and why, for the reports."""

    index: int
    candidates: int
    feasible: int
    #: How many feasible candidates ask for the chosen goal set (0 when none is feasible).
    votes: int
    #: The encoder's similarity of the chosen answer to the instruction (None when not computed).
    similarity: float | None = None

    def to_dict(self) -> dict[str, object]:
        return {"chosen": self.index, "candidates": self.candidates, "feasible": self.feasible,
                "votes": self.votes, "similarity": self.similarity}


def type_words(name: str) -> str:
    """The words of an object's type: `table_lamp_39` → `table lamp`."""
    return " ".join(part for part in name.split("_") if part and not part.isdigit())


def goal_phrase(atom: str) -> str:
    """A plain reading of one goal atom: `(p_holding person_0 soda_can_60)` → `give me the soda can`."""
    text = atom.strip()
    negated = text.startswith("(not ")
    if negated:
        text = text[len("(not "):-1].strip()
    parts = text.strip("()").split()
    if not parts:
        return ""
    predicate, args = parts[0], [type_words(a) for a in parts[1:]]
    template = (NEGATED_GOAL_PHRASES if negated else GOAL_PHRASES).get(predicate)
    if template is None:
        return " ".join([("not " if negated else "") + predicate.replace("_", " "), *args])
    return " ".join(template.format(*args, "", "").split())   # a missing argument reads as nothing


def answer_reading(goals: Sequence[str]) -> str:
    """A plain reading of an answer's goals, in order, each once; a pick-up followed by where the object goes
    reads as the placement only (the pick-up is a means), an answer of pick-ups alone as its pick-ups."""
    phrases = [goal_phrase(g) for g in goals if not g.startswith("(holding ")]
    if not phrases:
        phrases = [goal_phrase(g) for g in goals]
    return ", ".join(dict.fromkeys(p for p in phrases if p))


def goal_set(candidate: Candidate) -> tuple[str, ...]:
    """What a candidate votes for: its goal atoms as a set (order and repeats do not make another answer)."""
    return tuple(sorted(set(candidate.goals)))


def needs_similarity(candidates: Sequence[Candidate]) -> list[int]:
    """The feasible candidates whose similarity can decide the choice: those in the most-voted goal sets."""
    feasible = [i for i, c in enumerate(candidates) if c.feasible]
    if not feasible:
        return []
    votes = Counter(goal_set(candidates[i]) for i in feasible)
    top = max(votes.values())
    tied = {s for s, n in votes.items() if n == top}
    return [i for i in feasible if goal_set(candidates[i]) in tied] if len(tied) > 1 else []


def choose(candidates: Sequence[Candidate], similarities: dict[int, float] | None = None) -> Choice:
    """The chosen candidate (see the module docstring). `similarities`: candidate index → the encoder's
    similarity to the instruction, for the candidates `needs_similarity` names (others are not read)."""
    if not candidates:
        raise ValueError("no candidates to choose from")
    feasible = [i for i, c in enumerate(candidates) if c.feasible]
    if not feasible:
        return Choice(index=0, candidates=len(candidates), feasible=0, votes=0)
    votes = Counter(goal_set(candidates[i]) for i in feasible)
    sims = similarities or {}

    def rank(i: int) -> tuple[int, float, int]:
        return votes[goal_set(candidates[i])], sims.get(i, float("-inf")), -i

    best = max(feasible, key=rank)
    return Choice(index=best, candidates=len(candidates), feasible=len(feasible),
                  votes=votes[goal_set(candidates[best])], similarity=sims.get(best))


__all__ = ["GOAL_PHRASES", "NEGATED_GOAL_PHRASES", "Candidate", "Choice", "answer_reading", "choose", "goal_phrase",
           "goal_set", "needs_similarity", "type_words"]
