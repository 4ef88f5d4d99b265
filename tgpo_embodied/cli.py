"""The `tgpo` command line.

Exit codes: 0 when a command ran (whatever the verdict), 2 on unusable input (a scene
that does not read, a missing file, an invalid goal specification, an option out of range),
with the error on one line of stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict
from typing import TYPE_CHECKING

from scenes.graph import SceneGraphError
from tgpo_embodied.cli_base import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    ArgumentParser,
    StageBar,
    UsageError,
    bounded_float,
    load_scene_graph,
    one_line,
    positive_float,
    printable,
    probability,
    read_text,
    say,
    scene_path,
)
from tgpo_embodied.cli_data import add_data_parser
from tgpo_embodied.cli_episode import add_episode_parser
from tgpo_embodied.cli_eval import add_eval_parser
from tgpo_embodied.cli_llm import add_llm_parser
from tgpo_embodied.cli_plan import add_plan_parser
from tgpo_embodied.cli_train import add_train_parser
from tgpo_embodied.llm.client import LLMError

if TYPE_CHECKING:
    from planner.verifier import VerificationResult

#: Simulated seconds a house may settle for: a few seconds is plenty for resting objects, and a huge value
#: (1e9) would step for ever.
MAX_SETTLE_S = 60.0
settle_seconds = bounded_float(0.0, MAX_SETTLE_S)


# ---------------------------------------------------------------------- tgpo verify
def cmd_verify(args: argparse.Namespace) -> int:
    from planner.goals import GoalSpec, GoalSpecError
    from planner.solver import available_engines
    from planner.state import object_types
    from planner.verifier import Verifier

    if args.engine != "fast-downward" and args.engine not in (engines := available_engines()):
        raise UsageError(f"unknown planner engine {args.engine!r}; available: {', '.join(engines)}")
    graph = load_scene_graph(args.scene)
    output_text = read_text(args.output, "policy output")
    goal = None
    if args.goal:
        try:
            goal = GoalSpec.load(args.goal, object_types=object_types(graph))
        except GoalSpecError as e:
            raise UsageError(f"goal {args.goal}: {e}") from None
    with Verifier(engine=args.engine, time_limit_s=args.time_limit) as verifier:
        result = verifier.verify(graph, output_text, goal)
    if args.json:
        print(json.dumps(result.to_dict(include_state=args.final_state), indent=2))
    else:
        _print_verification(result)
    return EXIT_OK


def _print_verification(result: VerificationResult) -> None:
    """The human-readable verification report; every line through `say`, as it echoes the policy's text."""
    if not result.parsed:
        say("Policy output does not parse:")
        for err in result.errors:
            say(f"  - {err}")
    for sub in result.subgoals:
        say(f"[{sub.status:>10}] {sub.index}. {sub.description}  ({sub.time_s * 1000:.0f} ms)")
        say(f"             goal: {', '.join(sub.goal)}")
        if sub.reason:
            say(f"             reason: {sub.reason}")
        for action in sub.plan:
            say(f"               {action}")
    say()
    say(f"Plan ({len(result.plan)} actions):")
    for i, action in enumerate(result.plan, 1):
        say(f"  {i:3d}. {action}")
    r_comp = "n/a (no goal given)" if result.r_comp is None else f"{result.r_comp:.3f}"
    say()
    say(f"feasible: {result.feasible}   R_feas = {result.r_feas:.0f}   R_comp = {r_comp}   "
          f"R = {result.reward:.3f}   ({result.time_s:.2f} s)")


# ---------------------------------------------------------------------- tgpo scene check
def cmd_scene_check(args: argparse.Namespace) -> int:
    from planner.state import unmapped_states
    from scenes.reader import read_scene

    try:
        read = read_scene(scene_path(args.scene))
    except SceneGraphError as e:
        if args.json:
            print(json.dumps({"valid": False, "errors": e.problems, "normalisations": []}, indent=2))
        else:
            say(f"{args.scene}: INVALID ({len(e.problems)} problems)")
            for p in e.problems:
                say(f"  - {p}")
        return EXIT_BAD_INPUT
    graph = read.graph
    unmapped = unmapped_states(graph)
    if args.json:
        print(json.dumps({
            "valid": True, "errors": [],
            "normalisations": [str(n) for n in read.report],
            "unmapped_states": [f"{u.entity}.{u.key}" for u in unmapped],
            "counts": {"rooms": len(graph.rooms), "furnitures": len(graph.furnitures),
                       "objects": len(graph.objects), "links": len(graph.links)},
        }, indent=2))
        return EXIT_OK
    say(f"{args.scene}: valid — {len(graph.rooms)} rooms, {len(graph.furnitures)} furniture, "
        f"{len(graph.objects)} objects, {len(graph.links)} links")
    say(f"Normalisations ({len(read.report)}):")
    for n in read.report:
        say(f"  - {n}")
    if unmapped:
        say(f"State keys with no predicate in the domain, ignored by the planner ({len(unmapped)}):")
        for u in unmapped:
            say(f"  - {u.entity}: {u.key}")
    return EXIT_OK


