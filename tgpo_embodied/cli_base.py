"""What every `tgpo` subcommand shares: exit codes and the usage error that becomes one line on stderr."""

from __future__ import annotations

from pathlib import Path

EXIT_OK = 0
EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Unusable input: reported on stderr with exit code 2, never as a traceback."""


def read_text(path: str, what: str) -> str:
    """A UTF-8 text file, or a UsageError that names the file and the problem."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise UsageError(f"cannot read {what} {path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise UsageError(f"{what} {path} is not UTF-8 text") from None


def resolve_policy(spec: str | None, verifier: object, **kwargs: object) -> object:
    """`policy.choice.make_policy` for a command: a `--policy` that names no policy is a UsageError."""
    from tgpo_embodied.policy.choice import PolicyChoiceError, make_policy

    try:
        return make_policy(spec, verifier, **kwargs)  # type: ignore[arg-type]
    except PolicyChoiceError as err:
        raise UsageError(str(err)) from None


__all__ = ["EXIT_BAD_INPUT", "EXIT_OK", "UsageError", "read_text", "resolve_policy"]
