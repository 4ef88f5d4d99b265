"""Which subgoal policy a command runs: the one place `tgpo episode`, `plan` and `eval` turn `--policy` into a
policy object.

- `default` (and no `--policy` for `tgpo plan` and `tgpo eval`): the shipped goal reader
  `checkpoints/goal-reader` (MiniLM with a LoRA adapter scoring the house's goals, `goal_reader.py`), chosen
  over the decoder policies by measurement (docs/learned-policy.md), a clear error where it is missing.
  `tgpo episode` defaults to `reference` while the shipped policy does not complete the example task
  (README, "The learned policy");
- `decoder`: the shipped trace-writing decoder `checkpoints/tgpo-tiny-prior` (the tiny model with the MiniLM
  language prior, what SFT and RL train);
- `reference`: the oracle, which reads the task's goal specification (an upper bound, not a learned policy);
- `random`: the lower bound (`random_policy.RandomPolicy`), where a command allows it;
- `openai:MODEL`: a chat model behind an OpenAI-compatible endpoint (`llm_policy.LLMPolicy`; `--llm-url`);
- anything else: a checkpoint directory (e.g. `runs/sft-tiny/final`) or a model spec `models.load_model`
  resolves (`smollm2-135m`, a hub id in the local cache).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_CHECKPOINT = Path("checkpoints") / "goal-reader"
#: The shipped decoder policy (`--policy decoder`; `tgpo llm serve --model default` serves it).
DECODER_CHECKPOINT = Path("checkpoints") / "tgpo-tiny-prior"
NAMED_POLICIES = ("default", "reference", "decoder", "random")
#: The files that mark a checkpoint folder as a decoder (a causal LM) or a goal reader.
CHECKPOINT_MARKERS = ("config.json", "goal_reader.json")
#: The encoder relevance weight of a learned policy in the commands (`tgpo eval/plan/episode --relevance-weight`,
#: `relevance.py`), selected on the real-scene development set (`tgpo eval --tasks real-dev`; weights 0 to 40 in
#: "A second opinion on names" of docs/learned-policy.md), never on the test splits or the 71 evaluation tasks.
DEFAULT_RELEVANCE_WEIGHT = 20.0
#: Sampled answers a learned policy decodes beside its greedy one in the commands, and their temperature; it
#: answers with the one `candidate_choice` picks (`--samples N`, 0: the greedy answer alone). Chosen on the same
#: development set ("Choosing among sampled answers" in docs/learned-policy.md).
DEFAULT_SAMPLES = 8
DEFAULT_SAMPLE_TEMPERATURE = 1.0


@dataclass(frozen=True)
class LLMSettings:
    """Where an `openai:MODEL` policy's endpoint is and how to call it (`--llm-*` options)."""

    url: str | None = None
    key_env: str | None = None
    timeout_s: float = 120.0
    retries: int = 3
    concurrency: int = 4
    cache_dir: str | None = None
    prompt: str = "trained"
    max_tokens: int = 1024


class PolicyChoiceError(ValueError):
    """A `--policy` value that names no usable policy; the message says what exists."""


def default_checkpoint(which: Path = DEFAULT_CHECKPOINT) -> Path | None:
    """A shipped checkpoint (the default policy unless `which` says another): ./checkpoints/..., else the one
    in the source tree, else None."""
    for root in (Path.cwd(), Path(__file__).resolve().parents[2]):
        path = root / which
        if any((path / marker).is_file() for marker in CHECKPOINT_MARKERS):
            return path
    return None


def policy_help(allow_random: bool = False, *, default: str = "reference") -> str:
    extra = ", 'random' (lower bound)" if allow_random else ""
    return (f"subgoal policy: 'default' (the shipped learned policy, the goal reader {DEFAULT_CHECKPOINT}), "
            f"'decoder' (the shipped trace-writing model {DECODER_CHECKPOINT}), 'reference' (the oracle: reads the "
            f"goal), a checkpoint directory{extra}; default: {default}")


