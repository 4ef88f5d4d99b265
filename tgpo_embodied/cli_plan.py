"""`tgpo plan`: one instruction over one scene, through a policy, verified by the planner; prints the
decomposition trace, the grounded subgoals, each subgoal's verification and the whole plan.

Policies: a checkpoint directory (the learned policy; it sees only the instruction and the scene), or
`reference` (the oracle, which needs the task's goal specification, `--goal`). The default is the shipped
checkpoint `checkpoints/tgpo-tiny-prior` (looked up in the working directory, then next to the package).
Exit 0 when it ran (whatever the verdict), 2 on unusable input.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from tgpo_embodied.cli_base import (
    EXIT_OK,
    UsageError,
    add_llm_options,
    add_relevance_option,
    llm_settings,
    load_scene_graph,
    positive_float,
    positive_int,
    resolve_policy,
    say,
)
from tgpo_embodied.policy.choice import DEFAULT_CHECKPOINT, default_checkpoint


def cmd_plan(args: argparse.Namespace) -> int:
    from planner.goals import GoalSpec, GoalSpecError
    from planner.policy_output import parse_policy_output
    from planner.state import object_types
    from planner.verifier import Verifier
    from tgpo_embodied.cli import _print_verification
    from tgpo_embodied.policy import PolicyError, PolicyRequest, propose_detailed

    if not args.instruction.strip():
        raise UsageError("--instruction is empty")
    if args.goal and args.policy != "reference":
        raise UsageError("--goal is for the reference (oracle) policy only: a learned policy sees just the "
                         "instruction and the scene (score an output against a goal with 'tgpo verify')")
    if args.policy == "reference" and not args.goal:
        raise UsageError("--policy reference is an oracle and needs the task's goal specification: --goal GOAL.json")
    graph = load_scene_graph(args.scene)
    goal = None
    if args.goal:
        try:
            goal = GoalSpec.load(args.goal, object_types=object_types(graph))
        except GoalSpecError as e:
            raise UsageError(f"goal {args.goal}: {e}") from None
    with Verifier(time_limit_s=args.time_limit) as verifier:
        policy: Any = resolve_policy(args.policy, verifier, max_new_tokens=args.max_new_tokens,
                                     relevance_weight=args.relevance_weight, samples=args.samples,
                                     sample_temperature=args.sample_temperature, llm=llm_settings(args))
        t0 = time.perf_counter()
        request = PolicyRequest(instruction=args.instruction, scene=graph, goal=goal, seed=args.seed)
        try:
            proposal = propose_detailed(policy, request)   # shown: what a learned policy's decoding rules changed
            text, dropped = proposal.text, proposal.dropped
        except PolicyError as e:
            raise UsageError(f"policy {policy.name}: {e}") from None
        policy_s = time.perf_counter() - t0
        result = verifier.verify(graph, text, goal)
    if args.json:
        parsed = parse_policy_output(text)
        print(json.dumps({
            "policy": policy.name, "instruction": args.instruction, "scene": args.scene, "policy_s": policy_s,
            "output": text, "dropped_subgoals": list(dropped), "choice": proposal.choice,
            "trace": list(parsed.output.trace) if parsed.output is not None else None,
            "verification": result.to_dict()}, indent=2, default=str))
        return EXIT_OK
    say(f"Policy: {policy.name}  ({policy_s:.2f} s)")
    if dropped:
        say(f"(dropped the decoded subgoals {', '.join(map(str, dropped))}: each repeats an earlier subgoal)")
    if proposal.choice:
        say(choice_line(proposal.choice))
    say()
    say(text.rstrip() if text.strip() else "(empty output)")
    say()
    say("### Verification ###")
    _print_verification(result)
    return EXIT_OK


def choice_line(choice: dict[str, Any]) -> str:
    """How a learned policy chose its answer among sampled ones (or which goals the goal reader read), in one
    line."""
    if "goals" in choice:
        read = ", ".join(f"{g} {p:.2f}" for g, p in zip(choice["goals"], choice["probabilities"], strict=True))
        reach = "" if choice["goals_feasible"] else "; the planner cannot reach them all"
        restored = choice.get("restored") or []
        tidy = f"; and, left as found: {', '.join(restored)}" if restored else ""
        return f"(the goals it read, with their probabilities: {read}{reach}{tidy})"
    if not choice["feasible"]:
        return f"(none of its {choice['candidates']} answers is feasible: it gives its greedy answer)"
    which = "its greedy answer" if choice["chosen"] == 0 else f"sampled answer {choice['chosen']}"
    return (f"(chose {which} of {choice['candidates']}: {choice['feasible']} feasible, {choice['votes']} of them "
            "ask for these goals)")


def add_plan_parser(sub: Any) -> None:
    p = sub.add_parser(
        "plan", help="plan an instruction on a scene with a policy: trace, subgoals, verification, plan",
        description="Ask a subgoal policy for the decomposition trace and grounded subgoals of an instruction "
                    "over a scene graph, verify them subgoal by subgoal with the planner (Fast Downward) and print "
                    "the trace, the subgoals, each one's verdict and the concatenated plan. Exit 0 when it ran "
                    "(whatever the verdict), 2 on unusable input.")
    p.add_argument("--scene", required=True, help="scene graph JSON file")
    p.add_argument("--instruction", required=True, help="the instruction, in quotes")
    p.add_argument("--policy", default=None, metavar="PATH|decoder|reference",
                   help=f"a policy checkpoint directory, 'decoder' (the shipped trace-writing model), or 'reference' "
                        f"(the oracle; needs --goal); default {DEFAULT_CHECKPOINT} (the goal reader) when it exists")
    p.add_argument("--goal", help="goal specification JSON (only for --policy reference)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument("--seed", type=int, default=0, help="request seed (sampling policies; default 0)")
    p.add_argument("--max-new-tokens", type=positive_int, default=768, metavar="N",
                   help="decoding budget of a learned policy, >= 1 (default 768)")
    add_relevance_option(p)
    add_llm_options(p)
    p.add_argument("--time-limit", type=positive_float, default=10.0, metavar="S",
                   help="seconds per planner call, > 0 (default 10)")
    p.set_defaults(func=cmd_plan)


__all__ = ["DEFAULT_CHECKPOINT", "add_plan_parser", "cmd_plan", "default_checkpoint"]
