"""Plan execution in the closed loop: observe, run the skill, observe, check the transition.

Why stop at the first failure: the rest of the plan was made for the state this step was
supposed to produce; executing it anyway on a different state is guessing. The report
keeps every step's physics time and wall time so that slow skills are visible.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from planner.atoms import GroundAction
from planner.simulator import Simulator
from skills.base import ExecutionContext
from skills.check import check_transition, observe
from skills.dispatch import run_action


@dataclass
class ActionRecord:
    """What one plan step did: the skill's outcome and the transition check's verdict."""

    action: str
    ok: bool
    reason: str
    check_ok: bool
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    path: list[tuple[float, float]] = field(default_factory=list)


#: Called after every step with its index in the plan, the action and its record (a recorder logs there).
StepHook = Callable[[int, GroundAction, ActionRecord], None]


@dataclass
class ExecutionReport:
    """Per-step records; `executed` counts actions whose skill succeeded, `completed` is True when the whole
    plan ran with every transition check passing."""

    records: list[ActionRecord] = field(default_factory=list)
    executed: int = 0
    completed: bool = False


def execute_plan(ctx: ExecutionContext, plan: list[GroundAction], *, failure_prob: float = 0.0, seed: int = 0,
                 simulator: Simulator | None = None, rng: random.Random | None = None,
                 on_step: StepHook | None = None) -> ExecutionReport:
    """Run `plan` in order, stopping at the first failed skill or failed transition check.

    `failure_prob` makes a step fail (reason "injected failure") before its skill runs,
    drawn from `rng` (default `random.Random(seed)`; an episode passes one generator to
    all its sub-plans), to exercise the failure path reproducibly. `on_step` sees every
    step after it ran, the failed one included.
    """
    sim = simulator or Simulator()
    rng = rng or random.Random(seed)
    report = ExecutionReport()
    for index, action in enumerate(plan):
        record = _run_step(ctx, action, sim, failure_prob > 0.0 and rng.random() < failure_prob)
        report.records.append(record)
        report.executed += record.ok
        if on_step is not None:
            on_step(index, action, record)
        if not (record.ok and record.check_ok):
            return report
    report.completed = True
    return report


def _run_step(ctx: ExecutionContext, action: GroundAction, sim: Simulator, inject_failure: bool) -> ActionRecord:
    """Observe, run the skill (or fail it on purpose), observe again and check the transition."""
    t0 = time.perf_counter()
    if inject_failure:
        return ActionRecord(str(action), False, "injected failure", False, wall_s=time.perf_counter() - t0)
    before = observe(ctx)
    result = run_action(ctx, action)
    if not result.ok:
        return ActionRecord(str(action), False, result.reason, False, sim_time_s=result.sim_time_s,
                            wall_s=time.perf_counter() - t0, path=result.path)
    after = observe(ctx)
    check = check_transition(before, action, after, sim)
    missing = [*check.missing, *([check.error] if check.error else [])]
    return ActionRecord(str(action), True, "", check.ok, missing, check.unexpected, result.sim_time_s,
                        time.perf_counter() - t0, result.path)


__all__ = ["ActionRecord", "ExecutionReport", "StepHook", "execute_plan"]
