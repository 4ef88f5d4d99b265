"""The evaluation harness: a policy over task files, verified, scored and summarised the way the paper's tables are.

Each (task, seed) gets one policy output, verified on the task's scene by the verifier
(planner calls, no physics: the paper's S_feas / S_comp / SR). A record keeps what the
tables and the scalability breakdowns need: category, scores, policy and planning time,
errors, and the task's size features (scene nodes, plan length, instruction words,
abstraction ratio, preconditions per action). `summarise` is a pure function of the
records: per category, mean and standard deviation over seeds of the per-seed mean SR.

Records are made one at a time and handed to a sink as they are made (`RecordWriter` appends each to
records.jsonl, flushed to disk), so an interrupted evaluation keeps what it finished; `read_records` reads such
a file back (a line cut off by a kill is dropped) and `canonical_records` puts a resumed run's records in the
order of an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

from planner.atoms import GroundAction
from planner.domain import Domain
from planner.sexpr import SExpr
from planner.verifier import Verifier
from tgpo_embodied.policy import PolicyError, PolicyRequest, SubgoalPolicy, propose_detailed
from tgpo_embodied.task import BadTask, Task

#: Column order of the paper's tables (tab:main_results, tab:learning_comparison), then our extra suites.
CATEGORY_ORDER = ("easy", "complex", "abstract", "human", "real", "real-dev", "demo", "behavior", "recombined",
                  "example")
#: Record fields that measure time: two runs of one evaluation (one of them resumed) differ only in these.
TIME_FIELDS = ("policy_s", "planning_s", "time_s")
#: Fields `to_dict` derives from the others (written for readers, recomputed when a record is read back).
DERIVED_FIELDS = ("time_s", "abstraction_ratio")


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
    #: Where a learned policy chose among sampled answers (`candidate_choice`): how many answers it had (0: the
    #: greedy one only), which it gave (0: the greedy one) and how many of them the planner found feasible.
    candidates: int = 0
    chosen: int = 0
    feasible_candidates: int = 0

    @property
    def time_s(self) -> float:
        """Planning time as the paper reports it: the policy's and the planner's together."""
        return self.policy_s + self.planning_s

    @property
    def abstraction_ratio(self) -> float:
        """Plan length per instruction word (the paper: 0.76 on average over its data)."""
        return self.plan_length / self.instruction_words if self.instruction_words else 0.0

    @property
    def key(self) -> tuple[str, int]:
        """What identifies a record within one evaluation: a resumed run skips the keys already done."""
        return (self.task_id, self.seed)

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["time_s"] = self.time_s
        data["abstraction_ratio"] = self.abstraction_ratio
        return data

    @classmethod
    def from_dict(cls, data: Any) -> EvalRecord:
        """A record as `to_dict` wrote it; ValueError when `data` is not one (a resumed run evaluates it again)."""
        if not isinstance(data, dict):
            raise ValueError(f"a record must be a JSON object, got {type(data).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names - set(DERIVED_FIELDS)
        if unknown:
            raise ValueError(f"unknown fields {', '.join(sorted(unknown))}")
        for f in fields(cls):
            if f.name in data and not _is_a(data[f.name], str(f.type)):
                raise ValueError(f"{f.name} must be {f.type}, got {type(data[f.name]).__name__}")
        try:
            return cls(**{k: v for k, v in data.items() if k in names})
        except TypeError as err:   # a required field missing
            raise ValueError(str(err)) from None


def _is_a(value: Any, annotation: str) -> bool:
    """Whether a JSON value fits a record field's annotation (a summary of a mistyped record would crash)."""
    if isinstance(value, bool):
        return False
    kinds: dict[str, type | tuple[type, ...]] = {"str": str, "int": int, "float": (int, float)}
    if annotation in kinds:
        return isinstance(value, kinds[annotation])
    item = annotation.removeprefix("list[").removesuffix("]")
    return isinstance(value, list) and all(_is_a(v, item) for v in value)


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
    choice: dict[str, Any] = {}
    request = PolicyRequest(task.instruction, task.scene, task.goal if policy.is_oracle else None, seed=seed)
    try:
        proposal = propose_detailed(policy, request)   # kept: what a learned policy's decoding rules changed
        text, dropped = proposal.text, proposal.dropped
        decoded = proposal.raw if dropped else ""
        choice = proposal.choice or {}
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
                      preconditions_per_action(result.plan, verifier.domain), text, list(dropped), decoded,
                      int(choice.get("candidates", 0)), int(choice.get("chosen", 0)), int(choice.get("feasible", 0)))


def evaluate(tasks: Iterable[Task], policy: SubgoalPolicy, verifier: Verifier, seeds: Sequence[int] = (0,),
             progress: Any | None = None, *, done: Collection[tuple[str, int]] = frozenset(),
             on_record: Callable[[EvalRecord], None] | None = None) -> list[EvalRecord]:
    """Every task under every seed, in order, less the (task id, seed) pairs in `done` (a resumed run's);
    returns the new records. Each one goes to `on_record` as soon as it is made, so that an interruption loses
    at most the record in progress; `progress` gets update(1) per record."""
    records = []
    for task in tasks:
        for seed in seeds:
            if (task.id, seed) in done:
                continue
            record = evaluate_task(task, policy, verifier, seed)
            if on_record is not None:
                on_record(record)
            records.append(record)
            if progress is not None:
                progress.update(1)
    return records


