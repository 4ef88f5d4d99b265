"""Where the project keeps what it derives on a user's machine (converted weights, LLM replies): one root,
`$TGPO_CACHE`, else `~/.cache/tgpo-embodied`. Torch-free, so that commands that only call an LLM stay light."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """`$TGPO_CACHE`, else `~/.cache/tgpo-embodied`."""
    env = os.environ.get("TGPO_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "tgpo-embodied"


__all__ = ["cache_dir"]