# ---------------------------------------------------------------------- tgpo sim check
def cmd_sim_check(args: argparse.Namespace) -> int:
    """Build the scene in PyBullet, settle it, read the graph back and diff it with the input.

    A disagreement is a finding, not a failure to run: exit 0 whatever the differences.
    """
    import time

    graph = load_scene_graph(args.scene)
    # Imported only now so that bad input is reported without loading PyBullet.
    from scenes.extract import diff_scene_graphs, extract_scene_graph
    from scenes.layout import plan_layout
    from scenes.world import build_world

    t0 = time.perf_counter()
    layout = plan_layout(graph)
    layout_s = time.perf_counter() - t0
    with StageBar(disable=args.json) as bar, build_world(graph, layout, settle_s=args.settle, progress=bar) as world:
        bar("extracting the scene graph", 0, 1)
        t1 = time.perf_counter()
        extracted = extract_scene_graph(world)
        extract_s = time.perf_counter() - t1
        timings = world.timings
        report = list(world.build_report)
    differences = diff_scene_graphs(graph, extracted)
    counts = {"rooms": len(graph.rooms), "furnitures": len(graph.furnitures), "objects": len(graph.objects),
              "links": len(graph.links), "walls": len(layout.walls), "doors": sum(
                  1 for f in layout.furniture.values() if f.door is not None)}
    if args.json:
        print(json.dumps({
            "scene": args.scene, "counts": counts, "layout_s": layout_s, "build_s": timings.build_s,
            "settle_s": timings.settle_s, "extract_s": extract_s, "build_report": report,
            "differences": differences, "round_trip": not differences,
        }, indent=2))
        return EXIT_OK
    say(f"{args.scene}: {counts['rooms']} rooms, {counts['furnitures']} furniture ({counts['doors']} with doors), "
        f"{counts['objects']} objects, {counts['walls']} walls")
    say(f"Timings: layout {layout_s:.2f} s, build {timings.build_s:.2f} s, settle {timings.settle_s:.2f} s "
        f"({args.settle:g} s simulated), extract {extract_s:.2f} s")
    say(f"Build report ({len(report)}):")
    for line in report:
        say(f"  - {line}")
    say(f"Differences between the scene and the extracted graph ({len(differences)}):")
    for line in differences:
        say(f"  - {line}")
    print("round trip: exact" if not differences else "round trip: DIFFERS")
    return EXIT_OK


def read_plan(path: str) -> list:
    """Actions, one per line, as `tgpo verify` prints them (`(navigate agent_0 a b)`, optionally numbered).

    Blank lines and `;` or `#` comments are skipped; any other unreadable line is unusable input.
    """
    from planner.atoms import GroundAction

    actions = []
    for number, line in enumerate(read_text(path, "plan").splitlines(), 1):
        text = line.strip()
        if not text or text.startswith((";", "#")):
            continue
        head, _, rest = text.partition(". ")
        if head.isdigit() and rest:
            text = rest.strip()
        try:
            actions.append(GroundAction.parse(text))
        except ValueError:
            raise UsageError(f"plan {path}, line {number}: not an action: {line.strip()[:80]!r}") from None
    return actions


def cmd_sim_run(args: argparse.Namespace) -> int:
    """Execute a plan in the simulated house, checking every state transition; exit 0 whatever the outcome."""
    import time

    graph = load_scene_graph(args.scene)
    plan = read_plan(args.plan)
    from skills.executor import execute_plan
    from skills.house import open_house

    t0 = time.perf_counter()
    with StageBar(disable=args.json) as bar, open_house(graph, settle_s=args.settle, progress=bar) as ctx:
        bar.close()
        build_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        report = execute_plan(ctx, plan, failure_prob=args.failure_prob, seed=args.seed)
        run_s = time.perf_counter() - t1
    if args.json:
        print(json.dumps({
            "scene": args.scene, "plan": args.plan, "actions": [asdict(r) for r in report.records],
            "executed": report.executed, "completed": report.completed, "planned": len(plan),
            "build_s": build_s, "run_s": run_s,
        }, indent=2))
        return EXIT_OK
    for i, r in enumerate(report.records, 1):
        status = "ok" if r.ok and r.check_ok else ("CHECK" if r.ok else "FAIL")
        say(f"{i:3d}. [{status:>5}] {r.action}  ({r.sim_time_s:.1f} s simulated, {r.wall_s * 1000:.0f} ms)")
        if r.reason:
            say(f"            reason: {r.reason}")
        if r.missing:
            say(f"            expected but not observed: {', '.join(r.missing)}")
        if r.unexpected:
            say(f"            observed but not expected: {', '.join(r.unexpected)}")
    print()
    print(f"executed {report.executed} of {len(plan)} actions; completed: {report.completed} "
          f"(build {build_s:.2f} s, run {run_s:.2f} s)")
    return EXIT_OK