# ---------------------------------------------------------------------- the records file


@dataclass
class RecordLog:
    """What a records file holds: the records that read back, and a note per line that did not."""

    records: list[EvalRecord]
    notes: list[str]


def parse_records(text: str, where: str) -> RecordLog:
    """The records of a records.jsonl text. A line that does not parse is dropped with a note (its pair is
    evaluated again); so is a last line without its newline, which a kill mid-write leaves behind."""
    records: list[EvalRecord] = []
    notes: list[str] = []
    lines = text.split("\n")
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            records.append(EvalRecord.from_dict(json.loads(line)))
        except (ValueError, RecursionError) as err:   # json.JSONDecodeError is a ValueError
            cut = n == len(lines)   # no newline after it: the write of this line never ended
            notes.append(f"{where}:{n}: " + ("cut off mid-write (the run was killed); dropped" if cut
                                             else f"not a record ({_short(str(err))}); dropped"))
    return RecordLog(records, notes)


def read_records(path: str | Path) -> RecordLog:
    """`parse_records` of a file (no records when it is absent); bytes that are not UTF-8 count as a bad line."""
    path = Path(path)
    if not path.exists():
        return RecordLog([], [])
    return parse_records(path.read_text(encoding="utf-8", errors="replace"), str(path))


def _short(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def record_line(record: EvalRecord) -> str:
    """One line of records.jsonl."""
    return json.dumps(record.to_dict()) + "\n"


class RecordWriter:
    """Appends records to a records.jsonl as they are made, each line flushed and synced to disk before the next
    task starts, so that a run killed at any point keeps every record it finished."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.written = 0
        self._file: TextIO | None = None

    def __enter__(self) -> RecordWriter:
        self._file = self.path.open("a", encoding="utf-8")
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def write(self, record: EvalRecord) -> None:
        if self._file is None:
            raise RuntimeError("RecordWriter.write outside its `with` block")
        self._file.write(record_line(record))
        self._file.flush()
        os.fsync(self._file.fileno())
        self.written += 1


def canonical_records(records: Iterable[EvalRecord], tasks: Sequence[Task],
                      seeds: Sequence[int]) -> list[EvalRecord]:
    """The records of this run's (task, seed) pairs in task order, then seed order, the first of each pair: the
    order of an uninterrupted run, whatever order a resumed one made them in. Records of other pairs are left
    out."""
    by_key: dict[tuple[str, int], EvalRecord] = {}
    for record in records:
        by_key.setdefault(record.key, record)
    return [by_key[(t.id, s)] for t in tasks for s in seeds if (t.id, s) in by_key]


def without_times(record: EvalRecord) -> dict[str, Any]:
    """A record's fields less its timings: what must match between a resumed run and an uninterrupted one."""
    return {k: v for k, v in record.to_dict().items() if k not in TIME_FIELDS}


@dataclass(frozen=True)
class CategorySummary:
    """The summary.json entry of one category (field names fixed by the issue)."""

    n: int
    sr_mean: float
    sr_std: float
    feas_mean: float
    comp_mean: float
    #: Policy + planning seconds per task and seed: the mean, and the median the paper's targets are given as.
    time_mean_s: float
    time_median_s: float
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
            time_mean_s=statistics.fmean(r.time_s for r in rows),
            time_median_s=statistics.median(r.time_s for r in rows), seeds=len(seeds))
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
             "| time (s/task, mean / median) | " + " | ".join(
                 f"{summary[c].time_mean_s:.2f} / {summary[c].time_median_s:.2f}" for c in cats) + " |"]
    return "\n".join(lines) + "\n"


def skipped_markdown(skipped: Sequence[BadTask]) -> str:
    """The tasks an evaluation could not use, for summary.md: its numbers are over the others only."""
    if not skipped:
        return ""
    lines = [f"Skipped tasks ({len(skipped)}, not in the numbers above)", ""]
    lines += [f"- {_md(bad.where)}: {_md(bad.problem)}" for bad in skipped]
    return "\n".join(lines) + "\n"


def _md(text: str) -> str:
    """One line of markdown text: newlines and table bars of a hostile file's message cannot break the layout."""
    return " ".join(text.split()).replace("|", "\\|")


__all__ = ["CATEGORY_ORDER", "DERIVED_FIELDS", "TIME_FIELDS", "CategorySummary", "EvalRecord", "RecordLog",
           "RecordWriter", "canonical_records", "evaluate", "evaluate_task", "parse_records", "precondition_atoms",
           "preconditions_per_action", "read_records", "record_line", "skipped_markdown", "summarise",
           "summary_markdown", "without_times"]
