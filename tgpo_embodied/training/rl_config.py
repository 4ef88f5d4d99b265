"""RL run configuration (`tgpo train grpo|reinforce-pp|tgpo`): one YAML (or JSON) file, validated into `RLRunConfig`.

The method is named on the command line, not in the file, so one file runs every method on the same budget (the
issue's comparison): `free` rollouts per prompt for all of them, plus `corrected` ones for TGPO only (GRPO and
Reinforce++ ignore it). Batch terms follow the paper (`tab:tgpo_hparams`: batch 128, mini-batch 32): a *step* of
generation samples `prompts_per_step` prompts' groups, then `updates_per_step` optimiser updates run over them in
equal mini-batches (the later ones slightly off-policy, with the clipped ratio); a micro-batch is `micro_batch`
rows. `max_steps` counts optimiser updates, as the trainer does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tgpo_embodied.training.config import ConfigError, read_config_mapping

#: The methods built (`tgpo-e2e`, the paper's end-to-end variant, is named so that asking for it says so).
METHODS = ("grpo", "reinforce-pp", "tgpo")
PLANNED_METHODS = ("tgpo-e2e",)
SELECTION_RULES = ("lowest", "first")
CORRECTORS = ("programmatic", "llm")
AGGREGATIONS = ("sequence-mean", "token-mean")


@dataclass
class RLRunConfig:
    #: The SFT checkpoint RL starts from (a directory with a model card); it is the reference policy of the KL.
    model: str = "checkpoints/tgpo-tiny-prior"
    data: str = "data"
    train_file: str = "train.jsonl"
    out: str = "runs/rl"
    #: Train prompts: the first `limit` tasks of the training file after `skip` (None: all), less the probe set.
    limit: int | None = None
    skip: int = 0
    #: The probe set, a held-out part of the *training* wording (never the test splits): the last `probe_tasks`
    #: tasks taken, removed from training; greedy SR on it every `probe_steps` optimiser updates (0: at the end
    #: only).
    probe_tasks: int = 16
    probe_steps: int = 10
    probe_max_new_tokens: int = 640
    #: Share of training prompts whose house is cut to the nodes the task needs plus random others, to
    #: `subsample_nodes` = [min, max] nodes (`training.augment`, as SFT cuts them): a step on a cut house costs a
    #: fraction of one on a full house. The probe set is never cut. 0: every prompt on its full house.
    subsample_share: float = 0.0
    subsample_nodes: list[int] = dataclasses.field(default_factory=lambda: [20, 60])
    #: Rollouts per prompt: `free` sampled (every method), `corrected` with a forced corrected trace (TGPO only).
    free: int = 8
    corrected: int = 2
    #: A free rollout with R < tau has failed; which failures are corrected when more fail than `corrected`.
    tau: float = 1.0
    selection: str = "lowest"
    #: TGPO: whether the forced trace tokens are in the loss (the paper: yes, without importance correction).
    forced_in_loss: bool = True
    #: TGPO's trace corrector: `programmatic` (the goal specification and the verifier) or `llm` (the paper's
    #: Trace Improver over an OpenAI-compatible endpoint: `llm_url`, `llm_model`, the key in `llm_key_env`).
    corrector: str = "programmatic"
    llm_url: str | None = None
    llm_model: str | None = None
    llm_key_env: str | None = None
    llm_timeout_s: float = 120.0
    prompts_per_step: int = 8
    updates_per_step: int = 1
    micro_batch: int = 10
    max_steps: int = 100
    lr: float = 5e-6
    lr_scheduler: str = "constant"
    warmup_ratio: float = 0.0
    weight_decay: float = 0.0
    max_grad_norm: float = 1.0
    #: The clipped surrogate's epsilon; how the per-token loss is averaged (`sequence-mean`: the paper's 1/|o|
    #: per sequence, then over sequences; `token-mean`: over all tokens of the batch).
    epsilon: float = 0.2
    aggregation: str = "sequence-mean"
    #: KL coefficient: for GRPO and TGPO a k3 penalty in the loss (the paper: 0), for Reinforce++ the per-token
    #: penalty in the reward (its paper's beta). The KL to the starting policy is logged in every method.
    beta: float = 0.0
    reinforce_beta: float = 0.01
    temperature: float = 1.0
    top_p: float = 1.0
    max_new_tokens: int = 512
    #: Rows decoded together; threads verifying in parallel over the planner pool (`verify_workers` processes).
    decode_batch: int = 16
    verify_workers: int = 1
    seed: int = 0
    logging_steps: int = 1
    save_steps: int = 10
    save_total_limit: int | None = 3
    dtype: str = "fp32"
    gradient_checkpointing: bool = False
    #: For the paper's setting on GPUs: a DeepSpeed config file. ZeRO-2 (optimiser states and gradients sharded,
    #: weights whole on every GPU), because the rollouts decode with each process's own copy of the weights;
    #: ZeRO-3 would shard them. Generation through vLLM is not wired to our rollouts (docs/rl.md).
    deepspeed: str | None = None
    cpu_threads: int | None = None
    name: str = "tgpo-rl"

    def validate(self) -> RLRunConfig:
        def need(ok: bool, message: str) -> None:
            if not ok:
                raise ConfigError(message)

        def whole(value: Any) -> bool:
            return isinstance(value, int) and not isinstance(value, bool)

        need(isinstance(self.model, str) and bool(self.model), "model: the SFT checkpoint directory RL starts from")
        for key in ("free", "prompts_per_step", "updates_per_step", "micro_batch", "max_steps", "max_new_tokens",
                    "decode_batch", "verify_workers", "logging_steps", "save_steps", "probe_tasks",
                    "probe_max_new_tokens"):
            need(whole(getattr(self, key)) and getattr(self, key) >= 1, f"{key} must be an integer >= 1, got "
                 f"{getattr(self, key)!r}")
        for key in ("corrected", "skip", "probe_steps", "seed"):
            need(whole(getattr(self, key)) and getattr(self, key) >= 0, f"{key} must be an integer >= 0, got "
                 f"{getattr(self, key)!r}")
        need(self.limit is None or (whole(self.limit) and self.limit >= 1), "limit must be >= 1 (or null)")
        need(0 <= self.subsample_share <= 1, f"subsample_share must be in [0, 1], got {self.subsample_share}")
        need(isinstance(self.subsample_nodes, list | tuple) and len(self.subsample_nodes) == 2
             and all(whole(n) for n in self.subsample_nodes)
             and 1 <= self.subsample_nodes[0] <= self.subsample_nodes[1],
             f"subsample_nodes must be [min, max] with 1 <= min <= max, got {self.subsample_nodes}")
        need(self.free >= 2, "free must be >= 2: a group-relative advantage needs two rollouts to compare")
        need(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        need(self.corrector in CORRECTORS, f"corrector must be one of {', '.join(CORRECTORS)}, got "
             f"{self.corrector!r}")
        need(self.corrector != "llm" or (bool(self.llm_url) and bool(self.llm_model)),
             "corrector: llm needs llm_url (an OpenAI-compatible endpoint, e.g. http://127.0.0.1:8000/v1) and "
             "llm_model")
        need(self.llm_timeout_s > 0, f"llm_timeout_s must be > 0, got {self.llm_timeout_s}")
        need(self.selection in SELECTION_RULES, f"selection must be one of {', '.join(SELECTION_RULES)}, got "
             f"{self.selection!r}")
        need(self.aggregation in AGGREGATIONS, f"aggregation must be one of {', '.join(AGGREGATIONS)}, got "
             f"{self.aggregation!r}")
        need(self.lr > 0, f"lr must be > 0, got {self.lr}")
        need(0 <= self.warmup_ratio < 1, f"warmup_ratio must be in [0, 1), got {self.warmup_ratio}")
        need(self.weight_decay >= 0 and self.max_grad_norm > 0, "weight_decay >= 0 and max_grad_norm > 0")
        need(0 < self.epsilon < 1, f"epsilon must be in (0, 1), got {self.epsilon}")
        need(self.beta >= 0 and self.reinforce_beta >= 0, "beta and reinforce_beta must be >= 0")
        need(self.temperature > 0 and 0 < self.top_p <= 1, "temperature must be > 0 and top_p in (0, 1]")
        need(self.dtype in ("fp32", "bf16", "fp16"), f"dtype must be fp32, bf16 or fp16, got {self.dtype!r}")
        need(self.cpu_threads is None or (whole(self.cpu_threads) and self.cpu_threads >= 1),
             "cpu_threads must be >= 1 (or null)")
        need(self.save_total_limit is None or (whole(self.save_total_limit) and self.save_total_limit >= 1),
             "save_total_limit must be >= 1 (or null)")
        return self

    def group_size(self, method: str) -> int:
        """Rollouts per prompt for `method`: free ones, plus the corrected ones for TGPO."""
        return self.free + (self.corrected if method == "tgpo" else 0)

    def batch_terms(self, method: str, processes: int) -> dict[str, int]:
        """TRL's batch settings for `method` on `processes` processes: rows per generation (all processes),
        micro-batches per update per process (`grad_accumulation`), micro-batches per generation per process
        (`steps_per_generation`). Raises ConfigError when the rows do not split evenly."""
        rows = self.prompts_per_step * self.group_size(method)
        per_update = rows // self.updates_per_step
        if rows % self.updates_per_step or per_update % (self.micro_batch * processes):
            raise ConfigError(
                f"{self.prompts_per_step} prompts x {self.group_size(method)} rollouts = {rows} rows per step must "
                f"split into updates_per_step {self.updates_per_step} updates of micro_batch {self.micro_batch} "
                f"rows x {processes} processes")
        accumulation = per_update // (self.micro_batch * processes)
        return {"rows": rows, "grad_accumulation": accumulation,
                "steps_per_generation": accumulation * self.updates_per_step}

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def rl_config_from_dict(data: Any, *, where: str = "config") -> RLRunConfig:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of fields, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(RLRunConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {', '.join(map(str, unknown))}; "
                          f"known: {', '.join(sorted(known))}")
    values = dict(data)
    for key in ("lr", "warmup_ratio", "weight_decay", "max_grad_norm", "epsilon", "beta", "reinforce_beta",
                "temperature", "top_p", "tau", "subsample_share"):
        value = values.get(key)
        if isinstance(value, str):  # YAML reads 5e-6 (no dot) as a string
            try:
                values[key] = float(value)
            except ValueError:
                raise ConfigError(f"{where}: {key} must be a number, got {value!r}") from None
        elif isinstance(value, bool) or (value is not None and not isinstance(value, int | float)):
            raise ConfigError(f"{where}: {key} must be a number, got {value!r}")
    try:
        cfg = RLRunConfig(**values)
    except TypeError as err:
        raise ConfigError(f"{where}: {err}") from None
    try:
        return cfg.validate()
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def load_rl_config(path: str | Path, **overrides: Any) -> RLRunConfig:
    """An RL config file with `overrides` (None values ignored) applied on top."""
    return rl_config_from_dict(read_config_mapping(path, **overrides), where=f"config {path}")


__all__ = [
    "AGGREGATIONS",
    "METHODS",
    "PLANNED_METHODS",
    "SELECTION_RULES",
    "RLRunConfig",
    "load_rl_config",
    "rl_config_from_dict",
]
