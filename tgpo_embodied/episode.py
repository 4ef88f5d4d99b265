"""The episode runner: instruction → policy → per-subgoal planning → skills with checks → replanning → completion.

This is the project's main job (`tgpo episode`). The planner never sees the input file's
graph: the house is built from it, and every observation is extracted from the physics
state. For each subgoal the runner observes, solves (Construct + Fast Downward through the
verifier), and executes the sub-plan skill by skill with state-transition checks. When a
skill fails or a check disagrees, it observes again and replans the current and remaining
subgoals from what the world shows, within a budget of replans. Completion is judged on
the last observation against the task's goal specification.

S_feas is 1 when every subgoal was solved by the planner and its sub-plan executed (within
the replan budget); S_comp is the fraction of goal conditions met at the end; SR = S_feas · S_comp.

Where the results go (`tgpo episode`): each run gets a new folder
`runs/episode-<safe task id>/<UTC timestamp>[-N]/` (`new_run_folder`), so that runs of the same
task never overwrite each other, and `runs/episode-<safe task id>/latest` names the newest
(`point_latest`). A task id comes from a task file and may be anything, so it is mapped to a
safe folder name (`safe_folder_name`) and every folder is checked to lie inside the runs folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import os
import random
import re
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from planner.atoms import Atom, GroundAction
from planner.goals import GoalSpec, condition_to_json, holds
from planner.policy_output import parse_policy_output
from planner.verifier import Verifier
from scenes.extract import extract_scene_graph
from scenes.graph import SceneGraph
from skills.base import ExecutionContext
from skills.check import observe
from skills.executor import ActionRecord, execute_plan
from skills.house import open_house, reserve_from_goal
from tgpo_embodied.behavior.actions import export_plan
from tgpo_embodied.policy import PolicyError, PolicyRequest, SubgoalPolicy, propose_detailed
from tgpo_embodied.task import Task, write_json_atomic, write_text_atomic

DEFAULT_MAX_REPLANS = 5
REPORT_NAME = "report.json"
RECORDING_NAME = "episode.rrd"
LATEST_NAME = "latest"
#: `progress(message, subgoals_done, subgoals)`: what the episode is doing now ("subgoal 2 of 5: executing action
#: 3 of 7"), with the subgoals finished and their number (0 until the policy has answered).
EpisodeProgress = Callable[[str, int, int], None]


@dataclass(kw_only=True)
class ActionLog(ActionRecord):
    """One executed (or attempted) action: the executor's record, with the subgoal and attempt it belonged to."""

    index: int
    subgoal: int
    attempt: int


@dataclass
class SubgoalLog:
    """One subgoal: its goal, every planning attempt's status, the plan executed last, and how it ended."""

    index: int
    description: str
    goal: list[str]
    related: list[str]
    status: str = "skipped"        # done | satisfied | infeasible | execution_failed | skipped
    reason: str = ""
    attempts: int = 0
    plans: list[list[str]] = field(default_factory=list)
    planning_s: float = 0.0


@dataclass
class GoalCheck:
    """One top-level condition of the task's goal, in the goal file's JSON form (an atom string, or an
    `{"any-of": [...]}` / `{"all-of": [...]}` group), and whether the last observation met it: a reader of
    report.json sees which condition failed without opening the goal file."""

    condition: Any
    met: bool


def check_goal(goal: GoalSpec, atoms: frozenset[Atom] | set[Atom]) -> list[GoalCheck]:
    """Each top-level condition of `goal` with its verdict on `atoms`, in the goal's order."""
    return [GoalCheck(condition_to_json(c), holds(c, atoms)) for c in goal.conditions]


