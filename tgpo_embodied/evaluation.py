"""The evaluation harness: a policy over task files, verified, scored and summarised the way the paper's tables are.

Each (task, seed) gets one policy output, verified on the task's scene by the verifier
(planner calls, no physics: the paper's S_feas / S_comp / SR). A record keeps what the
tables and the scalability breakdowns need: category, scores, policy and planning time,
errors, and the task's size features (scene nodes, plan length, instruction words,
abstraction ratio, preconditions per action). `summarise` is a pure function of the
records: per category, mean and standard deviation over seeds of the per-seed mean SR.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from planner.atoms import GroundAction
from planner.domain import Domain
from planner.sexpr import SExpr
from planner.verifier import Verifier
from tgpo_embodied.policy import PolicyError, PolicyRequest, SubgoalPolicy, propose_detailed
from tgpo_embodied.task import Task

#: Column order of the paper's tables (tab:main_results, tab:learning_comparison), then our extra suites.
CATEGORY_ORDER = ("easy", "complex", "abstract", "human", "real", "behavior", "recombined", "example")


@dataclass
class EvalRecord:
    """One policy output on one task with one seed, verified."""

    task_id: str
    category: str
    seed: int
    s_feas: float
    s_comp: float
    sr: float
    policy_s: float
    planning_s: float
    errors: list[str] = field(default_factory=list)
    plan_length: int = 0
    scene_nodes: int = 0
    instruction_words: int = 0
    preconditions_per_action: float = 0.0
    #: The policy's output text, kept so that a failure can be read next to its score.
    output: str = ""
    #: Entries (1-based, of the decoded text) a learned policy dropped as repeats of earlier subgoals
    #: (`repeated_subgoals`), and the decoded text when it dropped any.
    dropped_subgoals: list[int] = field(default_factory=list)
    decoded_output: str = ""

    @property
    def time_s(self) -> float:
        """Planning time as the paper reports it: the policy's and the planner's together."""
        return self.policy_s + self.planning_s

    @property
    def abstraction_ratio(self) -> float:
        """Plan length per instruction word (the paper: 0.76 on average over its data)."""
        return self.plan_length / self.instruction_words if self.instruction_words else 0.0

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["time_s"] = self.time_s
        data["abstraction_ratio"] = self.abstraction_ratio
        return data


def precondition_atoms(expr: SExpr) -> int:
    """How many predicate atoms a precondition tests (the paper's constraint complexity counts them)."""
    if isinstance(expr, str) or not expr:
        return 0
    head = expr[0]
    if head in ("and", "or", "not", "imply"):
        return sum(precondition_atoms(e) for e in expr[1:])
    if head in ("exists", "forall"):
        return precondition_atoms(expr[2]) if len(expr) > 2 else 0
    return 1   # a predicate atom or an equality


def preconditions_per_action(plan: Sequence[str], domain: Domain) -> float:
    """Mean precondition atoms over the plan's actions (0 for an empty plan)."""
    sizes = []
    for text in plan:
        schema = domain.actions.get(GroundAction.parse(text).name)
        if schema is not None:
            sizes.append(precondition_atoms(schema.precondition))
    return statistics.fmean(sizes) if sizes else 0.0


def evaluate_task(task: Task, policy: SubgoalPolicy, verifier: Verifier, seed: int) -> EvalRecord:
    """One verified output; a policy error or a malformed output scores 0 with the reason, never raises."""
    t0 = time.perf_counter()
    errors: list[str] = []
    dropped: tuple[int, ...] = ()
    decoded = ""
    request = PolicyRequest(task.instruction, task.scene, task.goal if policy.is_oracle else None, seed=seed)
    try:
        proposal = propose_detailed(policy, request)   # kept: what a learned policy's decoding rules changed
        text, dropped = proposal.text, proposal.dropped
        decoded = proposal.raw if dropped else ""
    except PolicyError as err:
        text, errors = "", [f"policy: {err}"]
    policy_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    result = verifier.verify(task.scene, text, task.goal)
    planning_s = time.perf_counter() - t1
    s_feas = result.r_feas
    s_comp = result.r_comp if result.r_comp is not None else 0.0
    nodes = len(task.scene.rooms) + len(task.scene.furnitures) + len(task.scene.objects)
    return EvalRecord(task.id, task.category, seed, s_feas, s_comp, s_feas * s_comp, policy_s, planning_s,
                      errors + list(result.errors), len(result.plan), nodes, len(task.instruction.split()),
                      preconditions_per_action(result.plan, verifier.domain), text, list(dropped), decoded)


def evaluate(tasks: Iterable[Task], policy: SubgoalPolicy, verifier: Verifier, seeds: Sequence[int] = (0,),
             progress: Any | None = None) -> list[EvalRecord]:
    """Every task under every seed, in order; `progress` gets update(1) per record."""
    records = []
    for task in tasks:
        for seed in seeds:
            records.append(evaluate_task(task, policy, verifier, seed))
            if progress is not None:
                progress.update(1)
    return records


@dataclass(frozen=True)
class CategorySummary:
    """The summary.json entry of one category (field names fixed by the issue)."""

    n: int
    sr_mean: float
    sr_std: float
    feas_mean: float
    comp_mean: float
    time_mean_s: float
    seeds: int


def summarise(records: Sequence[EvalRecord]) -> dict[str, CategorySummary]:
    """Per category: n tasks, SR mean ± std over seeds (of each seed's mean), feasibility, completion, time."""
    out: dict[str, CategorySummary] = {}
    categories = sorted({r.category for r in records}, key=_category_key)
    for category in categories:
        rows = [r for r in records if r.category == category]
        seeds = sorted({r.seed for r in rows})
        per_seed = [statistics.fmean(r.sr for r in rows if r.seed == s) for s in seeds]
        out[category] = CategorySummary(
            n=len({r.task_id for r in rows}), sr_mean=statistics.fmean(per_seed),
            sr_std=statistics.pstdev(per_seed) if len(per_seed) > 1 else 0.0,
            feas_mean=statistics.fmean(r.s_feas for r in rows), comp_mean=statistics.fmean(r.s_comp for r in rows),
            time_mean_s=statistics.fmean(r.time_s for r in rows), seeds=len(seeds))
    return out


def _category_key(category: str) -> tuple[int, str]:
    return (CATEGORY_ORDER.index(category) if category in CATEGORY_ORDER else len(CATEGORY_ORDER), category)


def summary_markdown(policy_name: str, summary: dict[str, CategorySummary]) -> str:
    """The table in the paper's layout: one row per policy, SR (%) mean ± std per category, then feasibility."""
    cats = list(summary)
    head = "| Policy | " + " | ".join(c.capitalize() for c in cats) + " |"
    rule = "|---|" + "---|" * len(cats)
    sr = f"| {policy_name} | " + " | ".join(
        f"{100 * summary[c].sr_mean:.1f} ± {100 * summary[c].sr_std:.1f}" for c in cats) + " |"
    lines = ["SR (%), mean ± std over seeds", "", head, rule, sr, "",
             "| | " + " | ".join(c.capitalize() for c in cats) + " |", rule,
             "| n tasks | " + " | ".join(str(summary[c].n) for c in cats) + " |",
             "| S_feas (%) | " + " | ".join(f"{100 * summary[c].feas_mean:.1f}" for c in cats) + " |",
             "| S_comp (%) | " + " | ".join(f"{100 * summary[c].comp_mean:.1f}" for c in cats) + " |",
             "| time (s) | " + " | ".join(f"{summary[c].time_mean_s:.2f}" for c in cats) + " |"]
    return "\n".join(lines) + "\n"


__all__ = ["CATEGORY_ORDER", "CategorySummary", "EvalRecord", "evaluate", "evaluate_task", "precondition_atoms",
           "preconditions_per_action", "summarise", "summary_markdown"]
