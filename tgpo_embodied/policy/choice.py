"""Which subgoal policy a command runs: the one place `tgpo episode`, `plan` and `eval` turn `--policy` into a
policy object.

- `default` (and no `--policy` for `tgpo plan` and `tgpo eval`): the shipped learned checkpoint
  `checkpoints/tgpo-tiny-prior` (the tiny model with the MiniLM language prior), a clear error where it is
  missing. `tgpo episode` defaults to `reference` while the shipped policy does not complete the example task
  (README, "The learned policy");
- `reference`: the oracle, which reads the task's goal specification (an upper bound, not a learned policy);
- `random`: the lower bound (`random_policy.RandomPolicy`), where a command allows it;
- anything else: a checkpoint directory (e.g. `runs/sft-tiny/final`) or a model spec `models.load_model`
  resolves (`smollm2-135m`, a hub id in the local cache).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

DEFAULT_CHECKPOINT = Path("checkpoints") / "tgpo-tiny-prior"
NAMED_POLICIES = ("default", "reference", "random")
#: The encoder relevance weight of a learned policy in the commands (`tgpo eval/plan/episode --relevance-weight`,
#: `relevance.py`), selected on the real-scene development set (`tgpo eval --tasks real-dev`; weights 0 to 40 in
#: "A second opinion on names" of docs/learned-policy.md), never on the test splits or the 71 evaluation tasks.
DEFAULT_RELEVANCE_WEIGHT = 20.0


class PolicyChoiceError(ValueError):
    """A `--policy` value that names no usable policy; the message says what exists."""


def default_checkpoint() -> Path | None:
    """The shipped checkpoint: ./checkpoints/tgpo-tiny-prior, else the one in the source tree, else None."""
    for root in (Path.cwd(), Path(__file__).resolve().parents[2]):
        path = root / DEFAULT_CHECKPOINT
        if (path / "config.json").is_file():
            return path
    return None


def policy_help(allow_random: bool = False, *, default: str = "reference") -> str:
    extra = ", 'random' (lower bound)" if allow_random else ""
    return (f"subgoal policy: 'default' (the shipped learned policy {DEFAULT_CHECKPOINT}), 'reference' (the "
            f"oracle: reads the goal), a checkpoint directory{extra}; default: {default}")


def make_policy(spec: str | None, verifier: Any, *, allow_random: bool = False, max_new_tokens: int = 768,
                free_names: bool = False, free_format: bool = False, keep_repeats: bool = False,
                relevance_weight: float | None = None) -> Any:
    """The policy `spec` names (see the module docstring); PolicyChoiceError when it names none.
    `free_names` decodes a learned policy without limiting its object names to the scene's, `free_format` without
    writing the output layout for it, `keep_repeats` answers with the decoded text, repeated subgoals and all
    (each to measure what that rule adds); `relevance_weight` fuses the encoder's relevance of the scene's types to
    the instruction into the types a learned policy writes (`relevance`; None: `DEFAULT_RELEVANCE_WEIGHT`, selected
    on the real-scene dev set)."""
    if spec == "reference":
        from tgpo_embodied.policy.reference import ReferencePolicy

        return ReferencePolicy(verifier)
    if spec == "random":
        if not allow_random:
            raise PolicyChoiceError("--policy random is only for tgpo eval (a lower bound)")
        from tgpo_embodied.policy.random_policy import RandomPolicy

        return RandomPolicy()
    if spec in (None, "default"):
        path = default_checkpoint()
        if path is None:
            raise PolicyChoiceError(f"the shipped policy {DEFAULT_CHECKPOINT} is not here: run from the repository "
                                    "root, train one with 'tgpo train sft --config configs/sft_tiny_cpu.yaml --out "
                                    "runs/sft-tiny' and pass --policy runs/sft-tiny/final, or use --policy reference")
        target: str | Path = path
    else:
        target = spec
        if not Path(spec).is_dir() and ("/" in spec or spec.startswith(".")):
            raise PolicyChoiceError(f"--policy {spec}: not a checkpoint directory (or one of "
                                    f"{', '.join(NAMED_POLICIES[:2 + allow_random])})")
    from tgpo_embodied.policy.learned import LearnedPolicy
    from tgpo_embodied.policy.models import ModelUnavailable

    weight = DEFAULT_RELEVANCE_WEIGHT if relevance_weight is None else relevance_weight
    try:
        return LearnedPolicy(target, max_new_tokens=max_new_tokens, ground_names=not free_names,
                              follow_format=not free_format, drop_repeats=not keep_repeats,
                              relevance_weight=weight)
    except (OSError, ValueError, ModelUnavailable) as err:
        raise PolicyChoiceError(f"cannot load the policy checkpoint {target}: {err}") from None


__all__ = ["DEFAULT_CHECKPOINT", "DEFAULT_RELEVANCE_WEIGHT", "NAMED_POLICIES", "PolicyChoiceError",
           "default_checkpoint", "make_policy", "policy_help"]
