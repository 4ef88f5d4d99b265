"""What every `tgpo` subcommand shares: exit codes and the usage error that becomes one line on stderr."""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

EXIT_OK = 0
EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Unusable input: reported on stderr with exit code 2, never as a traceback."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse whose errors (a bad option value, a missing argument) are a UsageError: one line
    `tgpo: error: ...` and exit 2 from `cli.main`, like every other unusable input, instead of argparse's usage
    block and SystemExit. Subparsers made from it are of the same class."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see: {self.prog} --help)")


def read_text(path: str, what: str) -> str:
    """A UTF-8 text file (a policy output, a plan), read bounded (`scenes.bounded_io`: a device, FIFO, folder or
    oversize file is refused without reading it), or a UsageError that names the file and the problem."""
    from scenes.bounded_io import InputFileError, read_input_text

    try:
        return read_input_text(path, what)
    except InputFileError as err:
        raise UsageError(str(err)) from None


def one_line(message: str) -> str:
    """An error message of several lines (a scene's or goal's list of problems) as one line: a line ending in
    `:` runs on into the next, the others are joined by `; `, so that every error is one line on stderr."""
    out = ""
    for line in (part.strip() for part in message.splitlines()):
        if not line:
            continue
        out = line if not out else out + (" " if out.endswith(":") else "; ") + line
    return out


# ------------------------------------------------------------------ option types (argparse `type=`)
# argparse turns the ArgumentTypeError of a `type=` function into "argument --x: invalid value" with exit 2, so
# a range is checked where the option is read, before any work, for every command the same way.

def positive_float(text: str) -> float:
    """A finite number > 0 (time limits: 0 or a negative one would make every planner call a time-out)."""
    value = _float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def probability(text: str) -> float:
    """A finite number in [0, 1]."""
    value = _float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text!r}")
    return value


