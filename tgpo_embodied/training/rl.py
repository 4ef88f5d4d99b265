"""`tgpo train grpo|reinforce-pp|tgpo`: reinforcement learning from the verifier, from an SFT checkpoint.

One run = one method, one config, one output folder:
OUT/checkpoints/checkpoint-N (periodic, resumable: model, optimiser, scheduler, RNG, model card), OUT/final (the
policy, its card naming the SFT checkpoint it started from in `base_checkpoint`), OUT/log.json (TRL's log history:
reward, R_feas, R_comp, solved share, KL to the start, clip fraction, ...; and the probe SR), OUT/rollouts.jsonl
(every rollout: task, slot, kind, R and why, the corrections' edits) and OUT/curves.png.

Same data order and seeds on resume: TRL's sampler is seeded by `seed`, and each step's rollouts are seeded by
(`seed`, step), so a run cut at step k and resumed gives the run that was not cut.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any

from tgpo_embodied.training.config import ConfigError
from tgpo_embodied.training.rl_config import METHODS, PLANNED_METHODS, RLRunConfig
from tgpo_embodied.training.sft import CHECKPOINTS_DIR, FINAL_DIR, TrainingError, resume_point

LOG_FILE, ROLLOUT_LOG, CURVES_FILE = "log.json", "rollouts.jsonl", "curves.png"


@dataclass
class RLResult:
    out: Path
    final: Path
    steps: int
    probe: list[dict[str, Any]] = field(default_factory=list)
    history: list[dict[str, Any]] = field(default_factory=list)
    resumed_from: str | None = None
    seconds: float = 0.0


def check_method(method: str) -> None:
    if method in PLANNED_METHODS:
        raise ConfigError(f"{method}: the end-to-end variant (the policy writes the whole action sequence, verified "
                          "by replay) is not built yet; available: " + ", ".join(METHODS))
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; available: {', '.join(METHODS)}")



def make_corrector(cfg: Any, verifier: Any) -> Any:
    """TGPO's trace corrector as the config names it; an `llm` one is checked to answer before training starts
    (a TrainingError naming the endpoint otherwise)."""
    if cfg.corrector == "programmatic":
        from tgpo_embodied.training.trace_correction import ProgrammaticCorrector

        return ProgrammaticCorrector(verifier)
    from tgpo_embodied.cache_paths import cache_dir
    from tgpo_embodied.llm.client import ChatClient, LLMError, api_key_from_env
    from tgpo_embodied.training.llm_corrector import LLMTraceCorrector

    try:
        key = api_key_from_env(cfg.llm_key_env)
        ChatClient(cfg.llm_url, cfg.llm_model, api_key=key, timeout_s=cfg.llm_timeout_s).chat(  # not cached
            [{"role": "user", "content": "Reply with OK."}], max_tokens=4)
        client = ChatClient(cfg.llm_url, cfg.llm_model, api_key=key, timeout_s=cfg.llm_timeout_s,
                            cache_dir=cache_dir() / "llm-replies")
    except LLMError as err:
        raise TrainingError(f"corrector: llm: {err}") from None
    return LLMTraceCorrector(client)

def split_probe(tasks: list[Any], probe: int) -> tuple[list[Any], list[Any]]:
    """(train, probe): the last `probe` tasks are the probe set, never trained on; at least one task trains."""
    if len(tasks) < 2:
        raise TrainingError(f"{len(tasks)} task(s): RL needs at least one task to train on and one to probe")
    probe = min(probe, len(tasks) - 1)
    return tasks[:-probe], tasks[-probe:]


def relative_to_repo(path: str | Path) -> str:
    """A path as the card records it: relative to the repository when inside it (checkouts move), else absolute."""
    from tgpo_embodied.policy.models import REPO_ROOT

    resolved = Path(path).resolve()
    try:
        return str(resolved.relative_to(REPO_ROOT))
    except ValueError:
        return str(resolved)


def grpo_arguments(method: str, cfg: RLRunConfig, *, processes: int, progress: bool) -> Any:
    """TRL's `GRPOConfig` for `method` (batch terms from `RLRunConfig.batch_terms`)."""
    from trl import GRPOConfig

    from tgpo_embodied.training.trainer_settings import shared_trainer_settings

    terms = cfg.batch_terms(method, processes)
    return GRPOConfig(
        output_dir=str(Path(cfg.out) / CHECKPOINTS_DIR),
        per_device_train_batch_size=cfg.micro_batch,
        gradient_accumulation_steps=terms["grad_accumulation"],
        steps_per_generation=terms["steps_per_generation"],
        num_generations=cfg.group_size(method),
        max_completion_length=cfg.max_new_tokens + 512,  # forced tokens come on top of the sampled ones
        learning_rate=cfg.lr,
        lr_scheduler_type=cfg.lr_scheduler,
        warmup_steps=cfg.warmup_ratio,
        weight_decay=cfg.weight_decay,
        max_grad_norm=cfg.max_grad_norm,
        max_steps=cfg.max_steps,
        beta=0.0 if method == "reinforce-pp" else cfg.beta,
        epsilon=cfg.epsilon,
        loss_type="grpo" if cfg.aggregation == "sequence-mean" else "bnpo",
        scale_rewards="group",
        num_iterations=1,
        temperature=cfg.temperature,
        top_p=cfg.top_p,
        mask_truncated_completions=False,
        shuffle_dataset=True,
        **shared_trainer_settings(cfg, progress=progress),
        **({"deepspeed": cfg.deepspeed} if cfg.deepspeed else {}),
        remove_unused_columns=False,
        log_completions=False,
    )