# ---------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="tgpo", description="tgpo-embodied: household instructions to verified robot plans.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("verify", help="verify a policy output on a scene: subgoal feasibility, plan, reward",
                       description="Parse a policy output (decomposition trace + subgoal grounding), solve "
                                   "each subgoal incrementally with the planner and report the plan and "
                                   "R = R_feas * R_comp.")
    p.add_argument("--scene", required=True, help="scene graph JSON file")
    p.add_argument("--output", required=True, help="policy output text file")
    p.add_argument("--goal", help="goal specification JSON (for R_comp); without it R = R_feas")
    p.add_argument("--engine", default="fast-downward",
                   help="planner: fast-downward (default, fast in-process path) or any unified-planning "
                        "one-shot engine name; 'up:NAME' forces the unified-planning path")
    p.add_argument("--time-limit", type=positive_float, default=10.0, metavar="S",
                   help="seconds per planner call, > 0 (default 10)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument("--final-state", action="store_true", help="with --json, include the final state's atoms")
    p.set_defaults(func=cmd_verify)

    scene = sub.add_parser("scene", help="scene-graph tools", description="Scene-graph tools.")
    scene_sub = scene.add_subparsers(dest="scene_command", required=True, metavar="COMMAND")
    c = scene_sub.add_parser("check", help="read and validate a scene graph; list what was normalised",
                             description="Read a scene graph, report every normalisation applied to it "
                                         "and every validation problem. Exit 2 when it is invalid.")
    c.add_argument("scene", help="scene graph JSON file")
    c.add_argument("--json", action="store_true", help="print a JSON object")
    c.set_defaults(func=cmd_scene_check)

    sim = sub.add_parser("sim", help="PyBullet simulation tools", description="PyBullet simulation tools.")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True, metavar="COMMAND")
    c = sim_sub.add_parser("check", help="build a scene in PyBullet, settle it and diff the extracted graph",
                           description="Plan a layout for a scene graph, build it headless in PyBullet, let it "
                                       "settle, read the scene graph back from the physics state and list "
                                       "every difference from the input, with the build report (objects that "
                                       "fell, float or interpenetrate) and timings. Exit 0 when it ran, 2 on "
                                       "unusable input.")
    c.add_argument("scene", help="scene graph JSON file")
    c.add_argument("--json", action="store_true", help="print a JSON object")
    c.add_argument("--settle", type=settle_seconds, default=1.0, metavar="S",
                   help=f"seconds of simulated time to settle before checking, 0 to {MAX_SETTLE_S:g} (default 1); "
                        "a large house shows its progress on stderr")
    c.set_defaults(func=cmd_sim_check)
    r = sim_sub.add_parser("run", help="execute a plan in the simulated house with state-transition checks",
                           description="Build the scene in PyBullet, put the robot at the agent's location and "
                                       "execute the plan action by action through the skills. After each "
                                       "action the scene graph is extracted and compared with the action's "
                                       "PDDL effects; execution stops at the first failed skill or check. "
                                       "Exit 0 when it ran, 2 on unusable input.")
    r.add_argument("--scene", required=True, help="scene graph JSON file")
    r.add_argument("--plan", required=True, help="plan file: one action per line, as `tgpo verify` prints them")
    r.add_argument("--json", action="store_true", help="print a JSON object")
    r.add_argument("--failure-prob", type=probability, default=0.0, metavar="P",
                   help="make each action fail with probability P in [0, 1] (seeded), to exercise recovery")
    r.add_argument("--seed", type=int, default=0, help="seed of the failure injection (default 0)")
    r.add_argument("--settle", type=settle_seconds, default=1.0, metavar="S",
                   help=f"seconds of simulated time to settle the house first, 0 to {MAX_SETTLE_S:g} (default 1)")
    r.set_defaults(func=cmd_sim_run)
    add_episode_parser(sub)
    add_eval_parser(sub)
    add_data_parser(sub)
    add_plan_parser(sub)
    add_train_parser(sub)
    add_llm_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command: exit 0 when it ran, 2 on unusable input (an argument error included), 130 on Ctrl-C.

    The error message goes through `printable`: it may quote a name from a hostile file."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except UsageError as e:
        print(f"tgpo: error: {printable(one_line(str(e)))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except LLMError as e:   # an endpoint that is down, stalls or refuses: said, never a traceback
        print(f"tgpo: error: {printable(one_line(str(e)))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("tgpo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
