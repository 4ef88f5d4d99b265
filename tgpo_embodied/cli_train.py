"""`tgpo train sft|grpo|reinforce-pp|tgpo`: supervised fine-tuning, then RL from the verifier (`training/`).

Runs the same on one CPU and on many GPUs: `accelerate launch -m tgpo_embodied.cli train sft --config ...`.
Exit 0 when trained, 2 on an unusable config or data, 130 when interrupted (resume with --resume).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from tgpo_embodied.cli_base import EXIT_OK, UsageError, positive_int, prepare_out_dir


def cmd_train_sft(args: argparse.Namespace) -> int:
    from tgpo_embodied.training.config import ConfigError, load_config
    from tgpo_embodied.training.sft import TrainingError, run_sft

    try:
        cfg = load_config(args.config, data=args.data, out=args.out, max_steps=args.max_steps)
        # checked here, where the folder is named: in run_sft a file or an unwritable place would be a traceback
        prepare_out_dir(cfg.out, "output folder" if args.out else "output folder (the config's out)")
        result = run_sft(cfg, resume=args.resume, progress=not args.quiet, stop_after=args.stop_after,
                         command=" ".join(["tgpo", *sys.argv[1:]]) if sys.argv else None)
    except (ConfigError, TrainingError) as err:
        raise UsageError(str(err)) from None
    loss = f"{result.losses[-1][1]:.4f}" if result.losses else "n/a"
    t = result.throughput
    print(f"trained {result.steps} steps ({t['steps_this_run']} in this run), last logged loss {loss}; "
          f"{t['examples_per_s']:.2f} examples/s, {t['tokens_per_s']:.0f} tokens/s")
    print(f"data    {result.data['examples']} examples ({result.data['overlong_dropped']} dropped, "
          f"{result.data['overlong_truncated']} truncated as longer than the cutoff)")
    print(f"policy  {result.final}\nlog     {result.out / 'log.json'}, curve {result.out / 'loss.png'}")
    for check in result.sr_checks:
        print(f"SR check at step {check['step']}: SR {check['sr']:.3f}, feasible {check['feasible']:.3f} "
              f"({check['tasks']} tasks)")
    return EXIT_OK


def cmd_train_rl(args: argparse.Namespace) -> int:
    from tgpo_embodied.training.config import ConfigError
    from tgpo_embodied.training.rl import check_method, run_rl
    from tgpo_embodied.training.rl_config import load_rl_config
    from tgpo_embodied.training.sft import TrainingError

    try:
        check_method(args.train_command)
        cfg = load_rl_config(args.config, data=args.data, out=args.out, max_steps=args.max_steps)
        cfg.batch_terms(args.train_command, int(os.environ.get("WORLD_SIZE", "1")))  # before the folder is made
        prepare_out_dir(cfg.out, "output folder" if args.out else "output folder (the config's out)")
        result = run_rl(args.train_command, cfg, resume=args.resume, progress=not args.quiet,
                        stop_after=args.stop_after, command=" ".join(["tgpo", *sys.argv[1:]]) if sys.argv else None)
    except (ConfigError, TrainingError) as err:
        raise UsageError(str(err)) from None
    rewards = [h["verifier/reward_free"] for h in result.history if "verifier/reward_free" in h]
    first = f"{rewards[0]:.3f}" if rewards else "n/a"
    last = f"{rewards[-1]:.3f}" if rewards else "n/a"
    print(f"trained {result.steps} updates ({args.train_command}); mean free-rollout R {first} at the first step, "
          f"{last} at the last")
    for p in result.probe:
        print(f"probe SR at step {p['step']}: {p['sr']:.3f} (feasible {p['feasible']:.3f}, {p['tasks']} tasks)")
    print(f"policy  {result.final}\nlog     {result.out / 'log.json'}, rollouts {result.out / 'rollouts.jsonl'}, "
          f"curves {result.out / 'curves.png'}")
    return EXIT_OK


def cmd_train_reader(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tgpo_embodied.task import TaskError, load_tasks
    from tgpo_embodied.training.goal_reader_training import ReaderTrainConfig, train_goal_reader

    data = Path(args.data) / "train.jsonl" if Path(args.data).is_dir() else Path(args.data)
    if not data.is_file():
        raise UsageError(f"--data {args.data}: no train.jsonl there (build one with 'tgpo data build')")
    if not 0.0 <= args.plain_share <= 1.0:
        raise UsageError(f"--plain-share {args.plain_share}: a share between 0 and 1")
    out = prepare_out_dir(args.out)
    if not args.resume and any(out.glob("checkpoint-*")):
        raise UsageError(f"{out} already holds a goal-reader run: pass --resume to continue it, or another --out")
    if args.resume:
        _check_reader_stage(out, args.stage)
    try:
        tasks = load_tasks(data)
    except TaskError as err:
        raise UsageError(str(err)) from None
    config = ReaderTrainConfig(steps=args.steps, batch_tasks=args.batch_tasks, seed=args.seed, stage=args.stage,
                               bf16=args.bf16, plain_share=args.plain_share)

    def progress(step: int, total: int, loss: float) -> None:
        if not args.quiet and (step % 10 == 0 or step == total):
            print(f"step {step}/{total}  loss {loss:.4f}", flush=True)

    print(f"training the goal reader's {config.stage} on {len(tasks)} tasks of {data} for {config.steps} steps "
          f"({config.batch_tasks} tasks a step)", flush=True)
    final = train_goal_reader(tasks, out, config, resume=args.resume, progress=progress,
                              command=" ".join(["tgpo", *sys.argv[1:]]), data=str(data))
    if config.stage == "reranker":
        print(f"re-ranker  {final}  (a goal reader uses it from its folder's reranker/)\nlog        "
              f"{out / 'log.jsonl'}")
    else:
        print(f"policy  {final}  (use it with --policy {final})\nlog     {out / 'log.jsonl'}")
    return EXIT_OK


def _check_reader_stage(out: Any, stage: str) -> None:
    """--resume of a run of the other stage (a scorer's checkpoints resumed as a re-ranker) is a usage error."""
    from tgpo_embodied.policy.goal_reranker import CARD_FILE as RERANKER_CARD
    from tgpo_embodied.policy.goal_scorer import CARD_FILE as SCORER_CARD

    cards = {"scorer": SCORER_CARD, "reranker": RERANKER_CARD}
    for checkpoint in out.glob("checkpoint-*"):
        found = [name for name, card in cards.items() if (checkpoint / card).is_file()]
        if found and stage not in found:
            raise UsageError(f"{out} holds a goal-reader {found[0]} run: resume it with --stage {found[0]}, or "
                             "give another --out")


RL_HELP = {
    "grpo": "GRPO: group-relative advantages over the free rollouts (the paper's baseline)",
    "reinforce-pp": "Reinforce++: KL-penalised token returns, normalised over the global batch",
    "tgpo": "TGPO: GRPO whose failed rollouts get a corrected trace forced into a second rollout",
    "tgpo-e2e": "TGPO (E2E), the policy writing whole action sequences: not built yet (says so)",
}


def add_train_parser(sub: Any) -> None:
    t = sub.add_parser("train", help="train the subgoal policy (sft, then grpo / reinforce-pp / tgpo)",
                       description="Train the subgoal policy.")
    t_sub = t.add_subparsers(dest="train_command", required=True, metavar="COMMAND")
    s = t_sub.add_parser(
        "sft", help="supervised fine-tuning on the reference outputs (completion-only loss)",
        description="Supervised fine-tuning on the training split's reference outputs: the prompt (instruction + "
                    "scene) is masked, the loss runs over the completion (trace, subgoals, end token). Writes "
                    "OUT/checkpoints/ (periodic, resumable), OUT/final/ (the policy, with model card), OUT/log.json "
                    "and OUT/loss.png. Multi-GPU: accelerate launch -m tgpo_embodied.cli train sft ...")
    s.add_argument("--config", required=True, help="run config (.yaml or .json; see configs/)")
    s.add_argument("--data", help="data folder with train.jsonl (overrides the config)")
    s.add_argument("--out", help="output folder (overrides the config)")
    s.add_argument("--resume", action="store_true", help="continue from the last checkpoint in the output folder")
    s.add_argument("--max-steps", type=positive_int, metavar="N",
                   help="stop after N >= 1 optimiser steps (overrides the config)")
    s.add_argument("--stop-after", type=positive_int, metavar="N",
                   help="end at optimiser step N >= 1 with a checkpoint and OUT/final, keeping the learning-rate "
                        "schedule of the whole run (--max-steps shortens the schedule instead); --resume continues")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_train_sft)
    g = t_sub.add_parser(
        "reader", help="the goal reader: a MiniLM scorer of a house's entities and goals against the instruction",
        description="Train the goal reader (policy/goal_reader.py): all-MiniLM-L6-v2 with a LoRA adapter learns "
                    "which entities and goal literals of the house an instruction asks for, from the training "
                    "tasks' goals. Writes OUT/checkpoint-N/ every 50 steps (resumable), OUT/final/ (adapter, heads "
                    "and card; use it with --policy OUT/final) and OUT/log.jsonl.")
    g.add_argument("--data", required=True, help="data folder with train.jsonl, or a task file")
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--steps", type=positive_int, default=1000, metavar="N", help="optimiser steps (default 1000)")
    g.add_argument("--batch-tasks", type=positive_int, default=6, metavar="N", help="tasks per step (default 6)")
    g.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    g.add_argument("--stage", choices=("scorer", "reranker"), default="scorer",
                   help="scorer: the bi-encoder of the house's entities and goals (the policy itself); reranker: "
                        "the cross-encoder that re-scores the goals the scorer found, reading instruction and goal "
                        "together (copy OUT/final to the reader's folder as reranker/); default scorer")
    g.add_argument("--bf16", action="store_true",
                   help="bfloat16 autocast where the CPU computes bf16 natively (about 2x faster steps)")
    g.add_argument("--plain-share", type=float, default=0.0, metavar="P",
                   help="share of tasks (of at most 3 goals) trained on a plain request for their goals instead of "
                        "their instruction ('Can you put the bread in the refrigerator?'; default 0)")
    g.add_argument("--resume", action="store_true", help="continue from the last checkpoint in OUT")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    g.set_defaults(func=cmd_train_reader)
    for method, summary in RL_HELP.items():
        r = t_sub.add_parser(
            method, help=summary,
            description=f"{summary}. Reinforcement learning from the verifier's reward R = R_feas * R_comp, from an "
                        "SFT checkpoint (the config's model). Writes OUT/checkpoints/ (periodic, resumable), "
                        "OUT/final/ (the policy; its card names the starting checkpoint), OUT/log.json, "
                        "OUT/rollouts.jsonl and OUT/curves.png. One config runs every method on the same budget "
                        "(configs/rl_tiny_cpu.yaml). Multi-GPU: accelerate launch -m tgpo_embodied.cli train "
                        f"{method} ...")
        r.add_argument("--config", required=True, help="RL run config (.yaml or .json; see configs/rl_*.yaml)")
        r.add_argument("--data", help="data folder with the training file (overrides the config)")
        r.add_argument("--out", help="output folder (overrides the config)")
        r.add_argument("--resume", action="store_true", help="continue from the last checkpoint in the output folder")
        r.add_argument("--max-steps", type=positive_int, metavar="N", help="optimiser updates (overrides the config)")
        r.add_argument("--stop-after", type=positive_int, metavar="N",
                       help="end at update N with a checkpoint, keeping the run's schedule; --resume continues")
        r.add_argument("--quiet", action="store_true", help="no progress bar")
        r.set_defaults(func=cmd_train_rl)


__all__ = ["add_train_parser", "cmd_train_reader", "cmd_train_rl", "cmd_train_sft"]
