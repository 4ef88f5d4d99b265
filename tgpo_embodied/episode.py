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
"""

from __future__ import annotations

import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from planner.atoms import GroundAction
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
from tgpo_embodied.task import Task, write_json_atomic

DEFAULT_MAX_REPLANS = 5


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
    parsed: bool = False
    errors: list[str] = field(default_factory=list)
    subgoals: list[SubgoalLog] = field(default_factory=list)
    actions: list[ActionLog] = field(default_factory=list)
    replans: int = 0
    s_feas: float = 0.0
    s_comp: float = 0.0
    sr: float = 0.0
    goal_met: list[bool] = field(default_factory=list)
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
                settle_s: float = 1.0, progress: Any | None = None) -> EpisodeReport:
    """Run one task in a freshly built house; see the module docstring. Never raises for a bad policy output.

    `recorder` is a `viz.EpisodeRecorder` (or None); `progress` an optional tqdm-like bar
    that gets `update(1)` per action.
    """
    start = time.perf_counter()
    report = EpisodeReport(task.id, task.category, task.instruction, policy.name, policy.is_oracle,
                           failure_prob=failure_prob, seed=seed, unsupported=list(task.unsupported))
    rng = random.Random(seed)
    with open_house(task.scene, settle_s=settle_s, seed=seed, reserve=reserve_from_goal(task.goal, task.scene)) as ctx:
        state = observe(ctx)
        graph = _observed_graph(ctx)
        if recorder is not None:
            recorder.set_step(0, 0.0)
            recorder.log_house(ctx.world, ctx.world.layout)
            recorder.log_scene_graph(graph)
            recorder.log_robot(ctx.robot)
            recorder.log_cameras(ctx.world, ctx.robot)
        t0 = time.perf_counter()
        try:
            # only an oracle is given the goal; a learned policy sees the instruction and the observed scene
            request = PolicyRequest(task.instruction, graph, task.goal if policy.is_oracle else None)
            proposal = propose_detailed(policy, request)   # kept: what a learned policy's decoding rules changed
            report.policy_output, report.dropped_subgoals = proposal.text, list(proposal.dropped)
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
            _run_subgoals(ctx, output.subgoals, report, verifier, rng, max_replans, recorder, progress)
        final = observe(ctx)
        report.goal_met = task.goal.met(final.atoms)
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


def _observed_graph(ctx: ExecutionContext) -> SceneGraph:
    """The scene graph the policy sees: extracted from the physics world, never the input file."""
    ctx.sync(None)
    return extract_scene_graph(ctx.world)


def _run_subgoals(ctx: ExecutionContext, subgoals: Any, report: EpisodeReport, verifier: Verifier, rng: random.Random,
                  max_replans: int, recorder: Any | None, progress: Any | None) -> None:
    """Plan and execute each subgoal from the observed state; replan on failure until the budget is spent."""
    sim_clock = 0.0
    for sub, log in zip(subgoals, report.subgoals, strict=True):
        while True:
            log.attempts += 1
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

            def on_step(i: int, action: GroundAction, record: ActionRecord, sub_index: int = sub.index,
                        attempt: int = attempt) -> None:
                nonlocal sim_clock
                sim_clock += record.sim_time_s
                entry = ActionLog(**vars(record), index=len(report.actions), subgoal=sub_index, attempt=attempt)
                report.actions.append(entry)
                if progress is not None:
                    progress.update(1)
                if recorder is not None:
                    recorder.set_step(entry.index + 1, sim_clock)
                    if record.path:
                        recorder.log_path(record.path, label=record.action)
                    recorder.log_state(ctx.world)
                    recorder.log_robot(ctx.robot)
                    recorder.log_cameras(ctx.world, ctx.robot)
                    recorder.log_record(entry.index + 1, record, sim_clock)

            actions = [GroundAction.parse(a) for a in result.plan]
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


__all__ = ["DEFAULT_MAX_REPLANS", "ActionLog", "EpisodeReport", "SubgoalLog", "run_episode", "write_report"]