@dataclass
class EpisodeReport:
    """Everything an episode did; `to_dict` is the JSON written next to the recording."""

    task_id: str
    category: str
    instruction: str
    policy: str
    oracle: bool
    policy_output: str = ""
    #: Entries of the decoded text a learned policy dropped as repeats of earlier subgoals (`repeated_subgoals`).
    dropped_subgoals: list[int] = field(default_factory=list)
    #: Where a learned policy chose its answer among sampled ones (`candidate_choice.Choice.to_dict`), else None.
    policy_choice: dict[str, Any] | None = None
    parsed: bool = False
    errors: list[str] = field(default_factory=list)
    subgoals: list[SubgoalLog] = field(default_factory=list)
    actions: list[ActionLog] = field(default_factory=list)
    replans: int = 0
    s_feas: float = 0.0
    s_comp: float = 0.0
    sr: float = 0.0
    goal: list[GoalCheck] = field(default_factory=list)
    policy_s: float = 0.0
    planning_s: float = 0.0
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    failure_prob: float = 0.0
    seed: int = 0
    recording: str | None = None
    unsupported: list[str] = field(default_factory=list)

    @property
    def plan(self) -> list[str]:
        """The actions that ran successfully, in order (the plan the robot really executed)."""
        return [a.action for a in self.actions if a.ok]

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON data, with the executed plan and its BEHAVIOR-1K primitives (paper, tab:action_mapping;
        primitive None where BEHAVIOR has none)."""
        data = asdict(self)
        data["executed_plan"] = self.plan
        steps = export_plan([GroundAction.parse(a) for a in self.plan], strict=False)
        data["behavior_primitives"] = [step.to_json() for step in steps]
        return data


def run_episode(task: Task, policy: SubgoalPolicy, *, verifier: Verifier, failure_prob: float = 0.0,
                seed: int = 0, max_replans: int = DEFAULT_MAX_REPLANS, recorder: Any | None = None,
                settle_s: float = 1.0, progress: EpisodeProgress | None = None) -> EpisodeReport:
    """Run one task in a freshly built house; see the module docstring. Never raises for a bad policy output.

    `recorder` is a `viz.EpisodeRecorder` (or None); `progress` (see `EpisodeProgress`) hears
    what is happening: building the house, decoding, solving subgoal k of n, executing action i
    of m. Both are off (None) by default.
    """
    start = time.perf_counter()
    report = EpisodeReport(task.id, task.category, task.instruction, policy.name, policy.is_oracle,
                           failure_prob=failure_prob, seed=seed, unsupported=list(task.unsupported))
    rng = random.Random(seed)
    tell = progress or _silent
    house_progress = None if progress is None else (
        lambda stage, done, total: tell(f"house: {stage} ({done}/{total})", 0, 0))
    tell("building the house", 0, 0)
    with open_house(task.scene, settle_s=settle_s, seed=seed, reserve=reserve_from_goal(task.goal, task.scene),
                    progress=house_progress) as ctx:
        state = observe(ctx)
        graph = _observed_graph(ctx)
        if recorder is not None:
            recorder.set_step(0, 0.0)
            recorder.log_house(ctx.world, ctx.world.layout)
            recorder.log_scene_graph(graph)
            recorder.log_robot(ctx.robot)
            recorder.log_cameras(ctx.world, ctx.robot)
        tell(f"decoding subgoals ({policy.name})", 0, 0)
        t0 = time.perf_counter()
        try:
            # only an oracle is given the goal; a learned policy sees the instruction and the observed scene
            request = PolicyRequest(task.instruction, graph, task.goal if policy.is_oracle else None)
            proposal = propose_detailed(policy, request)   # kept: what a learned policy's decoding rules changed
            report.policy_output, report.dropped_subgoals = proposal.text, list(proposal.dropped)
            report.policy_choice = proposal.choice
        except PolicyError as err:
            report.errors.append(f"policy: {err}")
        report.policy_s = time.perf_counter() - t0
        domain = verifier.domain
        parsed = parse_policy_output(report.policy_output, predicates=domain.predicates, object_types=state.objects,
                                     is_subtype=domain.is_subtype)
        report.parsed = parsed.ok
        if not parsed.ok or parsed.output is None:
            report.errors.extend(e.message for e in parsed.errors)
        else:
            output = parsed.output
            report.subgoals = [SubgoalLog(s.index, s.description, [str(g) for g in s.goal], list(s.related_objects))
                               for s in output.subgoals]
            if recorder is not None:
                recorder.log_instruction_and_plan(task.instruction, list(output.trace), list(output.subgoals),
                                                  None, title=f"{task.id} — {policy.name}")
            _run_subgoals(ctx, output.subgoals, report, verifier, rng, max_replans, recorder, tell)
        tell("checking the goal", _done(report), len(report.subgoals))
        final = observe(ctx)
        report.goal = check_goal(task.goal, final.atoms)
        report.s_comp = task.goal.completion(final.atoms)
        report.s_feas = 1.0 if report.parsed and all(s.status in ("done", "satisfied") for s in report.subgoals) \
            else 0.0
        report.sr = report.s_feas * report.s_comp
        if recorder is not None:
            recorder.log_instruction_and_plan(task.instruction, list(parsed.output.trace) if parsed.output else [],
                                              list(parsed.output.subgoals) if parsed.output else [], report.plan,
                                              title=f"{task.id} — {policy.name}")
            done = sum(s.status in ("done", "satisfied") for s in report.subgoals)
            recorder.log_scalars(done, report.s_comp, sr=report.sr)
            recorder.log_scene_graph(_observed_graph(ctx))
    report.sim_time_s = sum(a.sim_time_s for a in report.actions)
    report.wall_s = time.perf_counter() - start
    return report


def _silent(message: str, done: int, total: int) -> None:
    """The progress callback of library use: says nothing."""


def _done(report: EpisodeReport) -> int:
    """Subgoals finished so far (done, or already true when planned)."""
    return sum(s.status in ("done", "satisfied") for s in report.subgoals)


def _observed_graph(ctx: ExecutionContext) -> SceneGraph:
    """The scene graph the policy sees: extracted from the physics world, never the input file."""
    ctx.sync(None)
    return extract_scene_graph(ctx.world)


def _run_subgoals(ctx: ExecutionContext, subgoals: Any, report: EpisodeReport, verifier: Verifier, rng: random.Random,
                  max_replans: int, recorder: Any | None, tell: EpisodeProgress) -> None:
    """Plan and execute each subgoal from the observed state; replan on failure until the budget is spent."""
    sim_clock = 0.0
    n = len(report.subgoals)
    for k, (sub, log) in enumerate(zip(subgoals, report.subgoals, strict=True), 1):
        while True:
            log.attempts += 1
            where = f"subgoal {k} of {n}"
            tell(f"{where}: solving" + (f" (attempt {log.attempts})" if log.attempts > 1 else ""), _done(report), n)
            state = observe(ctx)
            t0 = time.perf_counter()
            result, _ = verifier.solve_subgoal(state, sub.goal, sub.related_objects, index=sub.index,
                                               description=sub.description)
            log.planning_s += time.perf_counter() - t0
            report.planning_s += time.perf_counter() - t0
            if not result.ok:
                log.status, log.reason = "infeasible", f"{result.status}: {result.reason}"
                if recorder is not None:
                    recorder.log_text(f"subgoal {sub.index} {sub.description}: {log.reason}", "ERROR")
                _skip_rest(report, log)
                return
            log.plans.append(list(result.plan))
            if not result.plan:
                log.status = "satisfied"
                break
            attempt = log.attempts
            m = len(result.plan)

            def on_step(i: int, action: GroundAction, record: ActionRecord, sub_index: int = sub.index,
                        attempt: int = attempt, where: str = where, m: int = m) -> None:
                nonlocal sim_clock
                sim_clock += record.sim_time_s
                entry = ActionLog(**vars(record), index=len(report.actions), subgoal=sub_index, attempt=attempt)
                report.actions.append(entry)
                if i + 1 < m:
                    tell(f"{where}: executing action {i + 2} of {m}", _done(report), n)
                if recorder is not None:
                    recorder.set_step(entry.index + 1, sim_clock)
                    if record.path:
                        recorder.log_path(record.path, label=record.action)
                    recorder.log_state(ctx.world)
                    recorder.log_robot(ctx.robot)
                    recorder.log_cameras(ctx.world, ctx.robot)
                    recorder.log_record(entry.index + 1, record, sim_clock)

            actions = [GroundAction.parse(a) for a in result.plan]
            tell(f"{where}: executing action 1 of {m}", _done(report), n)
            executed = execute_plan(ctx, actions, failure_prob=report.failure_prob, rng=rng, on_step=on_step)
            if executed.completed:
                log.status = "done"
                break
            failed = executed.records[-1]
            why = failed.reason or f"transition check failed: missing {failed.missing}, unexpected {failed.unexpected}"
            if report.replans >= max_replans:
                log.status, log.reason = "execution_failed", f"{failed.action}: {why} (replan budget spent)"
                _skip_rest(report, log)
                return
            report.replans += 1
            if recorder is not None:
                recorder.log_text(f"replanning subgoal {sub.index} after {failed.action}: {why}", "WARN")


def _skip_rest(report: EpisodeReport, failed: SubgoalLog) -> None:
    for log in report.subgoals:
        if log.index > failed.index and log.status == "skipped":
            log.reason = "an earlier subgoal failed"


def write_report(report: EpisodeReport, path: str | Path) -> None:
    """The episode report as JSON, written atomically."""
    write_json_atomic(path, report.to_dict())


# ---------------------------------------------------------------------- where the results go
class EpisodeOutputError(ValueError):
    """An output folder an episode must not write to (outside the runs folder, or holding another episode)."""


_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")
_LEADING_DOTS = re.compile(r"^\.+")
#: Longest folder name kept from an id (file systems allow 255 bytes; the hash and a timestamp fit after it).
MAX_NAME = 80


def safe_folder_name(task_id: str) -> str:
    """`task_id` as one folder name: characters outside [A-Za-z0-9._-] become `_`, leading dots `_` (never `.`,
    `..` or a hidden folder), at most MAX_NAME of them; when anything changed, a short hash of the real id is added
    so that two ids that map alike still get two folders. A task file may hold any id (`x/../../etc`)."""
    name = _LEADING_DOTS.sub(lambda m: "_" * len(m.group()), _UNSAFE.sub("_", task_id))[:MAX_NAME]
    if name == task_id and name:
        return name
    digest = hashlib.sha256(task_id.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{name or 'task'}-{digest}"


def check_inside(folder: Path, root: Path) -> Path:
    """`folder`, or an EpisodeOutputError when, links resolved, it is not inside `root`."""
    if not folder.resolve().is_relative_to(root.resolve()):
        raise EpisodeOutputError(f"{folder} is outside the runs folder {root}")
    return folder


def new_run_folder(runs: str | Path, task_id: str, *, now: datetime | None = None) -> Path:
    """A new, empty folder `runs/episode-<safe id>/<UTC timestamp>[-N]` for one run of `task_id`.

    Created exclusively (`mkdir` without exist_ok), so two runs in the same second, even concurrent ones, get
    two folders (`-2`, `-3`, ...) and no run overwrites another.
    """
    runs = Path(runs)
    parent = check_inside(runs / f"episode-{safe_folder_name(task_id)}", runs)
    parent.mkdir(parents=True, exist_ok=True)
    stamp = (now or datetime.now(timezone.utc)).strftime("%Y%m%dT%H%M%SZ")
    for n in itertools.count(1):
        folder = parent / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        return check_inside(folder, runs)
    raise AssertionError("unreachable")


def point_latest(folder: Path) -> Path:
    """Make `folder.parent/latest` name `folder`: a relative symlink, replaced atomically (a reader sees the old or
    the new one); where links cannot be made, a text file holding the folder's name."""
    link = folder.parent / LATEST_NAME
    tmp = folder.parent / f".{LATEST_NAME}.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    try:
        os.symlink(folder.name, tmp, target_is_directory=True)
        os.replace(tmp, link)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        write_text_atomic(link, [folder.name, "\n"])
    return link


def check_out_folder(out: Path) -> Path:
    """`out` for `--out`: refused when it already holds an episode (its report or recording), which this run
    would overwrite; an empty or new folder, or one of other files, is used as it is."""
    held = [name for name in (REPORT_NAME, RECORDING_NAME) if (out / name).exists()]
    if held:
        raise EpisodeOutputError(f"--out {out} already holds an episode ({', '.join(held)}): give a new or empty "
                                 "folder, or leave out --out for a new folder under runs/")
    return out


__all__ = ["DEFAULT_MAX_REPLANS", "LATEST_NAME", "RECORDING_NAME", "REPORT_NAME", "ActionLog", "EpisodeOutputError",
           "EpisodeProgress", "EpisodeReport", "SubgoalLog", "check_inside", "check_out_folder", "new_run_folder",
           "point_latest", "run_episode", "safe_folder_name", "write_report"]