def make_policy(spec: str | None, verifier: Any, *, allow_random: bool = False, max_new_tokens: int = 768,
                free_names: bool = False, free_format: bool = False, keep_repeats: bool = False,
                relevance_weight: float | None = None, samples: int | None = None,
                sample_temperature: float | None = None, llm: LLMSettings | None = None) -> Any:
    """The policy `spec` names (see the module docstring); PolicyChoiceError when it names none.
    `free_names` decodes a learned policy without limiting its object names to the scene's, `free_format` without
    writing the output layout for it, `keep_repeats` answers with the decoded text, repeated subgoals and all
    (each to measure what that rule adds); `relevance_weight` fuses the encoder's relevance of the scene's types to
    the instruction into the types a learned policy writes (`relevance`; None: `DEFAULT_RELEVANCE_WEIGHT`, selected
    on the real-scene dev set); `samples` answers sampled at `sample_temperature` beside the greedy one, the policy
    answering with the one `candidate_choice` picks (None: `DEFAULT_SAMPLES`, `DEFAULT_SAMPLE_TEMPERATURE`);
    `llm` says where an `openai:MODEL` policy's endpoint is."""
    if spec == "reference":
        from tgpo_embodied.policy.reference import ReferencePolicy

        return ReferencePolicy(verifier)
    if spec == "random":
        if not allow_random:
            raise PolicyChoiceError("--policy random is only for tgpo eval (a lower bound)")
        from tgpo_embodied.policy.random_policy import RandomPolicy

        return RandomPolicy()
    if spec is not None and spec.startswith("openai:"):
        return _llm_policy(spec, llm or LLMSettings())
    if spec == "decoder":
        found = default_checkpoint(DECODER_CHECKPOINT)
        if found is None:
            raise PolicyChoiceError(f"the shipped decoder {DECODER_CHECKPOINT} is not here: run from the repository "
                                    "root or pass a checkpoint directory")
        spec = str(found)
    if spec in (None, "default"):
        path = default_checkpoint()
        if path is None:
            raise PolicyChoiceError(f"the shipped policy {DEFAULT_CHECKPOINT} is not here: run from the repository "
                                    "root, train one with 'tgpo train reader --data data --out runs/reader' and pass "
                                    "--policy runs/reader/final, or use --policy reference")
        target: str | Path = path
    else:
        target = spec
        if not Path(spec).is_dir() and ("/" in spec or spec.startswith(".")):
            raise PolicyChoiceError(f"--policy {spec}: not a checkpoint directory (or one of "
                                    f"{', '.join(n for n in NAMED_POLICIES if n != 'random' or allow_random)})")
    from tgpo_embodied.policy.goal_scorer import is_goal_reader

    if is_goal_reader(target):
        from tgpo_embodied.policy.goal_reader import GoalReaderPolicy
        from tgpo_embodied.policy.language_prior import PriorUnavailable

        try:
            return GoalReaderPolicy(target, verifier)
        except (OSError, ValueError, PriorUnavailable) as err:
            raise PolicyChoiceError(f"cannot load the goal reader {target}: {err}") from None
    from tgpo_embodied.policy.learned import LearnedPolicy
    from tgpo_embodied.policy.models import ModelUnavailable

    weight = DEFAULT_RELEVANCE_WEIGHT if relevance_weight is None else relevance_weight
    try:
        return LearnedPolicy(target, max_new_tokens=max_new_tokens, ground_names=not free_names,
                              follow_format=not free_format, drop_repeats=not keep_repeats,
                              relevance_weight=weight,
                              samples=DEFAULT_SAMPLES if samples is None else samples,
                              sample_temperature=(DEFAULT_SAMPLE_TEMPERATURE if sample_temperature is None
                                                  else sample_temperature), verifier=verifier)
    except (OSError, ValueError, ModelUnavailable) as err:
        raise PolicyChoiceError(f"cannot load the policy checkpoint {target}: {err}") from None


def _llm_policy(spec: str, settings: LLMSettings) -> Any:
    from tgpo_embodied.llm.client import ChatClient, LLMError, api_key_from_env
    from tgpo_embodied.policy.llm_policy import LLMPolicy

    model = spec.removeprefix("openai:")
    if not model:
        raise PolicyChoiceError("--policy openai:MODEL needs the model's name (e.g. openai:gpt-4o-mini)")
    if not settings.url:
        raise PolicyChoiceError(f"--policy {spec} needs --llm-url URL, the endpoint's base URL (e.g. "
                                "http://127.0.0.1:8000/v1; 'tgpo llm serve' starts a local one)")
    cache = settings.cache_dir
    if cache is None:
        from tgpo_embodied.cache_paths import cache_dir

        cache = str(cache_dir() / "llm-replies")
    try:
        client = ChatClient(settings.url, model, api_key=api_key_from_env(settings.key_env),
                            timeout_s=settings.timeout_s, max_retries=settings.retries,
                            concurrency=settings.concurrency, cache_dir=None if cache == "none" else cache)
        return LLMPolicy(client, prompt=settings.prompt, max_tokens=settings.max_tokens)
    except (LLMError, ValueError) as err:
        raise PolicyChoiceError(str(err)) from None


__all__ = ["CHECKPOINT_MARKERS", "DECODER_CHECKPOINT", "DEFAULT_CHECKPOINT", "DEFAULT_RELEVANCE_WEIGHT",
           "DEFAULT_SAMPLES", "DEFAULT_SAMPLE_TEMPERATURE",
           "NAMED_POLICIES", "LLMSettings", "PolicyChoiceError",
           "default_checkpoint", "make_policy", "policy_help"]