def bounded_float(low: float, high: float) -> Callable[[str], float]:
    """A finite number in [low, high], e.g. simulated settling seconds (a huge one never ends)."""

    def parse(text: str) -> float:
        value = _float(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be between {low:g} and {high:g}, got {text!r}")
        return value

    parse.__name__ = "number"
    return parse


def positive_int(text: str) -> int:
    """An integer >= 1 (workers, limits, steps, seeds per task)."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """An integer >= 0 (counts that may be zero, e.g. replans)."""
    return _int_at_least(text, 0)


def _int_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}, got {text!r}")
    return value


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


# ------------------------------------------------------------------ output folders and terminal text

def prepare_out_dir(path: str | Path, what: str = "output folder") -> Path:
    """Make sure `path` is a folder we can write, before any work starts (so that results are never lost at the
    end of a long run): an existing file, a device or an unwritable place is a UsageError naming it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{what} {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".tgpo-write-check-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise UsageError(f"cannot write to {what} {path}: {err.strerror or err}") from None
    return path


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def printable(text: str) -> str:
    """`text` with control characters (NUL, escape sequences, carriage returns; not tab or newline) written as
    escapes, so that a name from a hostile file cannot drive the user's terminal when echoed."""
    return _CONTROL.sub(lambda m: repr(m.group(0))[1:-1], text)


def scene_path(text: str) -> Path:
    """A scene argument as a path: always a file name, so one starting with `[` or `{` is a file (`read_scene`
    would take such a *string* as inline JSON, which the commands do not document)."""
    if not text.strip():
        raise UsageError("the scene path is empty")
    return Path(text)


def load_scene_graph(text: str) -> Any:
    """The scene graph of a scene argument (`scene_path`), or a UsageError naming the file and its problems."""
    from scenes.graph import SceneGraphError
    from scenes.reader import read_scene

    try:
        return read_scene(scene_path(text)).graph
    except SceneGraphError as e:
        raise UsageError(f"scene {text}: {e}") from None


def say(text: str = "") -> None:
    """Print one line of a human-readable report with its control characters escaped (`printable`): reports echo
    names, policy text and ids from user files."""
    print(printable(text))


class StageBar:
    """A `(stage, done, total)` progress callback (e.g. `scenes.world.BuildProgress`) drawn on stderr as one tqdm
    bar per stage. A stage that ends within `delay` seconds draws nothing, so a small house stays quiet."""

    def __init__(self, *, disable: bool = False, delay: float = 0.5):
        self.disable = disable
        self.delay = delay
        self._stage: str | None = None
        self._bar: Any = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self.disable:
            return
        if stage != self._stage:
            self.close()
            from tqdm import tqdm

            self._bar = tqdm(total=total or None, desc=printable(stage), unit="", file=sys.stderr, delay=self.delay,
                             leave=False)
            self._stage = stage
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        """End the current stage's bar (call once the work is done, before printing the report)."""
        if self._bar is not None:
            self._bar.close()
        self._bar, self._stage = None, None

    def __enter__(self) -> StageBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def add_relevance_option(parser: Any) -> None:
    """`--relevance-weight W`, `--samples N` and `--sample-temperature T`, the same for every command that runs a
    learned policy. They are decoding rules of the decoder (`--policy decoder`, a checkpoint directory); the goal
    reader, the default, decodes nothing and has none (its help says so)."""
    from tgpo_embodied.policy.choice import DEFAULT_RELEVANCE_WEIGHT, DEFAULT_SAMPLE_TEMPERATURE, DEFAULT_SAMPLES

    parser.add_argument(
        "--relevance-weight", type=bounded_float(0.0, 100.0), default=DEFAULT_RELEVANCE_WEIGHT, metavar="W",
        help="decoder policies only: how strongly the MiniLM encoder's relevance of each scene type to the "
             "instruction steers the types a learned decoder writes (0: the model alone; default "
             f"{DEFAULT_RELEVANCE_WEIGHT:g}, chosen on the real-scene dev set; docs/learned-policy.md)")
    parser.add_argument(
        "--samples", type=non_negative_int, default=DEFAULT_SAMPLES, metavar="N",
        help="decoder policies only: answers a learned decoder samples beside its greedy one; it gives the one "
             "the planner finds feasible, most of them agree on and, on a tie, the encoder finds closest to the "
             f"instruction (0: the greedy answer alone; default {DEFAULT_SAMPLES}, chosen on the real-scene dev set)")
    parser.add_argument(
        "--sample-temperature", type=bounded_float(0.05, 5.0), default=DEFAULT_SAMPLE_TEMPERATURE, metavar="T",
        help=f"the temperature of those samples (default {DEFAULT_SAMPLE_TEMPERATURE:g})")


def add_llm_options(parser: Any) -> None:
    """Where an `--policy openai:MODEL` endpoint is and how to call it, the same for every command."""
    group = parser.add_argument_group("an LLM as the policy (--policy openai:MODEL)")
    group.add_argument("--llm-url", metavar="URL",
                       help="base URL of an OpenAI-compatible chat-completions endpoint, e.g. http://127.0.0.1:8000/v1 "
                            "(vLLM, llama.cpp, Ollama, a hosted API, or 'tgpo llm serve')")
    group.add_argument("--llm-key-env", metavar="VAR",
                       help="environment variable holding the API key (never pass a key on the command line); "
                            "default: none, for a local server")
    group.add_argument("--llm-timeout", type=positive_float, default=120.0, metavar="S",
                       help="seconds to wait for one reply before a retry (default 120)")
    group.add_argument("--llm-retries", type=non_negative_int, default=3, metavar="N",
                       help="retries with back-off on time-outs, 429 and 5xx (default 3)")
    group.add_argument("--llm-concurrency", type=positive_int, default=4, metavar="N",
                       help="requests in flight at once (default 4)")
    group.add_argument("--llm-cache", metavar="DIR",
                       help="where replies are cached, keyed by model, prompt, seed and parameters, so a re-run "
                            "costs no calls (default ~/.cache/tgpo-embodied/llm-replies; 'none': no cache)")
    group.add_argument("--llm-prompt", choices=("trained", "instructions"), default="trained",
                       help="the messages sent: 'trained', those the project's checkpoints are trained on; "
                            "'instructions', the same with the goal predicates and a worked example, for a general "
                            "model (default trained)")


def llm_settings(args: Any) -> Any:
    """The `--llm-*` options of a parsed command line as `policy.choice.LLMSettings`."""
    from tgpo_embodied.policy.choice import LLMSettings

    return LLMSettings(url=args.llm_url, key_env=args.llm_key_env, timeout_s=args.llm_timeout,
                       retries=args.llm_retries, concurrency=args.llm_concurrency, cache_dir=args.llm_cache,
                       prompt=args.llm_prompt, max_tokens=getattr(args, "max_new_tokens", 1024) or 1024)


def resolve_policy(spec: str | None, verifier: object, **kwargs: object) -> object:
    """`policy.choice.make_policy` for a command: a `--policy` that names no policy is a UsageError."""
    from tgpo_embodied.policy.choice import PolicyChoiceError, make_policy

    try:
        return make_policy(spec, verifier, **kwargs)  # type: ignore[arg-type]
    except PolicyChoiceError as err:
        raise UsageError(str(err)) from None


__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_OK",
    "ArgumentParser",
    "StageBar",
    "UsageError",
    "add_llm_options",
    "add_relevance_option",
    "bounded_float",
    "llm_settings",
    "load_scene_graph",
    "non_negative_int",
    "positive_float",
    "positive_int",
    "prepare_out_dir",
    "printable",
    "probability",
    "read_text",
    "resolve_policy",
    "say",
    "scene_path",
]