def plot_curves(history: list[dict[str, Any]], probe: list[dict[str, Any]], path: Path, title: str) -> Path | None:
    """Reward, R_feas, R_comp, probe SR, KL to the start and clip fraction against the optimiser step."""
    rows = [h for h in history if "step" in h and "verifier/reward_free" in h]
    if not rows and not probe:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tgpo_embodied.figure_io import save_figure_atomic

    panels = [("verifier/reward_free", "mean R (free rollouts)"), ("verifier/r_feas", "R_feas"),
              ("verifier/r_comp", "R_comp"), ("probe", "probe SR (greedy)"), ("kl_ref", "KL to start"),
              ("clip_ratio/region_mean", "clip fraction")]
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5))
    for ax, (key, label) in zip(axes.flat, panels, strict=True):
        if key == "probe":
            points = [(p["step"], p["sr"]) for p in probe]
        else:
            points = [(h["step"], h[key]) for h in rows if key in h]
        if points:
            steps, values = [s for s, _ in points], [v for _, v in points]
            noisy = key != "probe" and len(points) >= 5  # each step is a few prompts: show a 5-step mean too
            ax.plot(steps, values, marker="." if len(points) < 40 else None, alpha=0.35 if noisy else 1.0)
            if noisy:
                ax.plot(steps, [sum(values[max(0, k - 4):k + 1]) / len(values[max(0, k - 4):k + 1])
                                for k in range(len(values))], color="C1", label="5-step mean")
                ax.legend(fontsize=7)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("optimiser step", fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure_atomic(fig, path, dpi=110)


def _callbacks(*, out: Path, probe_tasks: list[Any], probe: list[dict[str, Any]], cfg: RLRunConfig,
               policy_for_probe: Callable[[Any], Any], verifier: Any, card_for: Callable[[int], dict[str, Any]],
               stop_after: int | None) -> list[Any]:
    from transformers import TrainerCallback

    from tgpo_embodied.policy import models
    from tgpo_embodied.task import write_text_atomic
    from tgpo_embodied.training.trainer_settings import stop_after_callback

    def write_log(state: Any) -> None:
        write_text_atomic(out / LOG_FILE, [json.dumps({"log_history": state.log_history, "probe": probe},
                                                      indent=1) + "\n"])

    def run_probe(model: Any, step: int) -> None:
        from tgpo_embodied.evaluation import evaluate

        t0 = time.perf_counter()
        records = evaluate(probe_tasks, policy_for_probe(model), verifier)
        n = max(len(records), 1)
        probe.append({"step": step, "sr": round(sum(r.sr for r in records) / n, 4),
                      "feasible": round(sum(r.s_feas for r in records) / n, 4), "tasks": len(records),
                      "seconds": round(time.perf_counter() - t0, 1)})

    class Probe(TrainerCallback):
        """Greedy SR on the probe set at the start, every `probe_steps` updates and at the end."""

        def on_train_begin(self, args, state, control, model=None, **kwargs):
            if state.is_world_process_zero and not any(p["step"] == state.global_step for p in probe):
                run_probe(model, state.global_step)

        def on_step_end(self, args, state, control, model=None, **kwargs):
            if state.is_world_process_zero and cfg.probe_steps and state.global_step % cfg.probe_steps == 0:
                run_probe(model, state.global_step)
            return control

        def on_train_end(self, args, state, control, model=None, **kwargs):
            if state.is_world_process_zero and (not probe or probe[-1]["step"] != state.global_step):
                run_probe(model, state.global_step)
                write_log(state)

    class LiveLog(TrainerCallback):
        def on_log(self, args, state, control, logs=None, **kwargs):
            if state.is_world_process_zero:
                write_log(state)

    class CardOnSave(TrainerCallback):
        def on_save(self, args, state, control, **kwargs):
            folder = Path(args.output_dir) / f"checkpoint-{state.global_step}"
            if state.is_world_process_zero and folder.is_dir():
                write_text_atomic(folder / models.CARD_FILE,
                                  [json.dumps(card_for(state.global_step), indent=2, sort_keys=True) + "\n"])
                write_text_atomic(folder / "probe.json", [json.dumps(probe) + "\n"])
            return control

    return [Probe(), LiveLog(), CardOnSave(), stop_after_callback(stop_after)]


def run_rl(method: str, cfg: RLRunConfig, *, resume: bool = False, progress: bool = True,
           stop_after: int | None = None, command: str | None = None,
           log: Callable[[str], None] | None = None) -> RLResult:
    """Train `cfg.model` with `method` into `cfg.out` (module docstring); `resume` continues the last checkpoint."""
    from accelerate import PartialState
    from datasets import Dataset

    from planner.verifier import Verifier
    from tgpo_embodied.policy import models
    from tgpo_embodied.policy.language_prior import has_prior
    from tgpo_embodied.policy.learned import LearnedPolicy
    from tgpo_embodied.policy.prompt import card_mentions, card_scene_format
    from tgpo_embodied.task import TaskError, iter_tasks
    from tgpo_embodied.training.rl_trainer import PriorRows, build_trainer, make_rollout_func
    from tgpo_embodied.training.rollouts import GroupLayout, RolloutEngine, RolloutSettings
    say = log or (lambda m: print(m, file=sys.stderr))
    check_method(method)
    cfg.validate()
    out = Path(cfg.out)
    resume_from = resume_point(out, resume)
    if resume_from is not None:
        previous = json.loads((out / "config.json").read_text(encoding="utf-8")) if (out / "config.json").is_file() \
            else {}
        if previous.get("method") not in (None, method):
            raise TrainingError(f"--resume: {out} is a {previous['method']} run, not {method}")
    base_path = Path(cfg.model)
    if not base_path.is_dir():
        raise TrainingError(f"model: {cfg.model} is not a checkpoint directory (RL starts from an SFT checkpoint, "
                            "e.g. checkpoints/tgpo-tiny-prior)")
    state = PartialState()
    terms = cfg.batch_terms(method, state.num_processes)  # a bad split is an error before anything is written
    out.mkdir(parents=True, exist_ok=True)
    if cfg.cpu_threads is not None and state.device.type == "cpu":
        import torch

        torch.set_num_threads(cfg.cpu_threads)

    data_file = Path(cfg.data) / cfg.train_file if not Path(cfg.train_file).is_absolute() else Path(cfg.train_file)
    if not data_file.is_file():
        raise TrainingError(f"no training file {data_file}; build the data with 'tgpo data build --out {cfg.data} "
                            "--train N' or pass --data DIR")
    wanted = cfg.skip + cfg.limit + cfg.probe_tasks if cfg.limit else None
    try:  # reading stops once the tasks wanted are read (each reads its scene file)
        tasks = list(islice(iter_tasks(data_file), wanted))[cfg.skip:]
    except TaskError as err:
        raise TrainingError(str(err)) from None
    train, probe_tasks = split_probe(tasks, cfg.probe_tasks)
    if cfg.subsample_share:
        from tgpo_embodied.training.augment import subsample_tasks

        lo, hi = cfg.subsample_nodes
        train = subsample_tasks(train, cfg.subsample_share, (lo, hi), cfg.seed)

    checkpoint = models.load_model(base_path)
    model, tokenizer, card = checkpoint.model, checkpoint.tokenizer, checkpoint.card
    model.train()
    mentions, scene_format = card_mentions(card), card_scene_format(card)

    def policy(m: Any, **kwargs: Any) -> LearnedPolicy:
        return LearnedPolicy.from_model(m, tokenizer, cfg.name, mentions=mentions, scene_format=scene_format,
                                        **kwargs)

    layout = GroupLayout(free=cfg.free, corrected=cfg.corrected if method == "tgpo" else 0)
    settings = RolloutSettings(layout=layout, tau=cfg.tau, selection=cfg.selection,  # type: ignore[arg-type]
                               temperature=cfg.temperature, top_p=cfg.top_p, max_new_tokens=cfg.max_new_tokens,
                               batch_size=cfg.decode_batch, verify_parallel=cfg.verify_workers)
    verifier = Verifier(workers=cfg.verify_workers)
    corrector = make_corrector(cfg, verifier) if method == "tgpo" else None
    engine = RolloutEngine(policy(model), verifier, settings, corrector=corrector)
    prior_rows = PriorRows(tokenizer) if has_prior(model) else None
    rollout_func = make_rollout_func(engine, {t.id: t for t in train}, seed=cfg.seed,
                                     forced_in_loss=cfg.forced_in_loss, prior_rows=prior_rows,
                                     log_path=out / ROLLOUT_LOG)
    base_checkpoint = relative_to_repo(base_path)
    prompt_settings = card.get("prompt", {"mentions": mentions, "scene_format": scene_format})
    say(f"{method}: {len(train)} training prompts, {len(probe_tasks)} probe tasks; {cfg.prompts_per_step} prompts x "
        f"{layout.size} rollouts ({layout.free} free{f' + {layout.corrected} corrected' if layout.corrected else ''})"
        f" per step, {cfg.updates_per_step} update(s) per step of {terms['grad_accumulation']} micro-batch(es) of "
        f"{cfg.micro_batch} rows x {state.num_processes} process(es); from {base_checkpoint}"
        f"{' (language prior)' if prior_rows is not None else ''}; resume: {resume_from or 'no'}")
    if state.is_main_process:
        (out / "config.json").write_text(json.dumps({"method": method, **cfg.to_dict()}, indent=2) + "\n",
                                         encoding="utf-8")

    probe: list[dict[str, Any]] = []
    if resume_from is not None and (resume_from / "probe.json").is_file():
        probe.extend(json.loads((resume_from / "probe.json").read_text(encoding="utf-8")))

    def card_for(step: int) -> dict[str, Any]:
        return {"name": f"{cfg.name}-step{step}", "tier": card.get("tier"), "base_model": card.get("base_model"),
                "base_checkpoint": base_checkpoint, "stage": method, "step": step, "prompt": prompt_settings,
                "measured_results": "none: a trainer checkpoint (mid-run)"}

    args = grpo_arguments(method, cfg, processes=state.num_processes, progress=progress)
    callbacks = _callbacks(out=out, probe_tasks=probe_tasks, probe=probe, cfg=cfg,
                           policy_for_probe=lambda m: policy(m, max_new_tokens=cfg.probe_max_new_tokens),
                           verifier=verifier, card_for=card_for, stop_after=stop_after)
    dataset = Dataset.from_dict({"prompt": [t.id for t in train]})
    trainer = build_trainer(method=method, model=model, tokenizer=tokenizer, dataset=dataset, args=args,
                            engine=engine, rollout_func=rollout_func, prior_rows=prior_rows,
                            reinforce_beta=cfg.reinforce_beta,
                            log_kl=True, callbacks=callbacks)
    t0 = time.perf_counter()
    try:
        trainer.train(resume_from_checkpoint=str(resume_from) if resume_from else None)
    finally:
        verifier.close()
    seconds = time.perf_counter() - t0
    history = trainer.state.log_history
    final = out / FINAL_DIR
    if trainer.is_world_process_zero():
        final_card = {**card_for(trainer.state.global_step), "name": cfg.name,
                      "command": command or " ".join(sys.argv), "method": method,
                      "config": {"method": method, **cfg.to_dict()}, "probe": probe,
                      "training": {"steps": trainer.state.global_step, "seconds_this_run": round(seconds, 1),
                                   "resumed_from": str(resume_from) if resume_from else None},
                      "measured_results": "to fill: tgpo eval --policy-path <this dir> --tasks test-easy "
                                          "test-complex test-abstract real"}
        models.save_checkpoint(trainer.accelerator.unwrap_model(trainer.model), tokenizer, final, final_card)
        plot_curves(history, probe, out / CURVES_FILE, f"{method} from {base_checkpoint}")
    state.wait_for_everyone()
    return RLResult(out=out, final=final, steps=trainer.state.global_step, probe=probe, history=history,
                    resumed_from=str(resume_from) if resume_from else None, seconds=seconds)


__all__ = [
    "CURVES_FILE",
    "LOG_FILE",
    "ROLLOUT_LOG",
    "RLResult",
    "check_method",
    "grpo_arguments",
    "plot_curves",
    "relative_to_repo",
    "run_rl",
    "split_probe",
]
